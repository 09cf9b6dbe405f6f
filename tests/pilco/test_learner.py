"""The generic loop on a tiny system, from an environment and from recorded transitions."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hil.pilco.dataset import Dataset
from hil.pilco.errors import ConfigError, NonFiniteError
from hil.pilco.gp import GPFitConfig
from hil.pilco.learner import PilcoConfig, PilcoLearner
from hil.pilco.trials import run_pilco
from hil.pilco.policy_file import load_policy


class PointMass:
    """x = [position, velocity], u = force; drive to position 1. Linear, so a few trials suffice."""

    def __init__(self, seed: int = 0) -> None:
        self.rng = np.random.default_rng(seed)
        self.x = np.zeros(2)

    def reset(self) -> np.ndarray:
        self.x = np.array([0.0, 0.0]) + 0.05 * self.rng.standard_normal(2)
        return self.x.copy()

    def step(self, action: np.ndarray) -> np.ndarray:
        p, v = self.x
        self.x = np.array([p + 0.2 * v, 0.8 * v + 0.3 * float(action[0])])
        return self.x.copy()


def _config(**kw) -> PilcoConfig:
    return PilcoConfig(
        state_dim=2,
        action_dim=1,
        horizon=10,
        u_max=np.array([1.0]),
        init_mean=np.zeros(2),
        init_cov=0.05**2 * np.eye(2),
        cost_target=np.array([1.0, 0.0]),
        cost_weights=np.diag([4.0, 0.0]),
        policy_kind="linear",
        gp=GPFitConfig(restarts=0, maxiter=60),
        policy_maxiter=25,
        **{"model_capacity": 64, **kw},
    )


def test_run_pilco_improves_the_real_cost(tmp_path: Path) -> None:
    learner = run_pilco(PointMass(1), _config(), n_trials=2, n_random=1)
    random_cost = learner.episode_cost(np.vstack([np.zeros(2), learner.dataset.states[1:10]]))
    last = learner.history[-1]
    assert last.episode_cost is not None and last.episode_cost < 0.8 * random_cost
    assert last.opt.value < last.opt.initial_value
    digest = learner.save_policy(tmp_path / "pol.json", {"scenario": "point mass"})
    pol = load_policy(tmp_path / "pol.json")
    assert pol.metadata["scenario"] == "point mass" and len(digest) == 64
    x = np.array([0.3, -0.1])
    np.testing.assert_allclose(pol(x), learner.numpy_policy()(x))


def _random_dataset(env: PointMass, seed: int, n: int) -> Dataset:
    """n transitions under uniform random forces, as from a logged dive."""
    rng = np.random.default_rng(seed)
    ds = Dataset(2, 1)
    x = env.reset()
    xs, us, xn = [], [], []
    for _ in range(n):
        u = rng.uniform(-1, 1, 1)
        xs.append(x), us.append(u)
        x = env.step(u)
        xn.append(x)
    ds.add_transitions(np.array(xs), np.array(us), np.array(xn))
    return ds


def test_learning_from_recorded_transitions_only() -> None:
    ds = _random_dataset(PointMass(2), 3, 30)
    learner = PilcoLearner(_config(), dataset=ds)
    learner.fit_model()
    before, _ = learner.expected_return()
    res = learner.improve_policy()
    assert res.value < before


def test_continue_from_a_saved_policy(tmp_path: Path) -> None:
    cfg = PilcoConfig(
        state_dim=2,
        action_dim=1,
        horizon=5,
        u_max=np.array([2.0]),
        init_mean=np.zeros(2),
        init_cov=0.1 * np.eye(2),
        cost_target=np.zeros(2),
        cost_weights=np.eye(2),
        n_centres=4,
        seed=5,
    )
    first = PilcoLearner(cfg)
    first.save_policy(tmp_path / "p.json")
    second = PilcoLearner(PilcoConfig(**{**cfg.__dict__, "seed": 6}))
    x = np.array([0.2, -0.4])
    assert not np.allclose(second.numpy_policy()(x), first.numpy_policy()(x))
    second.set_policy(load_policy(tmp_path / "p.json"))
    np.testing.assert_allclose(second.numpy_policy()(x), first.numpy_policy()(x), rtol=1e-8)


def _two_random_episodes(env_seed: int, action_seed: int) -> Dataset:
    """Two 15-step point-mass episodes under uniform random forces."""
    env, rng = PointMass(env_seed), np.random.default_rng(action_seed)
    ds = Dataset(2, 1)
    for _ in range(2):
        x = env.reset()
        for _ in range(15):
            u = rng.uniform(-1, 1, 1)
            x_next = env.step(u)
            ds.add_transitions(x[None], u[None], x_next[None])
            x = x_next
    return ds


def test_linear_policy_gains_stay_within_their_input_scaled_bounds() -> None:
    """With a tight gain limit the optimiser must stop at the box; without one it goes beyond it."""
    ds = _two_random_episodes(4, 5)
    scale = ds.states.std(axis=0)
    results = {}
    for limit in (0.05, None):
        learner = PilcoLearner(_config(linear_gain_limit=limit), dataset=ds)
        learner.fit_model()
        learner.improve_policy()
        results[limit] = np.abs(learner.params["weights"][0]) * scale
    assert np.all(results[0.05] <= 0.05 + 1e-9)
    assert np.max(results[None]) > 0.05, "the unbounded optimum lies outside the tight box"


def test_noisy_inputs_bound_their_linear_gains() -> None:
    """With a measured noise on the position and a noise gain limit, the position gain stops where the
    noise alone would move the pre-squash output by that limit; the velocity gain keeps its data bound."""
    ds = _two_random_episodes(8, 9)
    noise_sd = np.array([0.5, 0.0])
    cfg = _config(obs_noise=noise_sd**2, noise_gain_limit=0.1, linear_gain_limit=1.5)
    learner = PilcoLearner(cfg, dataset=ds)
    low, high = learner._bounds()
    w_high = learner.policy.unflatten(high)["weights"][0]
    assert w_high[0] == pytest.approx(0.1 / 0.5)
    assert w_high[1] == pytest.approx(1.5 / ds.states[:, 1].std())
    learner.fit_model()
    learner.improve_policy()
    assert abs(learner.params["weights"][0, 0]) * 0.5 <= 0.1 + 1e-12
    unbounded = PilcoLearner(replace(cfg, noise_gain_limit=None), dataset=ds)
    assert unbounded.policy.unflatten(unbounded._bounds()[1])["weights"][0, 0] > 1.0


def test_a_masked_gain_stays_zero_and_the_others_learn() -> None:
    """The point mass needs its position gain; with only the velocity gain allowed the position gain
    stays exactly zero through initialisation, restarts and optimisation, and a bad mask is refused."""
    ds = _two_random_episodes(10, 11)
    learner = PilcoLearner(_config(linear_mask=np.array([[False, True]]), policy_restarts=2), dataset=ds)
    learner.params = {"weights": np.array([[0.7, 0.2]]), "bias": np.array([0.0])}  # e.g. a warm start
    learner.fit_model()
    learner.improve_policy()
    assert learner.params["weights"][0, 0] == 0.0 and learner.params["weights"][0, 1] != 0.2
    free = PilcoLearner(_config(), dataset=ds)
    free.fit_model()
    free.improve_policy()
    assert abs(free.params["weights"][0, 0]) > 0.05, "unmasked, the position gain is used"
    with pytest.raises(ConfigError, match="linear_mask"):
        PilcoLearner(_config(linear_mask=np.ones((2, 2), bool)))


def test_a_gain_held_to_a_sign_stays_on_its_side_and_the_others_learn() -> None:
    """Over the 10-step horizon the point mass's best position gain is positive; held to ``-1``
    it stays at or below zero through the first draw, restarts, a warm start of the other sign and
    optimisation, while the free velocity gain still learns; held to ``+1`` it learns as if free;
    a bad sign array is refused."""
    ds = _two_random_episodes(10, 11)
    free = PilcoLearner(_config(), dataset=ds)
    free.fit_model()
    free.improve_policy()
    assert free.params["weights"][0, 0] > 0.05, "free, the position gain is positive"
    held = PilcoLearner(_config(linear_signs=np.array([[-1, 0]]), policy_restarts=2), dataset=ds)
    assert held.params["weights"][0, 0] <= 0.0, "the first draw is inside the sign"
    held.params = {"weights": np.array([[0.7, 0.2]]), "bias": np.array([0.0])}  # e.g. a warm start
    held.fit_model()
    held.improve_policy()
    assert held.params["weights"][0, 0] <= 0.0 and held.params["weights"][0, 1] != 0.2
    same = PilcoLearner(_config(linear_signs=np.array([[1, 0]]), policy_restarts=2), dataset=ds)
    same.fit_model()
    same.improve_policy()
    assert same.params["weights"][0, 0] > 0.05, "the sign the task wants is not held back"
    for bad in (np.ones((2, 2)), np.array([[2, 0]])):
        with pytest.raises(ConfigError, match="linear_signs"):
            PilcoLearner(_config(linear_signs=bad))


def test_linear_policy_bias_stays_within_its_limit() -> None:
    """The point mass's target needs a pushing bias: with a small bias limit the optimiser stops at it,
    restart draws stay inside it, and a limit beyond the squash's peak is refused."""
    ds = _two_random_episodes(6, 7)
    biases = {}
    for limit in (0.05, np.pi / 2):
        learner = PilcoLearner(_config(linear_bias_limit=limit, policy_restarts=3), dataset=ds)
        learner.fit_model()
        assert all(abs(learner._draw_params(restart=True)["bias"][0]) <= limit for _ in range(20))
        learner.improve_policy()
        biases[limit] = abs(float(learner.params["bias"][0]))
    assert biases[0.05] <= 0.05 + 1e-12
    assert biases[np.pi / 2] > 0.05, "the unbounded optimum lies outside the tight limit"
    with pytest.raises(ConfigError, match="bias_limit"):
        learner.policy.param_bounds(np.ones(2), 1.5, bias_limit=2.0)
    with pytest.raises(ConfigError, match="bias_limit"):
        learner.policy.param_bounds(np.ones(2), 1.5, bias_limit=[0.1, 0.2])  # one action, two limits
    with pytest.raises(ConfigError, match="bias_limit"):
        learner.policy.param_bounds(np.ones(2), 1.5, bias_limit=[[0.4, 0.2]])  # low above high
    one_sided = PilcoLearner(_config(linear_bias_limit=[[0.2, 0.4]], policy_restarts=3), dataset=ds)
    one_sided.fit_model()
    assert one_sided._draw_params()["bias"][0] == 0.2, "the mid-range start moves into the interval"
    assert all(0.2 <= one_sided._draw_params(restart=True)["bias"][0] <= 0.4 for _ in range(20))
    one_sided.improve_policy()
    assert 0.2 <= float(one_sided.params["bias"][0]) <= 0.4
    none = PilcoLearner(_config(linear_bias_limit=[0.0]), dataset=ds)
    none.fit_model()
    none.improve_policy()
    assert none.params["bias"][0] == 0.0, "a zero limit (per action) allows no bias"


def test_sat_squash_policy_and_mismatched_squash(tmp_path: Path) -> None:
    sine = replace(_config(), policy_kind="rbf", n_centres=4)
    learner = PilcoLearner(replace(sine, policy_squash="sat"))
    assert learner.policy.squash == "sat" and learner.numpy_policy().squash == "sat"
    learner.save_policy(tmp_path / "sat.json")
    with pytest.raises(ConfigError, match="squash"):
        PilcoLearner(sine).set_policy(load_policy(tmp_path / "sat.json"))
    with pytest.raises(ConfigError, match="squash"):
        PilcoLearner(replace(sine, policy_squash="tanh"))


def test_rbf_centres_cover_the_initial_spread_of_sin_and_cos() -> None:
    """Centres come from the initial distribution of the policy inputs, trig features included:
    with an angle's sin/cos spread ignored the centres coincided there and their Gram matrix was
    near singular (the pendulum then never swung up)."""
    cfg = replace(_config(), policy_kind="rbf", n_centres=400, angle_indices=(1,),
                  init_mean=np.array([0.0, 0.0]), init_cov=np.diag([0.1**2, 0.3**2]),
                  cost_target=np.array([1.0, 0.0]), cost_weights=np.diag([4.0, 0.0, 0.0, 0.0]))
    centres = PilcoLearner(cfg).params["centres"]  # policy inputs: [x0, sin x1, cos x1]
    assert centres.shape == (400, 3)
    assert np.std(centres[:, 1]) == pytest.approx(np.sqrt((1 - np.exp(-2 * 0.3**2)) / 2), rel=0.15), "std of sin x1"
    assert np.std(centres[:, 0]) == pytest.approx(0.1, rel=0.15)


def test_imitate_recovers_a_demonstrated_linear_policy_within_mask_and_bounds() -> None:
    """Demonstrations from sin(W x + b) give back W and b; a masked gain stays zero, and a fit beyond
    the bias limit is clipped to it; an RBF policy or wrong shapes are refused."""
    ds = _two_random_episodes(6, 7)
    rng = np.random.default_rng(3)
    states = rng.normal(size=(200, 2))
    demo = np.sin(np.clip(states @ np.array([0.4, -0.3]) + 0.2, -np.pi / 2, np.pi / 2))[:, None]
    learner = PilcoLearner(_config(), dataset=ds)
    learner.imitate(states, demo)
    assert np.allclose(learner.params["weights"], [[0.4, -0.3]], atol=0.02)
    assert np.isclose(learner.params["bias"][0], 0.2, atol=0.02)
    masked = PilcoLearner(_config(linear_mask=np.array([[False, True]]), linear_bias_limit=0.1), dataset=ds)
    masked.imitate(states, demo)
    assert masked.params["weights"][0, 0] == 0.0 and masked.params["weights"][0, 1] < -0.1
    assert masked.params["bias"][0] == pytest.approx(0.1), "the bias fit (0.2) clipped to its limit"
    masked.fit_model()
    masked.improve_policy()  # the optimiser accepts the fit as its start
    assert masked.params["weights"][0, 0] == 0.0
    with pytest.raises(ConfigError, match="imitate needs"):
        learner.imitate(states[:, :1], demo)
    with pytest.raises(ConfigError, match="linear"):
        PilcoLearner(replace(_config(), policy_kind="rbf", n_centres=5), dataset=ds).imitate(states, demo)


def test_a_channel_saturated_over_all_the_data_is_redrawn_and_one_that_is_not_stays() -> None:
    """With the clipped sine a pre-squash output beyond pi/2 all along the rollout has no gradient:
    the optimiser left such a bias where it was; ``revive_saturated`` redraws it and learns again."""
    ds = _two_random_episodes(6, 7)
    cfg = replace(_config(), policy_squash="sin_clip")
    stuck = {"weights": np.array([[0.0, 0.0]]), "bias": np.array([-np.pi / 2])}  # full action, held at its bound
    frozen = PilcoLearner(replace(cfg, policy_restarts=0, plateau_cost=None), dataset=ds)
    frozen.params = {k: v.copy() for k, v in stuck.items()}
    frozen.fit_model()
    frozen.improve_policy()
    assert frozen.revived == [] and np.allclose(frozen.params["weights"], 0.0), "no gradient: nothing moved"
    assert frozen.params["bias"][0] == pytest.approx(-np.pi / 2, abs=1e-9)
    revived = PilcoLearner(replace(cfg, revive_saturated=True, policy_restarts=0, plateau_cost=None), dataset=ds)
    revived.params = {"weights": np.array([[-40.0, 0.0]]), "bias": np.array([-np.pi / 2])}
    revived.fit_model()
    assert revived.revive_saturated() == [], "a steep gain that crosses the peak on some states is not dead"
    revived.params = {k: v.copy() for k, v in stuck.items()}
    revived.improve_policy()
    assert revived.revived == [0]
    stuck_cost, revived_cost = frozen.expected_return()[0], revived.expected_return()[0]
    assert revived_cost < stuck_cost - 1.0, (revived_cost, stuck_cost)  # the full push away from the target undone


def test_a_start_whose_rollout_is_not_finite_is_left_to_the_search(monkeypatch: pytest.MonkeyPatch) -> None:
    """``revive_saturated`` judges the start's predicted rollout; where that is not finite at any
    jitter it redraws nothing and does not raise, and the search still finds a policy (the start's
    return screened out as not finite)."""
    ds = _two_random_episodes(6, 7)
    cfg = replace(_config(), policy_squash="sin_clip", revive_saturated=True)
    learner = PilcoLearner(cfg, dataset=ds)
    learner.fit_model()
    start = {k: np.array(v) for k, v in learner.params.items()}

    def broken(self):  # noqa: ANN001, ANN202
        self.numerics["rollout_retries"] += 1
        raise NonFiniteError("predicted action_cov is not finite")

    monkeypatch.setattr(PilcoLearner, "predict", broken)
    assert learner.revive_saturated() == []
    assert all(np.array_equal(learner.params[k], v) for k, v in start.items())
    res = learner.improve_policy()
    assert np.isfinite(res.value) and learner.numerics["rollout_retries"] >= 1
