"""Controllers that fly on learned-policy features: the PILCO policy itself and exploration.

Both compute the scenario's state features from the guidance law every tick and expose them in
``internals()`` as ``x.<name>`` (and the normalised actions as ``a.<name>``), so a dive's log holds
exactly the transitions the dynamics model learns from.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from firmware_iface.messages import ActuatorCommand
from hil.control.base import Controller
from hil.learning.spec import LearningSpec, LearningSpecError, integral_step, lag_gain
from hil.navstate import NavState
from hil.pilco.policy_file import NumpyPolicy, load_policy


class FeatureController:
    """Guidance + feature extraction; subclasses choose the normalised action."""

    def __init__(self, spec: LearningSpec, phase: str = "train") -> None:
        self.spec = spec
        self.phase = phase
        self.guidance = spec.scenario.make_guidance(phase, for_policy=True)
        self._internals: dict[str, float] = {}
        self._prev_action = spec.actions.neutral()
        self._lag = spec.actions.neutral()
        self._lag_gain = lag_gain(spec)
        self._integrators = spec.integrators  # derived from the state names: once, not every tick
        self._integral = np.zeros(len(self._integrators))

    def reset(self) -> None:
        """Restart the guidance (first target, path time zero)."""
        self.guidance.reset()
        self._internals = {}
        self._prev_action = self.spec.actions.neutral()
        self._lag = self.spec.actions.neutral()
        self._integral = np.zeros(len(self._integrators))

    @property
    def done(self) -> bool:
        """True once the guidance reached its last target (never for path tracking)."""
        return self.guidance.done

    def features(self, t: float, state: NavState) -> np.ndarray:
        """The policy state for time t (s) and the filtered state.

        A name is a guidance error (``e_psi``...), a NavState field (``q``, ``r``...), or
        ``prev.<action>``: the normalised action of the previous tick (the neutral command's at the
        first, which is what a disarmed vehicle had); ``lag.<action>``: its first-order lag
        (``hil.learning.spec.memory_columns``); ``int.<error>``: the error's integral over the ticks
        before this one (``hil.learning.spec.integral_columns``). One call per tick: it advances
        the integrals.
        """
        errors = self.guidance.update(t, state).errors()
        prev = dict(zip(self.spec.actions.names, self._prev_action))
        lag = dict(zip(self.spec.actions.names, self._lag))
        values = []
        for n in self.spec.state_names:
            if n in errors:
                values.append(errors[n])
            elif n.startswith("prev."):
                values.append(prev[n[5:]])
            elif n.startswith("lag."):
                values.append(lag[n[4:]])
            elif n.startswith("int."):
                values.append(np.nan)  # below, once the errors are in
            else:
                values.append(getattr(state, n))
        x = np.array(values, float)
        for k, (j, i, gain, decay) in enumerate(self._integrators):
            x[j] = self._integral[k]
            self._integral[k] = integral_step(self._integral[k], x[i], gain, decay)
        return x

    def action(self, x: np.ndarray) -> np.ndarray:
        """Normalised action in [-1, 1]^F for features x."""
        raise NotImplementedError

    def __call__(self, t: float, state: NavState) -> ActuatorCommand:
        """Features -> normalised action -> actuator command."""
        x = self.features(t, state)
        a = np.clip(self.action(x), -1.0, 1.0)
        self._prev_action = a
        self._lag = self._lag + self._lag_gain * (a - self._lag)
        self._internals = {**{f"x.{n}": float(v) for n, v in zip(self.spec.state_names, x)},
                           **{f"a.{n}": float(v) for n, v in zip(self.spec.actions.names, a)}}
        return self.spec.actions.to_command(a, t)

    def internals(self) -> dict[str, Any]:
        """Features and normalised actions of the last tick."""
        return dict(self._internals)


class PolicyController(FeatureController):
    """Flies a trained PILCO policy (plain numpy, no JAX in the loop).

    Attributes:
        policy_hash: SHA-256 of the policy file flown (logged in the episode's metadata).
    """

    def __init__(self, spec: LearningSpec, policy: NumpyPolicy, policy_hash: str, phase: str = "train") -> None:
        super().__init__(spec, phase)
        if policy.state_dim != spec.state_dim or policy.action_dim != spec.action_dim:
            raise LearningSpecError(f"policy is {policy.state_dim}->{policy.action_dim}, the scenario needs "
                             f"{spec.state_dim}->{spec.action_dim}")
        self.policy = policy
        self.policy_hash = policy_hash

    @classmethod
    def from_file(cls, path: str | Path, spec: LearningSpec, phase: str = "test") -> "PolicyController":
        """Load a policy file (hash-checked) for ``spec``.

        Raises:
            PolicyFileError: a corrupt, tampered or wrong-version file.
        """
        policy = load_policy(path)
        return cls(spec, policy, str(policy.to_dict()["sha256"]), phase)

    def action(self, x: np.ndarray) -> np.ndarray:
        """The policy's squashed output, already within [-1, 1]."""
        return np.asarray(self.policy(x), float)


class GaussMarkov:
    """A smooth random sequence per action: a_k = c a_{k-1} + sqrt(1 - c^2) sigma N(0, 1), from zero."""

    def __init__(self, dim: int, seed: int, correlation: float, sigma: float) -> None:
        if not 0.0 <= correlation < 1.0:
            raise ValueError(f"correlation must be in [0, 1), not {correlation}")
        self._rng = np.random.default_rng(seed)
        self._c, self._sigma = correlation, sigma
        self._a = np.zeros(dim)

    def reset(self) -> None:
        """Back to zero; the random stream carries on."""
        self._a = np.zeros_like(self._a)

    def __next__(self) -> np.ndarray:
        noise = self._rng.standard_normal(self._a.shape)
        self._a = self._c * self._a + np.sqrt(1 - self._c**2) * self._sigma * noise
        return self._a


class ExploreController(FeatureController):
    """Random actuation for the first episodes: a smooth (first-order Gauss-Markov) random action.

    Args:
        seed: random stream.
        correlation: a_k = c a_{k-1} + sqrt(1 - c^2) sigma N(0, 1) (per action), c in [0, 1).
        sigma: stationary std of the normalised actions.
        bias: mean normalised action per action name (e.g. keep the propeller turning).
    """

    def __init__(self, spec: LearningSpec, seed: int, *, correlation: float = 0.8, sigma: float = 0.6,
                 bias: dict[str, float] | None = None) -> None:
        super().__init__(spec, "train")
        self._noise = GaussMarkov(spec.action_dim, seed, correlation, sigma)
        self._bias = np.array([(bias or {"propeller_rpm": 0.3}).get(n, 0.0) for n in spec.actions.names])

    def reset(self) -> None:
        """Restart guidance; the random stream carries on."""
        super().reset()
        self._noise.reset()

    def action(self, x: np.ndarray) -> np.ndarray:
        """The next random action."""
        return self._bias + next(self._noise)


class PerturbedPolicyController(PolicyController):
    """A flown policy plus smooth random actuation: exploration around a policy known to fly.

    When a new policy is refused for its predicted breach risk, a random dive from the surface
    teaches the model little (it stays on the surface); this explores near the best policy so far,
    where the next policy will fly.
    """

    def __init__(self, spec: LearningSpec, policy: NumpyPolicy, policy_hash: str, seed: int, *,
                 correlation: float = 0.8, sigma: float = 0.25) -> None:
        super().__init__(spec, policy, policy_hash, "train")
        self._noise = GaussMarkov(spec.action_dim, seed, correlation, sigma)

    def reset(self) -> None:
        """Restart guidance; the random stream carries on."""
        super().reset()
        self._noise.reset()

    def action(self, x: np.ndarray) -> np.ndarray:
        """The policy's action plus the next perturbation (clipped to [-1, 1] by the caller)."""
        return super().action(x) + next(self._noise)


class PerturbedBaselineController(FeatureController):
    """A baseline controller (the scenario's PID) plus smooth random actuation: exploration that
    stays where the vehicle flies. ``internals()`` adds the baseline's own normalised actions as
    ``base.<action>``.

    Random fin commands at cruise thrust pitch an open-loop unstable hull past the envelope within
    seconds; a model learned from such dives spreads its pitch so wide at thrust that every
    propeller-on policy looks like a breach. Perturbing a stabilising baseline excites the same
    actuators (the noise is independent of the state, so the model can tell what each one does)
    at the attitudes and speeds a working policy will fly. The baseline's gains never enter the
    policy.

    Args:
        baseline: a fresh baseline controller on the training course.
        seed: random stream.
        correlation, sigma: the Gauss-Markov perturbation of the normalised actions.
    """

    def __init__(self, spec: LearningSpec, baseline: Controller, seed: int, *,
                 correlation: float = 0.8, sigma: float = 0.25) -> None:
        super().__init__(spec, "train")
        self.baseline = baseline
        self._noise = GaussMarkov(spec.action_dim, seed, correlation, sigma)
        self._base_action = spec.actions.neutral()

    def reset(self) -> None:
        """Restart guidance and the baseline's loops; the random stream carries on."""
        super().reset()
        self.baseline.reset()
        self._noise.reset()

    def __call__(self, t: float, state: NavState) -> ActuatorCommand:
        """The baseline's command, normalised, perturbed and mapped back to a command."""
        self._base_action = self.spec.actions.from_command(self.baseline(t, state))
        out = super().__call__(t, state)
        self._internals.update({f"base.{n}": float(v) for n, v in zip(self.spec.actions.names, self._base_action)})
        return out

    def action(self, x: np.ndarray) -> np.ndarray:
        """The baseline's normalised action plus the next perturbation (clipped by the caller)."""
        return self._base_action + next(self._noise)
