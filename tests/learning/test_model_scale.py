"""The dynamics model at a fast control rate: path's 10 Hz increments against the GP's noise floor,
and the linear prior mean that carries the propeller's effect past the exploration's data."""

from __future__ import annotations

import asyncio
import numpy as np
import pytest

from hil.commands.compose import make_link
from hil.episode.session import run_dive
from hil.learning.controllers import PerturbedBaselineController
from hil.learning.dataset import run_dataset
from hil.learning.spec import learning_spec
from hil.learning.train import initial_distribution, pilco_config
from hil.navigation.ekf import NavNoise
from hil.pilco import PilcoLearner
from hil.pilco.dataset import Dataset
from hil.safety.config import load_envelope, tightened_by
from hil.scenario import Recipe, load_scenario


@pytest.fixture(scope="module")
def path_dive(tmp_path_factory):  # type: ignore[no-untyped-def]
    """The path task's opening exploration, its LOS-PID perturbed over the 20 s window at 10 Hz: the
    spec and the dive's transitions (x, u, x_next), read from its log once for every test."""
    sc = load_scenario("path")
    envelope = tightened_by(load_envelope(), sc.envelope)
    spec = learning_spec(sc, envelope)
    log = tmp_path_factory.mktemp("dives") / "explore.mcap"
    ctrl = PerturbedBaselineController(spec, sc.make_controller(sc.task.controllers[0], "train"), seed=5)
    asyncio.run(run_dive(make_link("sil:", scenario=sc, seed=5), ctrl, envelope,
                         rate_hz=sc.control_rate_hz, duration_s=sc.training.duration_s, log_path=log, metadata={},
                         nav_noise=NavNoise.uniform(sc.noise_variance)))
    data, _ = run_dataset([log], spec)
    return spec, data


def _fitted(spec, data: tuple[np.ndarray, np.ndarray, np.ndarray], recipe: Recipe) -> PilcoLearner:  # type: ignore[no-untyped-def]
    x, u, x_next = data
    learner = PilcoLearner(pilco_config(spec, *initial_distribution(x[:1]), recipe, seed=0))
    learner.dataset = Dataset(spec.state_dim, spec.action_dim)
    learner.dataset.add_transitions(x, u, x_next)
    learner.fit_model()
    return learner


def test_standardised_fits_model_the_increments_an_absolute_floor_calls_noise(path_dive) -> None:  # type: ignore[no-untyped-def]
    """At 10 Hz the speed error's and the pitch rate's one-step increments vary less than the
    absolute noise floor (1e-4): fitted so, the pitch rate's signal is a fraction of its noise and the
    speed error's about equal to it (in a campaign's fits both fell to a few 1e-5 of it), and the model
    holds them near constant whatever the propeller and fins do. Fitted on standardised increments
    (``standardise_model``), the signal stands well above the noise."""
    spec, data = path_dive
    x, _, x_next = data
    names = list(spec.state_names)
    step_var = dict(zip(names, (x_next - x).var(0)))
    assert step_var["e_mu"] < 1e-4 and step_var["q"] < 1e-4, step_var
    absolute = _fitted(spec, data, Recipe()).model.hyper
    relative = _fitted(spec, data, Recipe(standardise_model=True)).model.hyper
    assert relative.noise_var.min() < 1e-4 <= absolute.noise_var.min() * (1 + 1e-9)
    snr_abs, snr_rel = (dict(zip(names, h.signal_var / h.noise_var)) for h in (absolute, relative))
    assert snr_abs["q"] < 0.2 and snr_abs["e_mu"] < 3.0, snr_abs
    assert snr_rel["q"] > 8.0 and snr_rel["e_mu"] > 10.0, snr_rel


def test_a_linear_mean_learns_that_thrust_closes_the_speed_error(path_dive) -> None:  # type: ignore[no-untyped-def]
    """``model_mean = "linear"`` reaches the fit: the speed error's prior mean falls with the
    propeller's lag (the thrust answers through it), and a metre per second further behind than the
    dive ever was, the model gives no thrust against full thrust more of a difference than the
    zero mean does, which returns towards "no change" away from the data."""
    spec, data = path_dive
    out, lag = (list(spec.state_names).index(n) for n in ("e_mu", "lag.propeller_rpm"))
    prop = spec.actions.names.index("propeller_rpm")

    def fitted(recipe: Recipe):  # type: ignore[no-untyped-def]
        learner = _fitted(spec, data, recipe)
        cols, row = list(learner.spec.dynamics_inputs), learner.spec.model_outputs.index(out)
        xin, _ = learner.dataset.model_data(learner.spec.angle_indices, learner.spec.dynamics_inputs,
                                            learner.spec.model_outputs)
        probe = np.repeat(xin.mean(0, keepdims=True), 3, axis=0)
        probe[:, cols.index(out)] = xin[:, cols.index(out)].max() + 1.0
        # command and lag together at no, half and full thrust
        probe[:, [cols.index(lag), len(cols) + prop]] = np.c_[[-1.0, 0.0, 1.0], [-1.0, 0.0, 1.0]]
        rates = learner.model.predict(probe)[0][:, row] / spec.dt_s
        return learner.model.posterior, cols, row, rates

    zero_post, _, _, zero = fitted(Recipe())
    post, cols, row, linear = fitted(Recipe(model_mean="linear"))
    assert zero_post.mean_weights is None
    assert post.mean_weights[row, cols.index(lag)] < 0.0, post.mean_weights[row]
    assert linear[0] > linear[1] > linear[2], linear
    assert linear[0] - linear[2] > 1.5 * (zero[0] - zero[2]) > 0.0, (linear, zero)
