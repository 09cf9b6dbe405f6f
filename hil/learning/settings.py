"""A campaign's settings: typed, built once from the scenario's recipe and the command line.

``campaign.json`` records them (:meth:`CampaignSettings.as_dict`); a resumed campaign, ``hil
train`` and the bench read them back with :meth:`CampaignSettings.from_dict`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from firmware_iface.registry import split_url
from hil.errors import ConfigError
from hil.scenario.recipe import RECIPE_FIELDS, Recipe

POLICY_TIME_BUDGET_S = 40.0
"""The cap on each training's policy optimisation on a vehicle link, s: the operator's wait between dives."""

IDENTITY = ("scenario", "seed", "link", "plant")
"""Settings that make a run directory's campaign what it is: a resume must repeat them."""

_V1_NAMES = {"max_episodes": "episodes", "n_random": "random_episodes"}
_V1_RECIPE_NAMES = {"explore": "exploration", "policy_maxiter": "policy_iterations"}


@dataclass(frozen=True)
class CampaignSettings:
    """What one campaign flies and how it learns.

    Attributes:
        scenario: the scenario's name.
        scenario_file: what to load it from again (a shipped name, or a file's absolute path).
        seed: the campaign's seed (every dive's and training's seed derives from it).
        link: ``sil:`` (an embedded plant per dive, virtual time) or a vehicle URL.
        episodes: learning dives in all (exploration + policy).
        random_episodes: exploration dives before the first training.
        stop_on_success: stop after the first policy that passes its test course.
        yes: do not ask before each dive (SIL, CI).
        plant: a plant parameter table (TOML) for the embedded SIL plant, a vehicle variant (None:
            MULLAYA's own).
        recipe: the learning recipe, the scenario's with the command line's overrides, its
            ``policy_seconds`` decided by the link (:meth:`resolved`).
    """

    scenario: str
    scenario_file: str
    seed: int = 0
    link: str = "sil:"
    episodes: int = 10
    random_episodes: int = 2
    stop_on_success: bool = False
    yes: bool = False
    plant: str | None = None
    recipe: Recipe = field(default_factory=Recipe)

    def __post_init__(self) -> None:
        if self.episodes < 0 or self.random_episodes < 0:
            raise ConfigError(f"episodes ({self.episodes}) and random episodes ({self.random_episodes}) must be >= 0")

    @property
    def embedded(self) -> bool:
        """True on ``sil:``: each dive on a fresh embedded plant, nobody waiting between dives."""
        return split_url(self.link)[0] == "sil"

    def resolved(self) -> "CampaignSettings":
        """These settings with the recipe's open ``policy_seconds`` decided: on the embedded plant no
        cap (0: the optimiser stops on iterations only, so a SIL campaign repeats exactly from its
        seed), on a vehicle link ``POLICY_TIME_BUDGET_S``."""
        if self.recipe.policy_seconds is not None:
            return self
        seconds = 0.0 if self.embedded else POLICY_TIME_BUDGET_S
        return dataclasses.replace(self, recipe=dataclasses.replace(self.recipe, policy_seconds=seconds))

    def as_dict(self) -> dict[str, Any]:
        """JSON-able, for ``campaign.json``."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, doc: dict[str, Any]) -> "CampaignSettings":
        """Read what :meth:`as_dict` wrote, or a version-1 run directory's flat settings.

        Raises:
            ConfigError: unknown or missing settings.
        """
        doc = dict(doc)
        if "recipe" in doc:
            recipe = doc.pop("recipe")
        else:  # format version 1: the recipe's knobs at the top level, under their old names
            names = {f.name for f in RECIPE_FIELDS}
            recipe = {}
            for key in list(doc):
                name = _V1_RECIPE_NAMES.get(key, key)
                if name in names:
                    recipe[name] = doc.pop(key)
            doc = {_V1_NAMES.get(k, k): v for k, v in doc.items()}
        try:
            return cls(**doc, recipe=Recipe(**recipe))
        except TypeError as exc:
            raise ConfigError(f"campaign settings do not fit this version: {exc}") from None
