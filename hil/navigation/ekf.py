"""An extended Kalman filter (filterpy) over pose and body velocity.

State ``x = [x, y, z, phi, theta, psi, u, v, w, p, q, r]`` (eta then nu, Fossen's notation, NED m,
rad, body m/s over ground and rad/s).

Noise models (documented; set them from the sensor datasheet or the scenario):

* Process: the kinematics ``eta_dot = J(eta) nu`` are exact; the body velocities are random walks
  driven by white acceleration with spectral densities ``accel_psd`` ((m/s^2)^2 s) and
  ``angular_accel_psd`` ((rad/s^2)^2 s), 0.01 by default (a velocity change of about 3 cm/s per
  0.1 s tick, tuned on the SIL plant's manoeuvres: pose error a third, velocity error half the raw
  sensor error at the paper's noise). That the filter knows nothing of the hull's dynamics is
  deliberate: the same filter runs on any vehicle build and on the real thing.
* Measurement: each sensor a direct, white, unbiased reading of its states with the variance in
  :class:`NavNoise` (the paper's runs: 0.005 or 0.001 on everything). A sensor that produced no
  reading (``None``) is simply not fused that tick.
* Gate: every sensor group's reading is tested on its innovation against the prediction before
  it is fused: the normalised squared innovation ``y^T S^-1 y`` (``S = H P H^T + R``) is
  chi-square with as many degrees of freedom as the group has readings, and a reading beyond
  the ``1 - GATE_FALSE_ALARM`` quantile is refused and counted (:meth:`take_rejections`). One
  outlier (a position fix kilometres off) then moves nothing; a sensor whose readings keep
  failing (``UNHEALTHY_AFTER`` in a row) makes the filter unhealthy (:attr:`unhealthy_reason`),
  which the episode manager turns into an abort on that cause. A group is gated only after its
  first reading was fused, so a first fix far from the start guess is taken.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from firmware_iface.angles import wrap_angle
from firmware_iface.messages import Telemetry
from hil.navstate import NavState
from hil.errors import HilError

_GROUPS: dict[str, tuple[tuple[str, ...], tuple[int, ...]]] = {
    "depth": (("depth_m",), (2,)),
    "attitude": (("roll_rad", "pitch_rad", "yaw_rad"), (3, 4, 5)),
    "rates": (("p_rad_s", "q_rad_s", "r_rad_s"), (9, 10, 11)),
    "dvl": (("u_m_s", "v_m_s", "w_m_s"), (6, 7, 8)),
    "position": (("north_m", "east_m"), (0, 1)),
}
_ANGLES = (3, 5)  # roll and yaw wrap; pitch stays within +/-90 deg

GATE_FALSE_ALARM = 1e-4
"""Probability that a consistent reading fails the innovation gate (per group and snapshot)."""
UNHEALTHY_AFTER = 5
"""Readings of one sensor group refused in a row before the filter calls itself unhealthy."""


@functools.cache
def gate_threshold(dof: int) -> float:
    """The chi-square gate on a reading's normalised innovation with ``dof`` components."""
    from scipy.stats import chi2  # on first use: scipy.stats alone takes a second to import

    return float(chi2.ppf(1.0 - GATE_FALSE_ALARM, dof))


@dataclass(frozen=True)
class Rejection:
    """A reading the innovation gate refused.

    Attributes:
        t_s: filter time, s.
        group: sensor group (``depth``, ``attitude``, ``rates``, ``dvl``, ``position``).
        distance2: its normalised squared innovation.
        threshold: the gate it exceeded.
        in_a_row: readings of this group refused in a row, this one included.
    """

    t_s: float
    group: str
    distance2: float
    threshold: float
    in_a_row: int


class NavigationError(HilError, ValueError):
    """The filter was given unusable input (e.g. a non-finite reading) or is not initialised."""


@dataclass(frozen=True)
class NavNoise:
    """Sensor variances (unit^2) and process noise densities of the filter.

    Attributes:
        depth_var, attitude_var, rates_var, dvl_var, position_var: measurement variances.
        accel_psd: white linear acceleration density driving u, v, w, (m/s^2)^2 s.
        angular_accel_psd: white angular acceleration density driving p, q, r, (rad/s^2)^2 s.
        initial_position_var: position variance before the first fix, m^2.
    """

    depth_var: float = 0.005
    attitude_var: float = 0.005
    rates_var: float = 0.005
    dvl_var: float = 0.005
    position_var: float = 0.005
    accel_psd: float = 0.01
    angular_accel_psd: float = 0.01
    initial_position_var: float = 100.0

    @classmethod
    def uniform(cls, variance: float) -> "NavNoise":
        """The same measurement variance on every sensor (the paper's setting)."""
        return cls(variance, variance, variance, variance, variance)

    def variance(self, group: str) -> float:
        """Measurement variance of a sensor group."""
        return float(getattr(self, f"{group}_var"))


def _kinematics(x: np.ndarray) -> np.ndarray:
    """d/dt of the state under eta_dot = J(eta) nu, nu_dot = 0."""
    _, _, _, phi, theta, psi, u, v, w, p, q, r = x
    sph, cph, sth, cth, sps, cps = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta), math.sin(psi), math.cos(psi)
    cth = math.copysign(max(abs(cth), 1e-3), cth)  # keep the Euler singularity finite
    return np.array([
        cps * cth * u + (cps * sth * sph - sps * cph) * v + (cps * sth * cph + sps * sph) * w,
        sps * cth * u + (sps * sth * sph + cps * cph) * v + (sps * sth * cph - cps * sph) * w,
        -sth * u + cth * sph * v + cth * cph * w,
        p + (q * sph + r * cph) * sth / cth,
        q * cph - r * sph,
        (q * sph + r * cph) / cth,
        0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
    ])


@functools.cache
def _ekf_class() -> type:
    """filterpy's EKF with the nonlinear state prediction of the kinematics (Euler step); imported on
    first use, since filterpy pulls in much of scipy and a command's ``--help`` should not wait for it."""
    from filterpy.kalman import ExtendedKalmanFilter

    class _Ekf(ExtendedKalmanFilter):  # type: ignore[misc]
        dt = 0.1

        def predict_x(self, u: object = 0) -> None:
            x = self.x[:, 0]
            self.x = (x + self.dt * _kinematics(x)).reshape(-1, 1)

    return _Ekf


class NavigationFilter:
    """Fuses telemetry snapshots into a :class:`NavState` with covariance."""

    def __init__(self, noise: NavNoise | None = None) -> None:
        self.noise = noise or NavNoise()
        self._ekf = _ekf_class()(dim_x=12, dim_z=1)
        self._t: float | None = None
        self._fused: set[str] = set()
        self._in_a_row: dict[str, int] = {group: 0 for group in _GROUPS}
        self._pending: list[Rejection] = []
        self.rejections: dict[str, int] = {group: 0 for group in _GROUPS}
        """Readings refused by the innovation gate, per sensor group, since initialisation."""

    @property
    def initialised(self) -> bool:
        """True after the first snapshot."""
        return self._t is not None

    @property
    def covariance_diag(self) -> np.ndarray:
        """Diagonal of the state covariance (units of the state squared)."""
        return np.diag(self._ekf.P).copy()

    @property
    def unhealthy_reason(self) -> str | None:
        """Why the estimate cannot be trusted (a sensor group failing the gate persistently), or None."""
        failing = [g for g, n in self._in_a_row.items() if n >= UNHEALTHY_AFTER]
        if not failing:
            return None
        return (f"navigation unhealthy: {', '.join(failing)} readings failed the innovation gate "
                f"{max(self._in_a_row[g] for g in failing)} times in a row")

    def take_rejections(self) -> list[Rejection]:
        """The readings refused since the last call (for the log)."""
        pending, self._pending = self._pending, []
        return pending

    @property
    def state(self) -> NavState:
        """The current estimate.

        Raises:
            NavigationError: before the first snapshot.
        """
        if self._t is None:
            raise NavigationError("navigation filter has not been initialised")
        x = self._ekf.x[:, 0].copy()
        x[list(_ANGLES)] = wrap_angle(x[list(_ANGLES)])
        return NavState.from_array(x)

    def initialise(self, t_s: float, telemetry: Telemetry, position_guess: tuple[float, float] = (0.0, 0.0)) -> NavState:
        """Start from one snapshot; a missing reading starts at zero (or the guess) with a wide variance.

        Raises:
            NavigationError: a present reading is not finite.
        """
        self._reject_non_finite(telemetry)
        x = np.zeros(12)
        P = np.zeros(12)
        x[0:2] = position_guess
        P[:] = [self.noise.initial_position_var] * 2 + [25.0] + [0.1] * 3 + [1.0] * 3 + [0.1] * 3
        self._fused = set()
        self._in_a_row = {group: 0 for group in _GROUPS}
        self._pending = []
        self.rejections = {group: 0 for group in _GROUPS}
        for group, (names, idx) in _GROUPS.items():
            values = [getattr(telemetry, n) for n in names]
            if all(v is not None for v in values):
                x[list(idx)] = values
                P[list(idx)] = self.noise.variance(group)
                self._fused.add(group)
        self._ekf.x = x.reshape(-1, 1)
        self._ekf.P = np.diag(P)
        self._t = t_s
        return self.state

    def update(self, t_s: float, telemetry: Telemetry | None) -> NavState:
        """Predict to ``t_s`` (s) and fuse the snapshot (None: predict only).

        Raises:
            NavigationError: not initialised, time going backwards, or a non-finite reading.
        """
        if self._t is None:
            raise NavigationError("initialise the navigation filter before updating it")
        dt = t_s - self._t
        if dt < 0:
            raise NavigationError(f"time went backwards: {t_s} after {self._t}")
        if telemetry is not None:
            self._reject_non_finite(telemetry)
        if dt > 0:
            self._predict(dt)
            self._t = t_s
        if telemetry is not None:
            self._fuse(telemetry)
        return self.state

    def _predict(self, dt: float) -> None:
        ekf = self._ekf
        x = ekf.x[:, 0]
        # Jacobian of the Euler step by forward differences: 12 cheap evaluations, no algebra to get wrong.
        f0 = _kinematics(x)
        F = np.eye(12)
        for j in range(3, 12):
            xp = x.copy()
            xp[j] += 1e-6
            F[:, j] += dt * (_kinematics(xp) - f0) / 1e-6
        q = np.zeros(12)
        q[6:9] = self.noise.accel_psd * dt
        q[9:12] = self.noise.angular_accel_psd * dt
        q[0:6] = 1e-6 * dt  # a little slack on the pose keeps P well conditioned
        ekf.F, ekf.Q, ekf.dt = F, np.diag(q), dt
        ekf.predict()

    def _passes_gate(self, group: str, idx: tuple[int, ...], readings: list[float], variance: float) -> bool:
        """Test one group's reading on its innovation against the prediction; count a refusal."""
        ekf = self._ekf
        rows = list(idx)
        y = np.asarray(readings, dtype=float) - ekf.x[rows, 0]
        wrap = [k for k, i in enumerate(rows) if i in _ANGLES]
        if wrap:
            y[wrap] = wrap_angle(y[wrap])
        S = ekf.P[np.ix_(rows, rows)] + variance * np.eye(len(rows))
        distance2 = float(y @ np.linalg.solve(S, y))
        threshold = gate_threshold(len(rows))
        if group not in self._fused or distance2 <= threshold:
            self._fused.add(group)
            self._in_a_row[group] = 0
            return True
        self._in_a_row[group] += 1
        self.rejections[group] += 1
        self._pending.append(Rejection(self._t or 0.0, group, distance2, threshold, self._in_a_row[group]))
        return False

    def _fuse(self, telemetry: Telemetry) -> None:
        rows: list[int] = []
        values: list[float] = []
        variances: list[float] = []
        for group, (names, idx) in _GROUPS.items():
            readings = [getattr(telemetry, n) for n in names]
            if any(v is None for v in readings):
                continue
            # Every group is gated against the same prediction, before any of them is fused.
            if not self._passes_gate(group, idx, readings, self.noise.variance(group)):  # type: ignore[arg-type]
                continue
            rows.extend(idx)
            values.extend(readings)  # type: ignore[arg-type]
            variances.extend([self.noise.variance(group)] * len(idx))
        if not rows:
            return
        H = np.zeros((len(rows), 12))
        H[np.arange(len(rows)), rows] = 1.0
        angle_rows = np.array([k for k, i in enumerate(rows) if i in _ANGLES], dtype=int)

        def residual(z: np.ndarray, hx: np.ndarray) -> np.ndarray:
            y = z - hx
            if angle_rows.size:
                y[angle_rows] = wrap_angle(y[angle_rows])
            return y

        self._ekf.update(np.array(values).reshape(-1, 1), lambda _x: H, lambda x: H @ x,
                         R=np.diag(variances), residual=residual)
        self._ekf.x[list(_ANGLES), 0] = wrap_angle(self._ekf.x[list(_ANGLES), 0])

    @staticmethod
    def _reject_non_finite(telemetry: Telemetry) -> None:
        bad = telemetry.non_finite_fields()
        if bad:
            raise NavigationError(f"non-finite readings would poison the filter: {', '.join(bad)}")
