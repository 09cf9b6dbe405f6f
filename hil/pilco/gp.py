"""GP dynamics model: one SE-ARD GP per output, fitted by evidence maximisation (L-BFGS-B)."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.optimize as sopt
from threadpoolctl import threadpool_limits

from hil.pilco._jax import jax, jnp
from hil.pilco.errors import ConfigError, NonFiniteError
from hil.pilco.evidence import (
    Curb,
    fitc_negative_log_evidence,
    negative_log_evidence_np,
    pack_raw,
    unpack_raw,
    vfe_negative_log_evidence,
)
from hil.pilco.kernels import se_ard
from hil.pilco.linalg import cho_solve_np, cholesky_np
from hil.pilco.posterior import GPPosterior, linear_prior_mean, predict_np
from hil.pilco.sparse import fitc_posterior, select_inducing

_SPARSE_VG = {
    "fitc": jax.jit(jax.value_and_grad(fitc_negative_log_evidence), static_argnames=("curb",)),
    "vfe": jax.jit(jax.value_and_grad(vfe_negative_log_evidence), static_argnames=("curb",)),
}


@dataclass(frozen=True)
class GPHyperparameters:
    """Hyperparameters of E GPs on D inputs: lengthscales (E, D), signal_var (E,), noise_var (E,),
    and the linear prior mean ``A x + b`` (mean_weights (E, D), mean_bias (E,); None: zero)."""

    lengthscales: np.ndarray
    signal_var: np.ndarray
    noise_var: np.ndarray
    mean_weights: np.ndarray | None = None
    mean_bias: np.ndarray | None = None

    def prior_mean(self, x: np.ndarray) -> np.ndarray:
        """``A x + b`` (n, E) at inputs x (n, D); zeros without a linear mean."""
        return linear_prior_mean(self.mean_weights, self.mean_bias, x, self.signal_var.shape[0])


@dataclass(frozen=True)
class GPFitConfig:
    """Settings of :func:`fit_gp`.

    ``restarts`` random restarts are run besides the initial point; the best final evidence wins.
    Above ``sparse_threshold`` points the model is FITC with ``n_inducing`` inducing inputs, and
    hyperparameters come from the full evidence on ``n_inducing`` points (``sparse_evidence="subset"``,
    fast), from the FITC evidence on all points (``"fitc"``) or from Titsias' variational bound on
    all points (``"vfe"``; :func:`hil.pilco.evidence.vfe_negative_log_evidence`). The posterior is
    FITC's whichever fitted the hyperparameters.
    """

    restarts: int = 2
    maxiter: int = 200
    curb: Curb = field(default_factory=Curb)
    sparse_threshold: int = 1000
    n_inducing: int = 300
    sparse_evidence: str = "subset"
    seed: int = 0
    mean: str = "zero"
    """The prior mean: "zero" (PILCO's) or "linear", ``A x + b`` fitted by ridge least squares
    (:func:`linear_mean`) before the GP is fitted to the residuals. Away from the data a zero mean
    predicts "no change" whatever the inputs; a linear one carries the data's trend there, e.g.
    that less thrust slows the vehicle, which a policy search otherwise exploits."""
    standardise: bool = False
    """Fit each output on targets divided by their std (the fitted variances are scaled back), so
    that ``curb.noise_floor`` is a fraction of each output's variance; False (default): an absolute
    floor. The absolute floor (1e-4) is larger than the whole variance of some 10 Hz state
    increments, which it then models as constant. Standardised, the smallest increments get a
    model, but at 5 Hz (waypoint, depth) one that the policies trust too far (docs/learning.md,
    "Why path loses to the LOS-PID")."""
    blas_threads: int | None = 1
    """BLAS threads during the fit (None: the library's default). One, because these matrices are
    small (n <= ~1000) and OpenBLAS threads spin-waiting on a busy 2-core machine made a
    200-point Cholesky 0.26 s instead of 1 ms (a 4 s fit took 190 s next to a running dive)."""


@dataclass
class GPModel:
    """A fitted model: hyperparameters, the posterior for moment matching and the fit record.

    Attributes:
        kind: "full" or "fitc".
        restart_values: per output, the final objective value of each restart (index 0: init).
        n_nonfinite: trial points of the evidence optimisation whose value or gradient was not
            finite (the optimiser saw a 1e300 substitute and backed off).
    """

    hyper: GPHyperparameters
    posterior: GPPosterior
    kind: str
    x: np.ndarray
    y: np.ndarray
    restart_values: list[list[float]]
    seconds: float = 0.0
    n_nonfinite: int = 0

    def predict(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Latent mean and variance (N, E) at deterministic inputs x (N, D)."""
        return predict_np(self.posterior, x)

    def conditioned_on(self, x: np.ndarray, y: np.ndarray) -> GPPosterior:
        """The posterior of these hyperparameters (and, for FITC, these inducing inputs) on other
        data (x, y): the same model kind and shapes, conditioned on what is given.

        Raises:
            NotPositiveDefiniteError: a matrix is not positive definite even with jitter.
        """
        return conditioned_posterior(self.hyper, x, y, self.posterior.support if self.kind == "fitc" else None)


def conditioned_posterior(hyper: GPHyperparameters, x: np.ndarray, y: np.ndarray,
                          inducing: np.ndarray | None = None) -> GPPosterior:
    """FITC on ``inducing`` inputs when given, else the exact posterior.

    Raises:
        NotPositiveDefiniteError: a matrix is not positive definite even with jitter.
    """
    residual = y - hyper.prior_mean(x)
    if inducing is None:
        post = full_posterior(hyper, x, residual)
    else:
        post = fitc_posterior(hyper.lengthscales, hyper.signal_var, hyper.noise_var, x, residual, np.asarray(inducing))
    if hyper.mean_weights is None:
        return post
    return post._replace(mean_weights=hyper.mean_weights.copy(), mean_bias=hyper.mean_bias.copy())


#: Ridge of :func:`linear_mean` on inputs scaled to unit std: small against the n of any data set
#: (so well-determined slopes are least squares), enough to keep collinear inputs' slopes finite.
_RIDGE = 1.0


def linear_mean(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ridge least-squares ``y ~ A x + b``: A (E, D) and b (E,) (the bias not penalised)."""
    mu, sd = x.mean(0), np.maximum(x.std(0), 1e-9)
    xs = (x - mu) / sd
    gram = xs.T @ xs + _RIDGE * np.eye(x.shape[1])
    coef = np.linalg.solve(gram, xs.T @ (y - y.mean(0)))  # (D, E), per unit of each input's std
    weights = (coef / sd[:, None]).T
    return weights, y.mean(0) - weights @ mu


def full_posterior(hyper: GPHyperparameters, x: np.ndarray, y: np.ndarray) -> GPPosterior:
    """Exact posterior: ``beta = (K + sn2 I)^-1 y``, ``inv_k = (K + sn2 I)^-1`` via Cholesky.

    Raises:
        NotPositiveDefiniteError: the Gram matrix is not positive definite even with jitter.
    """
    e, n = hyper.lengthscales.shape[0], x.shape[0]
    beta = np.empty((e, n))
    inv_k = np.empty((e, n, n))
    for a in range(e):
        k = se_ard(x, x, hyper.lengthscales[a], float(hyper.signal_var[a]), xp=np)
        chol = cholesky_np(k + float(hyper.noise_var[a]) * np.eye(n), what=f"GP Gram matrix (output {a})")
        beta[a] = cho_solve_np(chol, y[:, a])
        inv_k[a] = cho_solve_np(chol, np.eye(n))
    return GPPosterior(x.copy(), beta, inv_k, hyper.lengthscales.copy(), hyper.signal_var.copy())


def initial_hyperparameters(x: np.ndarray, y: np.ndarray, curb: Curb) -> GPHyperparameters:
    """Heuristic start: lengthscale = input std, sf2 = var(y), sn2 = var(y) / 100 (above the floor)."""
    std = np.maximum(x.std(0), 1e-6)
    var = np.maximum(y.var(0), 10 * curb.noise_floor)
    e = y.shape[1]
    return GPHyperparameters(np.tile(std, (e, 1)), var.copy(), np.maximum(var / 100.0, 2.0 * curb.noise_floor))


def _minimise(
    vg: Callable[[np.ndarray], tuple[float, np.ndarray]], raw0: np.ndarray, maxiter: int
) -> tuple[np.ndarray, float, int]:
    """L-BFGS-B on one output; a non-finite trial point is rejected (huge value) rather than used.

    Returns:
        (raw optimum, its value, number of non-finite trial points substituted).
    """
    rejected = [0]

    def fun(r: np.ndarray) -> tuple[float, np.ndarray]:
        f, g = vg(r)
        f, g = float(f), np.asarray(g, dtype=np.float64)
        if not (np.isfinite(f) and np.all(np.isfinite(g))):
            rejected[0] += 1
            return 1e300, np.zeros_like(r)
        return f, g

    res = sopt.minimize(fun, raw0, jac=True, method="L-BFGS-B", options={"maxiter": maxiter})
    return np.asarray(res.x), float(res.fun), rejected[0]


def _objective(
    cfg: GPFitConfig, x: np.ndarray, y: np.ndarray, z: np.ndarray | None, input_std: np.ndarray
) -> Callable[[np.ndarray], tuple[float, np.ndarray]]:
    """Value-and-gradient of one output's objective: a sparse evidence on ``z`` (JAX) or the full evidence (LAPACK)."""
    if z is not None:
        xa, ya, za, sa = jnp.asarray(x), jnp.asarray(y), jnp.asarray(z), jnp.asarray(input_std)
        vg = _SPARSE_VG[cfg.sparse_evidence]
        return lambda r: vg(jnp.asarray(r), xa, ya, za, sa, curb=cfg.curb)
    return lambda r: negative_log_evidence_np(r, x, y, input_std, cfg.curb)


def fit_gp(
    x: np.ndarray,
    y: np.ndarray,
    *,
    config: GPFitConfig | None = None,
    init: GPHyperparameters | None = None,
) -> GPModel:
    """Fit E independent SE-ARD GPs to targets y (n, E) at inputs x (n, D).

    Args:
        init: warm start (e.g. the previous trial's hyperparameters); the heuristic start is used
            otherwise. Random restarts perturb the heuristic start by N(0, 1) in log space.
    Raises:
        ConfigError: shapes disagree or there are fewer than 2 points.
        NonFiniteError: every restart of some output ended non-finite.
        NotPositiveDefiniteError: the final Gram matrix cannot be factorised.
    """
    cfg = config or GPFitConfig()
    with threadpool_limits(limits=cfg.blas_threads, user_api="blas"):
        return _fit_gp(x, y, cfg, init)


def _fit_gp(x: np.ndarray, y: np.ndarray, cfg: GPFitConfig, init: GPHyperparameters | None) -> GPModel:
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if x.ndim != 2 or y.ndim != 2 or x.shape[0] != y.shape[0] or x.shape[0] < 2:
        raise ConfigError(f"fit_gp needs x (n, D) and y (n, E) with n >= 2, got {x.shape} and {y.shape}")
    if cfg.sparse_evidence not in ("subset", *_SPARSE_VG):
        raise ConfigError(f"sparse_evidence must be 'subset', 'fitc' or 'vfe', got {cfg.sparse_evidence!r}")
    if cfg.mean not in ("zero", "linear"):
        raise ConfigError(f"mean must be 'zero' or 'linear', got {cfg.mean!r}")
    t0 = time.perf_counter()
    n, d = x.shape
    e = y.shape[1]
    curb = cfg.curb
    rng = np.random.default_rng(cfg.seed)
    sparse = n > cfg.sparse_threshold
    z = select_inducing(x, cfg.n_inducing, seed=cfg.seed) if sparse else None
    input_std = np.maximum(x.std(0), 1e-6)
    a_mean, b_mean = linear_mean(x, y) if cfg.mean == "linear" else (None, None)
    y_full, y = y, y - linear_prior_mean(a_mean, b_mean, x, e)  # the GP models what the trend leaves
    xs, ys, zs = x, y, None
    if sparse and cfg.sparse_evidence in _SPARSE_VG:
        zs = z
    elif sparse:  # hyperparameters from a subset: full evidence at O(m^3) instead of FITC at O(n m^2)
        idx = rng.choice(n, size=min(cfg.n_inducing, n), replace=False)
        xs, ys = x[idx], y[idx]

    # Standardised (cfg.standardise), each output is fitted on unit-variance targets, so the noise
    # floor and the start are relative to that output's variance.
    var_y = y.var(0)
    scale = np.sqrt(np.where(var_y > 1e-300, var_y, 1.0)) if cfg.standardise else np.ones(e)
    y_unit, ys = y / scale, ys / scale
    heur = initial_hyperparameters(x, y_unit, curb)
    start = heur if init is None else GPHyperparameters(init.lengthscales, init.signal_var / scale**2,
                                                         np.maximum(init.noise_var / scale**2, 2.0 * curb.noise_floor))
    ls, sf2, sn2 = np.empty((e, d)), np.empty(e), np.empty(e)
    restart_values: list[list[float]] = []
    n_nonfinite = 0
    for a in range(e):
        raw0 = pack_raw(start.lengthscales[a], start.signal_var[a], start.noise_var[a], curb)
        rawh = pack_raw(heur.lengthscales[a], heur.signal_var[a], heur.noise_var[a], curb)
        starts = [raw0] + [rawh + rng.normal(0.0, 1.0, rawh.shape) for _ in range(cfg.restarts)]
        vg = _objective(cfg, xs, ys[:, a], zs, input_std)
        results = [_minimise(vg, s, cfg.maxiter) for s in starts]
        n_nonfinite += sum(k for _, _, k in results)
        values = [f for _, f, _ in results]
        restart_values.append(values)
        best = int(np.argmin(values))
        if not np.isfinite(values[best]) or values[best] >= 1e300:
            raise NonFiniteError(f"GP fit of output {a}: every restart ended with a non-finite evidence")
        l_a, s_a, n_a = unpack_raw(jnp.asarray(results[best][0]), curb)
        ls[a], sf2[a], sn2[a] = np.asarray(l_a), float(s_a), float(n_a)

    hyper = GPHyperparameters(ls, sf2 * scale**2, sn2 * scale**2, a_mean, b_mean)
    post = conditioned_posterior(hyper, x, y_full, z)
    return GPModel(hyper, post, "fitc" if sparse else "full", x, y_full, restart_values, time.perf_counter() - t0,
                   n_nonfinite)
