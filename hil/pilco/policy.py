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
from hil.pilco.linalg import cho_solve, cholesky
from hil.pilco.moments import (
    Moments,
    clipped_sin_moments,
    gp_moments,
    sat_moments,
    squash_moments,
)
from hil.pilco.posterior import GPPosterior

Params = dict[str, Any]

#: Saturations of the policy output: name -> moments of the squashed action (numpy twin in policy_file).
#: "sin_clip" is ``u_max sin(clip(u0, -pi/2, pi/2))``: full action, never less, beyond the squash's
#: peak, where the sine would turn back and flip the feedback's sign (moments by quadrature).
SQUASH_MOMENTS = {"sin": squash_moments, "sat": sat_moments, "sin_clip": clipped_sin_moments}


def _check_squash(squash: str) -> None:
    if squash not in SQUASH_MOMENTS:
        raise ConfigError(f"squash must be one of {sorted(SQUASH_MOMENTS)}, got {squash!r}")


class _FlatParams:
    """Fixed-order flattening of a params dict (keys and shapes from ``param_shapes``)."""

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


@dataclass(frozen=True)
class RBFPolicy(_FlatParams):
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
            "log_lengthscales": np.tile(np.log(ls), (self.action_dim, 1)),
        }

    def posterior(self, params: Params) -> GPPosterior:
        """The deterministic-GP form (traced): support = centres, beta (F, N), no inv_k."""
        c = params["centres"]
        ls = jnp.exp(params["log_lengthscales"])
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
class LinearPolicy(_FlatParams):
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
