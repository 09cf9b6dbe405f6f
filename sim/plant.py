"""The SIL plant: dynamics + RK4 integrator + actuators + sensors + current + faults, composed.

Consumes :class:`~firmware_iface.messages.ActuatorCommand` and produces
:class:`~firmware_iface.messages.Telemetry`, exactly the types the vehicle's firmware speaks.
"""

from __future__ import annotations

import collections
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from firmware_iface.messages import ActuatorCommand, Telemetry
from sim.actuators import FinServo, Propeller
from sim.dynamics import make_rhs, rotation_body_to_ned
from sim.environment import Current, CurrentConfig
from sim.errors import FaultSpecError, PlantDiverged, PlantInputError
from sim.faults import FaultSchedule
from sim.integrator import rk4_step
from sim.params import VehicleParams, load_params
from sim.sensors import SensorConfig, SensorSuite, TrueState

DEFAULT_DT_S = 0.05
"""Default RK4 step, s: 2 and 4 steps per control period at the paper's 10 Hz and 5 Hz."""

_MAX_PITCH_RAD = math.radians(85.0)


@dataclass(frozen=True)
class PlantState:
    """The true state of the plant at ``time_s``.

    Attributes:
        eta: [x, y, z, phi, theta, psi], NED m and rad (psi unwrapped, continuous).
        nu: [u, v, w, p, q, r], body velocity over ground, m/s and rad/s.
        nu_r: the same relative to the water (equal to nu without current).
        propeller_rpm, rudder_rad, elevator_rad: actual actuator positions.
        current_ned: the current's velocity in NED, m/s.
    """

    time_s: float
    eta: np.ndarray
    nu: np.ndarray
    nu_r: np.ndarray
    propeller_rpm: float
    rudder_rad: float
    elevator_rad: float
    current_ned: tuple[float, float, float]


def _vector6(name: str, values: Sequence[float] | None) -> list[float]:
    if values is None:
        return [0.0] * 6
    out = [float(v) for v in values]
    if len(out) != 6:
        raise PlantInputError(f"{name} must have 6 components, got {len(out)}")
    if not all(math.isfinite(v) for v in out):
        raise PlantInputError(f"{name} must be finite, got {out}")
    return out


class Plant:
    """MULLAYA in the water, stepped in fixed RK4 steps of ``dt`` s.

    Args:
        params: parameter table (the embedded MULLAYA table by default).
        sensors: noise configuration (noise-free by default).
        current: ocean current (none by default).
        faults: faults to inject (none by default).
        dt: RK4 step, s.
        seed: seed of every random stream (sensor noise, current variation).

    Raises:
        PlantInputError: a non-positive or non-finite ``dt``.
        FaultSpecError: a stuck actuator position beyond the mechanical limits.
    """

    def __init__(
        self,
        params: VehicleParams | None = None,
        *,
        sensors: SensorConfig | None = None,
        current: CurrentConfig | None = None,
        faults: FaultSchedule | None = None,
        dt: float = DEFAULT_DT_S,
        seed: int = 0,
    ) -> None:
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and 0.0 < dt <= 1.0):
            raise PlantInputError(f"integration step dt must be in (0, 1] s, got {dt!r}")
        self.params = params if params is not None else load_params()
        self.dt = float(dt)
        self.faults = faults if faults is not None else FaultSchedule()
        self.sensor_config = sensors if sensors is not None else SensorConfig()
        self._current_config = current if current is not None else CurrentConfig()
        self._seed = seed
        self._rhs = make_rhs(self.params)
        self._check_stuck_faults()
        self.reset()

    def reset(self, eta: Sequence[float] | None = None, nu: Sequence[float] | None = None) -> None:
        """Start again at time 0 with pose ``eta`` and water-relative velocity ``nu`` (zeros by default).

        Also restarts every random stream from the seed, so a reset run repeats exactly.

        Raises:
            PlantInputError: a vector of the wrong length or with non-finite values.
        """
        eta_v = _vector6("eta", eta)
        nu_v = _vector6("nu", nu)
        if abs(eta_v[4]) >= _MAX_PITCH_RAD:
            raise PlantInputError(f"initial pitch {eta_v[4]:.3f} rad is too close to +/-90 deg")
        seeds = np.random.SeedSequence(self._seed).spawn(2)
        self._sensors = SensorSuite(self.sensor_config, np.random.default_rng(seeds[0]), self.faults)
        self._current = Current(self._current_config, np.random.default_rng(seeds[1]))
        self.propeller = Propeller.from_params(self.params)
        self.rudder = FinServo.from_params(self.params)
        self.elevator = FinServo.from_params(self.params)
        self._x = nu_v + eta_v
        self._steps = 0
        self._pending: collections.deque[Telemetry] = collections.deque()

    @property
    def time_s(self) -> float:
        """Plant time, s."""
        return self._steps * self.dt

    def apply(self, command: ActuatorCommand) -> None:
        """Set the actuator set-points (saturated at the mechanical limits; stuck actuators ignore it).

        Raises:
            PlantInputError: ``command`` is not an ActuatorCommand.
        """
        if not isinstance(command, ActuatorCommand):
            raise PlantInputError(f"expected an ActuatorCommand, got {type(command).__name__}")
        self.propeller.command(command.propeller_rpm)
        self.rudder.command(command.rudder_rad)
        self.elevator.command(command.elevator_rad)

    def _check_stuck_faults(self) -> None:
        """Refuse a stuck position beyond this build's mechanical limits (it could never be reached)."""
        limits = {"propeller": (0.0, self.params["propeller.max_rpm"]),
                  "rudder": (-self.params["fins.max_angle"], self.params["fins.max_angle"]),
                  "elevator": (-self.params["fins.max_angle"], self.params["fins.max_angle"])}
        for fault in self.faults.faults:
            if fault.kind == "stuck" and fault.value is not None:
                low, high = limits[fault.target]
                if not low <= fault.value <= high:
                    raise FaultSpecError(f"stuck:{fault.target}={fault.value:g} is beyond the plant's "
                                         f"mechanical range {low:g}..{high:g}")

    def _apply_stuck_faults(self) -> None:
        t = self.time_s
        for name, actuator, attr in (
            ("propeller", self.propeller, "rpm"),
            ("rudder", self.rudder, "angle_rad"),
            ("elevator", self.elevator, "angle_rad"),
        ):
            fault = self.faults.find("stuck", name, t)
            if fault is not None and fault.value is not None:
                setattr(actuator, attr, fault.value)
            actuator.stuck = fault is not None

    def advance(self, duration_s: float) -> None:
        """Integrate forward by ``duration_s`` s, rounded to whole steps of ``dt``.

        Raises:
            PlantInputError: negative or non-finite duration.
            PlantDiverged: the state became non-finite or pitch reached +/-85 deg.
        """
        if not (math.isfinite(duration_s) and duration_s >= 0.0):
            raise PlantInputError(f"duration must be finite and >= 0, got {duration_s!r}")
        n_steps = int(round(duration_s / self.dt))
        rhs, dt, x = self._rhs, self.dt, self._x
        has_faults = bool(self.faults.faults)
        for _ in range(n_steps):
            if has_faults:
                self._apply_stuck_faults()
            # Actuators move over the step; the dynamics see the mean of the start and end values
            # (trapezoidal hold), which keeps the scheme second order where a zero-order hold is first.
            thrust0, torque0 = self.propeller.thrust_torque()
            rudder0, elevator0 = self.rudder.angle_rad, self.elevator.angle_rad
            self.propeller.step(dt)
            self.rudder.step(dt)
            self.elevator.step(dt)
            thrust1, torque1 = self.propeller.thrust_torque()
            x = rk4_step(rhs, x, dt, 0.5 * (thrust0 + thrust1), 0.5 * (torque0 + torque1),
                         0.5 * (rudder0 + self.rudder.angle_rad), 0.5 * (elevator0 + self.elevator.angle_rad),
                         self._current.velocity_ned())
            self._current.advance(dt)
            self._steps += 1
            if not abs(x[10]) < _MAX_PITCH_RAD:  # also catches NaN, which spreads into pitch at once
                self._x = x
                raise PlantDiverged(
                    f"pitch {math.degrees(x[10]):.1f} deg at t = {self.time_s:.2f} s: outside the Euler-angle model"
                )
        self._x = x
        if not all(math.isfinite(v) for v in x):
            raise PlantDiverged(f"plant state became non-finite at t = {self.time_s:.2f} s")

    @property
    def state(self) -> PlantState:
        """The true state now (copies; changing them does not change the plant)."""
        x = self._x
        nu_r = np.array(x[:6])
        eta = np.array(x[6:])
        current = self._current.velocity_ned()
        R = rotation_body_to_ned(eta[3], eta[4], eta[5])
        nu = nu_r.copy()
        nu[:3] += R.T @ np.asarray(current)
        return PlantState(
            time_s=self.time_s,
            eta=eta,
            nu=nu,
            nu_r=nu_r,
            propeller_rpm=self.propeller.rpm,
            rudder_rad=self.rudder.angle_rad,
            elevator_rad=self.elevator.angle_rad,
            current_ned=current,
        )

    def measure(self) -> Telemetry | None:
        """A sensor snapshot now, or None while telemetry is in dropout or still delayed."""
        x = self._x
        nu = x[:6]
        current = self._current.velocity_ned()
        if current != (0.0, 0.0, 0.0):
            # The DVL sees velocity over ground: add the current, rotated into the body frame.
            R = rotation_body_to_ned(x[9], x[10], x[11])
            nu = list(nu)
            nu[:3] = (np.asarray(nu[:3]) + R.T @ np.asarray(current)).tolist()
        truth = TrueState(
            self.time_s,
            tuple(x[6:]),  # type: ignore[arg-type]
            tuple(nu),  # type: ignore[arg-type]
            (self.propeller.rpm, self.rudder.angle_rad, self.elevator.angle_rad),
        )
        snapshot = self._sensors.measure(truth)
        t = truth.time_s
        if self.faults.find("dropout", "telemetry", t):
            return None
        delay = self.faults.find("delay", "telemetry", t)
        if delay is None and not self._pending:
            return snapshot
        # Delayed telemetry: snapshots keep their own time stamps and come out late, in order.
        self._pending.append(snapshot)
        lag = delay.value if delay is not None and delay.value is not None else 0.0
        ready = None
        while self._pending and self._pending[0].time_s <= t - lag + 1e-9:
            ready = self._pending.popleft()
        return ready

    def active_faults(self) -> tuple[str, ...]:
        """Names of the faults active now."""
        return self.faults.active_names(self.time_s)
