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
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from hil.pilco._jax import jnp
from hil.pilco.config import PilcoConfig
from hil.pilco.dataset import Dataset
from hil.pilco.errors import ConfigError, NonFiniteError, NumericalError
from hil.pilco.gp import GPFitConfig, GPHyperparameters, GPModel, fit_gp
from hil.pilco.moments import augment_moments, bounded_moments
from hil.pilco.optimise import (
    PolicyOptResult,
    evaluate_policy,
    loop_arrays,
    predict_trajectory,
)
from hil.pilco.policy import LinearPolicy, Params, Policy, RBFPolicy
from hil.pilco.policy_file import NumpyPolicy, augment, bound_inputs, save_policy
from hil.pilco.posterior import GPPosterior, bucket_size, pad_posterior
from hil.pilco.propagate import LoopArrays, with_cov_jitter
from hil.pilco.records import Environment, TrialRecord, new_numerics
from hil.pilco.search import RETRY_JITTERS, SearchSettings, jitter_scale, search_policy

__all__ = ["Environment", "PilcoConfig", "PilcoLearner", "TrialRecord"]


class PilcoLearner:
    """Holds the dataset, the model and the policy parameters; each method is one PILCO stage.

    ``numerics`` counts, over the learner's life, what numerical trouble was absorbed:
    ``gp_fit_retries`` (GP fits repeated after a numerical failure: heuristic start instead of the
    warm start, a higher noise floor, fewer inducing points), ``gp_nonfinite_evidence`` (evidence
    trial points that were not finite, replaced by 1e300), ``policy_nonfinite_points`` (policy trial
    points replaced by the best value plus 1e6) and ``rollout_retries`` (returns or predictions
    repeated with more covariance jitter, see :data:`~hil.pilco.search.RETRY_JITTERS`).
    """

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
            self.cost.weight_stack,
            tuple(config.state_limits),
            config.limit_weight,
            None if config.obs_noise is None else np.asarray(config.obs_noise, float),
            tuple((np.asarray(m, float), np.asarray(c, float)) for m, c in config.extra_starts),
        )
        self.dataset = dataset if dataset is not None else Dataset(config.state_dim, config.action_dim)
        if (self.dataset.state_dim, self.dataset.action_dim) != (config.state_dim, config.action_dim):
            raise ConfigError("dataset dimensions differ from the config")
        self.rng = np.random.default_rng(config.seed)
        self.revived: list[int] = []  # actions redrawn by the last improve_policy (revive_saturated)
        self.numerics = new_numerics()
        self._jitter = 0.0  # relative covariance jitter the last rollout needed (RETRY_JITTERS)
        dp = self.spec.policy_input_dim
        if config.policy_kind == "rbf":
            self.policy: Policy = RBFPolicy(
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
        pin = list(self.spec.policy_index)
        mp, cp, _ = bounded_moments(jnp.asarray(mz[pin]), jnp.asarray(cz[np.ix_(pin, pin)]), self.spec.policy_bounds)
        self._init_inputs = (np.asarray(mp, float), np.asarray(cp, float) + 1e-12 * np.eye(len(pin)))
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
            policy_inputs=self.spec.policy_index,
            u_max=np.asarray(self.config.u_max, float),
            arrays=self.policy.export(self.params),
            metadata=meta,
            squash=self.config.policy_squash,
            input_bounds=self.spec.policy_bounds,
        )

    def set_policy(self, policy: NumpyPolicy) -> None:
        """Continue from a saved policy (e.g. the previous session's file).

        RBF pseudo-targets are recovered exactly as ``(K_f + noise_var I) beta_f``.

        Raises:
            ConfigError: the policy's kind, squash or shapes do not match this learner.
        """
        saved = (policy.kind, policy.squash, policy.state_dim, policy.action_dim)
        same = (*saved, policy.angle_indices, policy.policy_inputs, policy.input_bounds) == (
            self.config.policy_kind,
            self.config.policy_squash,
            self.config.state_dim,
            self.config.action_dim,
            self.spec.angle_indices,
            self.spec.policy_index,
            self.spec.policy_bounds,
        )
        if not same:
            raise ConfigError("saved policy does not match this learner (kind, squash, dimensions or inputs)")
        self.params = self.policy.from_export(policy.arrays)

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

    def fit_model(self, init: GPHyperparameters | None = None) -> GPModel:
        """Fit the dynamics GP to the dataset, from ``init`` (default: the previous fit's
        hyperparameters, if any).

        A numerical failure is retried (counted in ``numerics["gp_fit_retries"]``): from the
        heuristic start instead of the warm start, then with a 100 times higher noise floor, then
        with half the inducing points.

        Raises:
            NumericalError: every retry failed too.
        """
        x, y = self.dataset.model_data(self.spec.angle_indices, self.spec.dynamics_index, self.spec.model_outputs)
        if init is None and self.model is not None:
            init = self.model.hyper
        last: NumericalError | None = None
        for gp_config, start in self._fit_attempts(init, len(x)):
            try:
                model = fit_gp(x, y, config=gp_config, init=start)
            except NumericalError as exc:
                last = exc
                self.numerics["gp_fit_retries"] += 1
                continue
            self.numerics["gp_nonfinite_evidence"] += model.n_nonfinite
            self.model = model
            return model
        assert last is not None
        raise last

    def _fit_attempts(self, init: GPHyperparameters | None, n: int) -> list[tuple[GPFitConfig, GPHyperparameters | None]]:
        cfg = self.config.gp
        attempts: list[tuple[GPFitConfig, GPHyperparameters | None]] = [(cfg, init)]
        if init is not None:
            attempts.append((cfg, None))
        attempts.append((replace(cfg, curb=replace(cfg.curb, noise_floor=100.0 * cfg.curb.noise_floor)), None))
        if n > cfg.sparse_threshold and cfg.n_inducing >= 20:
            attempts.append((replace(cfg, n_inducing=cfg.n_inducing // 2), None))
        return attempts

    def _posterior(self) -> GPPosterior:
        if self.model is None:
            raise ConfigError("fit_model() must be called before the policy can be evaluated")
        return self.rollout_posterior(self.model.posterior, self.model.kind)

    def rollout_posterior(self, post: GPPosterior, kind: str) -> GPPosterior:
        """``post`` in the shape the compiled rollouts take (a full GP padded to the capacity)."""
        if kind == "fitc":  # a fixed number of inducing points: the shape never changes
            return post
        n, capacity = int(np.shape(post.support)[0]), self.config.capacity()
        # one padded shape for the whole full-GP phase: zero weights on the padding change no prediction
        return pad_posterior(post, capacity if n <= capacity else bucket_size(n, self.config.pad_step))

    def _draw_params(self, restart: bool = False) -> Params:
        """Fresh policy parameters (the policy's own initialisation, from ``self.rng``); a restart's
        draw may place its features at the policy inputs visited so far."""
        data = self._features(self.dataset.states) if restart and len(self.dataset) else None
        params = self.policy.draw(self.rng, *self._init_inputs, restart=restart,
                                  lengthscales=self.config.policy_lengthscales,
                                  bias_limit=self.config.linear_bias_limit, data=data)
        return self._masked(params)

    def _masked(self, params: Params) -> Params:
        """The parameters within ``linear_mask`` and ``linear_signs`` (a linear policy's)."""
        return self.policy.masked(params, self.config.linear_mask, self.config.linear_signs)

    def _features(self, states: np.ndarray) -> np.ndarray:
        """The policy's inputs z[policy_inputs] for states (N, D), z = [x, sin x_a, cos x_a], bounded
        as the policy sees them (``policy_bounds``)."""
        return bound_inputs(augment(states, self.spec.angle_indices)[:, list(self.spec.policy_index)],
                            self.spec.policy_bounds)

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
        states, actions = np.atleast_2d(np.asarray(states, float)), np.atleast_2d(np.asarray(actions, float))
        if states.shape[1:] != (self.config.state_dim,) or actions.shape != (len(states), self.config.action_dim):
            raise ConfigError(f"imitate needs (N, {self.config.state_dim}) states and (N, {self.config.action_dim}) "
                              f"actions, got {states.shape} and {actions.shape}")
        fitted = self.policy.fit_demonstration(self._features(states), actions, np.asarray(self.config.u_max, float),
                                               self.config.linear_mask)
        flat = self.policy.flatten(fitted)
        bounds = self._bounds()
        if bounds is not None:
            flat = np.clip(flat, *bounds)
        self.params = self.policy.unflatten(flat)

    def revive_saturated(self) -> list[int]:
        """Redraw the actions of a clipped-sine linear policy that are saturated on one side over
        the whole predicted rollout (pre-squash output at the start and at every predicted state
        mean all >= pi/2 or all <= -pi/2). Needs a fitted model.

        A start whose predicted rollout is not finite at any covariance jitter is left as it is
        (its retries are counted): there is no rollout to judge, and the search screens it out.

        Returns:
            The indices of the actions redrawn (none for other policies).
        """
        if self.model is None:
            return []
        try:
            predicted = self.predict()
        except NonFiniteError:
            return []
        means = np.vstack([np.asarray(self.config.init_mean, float)[None], np.asarray(predicted["state_mean"], float)])
        dead = self.policy.saturated(self._features(means), self.params)
        if dead:
            fresh = self._draw_params()
            self.params = {k: np.array(v, float) for k, v in self.params.items()}
            for k, v in fresh.items():  # the dead actions' rows of every (F, ...) parameter
                self.params[k][dead] = np.asarray(v)[dead]
        return dead

    def _candidates(self) -> tuple[list[Params], tuple[int, ...]]:
        """``policy_restarts`` candidates from ``self.rng``: fresh draws alternating with the current
        parameters perturbed by N(0, 0.1^2) in the flat coordinates (within bounds and mask), and
        the indices of the fresh draws."""
        out: list[Params] = []
        base = self.policy.flatten(self.params)
        bounds = self._bounds()
        for k in range(self.config.policy_restarts):
            if k % 2 == 0:
                out.append(self._draw_params(restart=True))
                continue
            flat = base + 0.1 * self.rng.standard_normal(base.shape)
            out.append(self._masked(self.policy.unflatten(flat if bounds is None else np.clip(flat, *bounds))))
        return out, tuple(range(0, len(out), 2))

    def improve_policy(self, maxiter: int | None = None) -> PolicyOptResult:
        """Optimise the policy on the current model (:func:`~hil.pilco.search.search_policy`): restart
        candidates screened with the current parameters, a wider cost first when even the best is
        on the saturating cost's plateau, L-BFGS-B, the best parameters kept; a non-finite return
        is retried with covariance jitter (``numerics["rollout_retries"]``).

        The screening's time counts against ``policy_time_budget``.

        Raises:
            NonFiniteError: no candidate had a finite return, whatever the jitter.
        """
        self.params = self._masked(self.params)
        self.revived = self.revive_saturated() if self.config.revive_saturated else []
        settings = SearchSettings(maxiter or self.config.policy_maxiter, self.config.policy_time_budget,
                                  self.config.plateau_cost, tuple(self.config.plateau_widths))
        candidates, fresh = self._candidates()
        res, self._jitter = search_policy(self.policy, self.params, candidates, self._posterior(), self.spec,
                                          self.arrays, settings, bounds=self._bounds(), jitter=self._jitter,
                                          fresh=fresh)
        self.numerics["rollout_retries"] += res.retries
        self.numerics["policy_nonfinite_points"] += res.n_rejected
        self.params = res.params
        return res

    def _bounds(self) -> tuple[np.ndarray, np.ndarray] | None:
        scale = None
        if self.config.linear_gain_limit is not None and len(self.dataset) >= 2:
            pin = list(self.spec.policy_index)
            scale = self._features(self.dataset.states).std(axis=0)
            if self.config.obs_noise is not None and self.config.noise_gain_limit is not None:
                # z = [x, sin x_a, cos x_a]; a sin/cos feature's noise is at most its angle's (|d sin x/dx| <= 1)
                noise = np.asarray(self.config.obs_noise, float)
                noise_sd = np.sqrt(np.r_[noise, np.tile(noise[list(self.spec.angle_indices)], 2)][pin])
                # |W_fj| <= min(gain_limit / std_j, noise_gain_limit / noise_sd_j), as one input scale
                scale = np.maximum(scale, noise_sd * self.config.linear_gain_limit / self.config.noise_gain_limit)
        return self.policy.bounds(scale, self.config.linear_gain_limit, self.config.linear_bias_limit,
                                  self.config.linear_mask, self.config.linear_signs)

    def _retried(self, run: Any, ok: Any = None) -> Any:
        """``run(arrays)`` at the current covariance jitter, then at each larger one of
        :data:`~hil.pilco.search.RETRY_JITTERS` while it raises NonFiniteError (or ``ok`` rejects it)."""
        scale = jitter_scale(self.arrays)
        last: Exception | None = None
        for rel in (j for j in RETRY_JITTERS if j >= self._jitter):
            try:
                out = run(with_cov_jitter(self.arrays, rel * scale) if rel > 0 else self.arrays)
            except NonFiniteError as exc:
                last = exc
            else:
                if ok is None or ok(out):
                    self._jitter = rel
                    return out
                last = NonFiniteError("no finite expected return")
            self.numerics["rollout_retries"] += 1
        assert last is not None
        raise last

    def expected_return(self, *, with_grad: bool = False) -> tuple[float, np.ndarray | None]:
        """Predicted summed expected cost of the current policy (and gradient).

        Raises:
            NonFiniteError: not finite even with the largest covariance jitter.
        """
        post = self._posterior()
        return self._retried(lambda arr: evaluate_policy(self.policy, self.params, post, self.spec, arr, with_grad=with_grad))

    def predict(self) -> dict[str, np.ndarray]:
        """Predicted trajectory of the current policy under the model.

        Raises:
            NonFiniteError: not finite even with the largest covariance jitter.
        """
        post = self._posterior()
        return self._retried(lambda arr: predict_trajectory(self.policy, self.params, post, self.spec, arr))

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
        rec = TrialRecord(len(self.history) + 1, len(self.dataset), model.kind, fit_s, res, numerics=dict(self.numerics))
        if env is not None:
            rec.states, rec.actions = self.collect(env)
            rec.episode_cost = self.episode_cost(rec.states)
        self.history.append(rec)
        return rec

