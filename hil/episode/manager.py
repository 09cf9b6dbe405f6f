"""The asynchronous episode manager: one dive, from preflight to the safe state, at a fixed rate.

The same code runs against a real link on the wall clock and against the in-process SIL plant in
virtual time: it only ever waits through ``link.clock.sleep_until``, which a real link implements
with ``asyncio.sleep`` and the SIL link by advancing the plant.

Per control tick: newest telemetry -> envelope telemetry checks -> navigation filter -> envelope
state checks -> controller -> envelope command limits -> link. Ctrl-C (cancellation), a crash in
the controller and a lost link all end in the safe state, commanded and logged.
"""

from __future__ import annotations

import asyncio
import dataclasses
import gc
import math
import time
from collections.abc import Callable
from typing import Any

from firmware_iface.errors import LinkError
from firmware_iface.link import Link
from firmware_iface.messages import ActuatorCommand, Telemetry
from hil.control.base import Controller
from hil.episode.states import (
    ALLOWED,
    EpisodeResult,
    EpisodeState,
    Outcome,
    PreflightError,
    StateTransitionError,
)
from hil.episode.timing import LoopTimer
from hil.logs.writer import EpisodeLogWriter
from hil.navigation.ekf import NavigationError, NavigationFilter
from hil.navigation.raw import RawNavigator
from hil.navstate import NavState
from hil.safety.envelope import ABORT, CLAMP, RECOVER, Intervention, SafetyEnvelope

_LEVEL = {ABORT: "error", RECOVER: "warning", CLAMP: "info"}
_BOUNDED_S = 5.0  # every wait on the link during arming, disarming and preflight


@dataclasses.dataclass(frozen=True)
class TickInfo:
    """What a live status display gets each tick."""

    t_s: float
    state: NavState
    command: ActuatorCommand
    recovering: bool
    depth_margin_m: float
    episode_state: EpisodeState


class EpisodeManager:
    """Runs one episode of ``controller`` over ``link`` inside ``envelope``.

    Args:
        link: a connected or unconnected link (connected in preflight).
        controller: called once per tick with the filtered state.
        envelope: the safety envelope; nothing reaches the link except through it.
        navigator: the navigation filter.
        rate_hz: control rate, Hz (the paper: 5 or 10).
        duration_s: planned episode length, s (the envelope's max duration still applies).
        log: episode log (None: no log).
        on_tick: called after every tick (live status display).
        position_guess: (north, east) start guess for the filter when no fix has arrived, m.
    """

    def __init__(
        self,
        link: Link,
        controller: Controller,
        envelope: SafetyEnvelope,
        navigator: NavigationFilter | RawNavigator,
        *,
        rate_hz: float,
        duration_s: float,
        log: EpisodeLogWriter | None = None,
        on_tick: Callable[[TickInfo], None] | None = None,
        position_guess: tuple[float, float] = (0.0, 0.0),
    ) -> None:
        if not (math.isfinite(rate_hz) and 0.1 <= rate_hz <= 200):
            raise ValueError(f"control rate must be 0.1..200 Hz, got {rate_hz}")
        if not (math.isfinite(duration_s) and duration_s > 0):
            raise ValueError(f"episode duration must be positive, got {duration_s}")
        self.link, self.controller, self.envelope, self.navigator = link, controller, envelope, navigator
        self.period_s = 1.0 / rate_hz
        self.duration_s = duration_s
        self.log = log
        self.on_tick = on_tick
        self.position_guess = position_guess
        self.state = EpisodeState.IDLE
        self.timer = LoopTimer(self.period_s)
        self.result = EpisodeResult(Outcome.PREFLIGHT_FAILED, "not started")
        # Episode time starts at the first telemetry of preflight; before that (the idle ->
        # preflight step, connecting) it is 0, whatever the link's clock origin is.
        self._t0: float | None = None
        self._armed = False
        self._last_tel: Telemetry | None = None
        self._last_rx = 0.0
        self._offset: float | None = None
        self._t_prev_tick: float | None = None
        self._compute_s = 0.0

    # ----- public --------------------------------------------------------------------------------
    async def run(self) -> EpisodeResult:
        """Run the episode to DONE and return what happened.

        Raises:
            asyncio.CancelledError: re-raised after the safe state was commanded and logged.
        """
        try:
            try:
                await self._preflight()
            except PreflightError as exc:
                self._event(self._now_rel(), "error", "preflight.failed", str(exc), {})
                self.result = EpisodeResult(Outcome.PREFLIGHT_FAILED, str(exc))
                self._set_state(EpisodeState.DONE)
                return self.result
            await self._arm()
            self._set_state(EpisodeState.RUNNING)
            outcome, reason, abort = await self._control_loop()
        except asyncio.CancelledError:
            self.result.outcome, self.result.reason = Outcome.CANCELLED, "cancelled by the operator"
            await self._finish_safe(Outcome.CANCELLED, "cancelled by the operator", None, hold=False)
            raise
        except Exception as exc:  # a bug below us must still leave the vehicle safe
            reason = f"internal error: {type(exc).__name__}: {exc}"
            await self._finish_safe(Outcome.ABORTED, reason, None, hold=False)
            raise
        await self._finish_safe(outcome, reason, abort, hold=True)
        return self.result

    # ----- phases --------------------------------------------------------------------------------
    async def _preflight(self) -> None:
        self._set_state(EpisodeState.PREFLIGHT)
        link = self.link
        if not link.health().connected:
            try:
                await link.connect(_BOUNDED_S)
            except LinkError as exc:
                raise PreflightError(f"cannot connect to {link.url}: {exc}") from exc
        # Wait (boundedly) for a first telemetry snapshot; in virtual time each sleep steps the plant.
        deadline = link.clock.now() + _BOUNDED_S
        while link.latest_telemetry is None and link.clock.now() < deadline:
            await link.clock.sleep_until(link.clock.now() + self.period_s)
        telemetry = link.latest_telemetry
        if telemetry is None:
            raise PreflightError(f"no telemetry from {link.url} within {_BOUNDED_S:g} s")
        self._t0 = link.clock.now()
        self._note_telemetry(telemetry, self._t0)
        verdict = self.envelope.check_telemetry(0.0, telemetry, 0.0)
        if verdict is not None:
            raise PreflightError(f"telemetry fails the envelope before arming: {verdict.reason}")
        status = link.status
        if status is not None and status.armed:
            raise PreflightError("the vehicle is already armed by someone else")
        try:
            nav = self.navigator.initialise(0.0, telemetry, self.position_guess)
        except NavigationError as exc:
            raise PreflightError(str(exc)) from exc
        self.envelope.start(0.0, nav)
        breaches = [e for e in self.envelope.check_state(0.0, nav) if e.action == ABORT]
        if breaches:
            raise PreflightError(f"the vehicle starts outside the envelope: {breaches[0].reason}")
        self.envelope.recovering = False
        self.controller.reset()

    async def _arm(self) -> None:
        self._set_state(EpisodeState.ARMED)
        await self.link.arm(_BOUNDED_S)
        self._armed = True
        self._event(0.0, "info", "vehicle.armed", f"armed over {self.link.url}", {})

    async def _control_loop(self) -> tuple[Outcome, str, Intervention | None]:
        clock, period = self.link.clock, self.period_s
        # Everything allocated so far (modules, models, the link) lives for the whole dive: moving
        # it out of the collector's reach keeps full collections, and so tick jitter, short.
        gc.collect()
        gc.freeze()
        try:
            return await self._ticks()
        finally:
            gc.unfreeze()  # a campaign flies many dives in one process: let the next one start clean

    async def _ticks(self) -> tuple[Outcome, str, Intervention | None]:
        clock, period = self.link.clock, self.period_s
        t0 = self._t0 = self.result.clock_start_s = clock.now()
        k = 0
        while True:
            scheduled = t0 + k * period
            await clock.sleep_until(scheduled)
            now = clock.now()
            lateness = max(0.0, now - scheduled)
            self.timer.record(lateness)
            if lateness > period:
                # Missed whole periods: skip them instead of bursting to catch up.
                skipped = int(lateness // period)
                self.timer.skipped_ticks += skipped
                k += skipped
            t = now - t0
            started = time.perf_counter()
            outcome = await self._tick(t, lateness)
            self._compute_s = time.perf_counter() - started
            self.result.ticks += 1
            if outcome is not None:
                return outcome
            if t + period > self.duration_s - 1e-9:
                return Outcome.TIMED_OUT, f"planned duration {self.duration_s:g} s reached", None
            k += 1

    async def _tick(self, t: float, lateness: float) -> tuple[Outcome, str, Intervention | None] | None:
        link, envelope = self.link, self.envelope
        telemetry = link.latest_telemetry
        fresh = telemetry is not None and telemetry is not self._last_tel
        now = link.clock.now()
        if fresh:
            self._note_telemetry(telemetry, now)  # type: ignore[arg-type]
            if self.log is not None:
                self.log.telemetry_raw(t, telemetry)  # type: ignore[arg-type]
        latency = self._latency(now, telemetry)
        verdict = envelope.check_telemetry(t, telemetry, latency)
        if verdict is not None:
            return self._aborting(verdict)
        status = link.status
        if status is not None and self._armed and not status.armed:
            return self._aborting(Intervention(t, ABORT, "vehicle.disarmed", "the vehicle disarmed itself", {}))
        nav = self.navigator.update(t, telemetry if fresh else None)
        for rejected in self.navigator.take_rejections():
            self.result.navigation_rejections += 1
            self._event(t, "warning", "navigation.rejected",
                        f"{rejected.group} reading refused by the innovation gate", dataclasses.asdict(rejected))
        unhealthy = self.navigator.unhealthy_reason
        if unhealthy is not None:
            return self._aborting(Intervention(t, ABORT, "navigation.unhealthy", unhealthy,
                                               {"rejections": dict(getattr(self.navigator, "rejections", {}))}))
        for event in envelope.check_state(t, nav, telemetry if fresh else None):
            self._log_intervention(event)
            if event.action == ABORT:
                return self._aborting(event)
        try:
            requested = self.controller(t, nav)
            if not isinstance(requested, ActuatorCommand):
                raise TypeError(f"controller returned {type(requested).__name__}, not an ActuatorCommand")
        except Exception as exc:
            return self._aborting(Intervention(t, ABORT, "controller.crash", f"controller raised {type(exc).__name__}: {exc}", {}))
        command, events = envelope.limit_command(t, requested)
        for event in events:
            self._log_intervention(event)
        try:
            await link.send_command(command)
        except LinkError as exc:
            return self._aborting(Intervention(t, ABORT, "link.lost", f"cannot send to the vehicle: {exc}", {}))
        self._record(t, nav, requested, command, lateness)
        if self.controller.done:
            return Outcome.COMPLETED, "the controller completed its task", None
        return None

    async def _finish_safe(self, outcome: Outcome, reason: str, abort: Intervention | None, *, hold: bool) -> None:
        """Command the safe state, hold it (logging telemetry), disarm; never raises LinkError."""
        if self.state is EpisodeState.DONE:
            return
        if outcome is Outcome.COMPLETED or outcome is Outcome.TIMED_OUT:
            self._set_state(EpisodeState.ENDING)
        elif self.state is not EpisodeState.ABORTING:
            self._set_state(EpisodeState.ABORTING)
        t = self._now_rel()
        level = "info" if outcome in (Outcome.COMPLETED, Outcome.TIMED_OUT) else "error"
        self._event(t, level, f"episode.{outcome.value}", reason, {})
        self.result.outcome, self.result.reason, self.result.abort = outcome, reason, abort
        self.result.duration_s = t
        self._set_state(EpisodeState.SAFE)
        safe = self.envelope.safe_command(t)
        cancelled = False
        try:
            await asyncio.wait_for(self.link.send_command(safe), _BOUNDED_S)
            self.result.safe_commanded = True
            self._event(t, "warning" if level == "error" else "info", "safe.commanded",
                        f"propeller off, rudder centred, elevator {math.degrees(safe.elevator_rad):.0f} deg "
                        "(nose up)", dataclasses.asdict(safe))
            if self.log is not None:
                self.log.command_applied(t, safe)
            if hold and self._armed:
                try:
                    await self._hold_safe(safe)
                except asyncio.CancelledError:
                    # Cancelled while holding: the safe command is out; still disarm, then re-raise.
                    cancelled = True
        except (LinkError, TimeoutError) as exc:
            self._event(t, "error", "safe.unsent",
                        f"safe command not delivered ({exc}); the vehicle's deadman stops the propeller", {})
        if self._armed:
            try:
                await self.link.disarm(_BOUNDED_S)
                self._event(self._now_rel(), "info", "vehicle.disarmed", "disarmed", {})
            except (LinkError, TimeoutError) as exc:
                self._event(self._now_rel(), "error", "vehicle.disarm_failed", str(exc), {})
            self._armed = False
        self.result.late_ticks = self.timer.late_ticks
        self.result.jitter_p50_s = self.timer.percentile(50)
        self.result.jitter_p99_s = self.timer.percentile(99)
        self._set_state(EpisodeState.DONE)
        if cancelled:
            raise asyncio.CancelledError

    async def _hold_safe(self, safe: ActuatorCommand) -> None:
        # Keep sending the safe command so the vehicle's deadman does not trip, and keep logging.
        clock = self.link.clock
        end = clock.now() + self.envelope.config.safe_hold_s
        while clock.now() < end - 1e-9:
            await clock.sleep_until(min(end, clock.now() + self.period_s))
            t = self._now_rel()
            telemetry = self.link.latest_telemetry
            if telemetry is not None and telemetry is not self._last_tel:
                self._note_telemetry(telemetry, clock.now())
                if self.log is not None:
                    self.log.telemetry_raw(t, telemetry)
            await self.link.send_command(dataclasses.replace(safe, time_s=t))

    # ----- helpers -------------------------------------------------------------------------------
    def _aborting(self, event: Intervention) -> tuple[Outcome, str, Intervention]:
        self._set_state(EpisodeState.ABORTING)
        if event not in self.result.events:
            self._log_intervention(event)
        return Outcome.ABORTED, event.reason, event

    def _note_telemetry(self, telemetry: Telemetry, now: float) -> None:
        self._last_tel, self._last_rx = telemetry, now
        sample = now - telemetry.time_s
        self._offset = sample if self._offset is None else min(self._offset, sample)

    def _latency(self, now: float, telemetry: Telemetry | None) -> float:
        """Age of the newest snapshot: since it arrived, or how late its own time stamp says it is.

        The vehicle's clock differs from ours by an unknown offset; the smallest offset seen is the
        estimate, so a snapshot that arrives late (a delay fault, a congested link) shows as late.
        """
        if telemetry is None:
            return math.inf
        age = now - self._last_rx
        late = (now - telemetry.time_s) - (self._offset if self._offset is not None else 0.0)
        return max(age, late)

    def _record(self, t: float, nav: NavState, requested: ActuatorCommand, command: ActuatorCommand, lateness: float) -> None:
        self.result.trajectory.append([t, *nav.to_array().tolist()])
        if self.log is not None:
            log = self.log
            state = dict(zip(NavState.FIELDS, nav.to_array().tolist()))
            log.telemetry_filtered(t, state)
            log.pose(t, nav.x, nav.y, nav.z, nav.phi, nav.theta, nav.psi)
            log.command_requested(t, requested)
            log.command_applied(t, command)
            internals: dict[str, Any] = dict(self.controller.internals())
            log.controller_internals(t, internals)
            log.loop_timing(t, {"period_s": t - self._t_prev_tick if self._t_prev_tick is not None else self.period_s,
                                # compute_s is the previous tick's: this one is still running.
                                "jitter_s": lateness, "compute_s": self._compute_s, "overruns": self.timer.late_ticks})
            self._t_prev_tick = t
            if self.result.ticks % max(1, int(round(1.0 / self.period_s))) == 0:
                health = self.link.health()
                log.link_health(t, dataclasses.asdict(health))
                if self.link.status is not None:
                    log.vehicle_status(t, self.link.status)
        if self.on_tick is not None:
            margin = self.envelope.config.hard_max_depth_m - nav.z
            self.on_tick(TickInfo(t, nav, command, self.envelope.recovering, margin, self.state))

    def _log_intervention(self, event: Intervention) -> None:
        self.result.events.append(event)
        self._event(event.t_s, _LEVEL.get(event.action, "info"), f"envelope.{event.limit}", event.reason,
                    {"action": event.action, **event.values})

    def _event(self, t: float, level: str, name: str, message: str, values: dict[str, Any]) -> None:
        if self.log is not None:
            self.log.event(max(t, 0.0), level, name, message, values)

    def _now_rel(self) -> float:
        if self._t0 is None:
            return 0.0
        try:
            return max(0.0, self.link.clock.now() - self._t0)
        except RuntimeError:  # no running loop (never the case inside run())
            return 0.0

    def _set_state(self, new: EpisodeState) -> None:
        if new is self.state:
            return
        if new not in ALLOWED[self.state]:
            raise StateTransitionError(f"episode cannot go from {self.state.value} to {new.value}")
        old, self.state = self.state, new
        self._event(self._now_rel(), "debug", "episode.state", f"{old.value} -> {new.value}", {"from": old.value, "to": new.value})
