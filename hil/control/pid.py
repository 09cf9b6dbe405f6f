"""A discrete PID with output limits, clamping anti-windup and a choice of derivative source."""

from __future__ import annotations

import math
from dataclasses import dataclass

from hil.control.errors import ControllerConfigError, ControlTimeError


@dataclass(frozen=True, slots=True)
class PidGains:
    """Gains and limits of one PID loop (units are those of the loop: output per error unit).

    Attributes:
        kp: proportional gain; ki: integral gain, per s; kd: derivative gain, s.
        out_min, out_max: output limits (the feed-forward is included before clipping).
        d_filter_s: time constant of the first-order filter on a finite-difference derivative, s
            (0: unfiltered). Not applied to a measured rate.

    Raises:
        ControllerConfigError: negative gains, non-finite values or out_min >= out_max.
    """

    kp: float
    ki: float = 0.0
    kd: float = 0.0
    out_min: float = -math.inf
    out_max: float = math.inf
    d_filter_s: float = 0.0

    def __post_init__(self) -> None:
        for name in ("kp", "ki", "kd", "d_filter_s"):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0.0:
                raise ControllerConfigError(f"PID {name} must be finite and >= 0, got {value!r}")
        if math.isnan(self.out_min) or math.isnan(self.out_max) or not self.out_min < self.out_max:
            raise ControllerConfigError(f"PID needs out_min < out_max, got {self.out_min}, {self.out_max}")


class Pid:
    """u = clip(ff + kp e + ki int(e) + D, out_min, out_max).

    The derivative term D is, in order of preference: ``-kd * rate`` when the caller passes the
    measured rate of the controlled variable (gyro rates: no differentiation noise, no kick);
    ``-kd * d(measurement)/dt`` when a measurement is passed (derivative on measurement, no kick
    on set-point steps); else ``kd * d(error)/dt``. Finite differences are low-pass filtered
    with ``d_filter_s``; the first step has no finite-difference derivative.

    With ``angular=True`` the finite differences are wrapped, so an angle error crossing +-pi
    does not kick the derivative.

    Anti-windup by clamping: the integral is not advanced on a step whose output is saturated
    when the error would drive it further into saturation.
    """

    def __init__(self, gains: PidGains, *, angular: bool = False) -> None:
        self.gains = gains
        self.angular = angular  # wrap finite differences to (-pi, pi]: the signal is an angle
        self.reset()

    def reset(self) -> None:
        """Zero the integral, the derivative memory and the logged terms."""
        self.integral = 0.0
        self._prev: float | None = None
        self._d_filtered = 0.0
        self.last = {"p": 0.0, "i": 0.0, "d": 0.0, "ff": 0.0, "out": 0.0, "saturated": 0.0}

    def update(
        self,
        error: float,
        dt: float,
        *,
        rate: float | None = None,
        measurement: float | None = None,
        feedforward: float = 0.0,
    ) -> float:
        """One step: error in loop units, dt in s; returns the clipped output.

        Args:
            error: set-point minus measurement.
            dt: time since the previous step, s (> 0).
            rate: measured time derivative of the controlled variable (keyword only).
            measurement: the controlled variable, for derivative on measurement.
            feedforward: added before clipping.

        Raises:
            ControlTimeError: dt not finite and positive.
        """
        if not (math.isfinite(dt) and dt > 0.0):
            raise ControlTimeError(f"PID dt must be finite and > 0, got {dt!r}")
        g = self.gains
        d_term = 0.0
        if rate is not None:
            d_term = -g.kd * rate
        elif g.kd > 0.0:
            signal = measurement if measurement is not None else error
            sign = -1.0 if measurement is not None else 1.0
            if self._prev is not None:
                step = signal - self._prev
                if self.angular:
                    step = math.remainder(step, 2.0 * math.pi)
                raw = step / dt
                alpha = dt / (g.d_filter_s + dt)
                self._d_filtered += alpha * (raw - self._d_filtered)
            self._prev = signal
            d_term = sign * g.kd * self._d_filtered
        p_term = g.kp * error
        candidate = self.integral + error * dt
        unclipped = feedforward + p_term + g.ki * candidate + d_term
        pushes_up = unclipped > g.out_max and error > 0.0
        pushes_down = unclipped < g.out_min and error < 0.0
        if not (pushes_up or pushes_down):
            self.integral = candidate
        raw_out = feedforward + p_term + g.ki * self.integral + d_term
        out = min(max(raw_out, g.out_min), g.out_max)
        self.last = {
            "p": p_term,
            "i": g.ki * self.integral,
            "d": d_term,
            "ff": feedforward,
            "out": out,
            "saturated": float(out != raw_out),
        }
        return out
