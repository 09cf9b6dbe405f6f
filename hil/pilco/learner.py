"""The PILCO loop for any environment: random rollouts, fit the model, optimise the policy, roll out.

    cfg = PilcoConfig(state_dim=4, action_dim=1, horizon=40, u_max=[10.0], init_mean=m0,
                      init_cov=S0, cost_target=x_goal, cost_weights=W, angle_indices=(3,))
    learner = PilcoLearner(cfg)
    learner.collect(env, random=True)           # uniform random actions within u_max
    for trial in range(10):
        learner.fit_model()
        learner.improve_policy()
        states, actions = learner.collect(env)  # with the new policy
    learner.save_policy("policy.json")

or ``hil.pilco.trials.run_pilco(env, cfg, n_trials=10)``. Without an environment, fill ``learner.dataset`` with
recorded transitions (``add_episode`` / ``add_transitions``, states already in the policy's state
vector) and call ``fit_model`` / ``improve_policy`` / ``save_policy``. ``cost_weights`` live in
``z = [x, sin x_a, cos x_a]`` (just x without angle states).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from hil.pilco._jax import jnp
from hil.pilco.config import PilcoConfig
from hil.pilco.dataset import Dataset
from hil.pilco.errors import ConfigError
from hil.pilco.gp import GPModel, fit_gp
from hil.pilco.kernels import se_ard
from hil.pilco.linalg import JITTER
from hil.pilco.linear_fit import fit_linear, saturated_actions
from hil.pilco.moments import augment_moments
from hil.pilco.optimise import (
    PolicyOptResult,
    evaluate_policy,
    loop_arrays,
    optimise_policy,
    predict_trajectory,
)
from hil.pilco.policy import LinearPolicy, Params, RBFPolicy, bias_interval
from hil.pilco.policy_file import NumpyPolicy, augment, save_policy
from hil.pilco.posterior import GPPosterior, bucket_size, pad_posterior
from hil.pilco.propagate import LoopArrays


class Environment(Protocol):
    """What the learner needs from a system: a reset to the initial-state distribution and a step."""

    def reset(self) -> np.ndarray:
        """Start an episode; return the state (D,)."""
        ...

    def step(self, action: np.ndarray) -> np.ndarray:
        """Apply action (F,) for one time step; return the next state (D,)."""
        ...


@dataclass
class TrialRecord:
    """One PILCO iteration: model fit, policy improvement, and the episode run with the new policy."""

    trial: int
    n_points: int
    model_kind: str
    fit_seconds: float
    opt: PolicyOptResult
    states: np.ndarray | None = None
    actions: np.ndarray | None = None
    episode_cost: float | None = None


class PilcoLearner:
    """Holds the dataset, the model and the policy parameters; each method is one PILCO stage."""

    def __init__(self, config: PilcoConfig, dataset: Dataset | None = None) -> None:
        self.config = config
        self.spec = config.spec()
        self.cost = config.cost()
        self.arrays: LoopArrays = loop_arrays(
            self.spec,
            np.asarray(config.u_max, float),
            np.asarray(config.init_mean, float),
            np.asarray(config.init_cov, float),
            self.cost.target,
            self.cost.weights,
            tuple(config.state_limits),
            config.limit_weight,
            None if config.obs_noise is None else np.asarray(config.obs_noise, float),
        )
        self.dataset = dataset if dataset is not None else Dataset(config.state_dim, config.action_dim)
        if (self.dataset.state_dim, self.dataset.action_dim) != (config.state_dim, config.action_dim):
            raise ConfigError("dataset dimensions differ from the config")
        self.rng = np.random.default_rng(config.seed)
        self.revived: list[int] = []  # actions redrawn by the last improve_policy (revive_saturated)
        dp = self.spec.policy_input_dim
        if config.policy_kind == "rbf":
            self.policy: RBFPolicy | LinearPolicy = RBFPolicy(
                dp, config.action_dim, config.n_centres, squash=config.policy_squash
            )
        elif config.policy_kind == "linear":
            self.policy = LinearPolicy(dp, config.action_dim, squash=config.policy_squash)
        else:
            raise ConfigError(f"policy_kind must be 'rbf' or 'linear', got {config.policy_kind!r}")
        # Centres are drawn from the initial distribution of the policy's inputs, sin/cos of angles
        # included with their true spread (MATLAB's gTrig): with the trig entries' variance left at
        # zero every centre had the same sin/cos, and the centres' Gram matrix was near singular.
        mz, cz = (np.asarray(a, float) for a in augment_moments(
            jnp.asarray(config.init_mean, dtype=jnp.float64), jnp.asarray(config.init_cov, dtype=jnp.float64),
            self.spec.angle_indices))
        pin = list(self.spec.policy_inputs)  # type: ignore[arg-type]
        self._init_inputs = (mz[pin], cz[np.ix_(pin, pin)] + 1e-12 * np.eye(len(pin)))
        self.params: Params = self._draw_params()
        self.model: GPModel | None = None
        self.history: list[TrialRecord] = []

    # -- stages ------------------------------------------------------------------------------
    def numpy_policy(self, metadata: dict[str, Any] | None = None) -> NumpyPolicy:
        """The current policy as a numpy evaluator (what the control loop runs)."""
        meta = {"horizon": self.config.horizon, "dt": self.config.dt, **(metadata or {})}
        return NumpyPolicy(
            kind=self.config.policy_kind,
            state_dim=self.config.state_dim,
            action_dim=self.config.action_dim,
            angle_indices=self.spec.angle_indices,
            policy_inputs=tuple(self.spec.policy_inputs),  # type: ignore[arg-type]
            u_max=np.asarray(self.config.u_max, float),
            arrays=self.policy.export(self.params),
            metadata=meta,
            squash=self.config.policy_squash,
        )

    def set_policy(self, policy: NumpyPolicy) -> None:
        """Continue from a saved policy (e.g. the previous session's file).

        RBF pseudo-targets are recovered exactly as ``(K_f + noise_var I) beta_f``.

        Raises:
            ConfigError: the policy's kind, squash or shapes do not match this learner.
        """
        saved = (policy.kind, policy.squash, policy.state_dim, policy.action_dim)
        same = (*saved, policy.angle_indices, policy.policy_inputs) == (
            self.config.policy_kind,
            self.config.policy_squash,
            self.config.state_dim,
            self.config.action_dim,
            self.spec.angle_indices,
            tuple(self.spec.policy_inputs),  # type: ignore[arg-type]
        )
        if not same:
            raise ConfigError("saved policy does not match this learner (kind, squash, dimensions or inputs)")
        arr = policy.arrays
        if isinstance(self.policy, LinearPolicy):
            self.params = {"weights": arr["weights"].copy(), "bias": arr["bias"].copy()}
            return
        if arr["centres"].shape[0] != self.policy.n_centres:
            raise ConfigError(f"saved policy has {arr['centres'].shape[0]} centres, expected {self.policy.n_centres}")
        c, ls = arr["centres"], arr["lengthscales"]
        eye = np.eye(c.shape[0])
        # the same regularised matrix the traced Cholesky factorised (noise plus relative jitter)
        reg = (1.0 + self.policy.noise_var) * JITTER + self.policy.noise_var
        targets = np.stack(
            [(se_ard(c, c, ls[f], 1.0, xp=np) + reg * eye) @ arr["beta"][:, f] for f in range(ls.shape[0])],
            axis=1,
        )
        self.params = {"centres": c.copy(), "targets": targets, "log_lengthscales": np.log(ls)}

    def collect(
        self, env: Environment, *, random: bool = False, horizon: int | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Run one episode (random uniform actions if ``random``, else the current policy) and add it.

        Returns:
            states (H + 1, D), actions (H, F).
        """
        h = horizon or self.config.horizon
        u_max = np.asarray(self.config.u_max, float)
        pol = None if random else self.numpy_policy()
        x = np.asarray(env.reset(), float)
        states, actions = [x], []
        for _ in range(h):
            u = self.rng.uniform(-u_max, u_max) if pol is None else pol(x)
            x = np.asarray(env.step(u), float)
            states.append(x)
            actions.append(u)
        s, a = np.array(states), np.array(actions)
        self.dataset.add_episode(s, a)
        return s, a

    def fit_model(self) -> GPModel:
        """Fit the dynamics GP to the dataset (warm start from the previous fit)."""
        x, y = self.dataset.model_data(self.spec.angle_indices, self.spec.dynamics_inputs)
        init = self.model.hyper if self.model is not None else None
        self.model = fit_gp(x, y, config=self.config.gp, init=init)
        return self.model

    def _posterior(self) -> GPPosterior:
        if self.model is None:
            raise ConfigError("fit_model() must be called before the policy can be evaluated")
        post = self.model.posterior
        if self.model.kind == "fitc":  # a fixed number of inducing points: the shape never changes
            return post
        return pad_posterior(post, bucket_size(np.shape(post.support)[0], self.config.pad_step))

    def _draw_params(self, restart: bool = False) -> Params:
        """Fresh policy parameters (the policy's own initialisation, from ``self.rng``)."""
        kw = {} if self.config.policy_lengthscales is None else {"lengthscales": self.config.policy_lengthscales}
        params = self._masked(self.policy.init_params(self.rng, *self._init_inputs, **kw))
        if isinstance(self.policy, LinearPolicy):
            low, high = bias_interval(self.config.linear_bias_limit, self.policy.action_dim)
            if restart:
                # A linear policy starts at zero bias, i.e. mid-range actions: a restart needs other operating points too.
                params["bias"] = self.rng.uniform(low, high)
            else:
                params["bias"] = np.clip(np.asarray(params["bias"], float), low, high)
        return params

    def _mask(self) -> np.ndarray:
        """The linear policy's (F, Dp) ``linear_mask`` (all True without one)."""
        shape = (self.policy.action_dim, self.policy.input_dim)
        mask = np.ones(shape, bool) if self.config.linear_mask is None else np.asarray(self.config.linear_mask, bool)
        if mask.shape != shape:
            raise ConfigError(f"linear_mask has shape {mask.shape}, expected {shape}")
        return mask

    def _masked(self, params: Params) -> Params:
        """The linear policy's parameters with the gains outside ``linear_mask`` set to zero."""
        if self.config.linear_mask is None or not isinstance(self.policy, LinearPolicy):
            return params
        return {**params, "weights": np.where(self._mask(), np.asarray(params["weights"], float), 0.0)}

    def _features(self, states: np.ndarray) -> np.ndarray:
        """The policy's inputs z[policy_inputs] for states (N, D), z = [x, sin x_a, cos x_a]."""
        return augment(states, self.spec.angle_indices)[:, list(self.spec.policy_inputs)]  # type: ignore[arg-type]

    def imitate(self, states: np.ndarray, actions: np.ndarray) -> None:
        """Set the linear policy to the least-squares fit of (state, action) pairs, e.g. a
        demonstration, as the start of the next optimisation.

        Each action uses only its ``linear_mask`` inputs (:func:`~hil.pilco.linear_fit.fit_linear`);
        the fit is then clipped into the optimiser's bounds (gain and bias limits).

        Args:
            states: (N, D) states, as the dataset holds them.
            actions: (N, F) actions, in the units of ``u_max``.

        Raises:
            ConfigError: the policy is not linear, or the shapes do not match.
        """
        if not isinstance(self.policy, LinearPolicy):
            raise ConfigError("only a linear policy can be fitted to demonstrations")
        states, actions = np.atleast_2d(np.asarray(states, float)), np.atleast_2d(np.asarray(actions, float))
        if states.shape[1:] != (self.config.state_dim,) or actions.shape != (len(states), self.config.action_dim):
            raise ConfigError(f"imitate needs (N, {self.config.state_dim}) states and (N, {self.config.action_dim}) "
                              f"actions, got {states.shape} and {actions.shape}")
        weights, bias = fit_linear(self._features(states), actions, np.asarray(self.config.u_max, float), self._mask())
        flat = self.policy.flatten({"weights": weights, "bias": bias})
        bounds = self._bounds()
        if bounds is not None:
            flat = np.clip(flat, *bounds)
        self.params = self.policy.unflatten(flat)

    def revive_saturated(self) -> list[int]:
        """Redraw the actions of a clipped-sine linear policy that are saturated on one side over
        the whole predicted rollout (pre-squash output at the start and at every predicted state
        mean all >= pi/2 or all <= -pi/2). Needs a fitted model.

        Returns:
            The indices of the actions redrawn (none for other policies).
        """
        if not isinstance(self.policy, LinearPolicy) or self.config.policy_squash != "sin_clip" or self.model is None:
            return []
        means = np.vstack([np.asarray(self.config.init_mean, float)[None], np.asarray(self.predict()["state_mean"], float)])
        weights, bias = np.array(self.params["weights"], float), np.array(self.params["bias"], float)
        dead = saturated_actions(self._features(means), weights, bias)
        if dead:
            fresh = self._draw_params()
            weights[dead], bias[dead] = np.asarray(fresh["weights"])[dead], np.asarray(fresh["bias"])[dead]
            self.params = {"weights": weights, "bias": bias}
        return dead

    def screen_restarts(self) -> tuple[int, float]:
        """Score ``policy_restarts`` random draws and the current parameters; keep the best.

        Returns:
            (index of the winner, 0 = the current parameters; its expected return).
        """
        best, best_value = 0, self.expected_return()[0]
        current = self.params
        for k in range(1, self.config.policy_restarts + 1):
            candidate = self._draw_params(restart=True)
            self.params = candidate
            value = self.expected_return()[0]
            if np.isfinite(value) and value < best_value:
                best, best_value, current = k, value, candidate
        self.params = current
        return best, best_value

    def improve_policy(self, maxiter: int | None = None) -> PolicyOptResult:
        """Optimise the policy on the current model (L-BFGS-B), after screening restarts; keeps the best parameters.

        The screening's time counts against ``policy_time_budget``.
        """
        t0 = time.perf_counter()
        self.params = self._masked(self.params)
        self.revived = self.revive_saturated() if self.config.revive_saturated else []
        if self.config.policy_restarts > 0:
            self.screen_restarts()
        budget = self.config.policy_time_budget
        if budget is not None:
            budget = max(budget - (time.perf_counter() - t0), 0.25 * budget)
        res = optimise_policy(
            self.policy,
            self.params,
            self._posterior(),
            self.spec,
            self.arrays,
            maxiter=maxiter or self.config.policy_maxiter,
            time_budget=budget,
            bounds=self._bounds(),
        )
        self.params = res.params
        return res

    def _bounds(self) -> tuple[np.ndarray, np.ndarray] | None:
        if not isinstance(self.policy, LinearPolicy):
            return None
        n = self.policy.n_params
        low, high = np.full(n, -np.inf), np.full(n, np.inf)
        if self.config.linear_gain_limit is not None and len(self.dataset) >= 2:
            pin = list(self.spec.policy_inputs)  # type: ignore[arg-type]
            scale = self._features(self.dataset.states).std(axis=0)
            if self.config.obs_noise is not None and self.config.noise_gain_limit is not None:
                # z = [x, sin x_a, cos x_a]; a sin/cos feature's noise is at most its angle's (|d sin x/dx| <= 1)
                noise = np.asarray(self.config.obs_noise, float)
                noise_sd = np.sqrt(np.r_[noise, np.tile(noise[list(self.spec.angle_indices)], 2)][pin])
                # |W_fj| <= min(gain_limit / std_j, noise_gain_limit / noise_sd_j), as one input scale
                scale = np.maximum(scale, noise_sd * self.config.linear_gain_limit / self.config.noise_gain_limit)
            low, high = self.policy.param_bounds(scale, self.config.linear_gain_limit, self.config.linear_bias_limit)
        if self.config.linear_mask is not None:
            ones = {"weights": np.ones((self.policy.action_dim, self.policy.input_dim)), "bias": np.ones(self.policy.action_dim)}
            free = self.policy.flatten(self._masked(ones)) > 0
            low, high = np.where(free, low, 0.0), np.where(free, high, 0.0)
        if not (np.isfinite(low).any() or np.isfinite(high).any()):
            return None
        return low, high

    def expected_return(self, *, with_grad: bool = False) -> tuple[float, np.ndarray | None]:
        """Predicted summed expected cost of the current policy (and gradient)."""
        return evaluate_policy(self.policy, self.params, self._posterior(), self.spec, self.arrays, with_grad=with_grad)

    def predict(self) -> dict[str, np.ndarray]:
        """Predicted trajectory of the current policy under the model."""
        return predict_trajectory(self.policy, self.params, self._posterior(), self.spec, self.arrays)

    def save_policy(self, path: str | Path, metadata: dict[str, Any] | None = None) -> str:
        """Write the current policy file; returns its SHA-256."""
        return save_policy(path, self.numpy_policy(metadata))

    def episode_cost(self, states: np.ndarray) -> float:
        """Summed true cost of states x_1..x_H of an episode."""
        return float(np.sum(self.cost(augment(states[1:], self.spec.angle_indices))))

    def iterate(self, env: Environment | None = None) -> TrialRecord:
        """Fit, improve, and (with an environment) run and record one episode."""
        t0 = time.perf_counter()
        model = self.fit_model()
        fit_s = time.perf_counter() - t0
        res = self.improve_policy()
        rec = TrialRecord(len(self.history) + 1, len(self.dataset), model.kind, fit_s, res)
        if env is not None:
            rec.states, rec.actions = self.collect(env)
            rec.episode_cost = self.episode_cost(rec.states)
        self.history.append(rec)
        return rec

