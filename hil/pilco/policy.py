"""Policies: an RBF network (a deterministic GP) and a linear map, both before the saturating squash.

A policy object is a small hashable description (shapes only, usable as a ``jit`` static
argument); its trainable parameters are a dict of arrays, flattened in a fixed key order.
Unsquashed output ``u0``; the applied action is ``u_max * sin(u0)`` or, with ``squash="sat"``,
``u_max * (9 sin u0 + sin 3 u0) / 8`` (see :func:`action_moments`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from hil.pilco._jax import jax, jnp
from hil.pilco.errors import ConfigError
from hil.pilco.kernels import se_ard
from hil.pilco.linalg import JITTER, cho_solve, cholesky
from hil.pilco.linear_fit import fit_linear, saturated_actions
from hil.pilco.moments import (
    Moments,
    clipped_sin_moments,
    gp_moments,
    sat_moments,
    squash_moments,
)
from hil.pilco.params import POSITIVE
from hil.pilco.posterior import GPPosterior

Params = dict[str, Any]

#: Saturations of the policy output: name -> moments of the squashed action (numpy twin in policy_file).
#: "sin_clip" is ``u_max sin(clip(u0, -pi/2, pi/2))``: full action, never less, beyond the squash's
#: peak, where the sine would turn back and flip the feedback's sign (moments by quadrature).
SQUASH_MOMENTS = {"sin": squash_moments, "sat": sat_moments, "sin_clip": clipped_sin_moments}


def _check_squash(squash: str) -> None:
    if squash not in SQUASH_MOMENTS:
        raise ConfigError(f"squash must be one of {sorted(SQUASH_MOMENTS)}, got {squash!r}")


class _PolicyBase:
    """Fixed-order flattening of a params dict (keys and shapes from ``param_shapes``), and the
    behaviour every policy has: the defaults here are those of a policy without box bounds, masks,
    saturation revival or a least-squares fit; :class:`LinearPolicy` overrides them."""

    action_dim: int
    input_dim: int

    def param_shapes(self) -> dict[str, tuple[int, ...]]:  # pragma: no cover - overridden
        raise NotImplementedError

    @property
    def n_params(self) -> int:
        """Length of the flat parameter vector."""
        return int(sum(np.prod(s) for s in self.param_shapes().values()))

    def flatten(self, params: Params) -> np.ndarray:
        """Params dict -> (n_params,) float64 vector."""
        return np.concatenate([np.asarray(params[k], dtype=np.float64).ravel() for k in self.param_shapes()])

    def unflatten(self, flat: Any) -> Params:
        """(n_params,) vector (numpy or traced) -> params dict."""
        out, i = {}, 0
        for k, shape in self.param_shapes().items():
            size = int(np.prod(shape))
            out[k] = flat[i : i + size].reshape(shape)
            i += size
        return out

    def draw(self, rng: np.random.Generator, mean: np.ndarray, cov: np.ndarray, *, restart: bool = False,
             lengthscales: np.ndarray | None = None, bias_limit: Any = np.pi / 2,
             data: np.ndarray | None = None) -> Params:  # pragma: no cover - overridden
        """Fresh parameters for inputs ~ N(mean, cov); ``restart``: a draw for a policy-search restart,
        ``data``: (N, Dp) policy inputs seen so far (where a restart may place its features)."""
        raise NotImplementedError

    def from_export(self, arrays: dict[str, np.ndarray]) -> Params:  # pragma: no cover - overridden
        """Parameters from the arrays of :meth:`export` (a saved policy file).

        Raises:
            ConfigError: the arrays do not fit this policy's shapes.
        """
        raise NotImplementedError

    def masked(self, params: Params, mask: np.ndarray | None, signs: np.ndarray | None = None) -> Params:
        """``params`` with the entries outside ``mask`` (F, Dp) fixed at zero and those of ``signs``
        on their side of zero (none: all free)."""
        return params

    def bounds(self, input_scale: np.ndarray, gain_limit: float | None, bias_limit: Any,
               mask: np.ndarray | None, signs: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray] | None:
        """Flat (low, high) box for the optimiser, or None (unbounded)."""
        return None

    def saturated(self, features: np.ndarray, params: Params) -> list[int]:
        """Actions whose squash is flat over all of ``features`` (N, Dp): no gradient reaches them."""
        return []

    def fit_demonstration(self, features: np.ndarray, actions: np.ndarray, u_max: np.ndarray,
                          mask: np.ndarray | None) -> Params:
        """Least-squares parameters reproducing (features, actions).

        Raises:
            ConfigError: this policy cannot be fitted to demonstrations.
        """
        raise ConfigError("only a linear policy can be fitted to demonstrations")


@dataclass(frozen=True)
class RBFPolicy(_PolicyBase):
    """``u0_f(x) = sum_i beta_fi exp(-0.5 |(x - c_i) / l_f|^2)``, beta from pseudo-targets (MATLAB congp).

    ``beta_f = (K_f + noise_var I)^-1 t_f`` with unit signal variance; parameters are the centres
    (N, Dp), pseudo-targets (N, F) and log lengthscales (F, Dp).
    """

    input_dim: int
    action_dim: int
    n_centres: int = 10
    noise_var: float = 1e-4
    squash: str = "sin"

    def __post_init__(self) -> None:
        _check_squash(self.squash)

    def param_shapes(self) -> dict[str, tuple[int, ...]]:
        """Shapes of the trainable arrays."""
        n, d, f = self.n_centres, self.input_dim, self.action_dim
        return {"centres": (n, d), "targets": (n, f), "log_lengthscales": (f, d)}

    def init_params(
        self, rng: np.random.Generator, mean: np.ndarray, cov: np.ndarray, lengthscales: np.ndarray | None = None
    ) -> Params:
        """Centres ~ N(mean, cov), targets ~ 0.1 N(0, 1) (MATLAB PILCO), lengthscales 1 unless given."""
        c = rng.multivariate_normal(np.asarray(mean, float), np.asarray(cov, float), size=self.n_centres)
        ls = np.ones(self.input_dim) if lengthscales is None else np.asarray(lengthscales, float)
        return {
            "centres": c,
            "targets": 0.1 * rng.standard_normal((self.n_centres, self.action_dim)),
            "log_lengthscales": np.tile(POSITIVE.inverse(ls), (self.action_dim, 1)),
        }

    def draw(self, rng: np.random.Generator, mean: np.ndarray, cov: np.ndarray, *, restart: bool = False,
             lengthscales: np.ndarray | None = None, bias_limit: Any = np.pi / 2,
             data: np.ndarray | None = None) -> Params:
        """:meth:`init_params`; a restart places its centres at visited inputs (``data``, jittered by
        a tenth of their spread) and draws targets of unit scale.

        Centres drawn only around the start leave the policy near zero wherever the system went
        since, and 0.1-scale targets barely move it: such restarts all predict the same return.
        """
        params = self.init_params(rng, mean, cov, lengthscales)
        if not restart:
            return params
        if data is not None and len(data) >= self.n_centres:
            data = np.asarray(data, float)
            pick = rng.choice(len(data), size=self.n_centres, replace=False)
            spread = 0.1 * np.maximum(data.std(axis=0), 1e-6)
            params["centres"] = data[pick] + spread * rng.standard_normal((self.n_centres, self.input_dim))
        params["targets"] = rng.standard_normal((self.n_centres, self.action_dim))
        return params

    def from_export(self, arrays: dict[str, np.ndarray]) -> Params:
        """Pseudo-targets recovered exactly as ``(K_f + reg I) beta_f`` (the regularised matrix the
        traced Cholesky factorised: noise plus relative jitter)."""
        c, ls = np.asarray(arrays["centres"], float), np.asarray(arrays["lengthscales"], float)
        if c.shape[0] != self.n_centres:
            raise ConfigError(f"saved policy has {c.shape[0]} centres, expected {self.n_centres}")
        eye = np.eye(c.shape[0])
        reg = (1.0 + self.noise_var) * JITTER + self.noise_var
        targets = np.stack(
            [(se_ard(c, c, ls[f], 1.0, xp=np) + reg * eye) @ arrays["beta"][:, f] for f in range(ls.shape[0])],
            axis=1,
        )
        return {"centres": c.copy(), "targets": targets, "log_lengthscales": POSITIVE.inverse(ls)}

    def posterior(self, params: Params) -> GPPosterior:
        """The deterministic-GP form (traced): support = centres, beta (F, N), no inv_k."""
        c = params["centres"]
        ls = POSITIVE.forward(params["log_lengthscales"])
        eye = jnp.eye(self.n_centres)

        def beta_one(l_f: Any, t_f: Any) -> Any:
            return cho_solve(cholesky(se_ard(c, c, l_f, 1.0) + self.noise_var * eye), t_f)

        beta = jax.vmap(beta_one)(ls, params["targets"].T)
        return GPPosterior(c, beta, None, ls, jnp.ones(self.action_dim))

    def moments(self, params: Params, m: Any, s: Any) -> Moments:
        """Unsquashed M (F,), V (F, F), C (Dp, F) at x ~ N(m, S)."""
        return gp_moments(self.posterior(params), m, s, latent_variance=False)

    def export(self, params: Params) -> dict[str, np.ndarray]:
        """Arrays the numpy evaluator needs: centres (N, Dp), beta (N, F), lengthscales (F, Dp)."""
        post = self.posterior({k: jnp.asarray(v) for k, v in params.items()})
        return {
            "centres": np.asarray(post.support),
            "beta": np.asarray(post.beta).T,
            "lengthscales": np.asarray(post.lengthscales),
        }


@dataclass(frozen=True)
class LinearPolicy(_PolicyBase):
    """``u0 = W x + b`` with W (F, Dp) and b (F,)."""

    input_dim: int
    action_dim: int
    squash: str = "sin"

    def __post_init__(self) -> None:
        _check_squash(self.squash)

    def param_shapes(self) -> dict[str, tuple[int, ...]]:
        """Shapes of the trainable arrays."""
        return {"weights": (self.action_dim, self.input_dim), "bias": (self.action_dim,)}

    def init_params(self, rng: np.random.Generator, mean: np.ndarray, cov: np.ndarray, **_: Any) -> Params:
        """Small random weights (0.1 N(0, 1) / sqrt(Dp)), zero bias."""
        w = 0.1 * rng.standard_normal((self.action_dim, self.input_dim)) / np.sqrt(self.input_dim)
        return {"weights": w, "bias": np.zeros(self.action_dim)}

    def draw(self, rng: np.random.Generator, mean: np.ndarray, cov: np.ndarray, *, restart: bool = False,
             lengthscales: np.ndarray | None = None, bias_limit: Any = np.pi / 2,
             data: np.ndarray | None = None) -> Params:
        """:meth:`init_params` with the bias in its :func:`bias_interval`; a restart draws the bias
        uniformly there (zero bias is mid-range actions only: a restart needs other operating points)."""
        params = self.init_params(rng, mean, cov)
        low, high = bias_interval(bias_limit, self.action_dim)
        params["bias"] = rng.uniform(low, high) if restart else np.clip(np.asarray(params["bias"], float), low, high)
        return params

    def from_export(self, arrays: dict[str, np.ndarray]) -> Params:
        """The saved weights and bias."""
        return {"weights": np.asarray(arrays["weights"], float).copy(), "bias": np.asarray(arrays["bias"], float).copy()}

    def _mask(self, mask: np.ndarray | None) -> np.ndarray:
        shape = (self.action_dim, self.input_dim)
        m = np.ones(shape, bool) if mask is None else np.asarray(mask, bool)
        if m.shape != shape:
            raise ConfigError(f"linear_mask has shape {m.shape}, expected {shape}")
        return m

    def _signs(self, signs: np.ndarray) -> np.ndarray:
        sign = np.asarray(signs, float)
        if sign.shape != (self.action_dim, self.input_dim) or not np.all(np.isin(sign, (-1.0, 0.0, 1.0))):
            raise ConfigError(f"linear_signs must be ({self.action_dim}, {self.input_dim}) entries of -1, 0, +1, "
                              f"got shape {sign.shape} with values {sorted(set(sign.ravel().tolist()))}")
        return sign

    def masked(self, params: Params, mask: np.ndarray | None, signs: np.ndarray | None = None) -> Params:
        """The gains outside ``mask`` (F, Dp) set to zero, and each gain of ``signs`` (F, Dp: +1 at
        least zero, -1 at most zero, 0 either) moved to zero if it is on the other side."""
        if mask is None and signs is None:
            return params
        w = np.where(self._mask(mask), np.asarray(params["weights"], float), 0.0)
        if signs is not None:
            sign = self._signs(signs)
            w = np.where(sign > 0, np.maximum(w, 0.0), np.where(sign < 0, np.minimum(w, 0.0), w))
        return {**params, "weights": w}

    def bounds(self, input_scale: np.ndarray | None, gain_limit: float | None, bias_limit: Any,
               mask: np.ndarray | None, signs: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray] | None:
        """:meth:`param_bounds` (when ``gain_limit`` and ``input_scale`` are given), with the gains
        outside ``mask`` pinned at zero and each gain of ``signs`` (F, Dp: +1 at least zero, -1 at
        most zero, 0 either) on its side of zero; None if nothing is bounded."""
        n = self.n_params
        low, high = np.full(n, -np.inf), np.full(n, np.inf)
        if gain_limit is not None and input_scale is not None:
            low, high = self.param_bounds(input_scale, gain_limit, bias_limit)
        if mask is not None:
            free = self.flatten({"weights": self._mask(mask).astype(float), "bias": np.ones(self.action_dim)}) > 0
            low, high = np.where(free, low, 0.0), np.where(free, high, 0.0)
        if signs is not None:
            flat = self.flatten({"weights": self._signs(signs), "bias": np.zeros(self.action_dim)})
            low, high = np.where(flat > 0, np.maximum(low, 0.0), low), np.where(flat < 0, np.minimum(high, 0.0), high)
        if not (np.isfinite(low).any() or np.isfinite(high).any()):
            return None
        return low, high

    def saturated(self, features: np.ndarray, params: Params) -> list[int]:
        """With the clipped sine: the actions whose pre-squash output is beyond the peak, on one side,
        at every row of ``features`` (the squash is flat there). Other squashes turn back: none."""
        if self.squash != "sin_clip":
            return []
        return saturated_actions(features, np.asarray(params["weights"], float), np.asarray(params["bias"], float))

    def fit_demonstration(self, features: np.ndarray, actions: np.ndarray, u_max: np.ndarray,
                          mask: np.ndarray | None) -> Params:
        """:func:`~hil.pilco.linear_fit.fit_linear`, each action on its ``mask`` inputs only."""
        weights, bias = fit_linear(features, actions, u_max, self._mask(mask))
        return {"weights": weights, "bias": bias}

    def moments(self, params: Params, m: Any, s: Any) -> Moments:
        """Exact linear-Gaussian moments: ``W m + b``, ``W S W^T``, ``C = W^T``."""
        w = params["weights"]
        return w @ m + params["bias"], w @ s @ w.T, w.T

    def param_bounds(
        self, input_scale: np.ndarray, gain_limit: float, bias_limit: Any = np.pi / 2
    ) -> tuple[np.ndarray, np.ndarray]:
        """Flat (low, high) bounds: ``|W_fj| <= gain_limit / input_scale_j`` and each bias within
        :func:`bias_interval` of ``bias_limit`` (rad).

        The sine squash is monotonic only on [-pi/2, pi/2]: unbounded, the optimiser finds gains whose
        pre-squash swings over several periods, a policy that fits the model's few trajectories and
        flies nothing else. With each input's spread (``input_scale``, e.g. its std in the data)
        scaled to at most ``gain_limit`` rad, the squashed map stays close to monotonic. A bias at the
        squash's peak (pi / 2) makes the action an even function of the feedback, ``u_max cos(W x)``: full
        deflection that any input, of either sign, can only reduce; ``bias_limit`` below pi / 2 keeps the
        feedback's sign.
        """
        scale = np.maximum(np.asarray(input_scale, float), 1e-9)
        w = np.broadcast_to(gain_limit / scale, (self.action_dim, self.input_dim))
        b_low, b_high = bias_interval(bias_limit, self.action_dim)
        return self.flatten({"weights": -w, "bias": b_low}), self.flatten({"weights": w, "bias": b_high})

    def export(self, params: Params) -> dict[str, np.ndarray]:
        """Arrays the numpy evaluator needs: weights (F, Dp), bias (F,)."""
        return {"weights": np.asarray(params["weights"], float), "bias": np.asarray(params["bias"], float)}


def bias_interval(bias_limit: Any, action_dim: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-action (low, high) bias bounds, rad, from a limit L (the bias in [-L, L]), one L per action,
    or one (low, high) pair per action, shape (F, 2); every bound within [-pi/2, pi/2].

    A pair keeps an action's zero-feedback output on one side of mid-range, e.g. a propeller that
    should not idle when every error is zero.

    Raises:
        ConfigError: a shape other than (), (F,) or (F, 2), a limit outside [0, pi/2], a bound
            outside [-pi/2, pi/2], or low > high.
    """
    b = np.asarray(bias_limit, float)
    half = np.pi / 2 + 1e-12
    if b.shape in ((), (action_dim,)) and np.all((b >= 0.0) & (b <= half)):
        high = np.broadcast_to(b, (action_dim,)).copy()
        return -high, high
    if b.shape == (action_dim, 2) and np.all(np.abs(b) <= half) and np.all(b[:, 0] <= b[:, 1]):
        return b[:, 0].copy(), b[:, 1].copy()
    raise ConfigError(
        f"bias_limit must be one number or {action_dim} numbers in [0, pi/2] rad, or {action_dim} "
        f"(low, high) pairs within [-pi/2, pi/2], got {bias_limit!r}"
    )


Policy = RBFPolicy | LinearPolicy


def action_moments(policy: Policy, params: Params, m: Any, s: Any, u_max: Any) -> Moments:
    """Moments of the squashed action (``u_max sin(pi(x))`` or gSat, per ``policy.squash``) at x ~ N(m, S).

    Returns:
        M (F,), V (F, F), C (Dp, F).
    """
    m0, v0, c0 = policy.moments(params, m, s)
    mu, vu, cu = SQUASH_MOMENTS[policy.squash](m0, v0, u_max)
    return mu, vu, c0 @ cu
