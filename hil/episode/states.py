"""The episode's explicit state machine and its result."""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

from hil.safety.envelope import Intervention
from hil.errors import ExitCode, HilError


class EpisodeState(enum.Enum):
    """Where an episode is. ABORTING can follow any state; every path ends SAFE then DONE."""

    IDLE = "idle"
    PREFLIGHT = "preflight"
    ARMED = "armed"
    RUNNING = "running"
    ENDING = "ending"
    ABORTING = "aborting"
    SAFE = "safe"
    DONE = "done"


ALLOWED: dict[EpisodeState, frozenset[EpisodeState]] = {
    EpisodeState.IDLE: frozenset({EpisodeState.PREFLIGHT, EpisodeState.ABORTING}),
    EpisodeState.PREFLIGHT: frozenset({EpisodeState.ARMED, EpisodeState.DONE, EpisodeState.ABORTING}),
    EpisodeState.ARMED: frozenset({EpisodeState.RUNNING, EpisodeState.ABORTING}),
    EpisodeState.RUNNING: frozenset({EpisodeState.ENDING, EpisodeState.ABORTING}),
    EpisodeState.ENDING: frozenset({EpisodeState.SAFE, EpisodeState.ABORTING}),
    EpisodeState.ABORTING: frozenset({EpisodeState.SAFE}),
    EpisodeState.SAFE: frozenset({EpisodeState.DONE}),
    EpisodeState.DONE: frozenset(),
}


class Outcome(enum.Enum):
    """How an episode ended."""

    COMPLETED = "completed"  # the controller finished its task
    TIMED_OUT = "timed_out"  # the planned episode duration ran out (not an envelope breach)
    ABORTED = "aborted"  # the envelope, a crash or a lost link ended it
    CANCELLED = "cancelled"  # the operator (Ctrl-C) or the caller cancelled it
    PREFLIGHT_FAILED = "preflight_failed"  # never armed


class EpisodeError(HilError):
    """Base of the episode manager's errors."""


class PreflightError(EpisodeError):
    """A preflight check failed; the vehicle was not armed."""

    exit_code = ExitCode.PREFLIGHT_FAILED


class StateTransitionError(EpisodeError):
    """A transition the state machine does not allow (a bug, never user input)."""


@dataclass
class EpisodeResult:
    """What an episode did.

    Attributes:
        outcome: how it ended.
        reason: one line on why it ended.
        abort: the intervention that aborted it, if one did.
        duration_s: time from the first control tick to the end, s.
        ticks: control ticks run; late_ticks: ticks that woke over half a period late.
        jitter_p50_s, jitter_p99_s: wake-up lateness percentiles, s (0 in virtual time).
        events: every envelope intervention, in order.
        safe_commanded: True once the safe command went out (or could not, see reason).
        trajectory: rows of [t, x, y, z, phi, theta, psi, u, v, w, p, q, r] (filtered state) per tick.
        clock_start_s: the link clock's reading at episode time 0, s.
        navigation_rejections: readings the navigation filter's innovation gate refused.
    """

    outcome: Outcome
    reason: str
    abort: Intervention | None = None
    duration_s: float = 0.0
    ticks: int = 0
    late_ticks: int = 0
    jitter_p50_s: float = 0.0
    jitter_p99_s: float = 0.0
    events: list[Intervention] = field(default_factory=list)
    safe_commanded: bool = False
    trajectory: list[list[float]] = field(default_factory=list)
    clock_start_s: float = 0.0
    navigation_rejections: int = 0
