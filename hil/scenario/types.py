"""Validated scenario values: frozen dataclasses, the scenario kinds and their state/action/loop names.

Angles are held in radians (``_rad``); every other field names its unit.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from hil.control.actuation import ActuatorMap
from hil.control.pid import PidGains
from hil.guidance.los import LosGains
from hil.guidance.paths import Helix, LinearRamp, TimedPath

Point = tuple[float, float, float]
KINDS = ("waypoint", "depth", "path")
STATE_NAMES = {
    "waypoint": ("e_psi", "e_theta", "e_u", "e_z"),
    "depth": ("e_psi", "e_theta", "e_u", "e_z"),
    "path": ("e_mu", "e_upsilon", "e_chi", "e_psi", "e_theta"),
}
"""Policy-state names each kind's guidance provides (``WaypointReference``/``LosReference.errors``)."""
ACTION_NAMES = ("propeller_rpm", "rudder_rad", "elevator_rad", "thrust_n", "pitch_moment_nm", "yaw_moment_nm")
REQUIRED_LOOPS = {
    "waypoint": ("speed", "heading", "pitch"),
    "depth": ("speed", "heading", "pitch", "depth"),
    "path": ("speed", "elevation", "azimuth"),
}


class ScenarioError(ValueError):
    """A scenario file is missing, unreadable, or has a bad, missing, unknown or inconsistent value."""


@dataclass(frozen=True)
class StartSpec:
    """Initial state: eta = [x, y, z, phi, theta, psi] (m, rad), nu (m/s, rad/s), position variance
    (m^2) and the standard deviation of the start heading psi (rad)."""

    eta: tuple[float, ...]
    nu: tuple[float, ...]
    position_variance_m2: float
    heading_sd_rad: float = 0.0


@dataclass(frozen=True)
class WaypointSpec:
    """Test targets (m), desired surge (m/s), switch/stop radii (m), optional depth to hold (m)."""

    targets_m: tuple[Point, ...]
    desired_surge_m_s: float
    switch_radius_m: float
    stop_radius_m: float
    hold_depth_m: float | None


@dataclass(frozen=True)
class PathSpec:
    """The path-tracking reference: a helix with a linear ramp w(t), over ``duration_s`` (s)."""

    helix: Helix
    ramp: LinearRamp
    duration_s: float

    def timed_path(self) -> TimedPath:
        """The helix with its time law."""
        return TimedPath(self.helix, self.ramp)


@dataclass(frozen=True)
class LosSpec:
    """LOS gains and the cap on the desired speed (m/s)."""

    gains: LosGains
    max_speed_m_s: float


@dataclass(frozen=True)
class TrainingSpec:
    """Learning episodes: length (s) and, for waypoint kinds, the training targets (m); and the
    scenario's defaults for ``hil campaign`` (its options override them).

    Attributes:
        exploration: the opening dives, "random" actuation or the "pid" baseline perturbed.
        limit_penalty: per-step weight of the predicted breach probability (None: the CLI's default).
        warm_start: each optimisation starts from the "last" policy or the "best" flown so far.
        policy_init: the first linear policy, a "random" draw or a fit of the "pid" baseline's commands.
        breach_threshold: predicted breach probability above which a policy is penalised, then
            refused (None: the CLI's default).
        revive_saturated: redraw a linear action saturated all along the predicted rollout.
    """

    duration_s: float
    targets_m: tuple[Point, ...]
    exploration: str = "random"
    limit_penalty: float | None = None
    warm_start: str = "last"
    policy_init: str = "random"
    breach_threshold: float | None = None
    revive_saturated: bool = False


@dataclass(frozen=True)
class EnvelopeSpec:
    """Safety envelope limits (m, rad, s); ``max_heading_change_rad`` bounds |psi(t) - psi(0)| unwrapped."""

    max_depth_m: float
    max_pitch_rad: float
    max_roll_rad: float
    max_heading_change_rad: float
    geofence_min_m: Point
    geofence_max_m: Point
    max_duration_s: float

    def contains(self, p: Point) -> bool:
        """True when p lies inside the geofence box."""
        return all(lo <= v <= hi for lo, v, hi in zip(self.geofence_min_m, p, self.geofence_max_m))


@dataclass(frozen=True)
class PolicySpec:
    """What PILCO learns: state error names, actions and their limits, saturating-cost target and
    diagonal weights (1/unit^2 of each state), the sparse-GP size limit (points) and its number of
    inducing points, the smoothing of logged features for training (s), the state added to the errors
    for the dynamics model (zero cost weight; None: ``hil.learning.spec.DEFAULT_EXTRA_STATE``), the
    part of that state the policy sees (None: all of it), the time constant of ``lag.<action>``
    features (s), the policy's form: ``rbf`` (PILCO's RBF network) or ``linear`` (a saturated linear
    state feedback), the linear policy's largest bias per action as a phase of the sine squash (rad;
    pi/2: full action, 0: none; None: pi/2 for all; see :meth:`hil.pilco.policy.LinearPolicy.param_bounds`), the squash of the policy's
    output (``hil.pilco.policy.SQUASH_MOMENTS``), and the linear policy's channels: per action, the
    inputs it may use (None: all; an action not named uses all)."""

    state_names: tuple[str, ...]
    actions: tuple[str, ...]
    action_min: tuple[float, ...]
    action_max: tuple[float, ...]
    cost_target: tuple[float, ...]
    cost_weights: tuple[float, ...]
    sparse_gp_limit: int
    policy_kind: str = "rbf"
    inducing_points: int = 200
    smoothing_s: float = 1.5
    extra_state: tuple[str, ...] | None = None
    policy_inputs: tuple[str, ...] | None = None
    action_lag_s: float = 1.0
    bias_limit_rad: tuple[tuple[float, float], ...] | None = None  # (low, high) per action
    policy_squash: str = "sin"
    channels: tuple[tuple[str, tuple[str, ...]], ...] | None = None


@dataclass(frozen=True)
class ControllerSpec:
    """Baseline PID loops by name, feed-forward coefficients by name, actuator conversion."""

    loops: Mapping[str, PidGains]
    feedforward: Mapping[str, float]
    actuators: ActuatorMap


@dataclass(frozen=True)
class Scenario:
    """One validated scenario. ``waypoints`` is set for kinds waypoint/depth, ``path``/``los`` for path."""

    name: str
    kind: str
    description: str
    source: str
    control_rate_hz: float
    noise_variance: float
    start: StartSpec
    training: TrainingSpec
    envelope: EnvelopeSpec
    policy: PolicySpec
    controller: ControllerSpec
    waypoints: WaypointSpec | None = None
    path: PathSpec | None = None
    los: LosSpec | None = None

    @property
    def dt_s(self) -> float:
        """Control period 1 / control_rate_hz, s."""
        return 1.0 / self.control_rate_hz

    def targets(self, phase: str = "test") -> tuple[Point, ...]:
        """Targets of ``phase`` ("test" or "train"); empty for a path scenario.

        Raises:
            ScenarioError: an unknown phase.
        """
        if phase not in ("test", "train"):
            raise ScenarioError(f"phase must be 'test' or 'train', got {phase!r}")
        if self.waypoints is None:
            return ()
        return self.training.targets_m if phase == "train" else self.waypoints.targets_m
