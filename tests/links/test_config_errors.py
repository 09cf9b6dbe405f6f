"""Bad link, fault and deadman settings are refused up front with the package's own error.

Each is checked where it is raised (the link, the vehicle, the fault parser, the firmware) and at
the command line, which must end non-zero with one ``Error:`` line.
"""

from __future__ import annotations

import pytest
from click.testing import CliRunner

from firmware_iface import LinkConfigError, open_link
from firmware_iface.errors import FirmwareIfaceError
from hil.cli import main
from sim.errors import FaultSpecError, SimError
from sim.faults import Fault, FaultSchedule
from sim.firmware import DEADMAN_RANGE_S, DeadmanRangeError, Firmware
from sim.plant import Plant
from sim.vehicle_mavlink import MavlinkVehicle


@pytest.mark.parametrize("device", ["nonsense", "udpin:127.0.0.1", "udpout::14550", "tcp:host:99999",
                                    "udp:127.0.0.1:14550:9", "udpin:127.0.0.1:x"])
def test_a_malformed_mavlink_url_is_a_link_config_error_naming_the_forms(device: str) -> None:
    with pytest.raises(LinkConfigError, match="udpout:HOST:PORT") as info:
        open_link(f"mavlink:{device}")
    assert isinstance(info.value, FirmwareIfaceError)
    with pytest.raises(LinkConfigError, match="udpin:HOST:PORT"):
        MavlinkVehicle(Firmware(Plant()), device)


@pytest.mark.parametrize("device", ["udpin:0.0.0.0:14550", "udpout:127.0.0.1:14550", "tcp:localhost:5760",
                                    "/dev/ttyUSB0", "/dev/ttyACM0,115200", "COM3,57600"])
def test_the_documented_mavlink_forms_are_accepted(device: str) -> None:
    assert open_link(f"mavlink:{device}").device == device  # type: ignore[attr-defined]


@pytest.mark.parametrize("spec", ["stuck:rudder=999@1", "stuck:elevator=-0.6", "stuck:propeller=-1",
                                  "stuck:propeller=3001@2-4"])
def test_a_stuck_position_off_the_wire_range_is_refused_at_parse_time(spec: str) -> None:
    with pytest.raises(FaultSpecError, match="out of range") as info:
        Fault.parse(spec)
    assert isinstance(info.value, SimError)


def test_a_stuck_position_beyond_the_mechanical_limit_is_refused_by_the_plant() -> None:
    faults = FaultSchedule.parse(["stuck:rudder=0.4@1"])  # 23 deg: on the wire, past the 15 deg stop
    with pytest.raises(FaultSpecError, match="mechanical"):
        Plant(faults=faults)
    Plant(faults=FaultSchedule.parse(["stuck:rudder=0.2@1", "stuck:propeller=3000"]))


@pytest.mark.parametrize("deadman_s", [1e9, 0.0, -1.0, float("nan"), float("inf"), 0.01, 6.0])
def test_a_deadman_outside_its_range_is_refused(deadman_s: float) -> None:
    with pytest.raises(DeadmanRangeError) as info:
        Firmware(Plant(), deadman_s=deadman_s)
    assert isinstance(info.value, SimError)
    with pytest.raises(LinkConfigError, match="deadman"):
        open_link("sil:", deadman_s=deadman_s)


def test_the_deadman_range_ends_are_accepted() -> None:
    for deadman_s in DEADMAN_RANGE_S:
        assert Firmware(Plant(), deadman_s=deadman_s).deadman_s == deadman_s


@pytest.mark.parametrize("args, expected", [
    (["sil", "--mavlink", "nonsense", "--duration", "1"], "udpin:HOST:PORT"),
    (["sil", "--mavlink", "udpin:127.0.0.1:0", "--duration", "1", "--fault", "stuck:rudder=999@1"], "out of range"),
    (["sil", "--mavlink", "udpin:127.0.0.1:0", "--duration", "1", "--deadman", "1e9"], "deadman"),
    (["sil", "--mavlink", "udpin:127.0.0.1:0", "--duration", "1", "--deadman", "0"], "deadman"),
    (["sil", "--mavlink", "udpin:127.0.0.1:0", "--duration", "1", "--deadman", "-1"], "deadman"),
    (["dive", "--link", "mavlink:nonsense", "--controller", "constant", "--command", "0,0,0"], "udpout:HOST:PORT"),
    (["dive", "--controller", "constant", "--command", "0,0,0", "--fault", "stuck:rudder=999@1"], "out of range"),
])  # fmt: skip
def test_the_cli_ends_with_one_error_line(args: list[str], expected: str, tmp_path) -> None:  # type: ignore[no-untyped-def]
    result = CliRunner().invoke(main, [*args, *(["--log-dir", str(tmp_path)] if args[0] == "dive" else [])])
    assert result.exit_code != 0
    error_lines = [line for line in result.output.splitlines() if line.startswith("Error:")]
    assert len(error_lines) == 1 and expected in error_lines[0], result.output
