"""The bridge signs with a key from a key file (URL option) or the environment, never a CLI option,
and a timeout against a vehicle that enforces signing says that signing is the likely cause."""

from __future__ import annotations

import asyncio
import hashlib
from pathlib import Path

import pytest
from click.testing import CliRunner

from firmware_iface import ActuatorCommand, LinkConfigError, LinkTimeout, open_link
from firmware_iface.transports.mavlink_keys import ENV_KEY, ENV_KEY_FILE
from hil.cli import main
from hil.errors import ExitCode
from hil.logs import read_episode
from sim.plant import Plant
from sim.vehicle_mavlink import MavlinkVehicle
from tests.links.conftest import SpyFirmware, connected, run
from tests.links.test_sil_cli import _start_sil, _stop

KEY = "mullaya shared secret"


def _key_file(tmp_path: Path, text: str, mode: int = 0o600) -> Path:
    path = tmp_path / "mavlink.key"
    path.write_text(text)
    path.chmod(mode)
    return path


async def _arm_and_command(h) -> None:  # type: ignore[no-untyped-def]
    await h.link.arm(timeout=3.0)
    await h.link.send_command(ActuatorCommand(900.0, 0.0, 0.0))
    await h.link.next_telemetry(2.0)
    assert h.firmware.armed


def test_the_key_from_a_url_key_file_arms_a_signing_vehicle(tmp_path: Path) -> None:
    path = _key_file(tmp_path, KEY + "\n")

    async def body() -> None:
        firmware = SpyFirmware(Plant())
        async with MavlinkVehicle(firmware, "udpin:127.0.0.1:0", signing_key=KEY) as vehicle:
            url = f"mavlink:udpout:127.0.0.1:{vehicle.local_port}?signing_key_file={path}"
            async with open_link(url) as link:
                await link.arm(timeout=3.0)
                assert firmware.armed and link.health().dropped == 0

    run(body())


@pytest.mark.parametrize("source", ["file", "value", "hex file"])
def test_the_key_from_the_environment_arms_a_signing_vehicle(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                             source: str) -> None:
    if source == "file":
        monkeypatch.setenv(ENV_KEY_FILE, str(_key_file(tmp_path, KEY)))
    elif source == "value":
        monkeypatch.setenv(ENV_KEY, KEY)
    else:
        monkeypatch.setenv(ENV_KEY_FILE, str(_key_file(tmp_path, hashlib.sha256(KEY.encode()).hexdigest())))

    async def body() -> None:
        async with connected("mavlink", vehicle_options={"signing_key": KEY}) as h:
            await _arm_and_command(h)

    run(body())


def test_bad_key_sources_are_config_errors(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    url = "mavlink:udpout:127.0.0.1:14550"
    with pytest.raises(LinkConfigError, match="chmod 600"):
        open_link(f"{url}?signing_key_file={_key_file(tmp_path, KEY, 0o644)}")
    with pytest.raises(LinkConfigError, match="cannot read"):
        open_link(f"{url}?signing_key_file={tmp_path / 'missing'}")
    with pytest.raises(LinkConfigError, match="empty"):
        open_link(f"{url}?signing_key_file={_key_file(tmp_path, chr(10))}")
    with pytest.raises(LinkConfigError, match="unknown mavlink: URL option"):
        open_link(f"{url}?signing_key={KEY}")  # the key itself never goes into a URL
    monkeypatch.setenv(ENV_KEY, KEY)
    monkeypatch.setenv(ENV_KEY_FILE, str(_key_file(tmp_path, KEY)))
    with pytest.raises(LinkConfigError, match="not both"):
        open_link(url)


def test_an_unsigned_bridge_that_hears_signed_heartbeats_is_told_the_vehicle_signs() -> None:
    async def body() -> None:
        firmware = SpyFirmware(Plant())
        # The bridge listens and the vehicle sends first, so the bridge hears its signed messages.
        link = open_link("mavlink:udpin:127.0.0.1:0")
        connecting = asyncio.ensure_future(link.connect(5.0))
        try:
            while link.local_port is None:  # type: ignore[attr-defined]
                await asyncio.sleep(0.01)
            vehicle = MavlinkVehicle(firmware, f"udpout:127.0.0.1:{link.local_port}",  # type: ignore[attr-defined]
                                     signing_key=KEY)
            async with vehicle:
                await connecting
                with pytest.raises(LinkTimeout, match="no answer to arm.*vehicle signs its messages"):
                    await link.arm(timeout=1.0)
                assert not firmware.armed
        finally:
            connecting.cancel()
            await link.close()

    run(body())


def test_an_unsigned_bridge_that_hears_nothing_is_told_about_signing() -> None:
    async def body() -> None:
        with pytest.raises(LinkTimeout, match="no heartbeat.*enforces MAVLink 2 signing"):
            async with connected("mavlink", vehicle_options={"signing_key": KEY}, connect_timeout=1.0):
                pass  # pragma: no cover

    run(body())


def test_a_bridge_with_another_key_is_told_that_the_keys_differ() -> None:
    async def body() -> None:
        with pytest.raises(LinkTimeout, match="no heartbeat.*signing.*key.*(differ|match)"):
            async with connected("mavlink", vehicle_options={"signing_key": KEY},
                                 link_options={"signing_key": "another key"}, connect_timeout=1.0):
                pass  # pragma: no cover

    run(body())


def test_an_unsigned_vehicle_times_out_without_a_signing_hint() -> None:
    async def body() -> None:
        async with connected("mavlink", firmware=SpyFirmware(Plant(faults=None))) as h:
            await h.vehicle.stop()  # type: ignore[union-attr]
            with pytest.raises(LinkTimeout) as info:
                await h.link.arm(timeout=0.6)
            assert "signing" not in str(info.value)

    run(body())


def test_hil_dive_signs_with_the_environment_key_and_names_signing_without_it(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    envelope = tmp_path / "envelope.toml"
    from importlib import resources

    envelope.write_text(resources.files("hil.data").joinpath("envelope.toml").read_text()
                        .replace("hold_s = 5.0", "hold_s = 0.0"))
    proc, port = _start_sil("--signing-key", KEY, "--depth", "1")
    try:
        args = ["dive", "--link", f"mavlink:udpout:127.0.0.1:{port}", "--controller", "constant",
                "--command", "800,0,0", "--duration", "1", "--envelope", str(envelope),
                "--log-dir", str(tmp_path / "logs")]
        unsigned = CliRunner().invoke(main, args)
        assert unsigned.exit_code != 0
        errors = [line for line in unsigned.output.splitlines() if line.startswith("Error:")]
        assert len(errors) == 1 and "signing" in errors[0] and "not armed" in errors[0], unsigned.output
        monkeypatch.setenv(ENV_KEY_FILE, str(_key_file(tmp_path, KEY)))
        signed = CliRunner().invoke(main, [*args[:-1], str(tmp_path / "signed")])
        # Armed and flown: completed (0) or, on a loaded machine, aborted on late telemetry (3).
        assert signed.exit_code in (ExitCode.OK, ExitCode.ABORTED), signed.output
        [log] = (tmp_path / "signed").glob("*.mcap")
        names = [e.name for e in read_episode(log).events]
        assert "vehicle.armed" in names and "safe.commanded" in names, signed.output
    finally:
        _stop(proc)
