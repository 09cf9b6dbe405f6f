"""What PILCO learns for a scenario: state features, actions and their ranges, cost, horizon."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from firmware_iface.messages import ActuatorCommand
from hil.navstate import NavState
from hil.pilco.cost import SaturatingCost
from hil.safety.config import EnvelopeConfig
from hil.scenario import Scenario
from hil.errors import ConfigError

ACTION_FIELDS = {"propeller_rpm": "propeller_rpm", "rudder_rad": "rudder_rad", "elevator_rad": "elevator_rad"}


class LearningSpecError(ConfigError):
    """A scenario's [policy] section cannot be learned (unknown state or action names)."""


@dataclass(frozen=True)
class ActionMap:
    """Normalised policy actions a in [-1, 1] <-> actuator commands, per action name.

    ``a = -1`` is the low end of an action's range and ``a = +1`` the high end, so the sine
    squashing of PILCO (|a| <= 1) can never ask for more than the range.
    """

    names: tuple[str, ...]
    low: tuple[float, ...]
    high: tuple[float, ...]

    def to_command(self, a: np.ndarray, t_s: float = 0.0) -> ActuatorCommand:
        """Actuator command for normalised actions ``a`` (clipped to [-1, 1])."""
        a = np.clip(np.asarray(a, float), -1.0, 1.0)
        values = {n: lo + 0.5 * (ai + 1.0) * (hi - lo) for n, ai, lo, hi in zip(self.names, a, self.low, self.high)}
        return ActuatorCommand(values.get("propeller_rpm", 0.0), values.get("rudder_rad", 0.0),
                               values.get("elevator_rad", 0.0), t_s)

    def neutral(self) -> np.ndarray:
        """The normalised actions of the neutral command (propeller off, fins centred)."""
        return self.from_command(ActuatorCommand.neutral())

    def from_command(self, cmd: ActuatorCommand) -> np.ndarray:
        """Normalised actions (F,) of one actuator command."""
        return self.from_columns({n: np.array([getattr(cmd, n)]) for n in self.names})[0]

    def from_columns(self, columns: dict[str, np.ndarray]) -> np.ndarray:
        """Normalised actions (N, F) from logged command columns (the envelope's applied commands)."""
        out = [2.0 * (np.asarray(columns[n], float) - lo) / (hi - lo) - 1.0 for n, lo, hi in zip(self.names, self.low, self.high)]
        return np.clip(np.stack(out, axis=1), -1.0, 1.0)


@dataclass(frozen=True)
class BreachLimit:
    """A limit on one learned state, for the predicted breach probability: breach when x < low or x > high."""

    name: str
    index: int
    low: float
    high: float


@dataclass(frozen=True)
class LearningSpec:
    """The learning problem of one scenario.

    Attributes:
        scenario: the scenario.
        envelope: the safety envelope the dives fly in (the action ranges and the learning's breach
            limits derive from it).
        state_names: the policy's (and the model's) state, e.g. (e_psi, e_theta, e_u), SI units.
        actions: the action map.
        horizon: steps of the training window (training duration x control rate).
        dt_s: control period, s.
        cost_weights: diagonal weights of the saturating cost on the state (1/unit^2).
        cost_target: the cost's target state.
        cost_widths: the widths of the cost's scale mixture (:class:`hil.pilco.cost.SaturatingCost`).
        sparse_limit: above this many transitions the dynamics GP goes sparse (FITC).
        policy_kind: ``rbf`` or ``linear`` (the scenario's [policy] policy_kind).
        n_inducing: inducing points of the FITC model above ``sparse_limit``.
        smoothing_s: width of the zero-phase smoothing of logged features before they become
            training transitions, s (``hil.learning.dataset.smooth_features``); 0 turns it off.
        lag_s: time constant of the ``lag.<action>`` features, s (the propeller's first-order lag).
        bias_limit: the linear policy's bias bounds, rad: a limit for all actions, or one (low,
            high) pair per action (the scenario's [policy] bias_limit_deg).
        policy_squash: the saturation of the policy's output (the scenario's [policy] policy_squash).
        policy_mask: (F, Dp) which policy inputs each action's linear gains may use (the scenario's
            [policy] channels; None: all).
        policy_signs: (F, Dp) +1 / -1 for a gain held at or above / at or below zero (a channel's
            ``+name`` / ``-name``), 0 free; None: all free.
        policy_inputs: the state entries the policy sees (None: all). The rest is there for the
            dynamics model only: z, for the free surface, is needed to predict the first seconds of a
            dive from the surface, but a policy fed z meets on the test course depths it never flew.
        policy_bounds: one bound per policy input, 0 for none (the scenario's [policy] input_bounds;
            :class:`hil.pilco.propagate.RolloutSpec`): the policy sees the named inputs bounded, in
            place of themselves.
        navigation_error: (state, variance, correlation per step) per policy input with the
            scenario's [policy] navigation_error, for :class:`hil.pilco.propagate.RolloutSpec`'s
            ``correlated_noise``: the correlation per step is exp(-dt / correlation time).
        cost_from: the training horizon's first step whose cost the policy search counts from the
            dive's start (:class:`hil.pilco.propagate.RolloutSpec`): the step at the task metric's
            start (``TaskKind.metric_from_s``: depth's after the descent), 0 if the window ends
            before it. The descent is then priced by where it leaves the vehicle when the score
            starts, not by its speed.
        angle_indices: state entries that are wrapped angles; transitions across the wrap are unwrapped in
            the dataset. They are fed to PILCO as plain numbers (no sin/cos), which is sound while the
            envelope keeps turns under 180 deg.
    """

    scenario: Scenario
    envelope: EnvelopeConfig
    state_names: tuple[str, ...]
    actions: ActionMap
    horizon: int
    dt_s: float
    cost_weights: tuple[float, ...]
    cost_target: tuple[float, ...]
    sparse_limit: int
    cost_widths: tuple[float | tuple[float, ...], ...] = (1.0,)
    angle_indices: tuple[int, ...] = ()
    policy_kind: str = "rbf"
    n_inducing: int = 200
    smoothing_s: float = 1.5
    policy_inputs: tuple[int, ...] | None = None
    lag_s: float = 1.0
    bias_limit: tuple[tuple[float, float], ...] | float = float(np.pi / 2)
    policy_squash: str = "sin"
    policy_mask: tuple[tuple[bool, ...], ...] | None = None
    policy_signs: tuple[tuple[int, ...], ...] | None = None
    policy_bounds: tuple[float, ...] = ()
    navigation_error: tuple[tuple[int, float, float], ...] = ()
    cost_from: int = 0

    @property
    def state_dim(self) -> int:
        """D."""
        return len(self.state_names)

    @property
    def action_dim(self) -> int:
        """F."""
        return len(self.actions.names)

    @property
    def integrators(self) -> tuple[tuple[int, int, float, float], ...]:
        """The ``int.<name>`` features as PILCO integrator states: (state, source, dt, 1) each, i.e.
        i' = i + dt x_source (:class:`hil.pilco.propagate.RolloutSpec`)."""
        return tuple((k, self.state_names.index(n.split(".", 1)[1]), self.dt_s, 1.0)
                     for k, n in enumerate(self.state_names) if is_integral(n))

    def breach_limits(self, pitch_limit_deg: float | None = None) -> list[BreachLimit]:
        """The envelope's limits expressed on the learned state (documented approximations).

        Pitch: theta = theta_d - e_theta, with |theta_d| small on these level courses, so a breach is
        |e_theta| (or |e_upsilon|) beyond the pitch limit; ``pitch_limit_deg`` tightens the envelope's
        for learning (a short horizon rewards a dive still steepening when it ends). Depth, where the
        task holds one: z = z_d - e_z beyond the hard depth limit.
        """
        pitch = self.envelope.max_pitch_rad
        if pitch_limit_deg is not None:
            pitch = min(pitch, math.radians(pitch_limit_deg))
        limits = [BreachLimit("pitch", self.state_names.index(n), -pitch, pitch)
                  for n in ("e_theta", "e_upsilon") if n in self.state_names]
        hold = self.scenario.task.reference_depth_m(self.scenario)
        if "e_z" in self.state_names and hold is not None:
            limits.append(BreachLimit("depth", self.state_names.index("e_z"), hold - self.envelope.hard_max_depth_m, math.inf))
        return limits


DEFAULT_EXTRA_STATE: tuple[str, ...] = ("q", "r", "lag.propeller_rpm")
"""State added to the paper's error state (with zero cost weight).

MULLAYA is open-loop unstable in pitch and yaw, so the error angles alone are not a Markov state at
5-10 Hz: their next change depends on the pitch and yaw rates the fins have built up (q, r). The
propeller follows its command with a 1 s lag, so the surge error's next change depends on the
propeller's actual speed: ``lag.propeller_rpm``, the first-order lag of the applied commands, is
that speed (it matches what the plant reports to the rpm); the previous command
(``prev.propeller_rpm``, the earlier choice) is that speed only once a command has been held for
seconds. With these in the state the dynamics GP can predict its own next step; the cost still
weighs only the paper's errors.
"""


def learning_spec(scenario: Scenario, envelope: EnvelopeConfig, extra_state: tuple[str, ...] | None = None) -> LearningSpec:
    """Derive the learning problem from a scenario, with action ranges inside the envelope's clamps.

    The state is the scenario's policy state followed by ``extra_state`` (NavState fields, cost weight 0):
    the argument, else the scenario's [policy] extra_state, else ``DEFAULT_EXTRA_STATE``. An
    ``extra_state`` argument also sets aside the scenario's policy_inputs and channels: the policy
    sees all, every action with every input.

    Raises:
        LearningSpecError: unknown action names or inconsistent lengths.
    """
    pol = scenario.policy
    unknown = [a for a in pol.actions if a not in ACTION_FIELDS]
    if unknown:
        raise LearningSpecError(f"{scenario.source}: unknown policy actions {unknown}; known: {sorted(ACTION_FIELDS)}")
    low, high = [], []
    for name, lo, hi in zip(pol.actions, pol.action_min, pol.action_max):
        if name == "propeller_rpm":
            lo, hi = max(lo, 0.0), min(hi, envelope.max_rpm)
        else:
            lo, hi = max(lo, -envelope.max_fin_rad), min(hi, envelope.max_fin_rad)
        if not lo < hi:
            raise LearningSpecError(f"{scenario.source}: action {name} has an empty range inside the envelope")
        low.append(lo)
        high.append(hi)
    if len(pol.cost_weights) != len(pol.state_names) or len(pol.cost_target) != len(pol.state_names):
        raise LearningSpecError(f"{scenario.source}: cost weights and target must match the policy state")
    horizon = int(round(scenario.training.duration_s * scenario.control_rate_hz))
    cost_from = int(round(scenario.task.metric_from_s * scenario.control_rate_hz))
    policy_names = pol.policy_inputs if extra_state is None else None
    channels = pol.channels if extra_state is None else None  # they name the scenario's inputs
    if extra_state is None:
        extra_state = pol.extra_state if pol.extra_state is not None else DEFAULT_EXTRA_STATE
    extras = tuple(n for n in extra_state if n not in pol.state_names)
    unknown_state = [n for n in extras if n not in NavState.FIELDS and not (is_memory(n) and n.split(".", 1)[1] in pol.actions)
                     and not (is_integral(n) and n.split(".", 1)[1] in pol.state_names)]
    if unknown_state:
        raise LearningSpecError(f"extra state {unknown_state} is not a navigation state field")
    names = tuple(pol.state_names) + extras
    angles = tuple(i for i, n in enumerate(names) if n in ("e_psi", "e_chi"))
    policy_inputs = None
    if policy_names is not None:
        missing = [n for n in policy_names if n not in names]
        if missing:
            raise LearningSpecError(f"{scenario.source}: policy_inputs {missing} are not in the learned state {list(names)}")
        policy_inputs = tuple(names.index(n) for n in policy_names)
    seen = [names[i] for i in policy_inputs] if policy_inputs is not None else list(names)
    bounds = dict(pol.input_bounds or ())
    for key, named in (("input_bounds", set(bounds)), ("navigation_error", {n for n, _, _ in pol.navigation_error})):
        if named - set(seen):
            raise LearningSpecError(f"{scenario.source}: {key} {sorted(named - set(seen))} are not among the policy's inputs {seen}")
    policy_bounds = tuple(bounds.get(n, 0.0) for n in seen) if bounds else ()
    dt = 1.0 / scenario.control_rate_hz
    nav_error = tuple((names.index(n), sd**2, math.exp(-dt / tau)) for n, sd, tau in pol.navigation_error)
    mask = None
    if channels is not None:
        chan = dict(channels)
        for action, inputs in chan.items():
            missing = [n for n in inputs if n not in seen]
            if missing:
                raise LearningSpecError(f"{scenario.source}: channels: {action} uses {missing}, not among the policy's inputs {seen}")
        mask = tuple(tuple(n in chan[a] if a in chan else True for n in seen) for a in pol.actions)
    signs = None
    if channels is not None and pol.gain_signs:
        held = {(a, n): sign for a, n, sign in pol.gain_signs}
        signs = tuple(tuple(held.get((a, n), 0) for n in seen) for a in pol.actions)
    return LearningSpec(
        scenario=scenario,
        envelope=envelope,
        state_names=names,
        actions=ActionMap(tuple(pol.actions), tuple(low), tuple(high)),
        horizon=horizon,
        dt_s=dt,
        cost_weights=tuple(pol.cost_weights) + (0.0,) * len(extras),
        cost_target=tuple(pol.cost_target) + (0.0,) * len(extras),
        # a per-state width covers the policy state; the extras have weight 0, any width will do
        cost_widths=tuple(w + (1.0,) * len(extras) if isinstance(w, tuple) else w for w in pol.cost_widths),
        sparse_limit=pol.sparse_gp_limit,
        angle_indices=angles,
        policy_kind=pol.policy_kind,
        n_inducing=pol.inducing_points,
        smoothing_s=pol.smoothing_s,
        policy_inputs=policy_inputs,
        lag_s=pol.action_lag_s,
        bias_limit=pol.bias_limit_rad if pol.bias_limit_rad is not None else float(np.pi / 2),
        policy_squash=pol.policy_squash,
        policy_mask=mask,
        policy_signs=signs,
        policy_bounds=policy_bounds,
        navigation_error=nav_error,
        cost_from=cost_from if cost_from < horizon else 0,
    )


def is_memory(name: str) -> bool:
    """True for a feature computed from the applied actions (``prev.<a>``, ``lag.<a>``), not measured."""
    return name.startswith(("prev.", "lag."))


def is_integral(name: str) -> bool:
    """True for ``int.<e>``: the running integral of the policy-state error ``e`` since the dive's start,
    i_k = dt (e_0 + ... + e_(k-1)), the integral action a PID has and a static feedback lacks."""
    return name.startswith("int.")


def is_computed(name: str) -> bool:
    """True for a feature the controller computes from others (memory or integral), not measured."""
    return is_memory(name) or is_integral(name)


def integral_step(level: float, error: float, gain: float, decay: float) -> float:
    """One tick of an ``int.`` feature: ``decay level + gain error`` (a non-finite error adds nothing).
    The controller in flight and :func:`integral_columns` offline both step with it."""
    return decay * level + (gain * error if np.isfinite(error) else 0.0)


def integral_columns(states: np.ndarray, spec: LearningSpec) -> dict[str, np.ndarray]:
    """The ``int.`` features at each tick from the other features (N, D), as the controller
    integrates them in flight."""
    out: dict[str, np.ndarray] = {}
    for j, i, gain, decay in spec.integrators:
        source = np.asarray(states, float)[:, i]
        col = np.empty(len(source))
        level = 0.0
        for k, e in enumerate(source):
            col[k] = level
            level = integral_step(level, e, gain, decay)
        out[spec.state_names[j]] = col
    return out


def lag_gain(spec: LearningSpec) -> float:
    """Per-step gain of the ``lag.<action>`` features: l' = l + g (a - l), g = 1 - exp(-dt / lag_s)."""
    return 1.0 - math.exp(-spec.dt_s / spec.lag_s)


def memory_columns(actions: np.ndarray, spec: LearningSpec) -> dict[str, np.ndarray]:
    """The ``prev.``/``lag.`` features at each tick from the normalised actions applied (N, F).

    At tick k, ``prev.a`` is the action applied at k-1 and ``lag.a`` its first-order lag over the
    actions before k (what a propeller with a ``lag_s`` time constant turns at). Both start at the
    neutral command's action, what a disarmed vehicle had.
    """
    neutral = spec.actions.neutral()
    g = lag_gain(spec)
    out: dict[str, np.ndarray] = {}
    for name in spec.state_names:
        if not is_memory(name):
            continue
        j = spec.actions.names.index(name.split(".", 1)[1])
        a = np.asarray(actions, float)[:, j]
        if name.startswith("prev."):
            out[name] = np.r_[neutral[j], a[:-1]]
        else:
            lag = np.empty(len(a))
            level = neutral[j]
            for k in range(len(a)):
                lag[k] = level
                level += g * (a[k] - level)
            out[name] = lag
    return out


def saturating_cost(states: np.ndarray, spec: LearningSpec) -> np.ndarray:
    """Per-step cost of states (N, D): PILCO's saturating cost, the one the policy search predicts
    (numpy, for real episodes)."""
    return training_cost(spec)(np.asarray(states, float))


def training_cost(spec: LearningSpec) -> SaturatingCost:
    """The saturating cost of the learning problem: diagonal weights, target, widths."""
    return SaturatingCost(np.asarray(spec.cost_target, float), np.diag(np.asarray(spec.cost_weights, float)),
                          tuple(spec.cost_widths))
