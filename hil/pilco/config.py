"""The settings of a PILCO problem and learner (:class:`PilcoConfig`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hil.pilco.cost import SaturatingCost
from hil.pilco.gp import GPFitConfig
from hil.pilco.policy_file import augment
from hil.pilco.propagate import RolloutSpec


@dataclass
class PilcoConfig:
    """Problem and learner settings.

    Attributes:
        state_dim, action_dim: D, F.  horizon: H steps.  dt: step length in s (recorded only).
        u_max: (F,) actuator limits (actions in [-u_max, u_max]).
        init_mean (D,), init_cov (D, D): initial-state distribution.
        cost_target: (D,) target state; cost_weights: (Dz, Dz) W in z = [x, sin x_a, cos x_a].
        cost_widths: the saturating cost's scale mixture: the per-step cost is the mean of the costs
            with weights ``W / w^2`` for each width w, a number or one per cost dimension (``(1.0,)``:
            the cost with W alone; see :mod:`hil.pilco.cost`).
        angle_indices, policy_inputs, dynamics_inputs, discount, integrators, policy_bounds,
            correlated_noise, cost_from: see :class:`RolloutSpec`.
        policy_kind: "rbf" or "linear"; n_centres: RBF centres.
        policy_squash: saturation of the policy output, "sin" (``u_max sin u0``) or "sat" (MATLAB
            PILCO's gSat ``u_max (9 sin u0 + sin 3 u0) / 8``: full force over a wider band of u0).
        gp: GP fit settings (restarts, noise floor, curbs, sparse threshold, inducing points).
        policy_maxiter: L-BFGS-B iterations per improvement; policy_time_budget: optional wall-clock
            cap (s) on one improvement, the seconds spent compiling not counted
            (:class:`~hil.pilco.optimise.BudgetClock`).
        state_limits, limit_weight: (index, low, high) boxes on the state; the predicted probability
            of leaving them, times ``limit_weight``, is added to each step's expected cost (0: off).
        linear_gain_limit: for the linear policy, bound each gain so that one std of its input (in
            the dataset) moves the pre-squash output at most this much, rad (None: unbounded).
        linear_bias_limit: with those bounds, the linear policy's bias is bounded by this, rad: a
            limit L (bias in [-L, L]), one L per action (0: no bias, e.g. for a symmetric vehicle's
            rudder), or one (low, high) pair per action (pi / 2: up to the squash's peak; see
            :func:`~hil.pilco.policy.bias_interval`).
        policy_restarts: before each improvement, this many candidates (fresh draws, an RBF
            policy's centres at visited inputs, alternating with perturbations of the current
            parameters) are scored in one batched call by their expected return beside the current
            parameters, and the optimiser starts from the best (an escape from the local optimum or
            the plateau a warm start sits in; 0: off).
        plateau_cost: a start whose mean expected cost per step is at least this is on the saturating
            cost's plateau, where its gradient vanishes: if the search under the true cost ends
            there too, a second one ranks and optimises under the cost widened by each of
            ``plateau_widths`` in turn, the true cost last; if that ends on the plateau as well, a
            third does the same from the best fresh draw of the restart candidates. The best under
            the true cost is kept (None: off; :mod:`hil.pilco.search`).
        plateau_widths: the width factors of those stages (each divides the weights by its square).
        model_capacity: support points of the compiled rollout while the model is a full GP: its
            posterior is padded to this fixed size, so a growing data set compiles no new shape
            (None: ``gp.sparse_threshold``, the most a full GP holds; 0: multiples of ``pad_step``,
            one compile per bucket, cheaper per evaluation while the data set is small). A FITC
            model has ``gp.n_inducing`` support points, its own fixed shape: a campaign compiles
            one rollout per model kind.
        obs_noise: (D,) variance of the measurement noise on the state the policy acts on, for the
            rollout's policy step (None: the policy sees the state itself). A model trained on
            smoothed data never sees this noise; without it, gains on noisy inputs look free.
        extra_starts: further (mean (D,), cov (D, D)) start distributions whose returns the policy
            search averages with the start's (``hil.pilco.optimise.loop_arrays``): a horizon from
            the start alone scores nothing of a regime it never reaches.
        noise_gain_limit: with ``obs_noise`` and ``linear_gain_limit``, also bound each linear gain so
            that one std of its input's noise moves the pre-squash output at most this much, rad (None:
            off). Even with the noise in the rollouts, fins swinging on noise cost the model little
            (the GP's mean is smooth in the action), and in flight they cost speed.
        linear_mask: (F, Dp) booleans, the linear policy's gains allowed to be non-zero (None: all),
            e.g. one control channel per action, as an autopilot's loops are.
        linear_signs: (F, Dp) of +1, -1, 0: the linear policy's gains held at or above zero, at or
            below zero, or free (None: all free), e.g. the signs an autopilot's loops have: a
            propeller that speeds up when behind. The search's bounds keep them there.
        revive_saturated: before each improvement, a linear policy's action whose pre-squash output
            lies beyond the clipped sine's peak, on one side, all along the predicted rollout is redrawn
            (``PilcoLearner.revive_saturated``): the squash is flat there, and the optimiser gets no
            gradient that could bring it back.
        pad_step: with ``model_capacity=0`` (or a model larger than it), support points are padded
            to a multiple of this.
    """

    state_dim: int
    action_dim: int
    horizon: int
    u_max: Any
    init_mean: Any
    init_cov: Any
    cost_target: Any
    cost_weights: Any
    cost_widths: tuple[float | tuple[float, ...], ...] = (1.0,)
    angle_indices: tuple[int, ...] = ()
    policy_inputs: tuple[int, ...] | None = None
    dynamics_inputs: tuple[int, ...] | None = None
    discount: float = 1.0
    integrators: tuple[tuple[int, int, float, float], ...] = ()
    policy_bounds: tuple[float, ...] = ()
    correlated_noise: tuple[tuple[int, float, float], ...] = ()
    cost_from: int = 0
    dt: float | None = None
    policy_kind: str = "rbf"
    n_centres: int = 10
    policy_lengthscales: Any = None
    policy_squash: str = "sin"
    gp: GPFitConfig = field(default_factory=GPFitConfig)
    policy_maxiter: int = 100
    policy_time_budget: float | None = None
    state_limits: tuple[tuple[int, float, float], ...] = ()
    limit_weight: float = 0.0
    linear_gain_limit: float | None = 1.5
    linear_bias_limit: Any = float(np.pi / 2)
    policy_restarts: int = 4
    plateau_cost: float | None = 0.6
    plateau_widths: tuple[float, ...] = (4.0,)
    model_capacity: int | None = None
    obs_noise: Any = None
    extra_starts: tuple[tuple[Any, Any], ...] = ()
    noise_gain_limit: float | None = None
    linear_mask: Any = None
    linear_signs: Any = None
    revive_saturated: bool = False
    pad_step: int = 64
    seed: int = 0

    def capacity(self) -> int:
        """Support points of every full-GP rollout of this learner (0: bucketed by ``pad_step``)."""
        if self.model_capacity is not None:
            return int(self.model_capacity)
        return int(self.gp.sparse_threshold)

    def spec(self) -> RolloutSpec:
        """The static rollout description."""
        return RolloutSpec(
            self.state_dim,
            self.action_dim,
            self.horizon,
            tuple(self.angle_indices),
            self.policy_inputs,
            self.dynamics_inputs,
            self.discount,
            tuple(tuple(e) for e in self.integrators),
            tuple(self.policy_bounds),
            tuple(tuple(e) for e in self.correlated_noise),
            self.cost_from,
        )

    def cost(self) -> SaturatingCost:
        """The saturating cost in z-space (target state augmented)."""
        return SaturatingCost(augment(np.asarray(self.cost_target, float), self.angle_indices), self.cost_weights,
                              tuple(self.cost_widths))
