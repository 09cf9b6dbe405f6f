"""A campaign's run directory: its layout and its state file, written atomically after every step.

Layout::

    RUN_DIR/campaign.json        settings and the record of every step (the resume point)
    RUN_DIR/episodes/NNN-KIND.mcap   learning dives (random exploration or a policy)
    RUN_DIR/tests/NNN-KIND.mcap      test dives on the scenario's test course (policy or PID)
    RUN_DIR/policies/policy-NNN.json every policy tried (hashed), with params-NNN.npz to warm-start
    RUN_DIR/reports/train-NNN.json   training reports
    RUN_DIR/summary.json, RUN_DIR/plots/*.png
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from hil.errors import ConfigError, HilError
from hil.learning.settings import IDENTITY, CampaignSettings

STATE_FILE = "campaign.json"
FORMAT_VERSION = 2
"""Version 2 holds typed settings (``settings.recipe``); version 1 files are read and resumed too."""
READABLE_VERSIONS = (1, 2)


class RunDirError(HilError, ValueError):
    """The run directory holds another campaign, or its state file is unreadable."""


@dataclass
class RunState:
    """Settings and progress of one campaign."""

    root: Path
    settings: CampaignSettings
    episodes: list[dict[str, Any]] = field(default_factory=list)
    trainings: list[dict[str, Any]] = field(default_factory=list)
    pid: dict[str, Any] | None = None

    def path(self, *parts: str) -> Path:
        """A path in the run directory (its folder created)."""
        p = self.root.joinpath(*parts)
        p.parent.mkdir(parents=True, exist_ok=True)
        return p

    @classmethod
    def open(cls, root: Path, settings: CampaignSettings | None = None) -> "RunState":
        """Resume the campaign in ``root`` or start one there with ``settings``.

        A resumed campaign flies on with the ``settings`` given (the same scenario, seed and link);
        without them (``hil train``), with the ones it recorded.

        Raises:
            RunDirError: ``root`` holds a campaign with other settings, or a broken state file, or
                no campaign when no settings are given.
        """
        state_path = root / STATE_FILE
        if not state_path.exists():
            if settings is None:
                raise RunDirError(f"{root} holds no {STATE_FILE}")
            root.mkdir(parents=True, exist_ok=True)
            state = cls(root, settings)
            state.save()
            return state
        try:
            doc = json.loads(state_path.read_text())
            if doc.get("format_version") not in READABLE_VERSIONS:
                raise RunDirError(f"{state_path}: format_version {doc.get('format_version')!r}, expected one of {READABLE_VERSIONS}")
            saved = CampaignSettings.from_dict(doc["settings"])
        except (OSError, json.JSONDecodeError, KeyError, TypeError, ConfigError) as exc:
            raise RunDirError(f"{state_path}: unreadable campaign state ({exc}); move it away to start over") from exc
        if settings is None:
            settings = saved
        differing = {k for k in IDENTITY if getattr(saved, k) != getattr(settings, k)}
        if differing:
            raise RunDirError(f"{root} holds a campaign with other {', '.join(sorted(differing))}: "
                              f"{ {k: getattr(saved, k) for k in differing} }; use another run directory")
        state = cls(root, settings, doc.get("episodes", []), doc.get("trainings", []), doc.get("pid"))
        if settings != saved or doc.get("format_version") != FORMAT_VERSION:
            state.save()  # the record says what the resumed campaign flies with
        return state

    def save(self) -> None:
        """Write the state atomically (a kill leaves the old or the new file, never half of one)."""
        doc = {"format_version": FORMAT_VERSION, "settings": self.settings.as_dict(), "episodes": self.episodes,
               "trainings": self.trainings, "pid": self.pid}
        tmp = self.root / (STATE_FILE + ".tmp")
        tmp.write_text(dumps(doc))
        os.replace(tmp, self.root / STATE_FILE)


def best_flown(episodes: list[dict[str, Any]], trainings: list[dict[str, Any]]) -> dict[str, Any] | None:
    """The learning dive of the policy that flew best so far, or None before any policy flew.

    A policy that passed its test course ranks first, then by the real cost of its learning dive
    (a dive the envelope cut short ranks after any complete one).
    """
    flown_hashes = {t["policy_hash"] for t in trainings if not t.get("refused")}
    flown = [e for e in episodes if e["controller"] == "policy" and e.get("cost") is not None
             and e.get("policy_hash") in flown_hashes]
    return min(flown, key=lambda e: (not e.get("success"), bool(e.get("aborted")), e["cost"])) if flown else None


def warm_start_iteration(episodes: list[dict[str, Any]], trainings: list[dict[str, Any]], mode: str,
                         iteration: int) -> int:
    """The training whose policy parameters start training ``iteration``'s optimisation.

    ``"last"``: the previous training, PILCO's usual warm start. ``"best"``: the training of
    ``best_flown``'s policy; the previous training when no policy has flown yet. The GP
    hyperparameters always come from the previous fit.
    """
    if mode not in ("best", "last"):
        raise ValueError(f"warm_start must be 'best' or 'last', not {mode!r}")
    best = best_flown(episodes, trainings) if mode == "best" else None
    return iteration - 1 if best is None else int(training_of(trainings, best["policy_hash"])["iteration"])


def training_of(trainings: list[dict[str, Any]], policy_hash: str) -> dict[str, Any]:
    """The training record that produced the policy with this hash."""
    return next(t for t in trainings if t["policy_hash"] == policy_hash)


def dumps(doc: Any) -> str:
    """JSON text of a run's records (numpy arrays and scalars as lists and numbers, paths as text)."""
    return json.dumps(doc, indent=1, default=_jsonable)


def _jsonable(value: Any) -> Any:
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"{type(value).__name__} is not JSON-able")
