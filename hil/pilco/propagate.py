"""Long-horizon moment propagation of the closed loop (state -> policy -> GP), with lax.scan.

One step (PILCO's ``propagate``): the state x ~ N(m, S) is augmented to z = [x, sin x_a, cos x_a];
the policy sees z[policy_inputs] of a noisy measurement x + e, e ~ N(0, diag(obs_noise)) (MATLAB
PILCO's "noisy state measurement"); the squashed action joins z; the GP sees
[z[dynamics_inputs], u] and predicts the state difference; x' = x + delta with the cross-covariance.
An integrator state (``RolloutSpec.integrators``) is not modelled: its step is exact and linear,
x_j' = decay x_j + gain x_i, so its moments follow from the state's own.

A navigation filter's error is not white: it wanders over seconds, and a controller follows it.
``RolloutSpec.correlated_noise`` adds, on given states, an AR(1) error n' = a n + w to what the
policy sees; the rollout carries cov(x, n), since the policy's response to n moves x.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from hil.pilco._jax import jax, jnp
from hil.pilco.cost import saturating_cost_moments
from hil.pilco.errors import ConfigError
from hil.pilco.moments import (
    augment_moments,
    bounded_moments,
    gp_moments,
    variance_weights,
)
from hil.pilco.policy import Params, Policy, action_moments
from hil.pilco.policy_file import input_bounds_of
from hil.pilco.posterior import GPPosterior


@dataclass(frozen=True)
class RolloutSpec:
    """Static description of the closed loop (hashable: a ``jit`` static argument).

    Attributes:
        state_dim: D.  horizon: H steps.  action_dim: F.
        angle_indices: states also given to policy/model/cost as sin and cos.
        policy_inputs, dynamics_inputs: indices into z = [x, sin x_a, cos x_a] (D + 2k); default:
            the non-angle states and all sin/cos (the raw angles are left out, as in MATLAB PILCO),
            the dynamics without the integrators.
        discount: gamma of the summed expected cost.
        cost_from: the first start's expected cost counts from step ``cost_from + 1`` on
            (x_(cost_from+1) .. x_H), e.g. from where a task's score starts, so that what comes before
            is priced only by what it leaves there; the limit penalty counts at every step, and a
            further start (``LoopArrays.extra_means``) every step: it stands for a later moment of
            the task (:meth:`cost_steps`). 0: every step.
        integrators: (state j, source i, gain, decay) per integrator state: x_j' = decay x_j +
            gain x_i (e.g. gain dt: the integral of a tracking error, for a policy's integral
            action). Known, not learned: the dynamics model neither predicts it nor takes it as an
            input, so the default ``dynamics_inputs`` leave it out and an explicit one may not
            name it.
        correlated_noise: (state, variance, correlation per step) per state whose measurement also
            carries an AR(1) error n' = a n + w of that stationary variance (the navigation filter's
            error, which lasts seconds), on top of the white ``obs_noise``; the state not an
            integrator. Empty: the measurement noise is white.
        policy_bounds: one bound per policy input (0: none): the policy sees
            ``b sin(clip(p / b, -pi/2, pi/2))`` of input p, itself near 0 and at most b in size
            (:func:`~hil.pilco.moments.bounded_moments`), so that one gain can be high near the
            target and still bounded far from it. Empty: no input bounded.
    """

    state_dim: int
    action_dim: int
    horizon: int
    angle_indices: tuple[int, ...] = ()
    policy_inputs: tuple[int, ...] | None = None
    dynamics_inputs: tuple[int, ...] | None = None
    discount: float = 1.0
    integrators: tuple[tuple[int, int, float, float], ...] = ()
    policy_bounds: tuple[float, ...] = ()
    correlated_noise: tuple[tuple[int, float, float], ...] = ()
    cost_from: int = 0

    def __post_init__(self) -> None:
        d, k = self.state_dim, len(self.angle_indices)
        if any(not 0 <= a < d for a in self.angle_indices) or len(set(self.angle_indices)) != k:
            raise ConfigError(f"angle_indices {self.angle_indices} must be distinct states in [0, {d})")
        self._check_integrators()
        self._check_correlated_noise()
        held = self.integrator_states
        default = tuple(i for i in range(d) if i not in self.angle_indices) + tuple(range(d, d + 2 * k))
        for name in ("policy_inputs", "dynamics_inputs"):
            idx = getattr(self, name)
            if idx is None:  # the policy acts on its integrators; the motion does not depend on them
                idx = default if name == "policy_inputs" else tuple(i for i in default if i not in held)
            idx = tuple(int(i) for i in idx)
            if not idx or any(not 0 <= i < d + 2 * k for i in idx):
                raise ConfigError(f"{name} {idx} must index z of dimension {d + 2 * k}")
            object.__setattr__(self, name, idx)
        if set(self.dynamics_index) & set(held):
            raise ConfigError(f"dynamics_inputs {self.dynamics_index} name integrator states {held}: their step is known")
        object.__setattr__(self, "angle_indices", tuple(int(a) for a in self.angle_indices))
        bounds = tuple(float(b) for b in self.policy_bounds)
        if bounds and (len(bounds) != len(self.policy_index) or not all(np.isfinite(b) and b >= 0.0 for b in bounds)):
            raise ConfigError(f"policy_bounds {bounds} must be {len(self.policy_index)} finite numbers >= 0")
        object.__setattr__(self, "policy_bounds", input_bounds_of(bounds))
        if self.horizon < 1:
            raise ConfigError("horizon must be >= 1")
        if not 0 <= int(self.cost_from) < self.horizon:
            raise ConfigError(f"cost_from {self.cost_from} must be in [0, horizon {self.horizon})")
        object.__setattr__(self, "cost_from", int(self.cost_from))

    def _check_integrators(self) -> None:
        d, out = self.state_dim, []
        for entry in self.integrators:
            if len(entry) != 4:
                raise ConfigError(f"integrator {entry} must be (state, source, gain, decay)")
            j, i, gain, decay = int(entry[0]), int(entry[1]), float(entry[2]), float(entry[3])
            if not (0 <= j < d and 0 <= i < d) or i == j or j in self.angle_indices:
                raise ConfigError(f"integrator {entry}: state and source must be distinct states in [0, {d}), "
                                  "the state not an angle")
            if not (np.isfinite(gain) and 0.0 < decay <= 1.0):
                raise ConfigError(f"integrator {entry}: gain must be finite and decay in (0, 1]")
            out.append((j, i, gain, decay))
        if len({e[0] for e in out}) != len(out) or {e[1] for e in out} & {e[0] for e in out}:
            raise ConfigError(f"integrators {self.integrators}: one per state, and none integrating another")
        object.__setattr__(self, "integrators", tuple(out))

    def _check_correlated_noise(self) -> None:
        out = []
        for entry in self.correlated_noise:
            if len(entry) != 3:
                raise ConfigError(f"correlated noise {entry} must be (state, variance, correlation)")
            i, var, corr = int(entry[0]), float(entry[1]), float(entry[2])
            if not 0 <= i < self.state_dim or i in self.integrator_states:
                raise ConfigError(f"correlated noise {entry}: the state must be in [0, {self.state_dim}), not an integrator")
            if not (np.isfinite(var) and var >= 0.0 and 0.0 <= corr < 1.0):
                raise ConfigError(f"correlated noise {entry}: variance must be finite and >= 0, correlation in [0, 1)")
            out.append((i, var, corr))
        if len({e[0] for e in out}) != len(out):
            raise ConfigError(f"correlated noise {self.correlated_noise}: one entry per state")
        object.__setattr__(self, "correlated_noise", tuple(out))

    def cost_steps(self, first: bool = True) -> np.ndarray:
        """(H,) the weight of each step's expected cost in a return: gamma^(t-1), and 0 before
        ``cost_from`` for the ``first`` start."""
        steps = self.discount ** np.arange(self.horizon, dtype=np.float64)
        if first:
            steps[: self.cost_from] = 0.0
        return steps

    @property
    def integrator_states(self) -> tuple[int, ...]:
        """The states of ``integrators``, in their order."""
        return tuple(e[0] for e in self.integrators)

    @property
    def model_outputs(self) -> tuple[int, ...]:
        """The states the dynamics model predicts: all but the integrators."""
        return tuple(i for i in range(self.state_dim) if i not in self.integrator_states)

    def integrator_step(self) -> np.ndarray:
        """(k, D) L with the integrators' step delta_J = L x (rows in ``integrators`` order)."""
        out = np.zeros((len(self.integrators), self.state_dim))
        for row, (j, i, gain, decay) in enumerate(self.integrators):
            out[row, j] = decay - 1.0
            out[row, i] += gain
        return out

    @property
    def z_dim(self) -> int:
        """Dimension of the augmented state (cost space)."""
        return self.state_dim + 2 * len(self.angle_indices)

    @property
    def policy_index(self) -> tuple[int, ...]:
        """``policy_inputs`` as resolved by the constructor (never None)."""
        return self.policy_inputs or ()

    @property
    def dynamics_index(self) -> tuple[int, ...]:
        """``dynamics_inputs`` as resolved by the constructor (never None)."""
        return self.dynamics_inputs or ()

    @property
    def model_input_dim(self) -> int:
        """Input dimension of the dynamics GP: len(dynamics_inputs) + F."""
        return len(self.dynamics_index) + self.action_dim

    @property
    def policy_input_dim(self) -> int:
        """Input dimension of the policy."""
        return len(self.policy_index)


class LoopArrays(NamedTuple):
    """Array inputs of a rollout: u_max (F,), init mean (D,), init cov (D, D), cost target (Dz,), W per
    width of the cost's scale mixture (n, Dz, Dz),
    state limits (D,) and their weight, the variance of the policy's measurement noise (D,), and a
    variance (scalar) added to every predicted state covariance (0; a retry after a non-finite return
    raises it, see :func:`with_cov_jitter`), and optionally further start distributions, means
    (K, D) and covs (K, D, D), whose returns the policy search averages with the first's
    (:func:`hil.pilco.optimise.loop_arrays`; None: the first start only)."""

    u_max: Any
    init_mean: Any
    init_cov: Any
    cost_target: Any
    cost_weights: Any
    limit_low: Any
    limit_high: Any
    limit_weight: Any
    obs_noise: Any
    cov_jitter: Any = 0.0
    extra_means: Any = None
    extra_covs: Any = None


OPEN_LIMIT = 1e9
"""Stands for "no limit" in ``limit_low``/``limit_high``: finite, so that Phi's gradient stays 0, not NaN."""


def limit_probability(m: Any, s: Any, low: Any, high: Any) -> Any:
    """Sum over states of P(x_i < low_i) + P(x_i > high_i) under the marginals of x ~ N(m, S)."""
    sd = jnp.sqrt(jnp.maximum(jnp.diag(s), 1e-12))
    return jnp.sum(jax.scipy.stats.norm.cdf((low - m) / sd) + jax.scipy.stats.norm.cdf((m - high) / sd))


def step_moments(
    policy: Policy,
    spec: RolloutSpec,
    params: Params,
    post: GPPosterior,
    u_max: Any,
    m: Any,
    s: Any,
    weights: Any = None,
    obs_noise: Any = None,
) -> tuple[Any, Any, Any, Any]:
    """One closed-loop step: returns next mean (D,), next cov (D, D), action mean (F,), action cov (F, F).

    ``weights``: the model's :func:`~hil.pilco.moments.variance_weights`, hoisted out of the time loop.
    ``obs_noise``: (D,) variance of the noise on the state the policy sees (None: it sees x itself).
    """
    pi = np.asarray(spec.policy_inputs)
    mz, sz = augment_moments(m, s, spec.angle_indices)
    # The policy acts on a measurement: high gains on a noisy input spread the action, and through
    # the model the next state, so they cost what they cost in flight.
    mzn, szn = (mz, sz) if obs_noise is None else augment_moments(m, s + jnp.diag(obs_noise), spec.angle_indices)
    mu, su, cu = _act(policy, spec, params, u_max, mzn[pi], szn[np.ix_(pi, pi)])
    # cov(z, u) = cov(z, z_measured) S_measured^-1 cov(z_measured, u): the noise is independent of z.
    czu = sz[:, pi] @ cu
    m2, s2, _ = _model_step(spec, post, weights, m, s, mz, sz, mu, su, czu)
    return m2, s2, mu, su


def _act(policy: Policy, spec: RolloutSpec, params: Params, u_max: Any, mp: Any, sp: Any) -> tuple[Any, Any, Any]:
    """The action's moments from the measured policy inputs ~ N(mp, sp), bounded as the spec says:
    its mean, cov and ``S_p^-1 cov(p, u)`` as seen from the unbounded inputs."""
    mp, sp, bound = bounded_moments(mp, sp, spec.policy_bounds)
    mu, su, cu = action_moments(policy, params, mp, sp, u_max)
    return mu, su, cu if bound is None else bound @ cu


def _model_step(spec: RolloutSpec, post: GPPosterior, weights: Any, m: Any, s: Any, mz: Any, sz: Any, mu: Any,
                su: Any, czu: Any) -> tuple[Any, Any, Any]:
    """The model's step from z ~ N(mz, sz) and the action (mu, su, cov(z, u) = czu): the next mean,
    the next cov and the factor ``cd = S_in^-1 cov(in, delta)`` of the GP's inputs [z[dyn], u]."""
    d = spec.state_dim
    my = jnp.concatenate([mz, mu])
    sy = jnp.block([[sz, czu], [czu.T, su]])
    din = np.r_[np.asarray(spec.dynamics_inputs), spec.z_dim + np.arange(spec.action_dim)]
    md, sd, cd = gp_moments(post, my[din], sy[np.ix_(din, din)], weights=weights)
    cxd = sy[:d, din] @ cd
    if spec.integrators:
        md, sd, cxd = _with_integrators(spec, m, s, md, sd, cxd)
    s_next = s + sd + cxd + cxd.T
    return m + md, 0.5 * (s_next + s_next.T), cd


def correlated_step_moments(
    policy: Policy,
    spec: RolloutSpec,
    params: Params,
    post: GPPosterior,
    u_max: Any,
    m: Any,
    s: Any,
    cxn: Any,
    weights: Any = None,
    obs_noise: Any = None,
) -> tuple[Any, Any, Any, Any, Any]:
    """:func:`step_moments` with the AR(1) errors n of ``spec.correlated_noise`` (K states) in the
    measurement: ``cxn`` (D, K) is cov(x, n) (n is stationary, independent of x at the start); also
    returns the next cov(x', n').

    The state, the measurement x + n + e and n are one Gaussian, so z, its measured twin and n come
    from one augmentation, and cov(z, z_measured) is exact for angles too.
    """
    d, k = spec.state_dim, len(spec.correlated_noise)
    na = len(spec.angle_indices)
    idx = np.array([e[0] for e in spec.correlated_noise])
    var = jnp.asarray([e[1] for e in spec.correlated_noise], dtype=m.dtype)
    corr = jnp.asarray([e[2] for e in spec.correlated_noise], dtype=m.dtype)
    white = jnp.zeros(d, m.dtype) if obs_noise is None else obs_noise
    c_meas = jnp.zeros((d, d), m.dtype).at[:, idx].set(cxn)  # cov(x, P n)
    s_nn = jnp.diag(var)
    c_mn = cxn.at[idx].add(s_nn)  # cov(x + P n, n)
    s_meas = s + c_meas + c_meas.T + jnp.zeros((d, d), m.dtype).at[np.ix_(idx, idx)].set(s_nn) + jnp.diag(white)
    mw = jnp.concatenate([m, m, jnp.zeros(k, m.dtype)])
    sw = jnp.block([[s, s + c_meas, cxn], [(s + c_meas).T, s_meas, c_mn], [cxn.T, c_mn.T, s_nn]])
    angles = tuple(spec.angle_indices) + tuple(a + d for a in spec.angle_indices)
    mw, sw = augment_moments(mw, sw, angles)
    base, trig = 2 * d + k, np.arange(na)
    zi = np.r_[np.arange(d), base + trig, base + 2 * na + trig]
    zmi = np.r_[d + np.arange(d), base + na + trig, base + 3 * na + trig]
    ni = 2 * d + np.arange(k)
    pi = zmi[np.asarray(spec.policy_inputs)]
    mz, sz = mw[zi], sw[np.ix_(zi, zi)]
    mu, su, cu = _act(policy, spec, params, u_max, mw[pi], sw[np.ix_(pi, pi)])
    czu, cnu = sw[np.ix_(zi, pi)] @ cu, sw[np.ix_(ni, pi)] @ cu
    m2, s2, cd = _model_step(spec, post, weights, m, s, mz, sz, mu, su, czu)
    cn_in = jnp.concatenate([sw[np.ix_(ni, zi[np.asarray(spec.dynamics_inputs)])], cnu], axis=1)
    cnd = cn_in @ cd  # cov(n, delta) over the model's outputs
    out = np.asarray(spec.model_outputs)
    cn_delta = jnp.zeros((k, d), m.dtype).at[:, out].set(cnd)
    if spec.integrators:
        cn_delta = cn_delta.at[:, np.asarray(spec.integrator_states)].set(cxn.T @ jnp.asarray(spec.integrator_step()).T)
    return m2, s2, mu, su, (cxn + cn_delta.T) * corr


def _with_integrators(spec: RolloutSpec, m: Any, s: Any, md: Any, sd: Any, cxd: Any) -> tuple[Any, Any, Any]:
    """The model's moments of delta over ``model_outputs`` (E,), (E, E), cov(x, delta) (D, E) completed
    to all D states with the integrators' exact step delta_J = L x."""
    d, out, held = spec.state_dim, np.asarray(spec.model_outputs), np.asarray(spec.integrator_states)
    step = jnp.asarray(spec.integrator_step())
    mean = jnp.zeros(d, md.dtype).at[out].set(md).at[held].set(step @ m)
    cross = jnp.zeros((d, d), md.dtype).at[:, out].set(cxd).at[:, held].set(s @ step.T)
    held_rows = step @ cross  # cov(delta_J, delta): L cov(x, delta)
    var = jnp.zeros((d, d), md.dtype).at[np.ix_(out, out)].set(sd).at[held, :].set(held_rows).at[:, held].set(held_rows.T)
    return mean, var, cross


def _scan(policy: Policy, spec: RolloutSpec, params: Params, post: GPPosterior, arr: LoopArrays) -> Any:
    weights = variance_weights(post)

    def body(carry: tuple[Any, Any, Any], _: Any) -> tuple[tuple[Any, Any, Any], Any]:
        m, s, cxn = carry
        if spec.correlated_noise:
            m2, s2, mu, su, cxn = correlated_step_moments(policy, spec, params, post, arr.u_max, m, s, cxn, weights,
                                                          arr.obs_noise)
        else:
            m2, s2, mu, su = step_moments(policy, spec, params, post, arr.u_max, m, s, weights, arr.obs_noise)
        s2 = s2 + arr.cov_jitter * jnp.eye(spec.state_dim)
        mz, sz = augment_moments(m2, s2, spec.angle_indices)
        c_mean, c_var = saturating_cost_moments(mz, sz, arr.cost_target, arr.cost_weights)
        p_out = limit_probability(m2, s2, arr.limit_low, arr.limit_high)
        return (m2, s2, cxn), (m2, s2, mu, su, c_mean, c_var, p_out)

    # No remat: the O(n^2) kernels keep only O(n D) residuals (hil.pilco._gauss_sum), so storing
    # every step's residuals is cheap, and recomputing each step's forward pass in the backward
    # pass (jax.checkpoint) would cost one more evaluation of every n x n exponential.
    cxn = jnp.zeros((spec.state_dim, len(spec.correlated_noise)), arr.init_mean.dtype)  # n independent of the start
    _, out = jax.lax.scan(body, (arr.init_mean, arr.init_cov, cxn), None, length=spec.horizon)
    return out


def with_cov_jitter(arr: LoopArrays, jitter: float) -> LoopArrays:
    """``arr`` with ``jitter`` added to each predicted state covariance: a covariance that rounding
    made slightly indefinite turns the next step's Cholesky factors NaN; this keeps it definite."""
    return arr._replace(cov_jitter=jnp.asarray(jitter, dtype=jnp.float64))


def widened(arr: LoopArrays, factor: float) -> LoopArrays:
    """``arr`` with the saturating cost ``factor`` times wider (weights / factor^2), same shapes."""
    return arr._replace(cost_weights=arr.cost_weights / factor**2)


def summed_return(traj: dict[str, Any], spec: RolloutSpec, arr: LoopArrays, *, first: bool = True) -> Any:
    """``sum_{t=1..H} gamma^(t-1) (E[c(x_t)] + w P(x_t outside the limits))`` of a :func:`trajectory`,
    from the ``first`` start (its cost from ``spec.cost_from`` on) or a further one.

    The penalty term is zero unless ``limit_weight`` is set (``PilcoConfig.state_limits``); the
    probability is the sum of the per-state marginal tail masses (a union bound).
    """
    steps = jnp.asarray(spec.cost_steps(first=False))
    penalty = arr.limit_weight * traj["limit_probability"]
    if first and spec.cost_from:
        return jnp.sum(jnp.asarray(spec.cost_steps(first=True)) * traj["cost_mean"] + steps * penalty)
    # every step counted: one weighted sum of cost and penalty, which rounds as the campaigns of
    # every earlier revision did, so a seeded campaign still trains the same policies
    return jnp.sum(steps * (traj["cost_mean"] + penalty))


def trajectory(policy: Policy, spec: RolloutSpec, params: Params, post: GPPosterior, arr: LoopArrays) -> dict[str, Any]:
    """Predicted trajectory (traced): state means (H, D), covs (H, D, D) of x_1..x_H, action
    means (H, F) / covs (H, F, F) of u_0..u_{H-1}, cost mean and variance (H,), and the probability
    mass outside the state limits (H,)."""
    m, s, mu, su, cm, cv, p_out = _scan(policy, spec, params, post, arr)
    return {"state_mean": m, "state_cov": s, "action_mean": mu, "action_cov": su, "cost_mean": cm, "cost_var": cv,
            "limit_probability": p_out}
