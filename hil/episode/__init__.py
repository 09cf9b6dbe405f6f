"""Episodes: the asynchronous manager that runs one dive from preflight to the safe state."""

from hil.episode.manager import EpisodeManager, TickInfo
from hil.episode.states import EpisodeError, EpisodeResult, EpisodeState, Outcome, PreflightError

__all__ = ["EpisodeError", "EpisodeManager", "EpisodeResult", "EpisodeState", "Outcome", "PreflightError", "TickInfo"]
