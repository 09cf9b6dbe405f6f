"""The field preflight: the checklist an operator runs before arming for a dive.

Passive checks first (link, every sensor fresh, depth at the surface, attitude plausible); only if
they all pass, the vehicle is armed at the surface for a restrained actuator sweep (each fin to
+/- a few degrees and back, the propeller to a low rpm for a moment, each checked against the
vehicle's actuator feedback) and a deadman test (commands stop; the vehicle must report its
deadman within the deadman time), then disarmed. Every wait goes through the link's clock, so
the same code checks a vehicle on the wall clock and the SIL plant in virtual time.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

from firmware_iface.errors import LinkError
from firmware_iface.link import Link
from firmware_iface.messages import ActuatorCommand, Telemetry
from hil.episode.states import PreflightError

SENSORS = {
    "depth": ("depth_m",),
    "attitude": ("roll_rad", "pitch_rad", "yaw_rad"),
    "rates": ("p_rad_s", "q_rad_s", "r_rad_s"),
    "velocity": ("u_m_s", "v_m_s", "w_m_s"),
    "position": ("north_m", "east_m"),
    "actuators": ("propeller_rpm", "rudder_rad", "elevator_rad"),
}
"""Telemetry fields by sensor: each must have given a finite reading within ``fresh_s``."""
ACTUATORS = ("rudder", "elevator", "propeller")


@dataclass(frozen=True)
class PreflightLimits:
    """Tolerances and sizes of the checks (SI units; angles in rad)."""

    connect_s: float = 5.0
    heartbeat_age_s: float = 2.0
    listen_s: float = 2.0
    fresh_s: float = 1.5
    surface_depth_m: float = 0.5
    attitude_rad: float = math.radians(25.0)
    fin_rad: float = math.radians(5.0)
    fin_tolerance_rad: float = math.radians(1.5)
    fin_hold_s: float = 1.0
    rpm: float = 400.0
    rpm_tolerance: float = 0.35
    rpm_hold_s: float = 2.5
    deadman_s: float = 0.5
    deadman_margin_s: float = 1.0


@dataclass(frozen=True)
class Check:
    """One line of the checklist: its name, pass or fail, and the figure it was judged on."""

    name: str
    passed: bool
    detail: str


@dataclass
class PreflightReport:
    """The checklist's lines, in order; ``passed`` when every one passed."""

    checks: list[Check] = field(default_factory=list)
    depth_offset_m: float | None = None

    @property
    def passed(self) -> bool:
        """True when every check passed."""
        return bool(self.checks) and all(c.passed for c in self.checks)

    @property
    def failed(self) -> list[str]:
        """The names of the checks that failed."""
        return [c.name for c in self.checks if not c.passed]

    def as_dict(self) -> dict[str, Any]:
        """For the dive log's metadata and ``--json``."""
        return {"passed": self.passed, "depth_offset_m": self.depth_offset_m, "checks": [asdict(c) for c in self.checks]}


async def run_preflight(link: Link, limits: PreflightLimits = PreflightLimits()) -> PreflightReport:
    """Run the checklist on ``link`` and leave the vehicle disarmed; the report.

    Raises:
        asyncio.CancelledError: re-raised after the vehicle was told to disarm.
    """
    report = PreflightReport()
    if not await _link(link, limits, report) or not await _passive(link, limits, report):
        return report
    if not _reported_faults(link, report):
        return report  # a vehicle that knows an actuator is bad is not armed to find it out
    try:
        await link.arm(limits.connect_s)
    except LinkError as exc:
        report.checks.append(Check("arm", False, f"the vehicle did not arm: {exc}"))
        return report
    try:
        await _sweep(link, limits, report)
        await _deadman(link, limits, report)
    finally:
        try:
            await link.send_command(ActuatorCommand.neutral(link.clock.now()))
            await link.disarm(limits.connect_s)
        except LinkError as exc:
            report.checks.append(Check("disarm", False, f"could not disarm: {exc}"))
    return report


def require(report: PreflightReport) -> None:
    """Raise when the checklist failed (the dive must not arm).

    Raises:
        PreflightError: naming the failed checks.
    """
    if not report.passed:
        details = "; ".join(f"{c.name}: {c.detail}" for c in report.checks if not c.passed)
        raise PreflightError(f"preflight failed ({details}); the vehicle was not armed for the dive")


async def _link(link: Link, limits: PreflightLimits, report: PreflightReport) -> bool:
    try:
        if not link.health().connected:
            await link.connect(limits.connect_s)
    except LinkError as exc:
        report.checks.append(Check("link", False, f"no vehicle heartbeat: {exc}"))
        return False
    await _wait(link, limits.listen_s)
    health = link.health()
    age = health.heartbeat_age_s
    ok = health.connected and age is not None and age <= limits.heartbeat_age_s
    status = link.status
    if ok and status is not None and status.armed:
        report.checks.append(Check("link", False, "the vehicle is already armed by someone else"))
        return False
    report.checks.append(Check("link", ok, f"heartbeat age {age if age is None else round(age, 2)} s "
                                           f"(limit {limits.heartbeat_age_s:g} s), {health.dropped} dropped"))
    return ok


async def _passive(link: Link, limits: PreflightLimits, report: PreflightReport) -> bool:
    seen = await _collect(link, limits.listen_s)
    now = link.clock.now()
    stale = []
    for sensor, names in SENSORS.items():
        for name in names:
            t = seen.get(name)
            if t is None or now - t > limits.fresh_s:
                stale.append(f"{sensor}.{name}")
    report.checks.append(Check("telemetry", not stale, "every sensor fresh" if not stale
                               else f"stale or missing: {', '.join(stale)} (within {limits.fresh_s:g} s)"))
    tel = link.latest_telemetry
    depth = tel.depth_m if tel is not None else None
    ok = depth is not None and math.isfinite(depth) and abs(depth) <= limits.surface_depth_m
    report.depth_offset_m = depth if ok else None
    report.checks.append(Check("depth", ok, f"{depth if depth is None else round(depth, 3)} m at the surface "
                                            f"(within {limits.surface_depth_m:g} m; recorded as the zero offset)"))
    roll, pitch = (tel.roll_rad, tel.pitch_rad) if tel is not None else (None, None)
    ok = all(v is not None and math.isfinite(v) and abs(v) <= limits.attitude_rad for v in (roll, pitch))
    report.checks.append(Check("attitude", ok, f"roll {_deg(roll)}, pitch {_deg(pitch)} deg "
                                               f"(within {math.degrees(limits.attitude_rad):g})"))
    return all(c.passed for c in report.checks)


def _reported_faults(link: Link, report: PreflightReport) -> bool:
    """Fail the actuator checks the vehicle's own status already fails (``stuck:rudder``...)."""
    faults = link.status.faults if link.status is not None else ()
    ok = True
    for name in ACTUATORS:
        named = [f for f in faults if name in f]
        if named:
            ok = False
            report.checks.append(Check(f"actuator.{name}", False, f"the vehicle reports {', '.join(named)}"))
    return ok


async def _sweep(link: Link, limits: PreflightLimits, report: PreflightReport) -> None:
    for name, field_name in (("rudder", "rudder_rad"), ("elevator", "elevator_rad")):
        errors = []
        for target in (limits.fin_rad, -limits.fin_rad, 0.0):
            await _hold(link, {field_name: target}, limits.fin_hold_s)
            actual = getattr(link.latest_telemetry, field_name, None)
            errors.append(math.inf if actual is None or not math.isfinite(actual) else abs(actual - target))
        worst = max(errors)
        report.checks.append(Check(f"actuator.{name}", worst <= limits.fin_tolerance_rad,
                                   f"+/-{math.degrees(limits.fin_rad):g} deg and back: worst error "
                                   f"{math.degrees(worst):.2f} deg (tolerance {math.degrees(limits.fin_tolerance_rad):g})"))
    await _hold(link, {"propeller_rpm": limits.rpm}, limits.rpm_hold_s)
    actual = getattr(link.latest_telemetry, "propeller_rpm", None)
    ok = actual is not None and math.isfinite(actual) and abs(actual - limits.rpm) <= limits.rpm_tolerance * limits.rpm
    await _hold(link, {}, limits.fin_hold_s)
    report.checks.append(Check("actuator.propeller", ok, f"{limits.rpm:g} rpm for {limits.rpm_hold_s:g} s: "
                                                         f"feedback {actual if actual is None else round(actual)} rpm "
                                                         f"(tolerance {limits.rpm_tolerance:.0%})"))


async def _deadman(link: Link, limits: PreflightLimits, report: PreflightReport) -> None:
    await _hold(link, {"propeller_rpm": limits.rpm}, 0.5)
    start = link.clock.now()
    deadline = start + limits.deadman_s + limits.deadman_margin_s
    while link.clock.now() < deadline:  # no commands: the vehicle's deadman must take over
        status = link.status
        if status is not None and status.deadman:
            break
        await link.clock.sleep_until(link.clock.now() + 0.05)
    status = link.status
    took = link.clock.now() - start
    ok = status is not None and status.deadman
    report.checks.append(Check("deadman", ok, f"safe {took:.2f} s after the last command (deadman "
                                              f"{limits.deadman_s:g} s + {limits.deadman_margin_s:g} s for its report)"
                               if ok else f"no deadman reported within {took:.2f} s of the last command"))


async def _hold(link: Link, values: dict[str, float], seconds: float, period_s: float = 0.1) -> None:
    """Send one command (neutral but ``values``) every ``period_s`` for ``seconds``."""
    end = link.clock.now() + seconds
    while link.clock.now() < end:
        await link.send_command(ActuatorCommand(values.get("propeller_rpm", 0.0), values.get("rudder_rad", 0.0),
                                                values.get("elevator_rad", 0.0), link.clock.now()))
        await link.clock.sleep_until(min(end, link.clock.now() + period_s))


async def _collect(link: Link, seconds: float) -> dict[str, float]:
    """Link time of each telemetry field's newest finite reading over ``seconds``."""
    seen: dict[str, float] = {}
    end = link.clock.now() + seconds
    last: Telemetry | None = None
    while True:
        tel = link.latest_telemetry
        if tel is not None and tel is not last:
            last = tel
            for names in SENSORS.values():
                for name in names:
                    v = getattr(tel, name)
                    if v is not None and math.isfinite(v):
                        seen[name] = link.clock.now()
        if link.clock.now() >= end:
            return seen
        await link.clock.sleep_until(min(end, link.clock.now() + 0.05))


async def _wait(link: Link, seconds: float) -> None:
    end = link.clock.now() + seconds
    while link.clock.now() < end:
        await link.clock.sleep_until(min(end, link.clock.now() + 0.1))


def _deg(v: float | None) -> str:
    return "none" if v is None or not math.isfinite(v) else f"{math.degrees(v):.1f}"
