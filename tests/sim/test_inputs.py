"""Bad input to the plant and its messages is a clear, specific error."""

from __future__ import annotations

import math

import pytest

from firmware_iface.errors import MessageError
from firmware_iface.messages import ActuatorCommand
from sim.errors import FaultSpecError, PlantDiverged, PlantInputError
from sim.faults import Fault, FaultSchedule
from sim.params import load_params
from sim.plant import Plant


@pytest.mark.parametrize(
    "args",
    [
        (math.nan, 0, 0),
        (1000, math.inf, 0),
        (1000, 0, -math.nan),
        (-1.0, 0, 0),  # no reverse
        (3001.0, 0, 0),
        (1000, math.radians(31), 0),
        (1000, 0, -math.radians(31)),
        ("fast", 0, 0),
    ],
)
def test_invalid_commands_are_rejected_at_the_message(args) -> None:
    with pytest.raises(MessageError):
        ActuatorCommand(*args)


def test_plant_rejects_non_commands_and_bad_states() -> None:
    p = Plant()
    with pytest.raises(PlantInputError):
        p.apply((1000, 0, 0))  # type: ignore[arg-type]
    with pytest.raises(PlantInputError, match="finite"):
        p.reset(eta=[0, 0, math.nan, 0, 0, 0])
    with pytest.raises(PlantInputError, match="6 components"):
        p.reset(nu=[1, 0, 0])
    with pytest.raises(PlantInputError, match="90 deg"):
        p.reset(eta=[0, 0, 5, 0, math.radians(89), 0])
    with pytest.raises(PlantInputError):
        p.advance(math.nan)
    with pytest.raises(PlantInputError):
        p.advance(-1.0)
    for dt in (0.0, -0.1, math.nan, 5.0):
        with pytest.raises(PlantInputError):
            Plant(dt=dt)


def test_mechanical_limits_saturate_a_valid_command() -> None:
    p = Plant()
    p.apply(ActuatorCommand(3000, math.radians(30), -math.radians(30)))
    p.advance(3.0)
    limit = load_params()["fins.max_angle"]
    assert p.state.rudder_rad == pytest.approx(limit)
    assert p.state.elevator_rad == pytest.approx(-limit)


def test_divergence_is_reported_not_silent() -> None:
    # A made-up hull with a huge Munk moment pitches over: the plant must say so when it happens.
    params = load_params().with_overrides({"coefficients.Muw": 500.0})
    p = Plant(params)
    p.reset(eta=[0, 0, 20, 0, 0.05, 0], nu=[1.0, 0, 0, 0, 0, 0])
    p.apply(ActuatorCommand(3000, 0, 0))
    with pytest.raises(PlantDiverged, match="pitch"):
        p.advance(60.0)
    assert p.time_s < 60.0, "stopped at the step where it happened"


@pytest.mark.parametrize(
    "spec",
    ["nan", "nan:sonar", "boil:depth", "delay:telemetry", "delay:depth=1", "stuck:depth", "nan:depth@5-2", "nan:depth@x"],
)
def test_bad_fault_specs(spec: str) -> None:
    with pytest.raises(FaultSpecError):
        Fault.parse(spec)


def test_fault_spec_forms() -> None:
    f = Fault.parse("delay:telemetry=0.8@2-10")
    assert (f.kind, f.target, f.value, f.start_s, f.end_s) == ("delay", "telemetry", 0.8, 2.0, 10.0)
    g = Fault.parse("stuck:rudder@12")
    assert g.end_s == math.inf and g.value is None
    assert FaultSchedule.parse(["nan:depth"]).find("nan", "depth", 1e6) is not None
