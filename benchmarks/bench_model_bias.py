"""How far a campaign's dynamics model is off, one step at a time, on the dives it did not learn from.

A policy holds the state where its model predicts no change. A model that is off by a little each
step on the held regime moves that state by a lot: the policy then holds where the model is wrong.
This rebuilds training ``K`` of a run directory (its dives, its hyperparameters), predicts each tick
of the given dive logs one step ahead, and prints the mean error per state over the ticks after
``--after`` (its sd beside it, and the flown step's sd for scale), and where the model says the
training's policy settles: its predicted state over the last ``--tail`` s of the rollouts from the
training's starts. ``--extra-state`` fits a second model on the same dives with another model state
(the scenario's ``[policy] extra_state``), to see whether a state the model lacks is what it gets
wrong:

    python benchmarks/bench_model_bias.py RUN --training 5 RUN/tests/006-policy.mcap RUN/tests/pid.mcap \\
        --after 30 --extra-state q,r,lag.propeller_rpm,z,theta

(the PID baseline's first two training horizons are in the model's data: give it ``--after`` past them).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from hil.commands.overrides import Override, apply
from hil.learning.campaign import training_seed
from hil.learning.dataset import (
    TrainingData,
    measurement_noise,
    run_dataset,
    training_data,
)
from hil.learning.spec import LearningSpec, learning_spec
from hil.learning.train import (
    initial_distribution,
    load_hyper,
    load_params,
    pilco_config,
)
from hil.pilco.dataset import Dataset
from hil.pilco.gp import GPHyperparameters
from hil.pilco.learner import PilcoLearner
from hil.pilco.posterior import predict_np
from hil.safety.config import load_envelope, tightened_by
from hil.scenario import Recipe, scenario_data, scenario_from_dict


def model_of(spec: LearningSpec, td: TrainingData, recipe: Recipe, hyper: GPHyperparameters | None,
             seed: int) -> PilcoLearner:
    """The training's dynamics model: fitted on ``td`` from ``hyper`` (None: from the heuristic start),
    with the training's seed (with few inducing points their draw moves the predictions)."""
    learner = PilcoLearner(pilco_config(spec, *initial_distribution(td.starts), recipe, seed=seed,
                                        gp_restarts=0 if hyper is not None else 1))
    learner.dataset = Dataset(spec.state_dim, spec.action_dim)
    learner.dataset.add_transitions(*td.transitions)
    learner.fit_model(hyper)
    return learner


def rollout_rows(learner: PilcoLearner, spec: LearningSpec, td: TrainingData, recipe: Recipe, params: dict,
                 tail_s: float) -> list[str]:
    """The training's policy rolled out through the model from each start: each state's predicted mean
    over the rollout's last ``tail_s``."""
    starts = [("the learning dives' start", initial_distribution(td.starts))]
    if td.cruise is not None and len(td.cruise) > 1:
        starts.append(("the second start (the PID baseline past one horizon)", initial_distribution(td.cruise)))
    tail = max(1, round(tail_s / spec.dt_s))
    noise = measurement_noise(td.infos) if recipe.policy_noise else None  # as the training rolled out
    rows = []
    for label, (mean, cov) in starts:
        roll = PilcoLearner(pilco_config(spec, mean, cov, recipe, seed=0, obs_noise=noise))
        roll.dataset, roll.model, roll.params = learner.dataset, learner.model, params
        predicted = roll.predict()["state_mean"][-tail:].mean(axis=0)
        rows.append(f"    from {label}: " + ", ".join(f"{n} {v:+.4f}" for n, v in zip(spec.state_names, predicted)))
    return rows


def bias_rows(learner: PilcoLearner, spec: LearningSpec, dive: Path, after_s: float) -> list[str]:
    """One line per modelled state: the mean one-step error on ``dive`` past ``after_s``."""
    (x, u, x_next), _ = run_dataset([dive], spec)
    data = Dataset(spec.state_dim, spec.action_dim)
    data.add_transitions(x, u, x_next)
    lspec = learner.spec
    xin, y = data.model_data(lspec.angle_indices, lspec.dynamics_inputs, lspec.model_outputs)
    pred, _ = predict_np(learner.model.posterior, xin)
    late = np.arange(len(y)) * spec.dt_s > after_s
    if not late.any():
        return [f"    no ticks past {after_s:g} s"]
    err = pred[late] - y[late]
    return [f"    {spec.state_names[k]:18s} {err[:, i].mean():+9.5f}  sd {err[:, i].std():.5f}   flown step sd {y[late, i].std():.5f}"
            for i, k in enumerate(lspec.model_outputs)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, help="A campaign's run directory.")
    parser.add_argument("dives", type=Path, nargs="+", help="Dive logs to predict (e.g. RUN/tests/NNN-policy.mcap).")
    parser.add_argument("--training", type=int, required=True, help="The training whose model to rebuild.")
    parser.add_argument("--after", type=float, default=0.0, help="Only the ticks after this time, s.")
    parser.add_argument("--extra-state", default=None, help="Comma-separated model state for a second fit.")
    parser.add_argument("--tail", type=float, default=12.0,
                        help="The training's policy rolled out through its model: mean over the last this many s.")
    args = parser.parse_args()
    campaign, report = args.run / "campaign.json", args.run / "reports" / f"train-{args.training:03d}.json"
    for path in (campaign, report, *args.dives):
        if not path.exists():
            parser.error(f"no file {path}")
    doc, trained = json.loads(campaign.read_text()), json.loads(report.read_text())
    settings = doc["settings"]
    flown = [e["index"] for e in doc["episodes"] if e.get("policy_hash") == trained["policy_hash"]]
    if not flown:
        parser.error(f"training {args.training}'s policy was never flown, so no point of the campaign is known for it")
    data, source = scenario_data(settings["scenario_file"])
    trained_on = scenario_from_dict(data, source)
    env = tightened_by(load_envelope(), trained_on.envelope)
    recipe = Recipe(**settings["recipe"])
    variants = [("as trained", trained_on, load_hyper(args.run / "policies" / f"gp-{args.training:03d}.npz"))]
    if args.extra_state:
        extra = Override("policy.extra_state", args.extra_state.split(","))
        variant = apply(data, [extra], source)  # the same variant hil sweep --set would make
        variants.append((f"extra_state {args.extra_state}", scenario_from_dict(variant, f"{source} (variant)"), None))
    print(f"{args.run.name}, training {args.training} (the dives before episode {flown[0]}): mean one-step error "
          f"(predicted - flown) past {args.after:g} s")
    with threadpool_limits(limits=1, user_api="blas"):  # as the campaign trains
        for label, scenario, hyper in variants:
            spec = learning_spec(scenario, env)
            td = training_data(args.run, spec, before=flown[0])
            learner = model_of(spec, td, recipe, hyper, training_seed(settings["seed"], args.training))
            print(f"  model {label}: {len(td.transitions[0])} transitions, {learner.model.kind}")
            if hyper is not None:  # the model the policy was trained on
                params = load_params(args.run / "policies" / f"params-{args.training:03d}.npz")
                print(f"   policy {args.training}'s predicted state, mean over the rollout's last {args.tail:g} s")
                print("\n".join(rollout_rows(learner, spec, td, recipe, params, args.tail)))
            for dive in args.dives:
                print(f"   {dive.name}")
                print("\n".join(bias_rows(learner, spec, dive, args.after)))


if __name__ == "__main__":
    main()
