"""The learning recipe: how a campaign explores, penalises, warm-starts and bounds its trainings.

Each knob is one field of :class:`Recipe`, with its default, its range and its help text. The
scenario file's ``[training]`` section sets any of them by field name, ``hil campaign`` offers
each as an option (``hil.commands.recipe_options``), and ``campaign.json`` records the values used.
Why each shipped value is what it is: docs/learning.md, "The recipe".
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any


def knob(default: Any, help: str, *, choices: tuple[str, ...] | None = None, lo: float | None = None,
         hi: float | None = None, flag: str | None = None, optional: bool = False) -> Any:
    """A recipe field: ``default``, ``help`` (one sentence for ``--help``), its values (``choices``
    for text, ``lo``/``hi`` for numbers), the CLI ``flag`` (``--<name>`` unless given), and whether
    None ("decided elsewhere", said in the help) is a value."""
    return field(default=default, metadata={"help": help, "choices": choices, "lo": lo, "hi": hi,
                                            "flag": flag, "optional": optional})


@dataclass(frozen=True)
class Recipe:
    """The knobs of one campaign's learning (see the module docstring)."""

    exploration: str = knob(
        "random", "How the opening dives explore: random actuation (the paper's), or the PID baseline with smooth "
        "random perturbations.", choices=("random", "pid"), flag="--explore")
    policy_init: str = knob(
        "random", "The first (linear) policy: a random draw (the paper's), or a least-squares fit of the PID "
        "baseline's commands at the start of its dive; PILCO optimises it from there.", choices=("random", "pid"))
    warm_start: str = knob(
        "last", "Start each policy optimisation from the last policy (PILCO's usual), or from the one that flew "
        "best so far.", choices=("last", "best"))
    on_refusal: str = knob(
        "random", "In place of a refused policy, fly the exploration dive, or the best policy so far with random "
        "perturbations.", choices=("random", "perturb"))
    limit_penalty: float = knob(
        5.0, "Per-step weight of the predicted probability of leaving the envelope, in every policy "
        "optimisation.", lo=0.0)
    breach_threshold: float = knob(
        0.2, "Predicted breach probability above which a policy is re-optimised with a heavier penalty, then "
        "refused (1: never refused; below 0: always, which forces the exploration dives).")
    learn_pitch_limit_deg: float | None = knob(
        None, "Pitch limit of the policy penalty and the breach check, deg (default: the envelope's).",
        lo=1.0, hi=90.0, optional=True)
    revive_saturated: bool = knob(
        False, "Before each policy optimisation, redraw a (clipped-sine linear) action saturated on one side "
        "along the whole predicted rollout, where it gets no gradient.")
    cruise_start: bool = knob(
        False, "Optimise each policy from a second start as well: the states of the PID baseline's test dive "
        "after one training horizon, a regime the learning dive's horizon never reaches.")
    standardise_model: bool = knob(
        False, "Fit each output of the dynamics model on its increments divided by their sd, so that the GP's "
        "noise floor is a fraction of that output's variance; off, the floor is one absolute variance for every "
        "output, larger than some outputs' whole variance at a fast control rate.")
    model_mean: str = knob(
        "zero", "The dynamics model's prior mean: zero (PILCO's: away from the data it predicts no change), or "
        "a linear trend fitted to the data, which it predicts there instead.", choices=("zero", "linear"))
    policy_noise: bool = knob(
        True, "The predicted rollouts give the policy the measurement noise measured in the logs, so that gains "
        "on noisy inputs cost what they cost in flight.")
    policy_iterations: int = knob(40, "L-BFGS-B iterations per policy optimisation.", lo=1)
    policy_seconds: float | None = knob(
        None, "Wall-clock cap on each training's policy optimisation, s, the one-off compile of a process's "
        "first training not counted; 0: iterations only, so that a SIL campaign repeats exactly from its "
        "seed (default: 0 on sil:, 40 on a vehicle link).", lo=0.0,
        optional=True)

    def with_overrides(self, **values: Any) -> "Recipe":
        """This recipe with the given fields replaced; None leaves a field as it is."""
        return dataclasses.replace(self, **{k: v for k, v in values.items() if v is not None})

    def as_dict(self) -> dict[str, Any]:
        """Field name -> value (for ``campaign.json``)."""
        return dataclasses.asdict(self)


FIELD_TYPES = {"str": str, "float": float, "int": int, "bool": bool}


def field_type(f: dataclasses.Field[Any]) -> type:
    """The value type of a recipe field (its annotation, without ``| None``)."""
    return FIELD_TYPES[str(f.type).split(" | ")[0]]


RECIPE_FIELDS = tuple(dataclasses.fields(Recipe))
