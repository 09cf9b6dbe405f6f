"""Validated scenario values: frozen dataclasses shared by every task kind.

Angles are held in radians (``_rad``); every other field names its unit. What a kind adds (its
course: waypoints, a path) is the kind's own dataclass, held in :attr:`Scenario.course`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from hil.control.actuation import ActuatorMap
from hil.control.errors import ControllerConfigError
from hil.control.pid import PidGains
from hil.errors import ConfigError
from hil.scenario.recipe import Recipe

if TYPE_CHECKING:
    from hil.control.base import Controller
    from hil.episode.states import EpisodeResult
    from hil.guidance.base import Guidance
    from hil.scenario.kinds.base import TaskKind

Point = tuple[float, float, float]
ACTION_NAMES = ("propeller_rpm", "rudder_rad", "elevator_rad", "thrust_n", "pitch_moment_nm", "yaw_moment_nm")


class ScenarioError(ConfigError):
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
class TrainingSpec:
    """Learning episodes: length (s), the training targets (m; for kinds with targets) and the
    campaign's recipe (``hil campaign``'s options override it)."""

    duration_s: float
    targets_m: tuple[Point, ...] = ()
    recipe: Recipe = field(default_factory=Recipe)


@dataclass(frozen=True)
class PaperResults:
    """The paper's reported results for this scenario (the ``[paper]`` section; None: not reported):
    the PID's and PILCO's task metric, and the episodes PILCO needed."""

    pid: float | None = None
    pilco: float | None = None
    episodes: int | None = None

    def as_dict(self, metric: str) -> dict[str, Any]:
        """For ``summary.json``: the metric's name with the values."""
        return {"metric": metric, "pid": self.pid, "pilco": self.pilco, "episodes": self.episodes}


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
    output (``hil.pilco.policy.SQUASH_MOMENTS``), the linear policy's channels: per action, the
    inputs it may use (None: all; an action not named uses all), the channels' gains held to a
    sign, (action, input, +1 or -1) each, and the widths of the cost's scale
    mixture (``hil.pilco.cost``; each a number or one per state, dividing the weights by its square,
    the costs averaged), and the policy's bounded inputs: per input name, the bound b of
    ``b sin(clip(x / b, -pi/2, pi/2))``, in the input's unit (``hil.pilco.propagate.RolloutSpec``;
    None: none), and the navigation filter's error on policy inputs: (input name, sd in the input's
    unit, correlation time s) each, a lasting error the rollouts add to what the policy sees (empty:
    none)."""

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
    gain_signs: tuple[tuple[str, str, int], ...] = ()
    cost_widths: tuple[float | tuple[float, ...], ...] = (1.0,)
    input_bounds: tuple[tuple[str, float], ...] | None = None
    navigation_error: tuple[tuple[str, float, float], ...] = ()


@dataclass(frozen=True)
class ControllerSpec:
    """Baseline PID loops by name, feed-forward coefficients by name, actuator conversion."""

    loops: Mapping[str, PidGains]
    feedforward: Mapping[str, float]
    actuators: ActuatorMap


@dataclass(frozen=True)
class Scenario:
    """One validated scenario. ``task`` is its kind (``hil.scenario.kinds``), ``course`` what that
    kind reads from the file beyond the common sections (its targets, its path)."""

    name: str
    task: TaskKind
    description: str
    source: str
    control_rate_hz: float
    noise_variance: float
    start: StartSpec
    training: TrainingSpec
    envelope: EnvelopeSpec
    policy: PolicySpec
    controller: ControllerSpec
    course: Any
    paper: PaperResults = field(default_factory=PaperResults)
    origin_deg: tuple[float, float] | None = None
    """Geodetic (lat, lon) of the NED origin, deg (``[scenario] origin_lat_deg/origin_lon_deg``)."""

    @property
    def kind(self) -> str:
        """The task kind's name (``waypoint``, ``depth``, ``path``...)."""
        return self.task.name

    @property
    def dt_s(self) -> float:
        """Control period 1 / control_rate_hz, s."""
        return 1.0 / self.control_rate_hz

    def duration_s(self, phase: str = "test") -> float:
        """Planned length of a dive of ``phase``: the training window, or the kind's test course, s.

        Raises:
            ScenarioError: an unknown phase.
        """
        return self.training.duration_s if _phase(phase) == "train" else self.task.test_duration_s(self)

    def make_guidance(self, phase: str = "test", *, for_policy: bool = False) -> Guidance:
        """The kind's guidance law on the ``phase`` ("test" or "train") course: the baselines' or,
        ``for_policy``, the one whose errors a learned policy's state holds."""
        if for_policy:
            return self.task.make_policy_guidance(self, _phase(phase))
        return self.task.make_guidance(self, _phase(phase))

    def make_controller(self, kind: str = "pid", phase: str = "test") -> Controller:
        """A fresh baseline controller ``kind`` (one of the kind's ``controllers``) on the ``phase`` course.

        Raises:
            ControllerConfigError: a controller the kind does not build, or loops or terms it needs are missing.
        """
        if kind not in self.task.controllers:
            raise ControllerConfigError(f"controller kind {kind!r} not available for a {self.kind} scenario "
                                        f"(choose from {', '.join(self.task.controllers)})")
        return self.task.make_controller(self, kind, _phase(phase))

    def metrics(self, result: EpisodeResult) -> dict[str, Any]:
        """The kind's task metrics of a dive."""
        return self.task.metrics(self, result)

    def targets(self, phase: str = "test") -> tuple[Point, ...]:
        """Targets of ``phase`` ("test" or "train"); empty for a kind without targets (a path).

        Raises:
            ScenarioError: an unknown phase.
        """
        return self.training.targets_m if _phase(phase) == "train" else self.task.test_targets(self)


def _phase(phase: str) -> str:
    if phase not in ("test", "train"):
        raise ScenarioError(f"phase must be 'test' or 'train', got {phase!r}")
    return phase
