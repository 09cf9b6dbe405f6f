"""Policy improvement: scipy L-BFGS-B on the expected return, JAX value-and-gradient (jit once per shape)."""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.optimize as sopt

from hil.pilco._jax import jax, jnp
from hil.pilco.errors import ConfigError
from hil.pilco.linalg import check_finite, check_pd_np
from hil.pilco.policy import Params, Policy
from hil.pilco.posterior import GPPosterior
from hil.pilco.propagate import (
    OPEN_LIMIT,
    LoopArrays,
    RolloutSpec,
    summed_return,
    trajectory,
)


def _flat_return(flat: Any, post: GPPosterior, arr: LoopArrays, *, policy: Policy, spec: RolloutSpec) -> Any:
    """The expected return and, as the auxiliary output, the trajectory it sums (from the first
    start). With further starts (``arr.extra_means``) the return is the mean over all starts'."""
    params = policy.unflatten(flat)
    traj = trajectory(policy, spec, params, post, arr)
    value = summed_return(traj, spec, arr)
    if arr.extra_means is not None:
        def from_start(mean: Any, cov: Any) -> Any:
            one = arr._replace(init_mean=mean, init_cov=cov, extra_means=None, extra_covs=None)
            return summed_return(trajectory(policy, spec, params, post, one), spec, one, first=False)

        extra = jax.vmap(from_start)(arr.extra_means, arr.extra_covs)
        value = (value + jnp.sum(extra)) / (1 + arr.extra_means.shape[0])
    return value, traj


# Module-level jit: the cache key is (policy, spec, array shapes), so a new model with the same
# (padded) shapes reuses the compiled code. The optimiser and the prediction share this one
# program, so a prediction is the rollout the optimiser saw to the last bit (a forward-only
# program rounded differently), and a process compiles one program per shape, not two.
_value_and_grad = jax.jit(jax.value_and_grad(_flat_return, has_aux=True), static_argnames=("policy", "spec"))
# Restart candidates in one call: vmap batches the K rollouts' n x n kernels into larger arrays
# (fewer, bigger XLA ops); forward only, the screening needs no gradient.
_batch_return = jax.jit(
    lambda flats, post, arr, *, policy, spec: jax.vmap(
        lambda f: _flat_return(f, post, arr, policy=policy, spec=spec)[0]
    )(flats),
    static_argnames=("policy", "spec"),
)


_COMPILE = {"seconds": 0.0}


def _call(fn: Any, *args: Any, **kwargs: Any) -> Any:
    """``fn(*args, **kwargs)`` for a jitted ``fn``; a call that added a program to its cache (a trace
    and compile, or a load from the persistent cache) adds its duration to :func:`compile_seconds`."""
    size = getattr(fn, "_cache_size", None)  # jax's jit cache; without it nothing counts as compiling
    before = size() if size is not None else None
    t = time.perf_counter()
    out = jax.block_until_ready(fn(*args, **kwargs))
    if before is not None and size() > before:
        _COMPILE["seconds"] += time.perf_counter() - t
    return out


def compile_seconds() -> float:
    """Seconds this process has spent in rollout calls that compiled (a running total)."""
    return _COMPILE["seconds"]


class BudgetClock:
    """Seconds since it started, less those spent compiling meanwhile: a time budget bounds the
    search, not the one-off compile of a process's first rollout of each shape."""

    def __init__(self) -> None:
        self._t0, self._c0 = time.perf_counter(), compile_seconds()

    def elapsed(self) -> float:
        """Search seconds so far (compiling excluded)."""
        return time.perf_counter() - self._t0 - self.compiling()

    def compiling(self) -> float:
        """Seconds spent compiling since the start."""
        return compile_seconds() - self._c0

    def wall(self) -> float:
        """Wall-clock seconds since the start."""
        return time.perf_counter() - self._t0


def return_and_grad(flat: Any, post: GPPosterior, arr: LoopArrays, *, policy: Policy, spec: RolloutSpec) -> Any:
    """(expected return, its gradient w.r.t. the flat parameters), both JAX arrays."""
    (value, _), grad = _call(_value_and_grad, flat, post, arr, policy=policy, spec=spec)
    return value, grad


@dataclass
class PolicyOptResult:
    """Outcome of :func:`optimise_policy`: best params, its expected return and the run record.

    ``n_rejected`` counts the trial points whose value or gradient was not finite (the optimiser saw
    a substitute, the best value plus 1e6). The learner's policy search fills the rest:
    ``restart`` (index of the start it optimised from, 0: the current parameters), ``stages`` (cost
    widths optimised in turn, the true cost last), ``retries`` (attempts after a non-finite return).
    ``seconds`` is wall-clock time, ``compile_seconds`` the part of it spent compiling.
    """

    params: Params
    value: float
    initial_value: float
    n_evals: int
    n_rejected: int
    seconds: float
    message: str
    restart: int = 0
    stages: tuple[float, ...] = (1.0,)
    retries: int = 0
    compile_seconds: float = 0.0


def loop_arrays(
    spec: RolloutSpec,
    u_max: np.ndarray,
    init_mean: np.ndarray,
    init_cov: np.ndarray,
    cost_target: np.ndarray,
    cost_weights: np.ndarray,
    state_limits: tuple[tuple[int, float, float], ...] = (),
    limit_weight: float = 0.0,
    obs_noise: np.ndarray | None = None,
    extra_starts: tuple[tuple[np.ndarray, np.ndarray], ...] = (),
) -> LoopArrays:
    """Validate shapes and the initial covariance, and convert to JAX arrays.

    ``cost_weights``: W (Dz, Dz), or one W per width of a scale mixture (n, Dz, Dz)
    (:attr:`~hil.pilco.cost.SaturatingCost.weight_stack`); the arrays hold the stack.

    ``state_limits``: (state index, low, high) boxes whose predicted probability of being left is
    added to the return with ``limit_weight`` per step (a soft constraint; +-inf for one-sided).
    ``obs_noise``: (D,) variance of the measurement noise on the state the policy sees (None: 0).
    ``extra_starts``: further (mean (D,), cov (D, D)) start distributions; the policy search then
    optimises the mean of the returns from every start, e.g. a regime the first start's horizon
    never reaches. Predictions (and so the predicted cost and breach) stay the first start's.

    Raises:
        ConfigError: a shape does not match the spec.
        NotPositiveDefiniteError: ``init_cov`` is not positive definite.
    """
    d, f, dz = spec.state_dim, spec.action_dim, spec.z_dim
    shapes = {
        "u_max": (np.shape(u_max), (f,)),
        "init_mean": (np.shape(init_mean), (d,)),
        "init_cov": (np.shape(init_cov), (d, d)),
        "cost_target": (np.shape(cost_target), (dz,)),
    }
    for name, (got, want) in shapes.items():
        if got != want:
            raise ConfigError(f"{name} has shape {got}, expected {want}")
    weights = np.asarray(cost_weights, float)
    stack = weights[None] if weights.ndim == 2 else weights
    if stack.ndim != 3 or not len(stack) or stack.shape[1:] != (dz, dz):
        raise ConfigError(f"cost_weights has shape {weights.shape}, expected ({dz}, {dz}) or (n, {dz}, {dz})")
    cov = check_pd_np(init_cov, what="initial state covariance")
    low, high = np.full(d, -OPEN_LIMIT), np.full(d, OPEN_LIMIT)
    for i, lo, hi in state_limits:
        if not (0 <= i < d and lo < hi):
            raise ConfigError(f"state limit ({i}, {lo}, {hi}) needs a state index in [0, {d}) and low < high")
        low[i], high[i] = max(lo, -OPEN_LIMIT), min(hi, OPEN_LIMIT)
    if not (np.isfinite(limit_weight) and limit_weight >= 0):
        raise ConfigError(f"limit_weight must be finite and >= 0, got {limit_weight}")
    noise = np.zeros(d) if obs_noise is None else np.asarray(obs_noise, float)
    if noise.shape != (d,) or not np.all(np.isfinite(noise) & (noise >= 0)):
        raise ConfigError(f"obs_noise must be {d} finite variances >= 0, got {noise}")
    arrays = (u_max, init_mean, cov, cost_target, stack, low, high, limit_weight, noise, 0.0)
    out = LoopArrays(*(jnp.asarray(a, dtype=jnp.float64) for a in arrays))
    if not extra_starts:
        return out
    means, covs = [], []
    for k, (m, c) in enumerate(extra_starts):
        if np.shape(m) != (d,) or np.shape(c) != (d, d):
            raise ConfigError(f"extra start {k} has shapes {np.shape(m)} and {np.shape(c)}, expected ({d},) and ({d}, {d})")
        means.append(m)
        covs.append(check_pd_np(c, what=f"extra start {k}'s covariance"))
    return out._replace(extra_means=jnp.asarray(np.array(means, float)), extra_covs=jnp.asarray(np.array(covs, float)))


def _check_model(post: GPPosterior, spec: RolloutSpec) -> None:
    if post.n_outputs != len(spec.model_outputs) or post.input_dim != spec.model_input_dim:
        raise ConfigError(
            f"dynamics model maps {post.input_dim} -> {post.n_outputs}, the spec needs "
            f"{spec.model_input_dim} -> {len(spec.model_outputs)}"
        )


def evaluate_policy(
    policy: Policy, params: Params, post: GPPosterior, spec: RolloutSpec, arr: LoopArrays, *, with_grad: bool = False
) -> tuple[float, np.ndarray | None]:
    """Expected return (and its gradient w.r.t. the flat params) under the model.

    Raises:
        NonFiniteError: the return or the gradient is NaN/inf.
    """
    _check_model(post, spec)
    flat = jnp.asarray(policy.flatten(params))
    # always the value-and-grad function: one compiled program per shape serves evaluation and
    # optimisation (a separate forward-only compile costs more than the gradient it saves)
    v, g = return_and_grad(flat, post, arr, policy=policy, spec=spec)
    check_finite(v, what="expected return")
    if not with_grad:
        return float(v), None
    check_finite(g, what="gradient of the expected return")
    return float(v), np.asarray(g)


def screen_returns(policy: Policy, flats: np.ndarray, post: GPPosterior, spec: RolloutSpec, arr: LoopArrays) -> np.ndarray:
    """Expected returns (K,) of K flat parameter vectors (K, n_params) in one batched call; a
    non-finite return is reported as +inf (a candidate to skip, not an error)."""
    _check_model(post, spec)
    values = np.asarray(_call(_batch_return, jnp.asarray(flats), post, arr, policy=policy, spec=spec), dtype=np.float64)
    return np.where(np.isfinite(values), values, np.inf)


def predict_trajectory(
    policy: Policy, params: Params, post: GPPosterior, spec: RolloutSpec, arr: LoopArrays
) -> dict[str, np.ndarray]:
    """Numpy version of :func:`hil.pilco.propagate.trajectory`, checked finite: the optimiser's own
    program (its gradient unused), so a policy the search saw finite predicts the moments it saw.

    Raises:
        NonFiniteError: a predicted moment is NaN/inf.
    """
    _check_model(post, spec)
    (_, out), _ = _call(_value_and_grad, jnp.asarray(policy.flatten(params)), post, arr, policy=policy, spec=spec)
    res = {k: np.asarray(v) for k, v in out.items()}
    for k, v in res.items():
        check_finite(v, what=f"predicted {k}")
    return res


def optimise_policy(
    policy: Policy,
    params: Params,
    post: GPPosterior,
    spec: RolloutSpec,
    arr: LoopArrays,
    *,
    maxiter: int = 100,
    time_budget: float | None = None,
    bounds: tuple[np.ndarray, np.ndarray] | None = None,
) -> PolicyOptResult:
    """Minimise the expected return with L-BFGS-B from ``params``; the best point seen is returned.

    A trial point whose value or gradient is not finite is rejected (the line search backs off) and
    counted in ``n_rejected``. ``time_budget`` (s) stops after the iteration that exceeds it; the
    seconds spent compiling do not count (:class:`BudgetClock`).
    ``bounds``: flat (low, high) box on the parameters (the start is clipped into it).

    Raises:
        NonFiniteError: the starting point itself gives a non-finite return or gradient.
    """
    _check_model(post, spec)
    clock = BudgetClock()
    x0 = policy.flatten(params)
    if bounds is not None:
        x0 = np.clip(x0, *bounds)
        params = policy.unflatten(x0)
    v0, g0 = evaluate_policy(policy, params, post, spec, arr, with_grad=True)
    start_grad = np.zeros_like(x0) if g0 is None else g0
    best = {"f": v0, "x": x0.copy()}
    counts = {"evals": 1, "rejected": 0}

    def fun(x: np.ndarray) -> tuple[float, np.ndarray]:
        if np.array_equal(x, x0):  # L-BFGS-B starts where the check above already evaluated
            return v0, start_grad
        counts["evals"] += 1
        v, g = return_and_grad(jnp.asarray(x), post, arr, policy=policy, spec=spec)
        v, g = float(v), np.asarray(g, dtype=np.float64)
        if not (np.isfinite(v) and np.all(np.isfinite(g))):
            counts["rejected"] += 1
            return best["f"] + 1e6, np.zeros_like(x)
        if v < best["f"]:
            best["f"], best["x"] = v, x.copy()
        return v, g

    def stop_on_budget(_: Any) -> None:
        if time_budget is not None and clock.elapsed() > time_budget:
            raise StopIteration

    box = None if bounds is None else list(zip(*bounds))
    res = sopt.minimize(fun, x0, jac=True, method="L-BFGS-B", bounds=box, options={"maxiter": maxiter},
                        callback=stop_on_budget)
    if counts["rejected"]:
        warnings.warn(
            f"policy optimisation rejected {counts['rejected']} non-finite trial points", RuntimeWarning, stacklevel=2
        )
    return PolicyOptResult(
        policy.unflatten(best["x"]),
        best["f"],
        v0,
        counts["evals"],
        counts["rejected"],
        clock.wall(),
        str(res.message),
        compile_seconds=clock.compiling(),
    )
