"""PID: proportional sign, integral with explicit dt, limits, anti-windup, derivative sources."""

from __future__ import annotations

import math

import pytest

from hil.control import ControllerConfigError, ControlTimeError, Pid, PidGains


def test_proportional_sign_and_feedforward() -> None:
    pid = Pid(PidGains(kp=2.0))
    assert pid.update(0.5, 0.1) == pytest.approx(1.0)
    assert pid.update(-0.5, 0.1) == pytest.approx(-1.0)
    assert pid.update(0.0, 0.1, feedforward=3.0) == pytest.approx(3.0)


def test_integral_uses_the_explicit_dt() -> None:
    a, b = Pid(PidGains(kp=0.0, ki=1.0)), Pid(PidGains(kp=0.0, ki=1.0))
    for _ in range(10):
        out_a = a.update(1.0, 0.1)
    for _ in range(20):
        out_b = b.update(1.0, 0.05)
    assert out_a == pytest.approx(1.0) and out_b == pytest.approx(1.0)


def test_output_limits() -> None:
    pid = Pid(PidGains(kp=10.0, out_min=-1.0, out_max=2.0))
    assert pid.update(5.0, 0.1) == 2.0
    assert pid.update(-5.0, 0.1) == -1.0
    assert pid.last["saturated"] == 1.0


def test_anti_windup_releases_saturation_at_once() -> None:
    gains = PidGains(kp=1.0, ki=1.0, out_min=-1.0, out_max=1.0)
    pid = Pid(gains)
    for _ in range(100):  # 10 s pinned at the upper limit
        assert pid.update(5.0, 0.1) == 1.0
    assert pid.integral < 1.5  # a naive integrator would hold 50
    out = pid.update(-0.5, 0.1)
    assert out < 1.0  # leaves saturation on the first reversed step
    # An unsaturated integrator keeps integrating normally.
    free = Pid(PidGains(kp=0.0, ki=1.0, out_min=-10.0, out_max=10.0))
    for _ in range(50):
        free.update(1.0, 0.1)
    assert free.integral == pytest.approx(5.0)


def test_integral_may_unwind_while_saturated() -> None:
    pid = Pid(PidGains(kp=10.0, ki=1.0, out_min=-1.0, out_max=1.0))
    pid.integral = 3.0
    pid.update(-0.05, 0.1)  # saturated low by kp e, but the error drives it down: integrate
    assert pid.integral == pytest.approx(3.0 - 0.005)


def test_derivative_on_measurement_does_not_kick_on_setpoint_steps() -> None:
    on_meas = Pid(PidGains(kp=0.0, kd=1.0))
    on_err = Pid(PidGains(kp=0.0, kd=1.0))
    on_meas.update(0.0, 0.1, measurement=0.0)
    on_err.update(0.0, 0.1)
    assert on_meas.update(1.0, 0.1, measurement=0.0) == 0.0  # set-point stepped, measurement still
    assert on_err.update(1.0, 0.1) == pytest.approx(10.0)
    # Measurement rising by 0.2 in 0.1 s: D = -kd * 2.
    assert on_meas.update(0.8, 0.1, measurement=0.2) == pytest.approx(-2.0)


def test_measured_rate_is_used_directly() -> None:
    pid = Pid(PidGains(kp=1.0, kd=0.5))
    assert pid.update(0.2, 0.1, rate=0.4) == pytest.approx(0.2 - 0.2)


def test_derivative_filter_smooths_a_step() -> None:
    raw, filt = Pid(PidGains(kp=0.0, kd=1.0)), Pid(PidGains(kp=0.0, kd=1.0, d_filter_s=0.9))
    for pid in (raw, filt):
        pid.update(0.0, 0.1, measurement=0.0)
    assert filt.update(0.0, 0.1, measurement=1.0) == pytest.approx(-1.0)  # alpha = 0.1 of -10
    assert raw.update(0.0, 0.1, measurement=1.0) == pytest.approx(-10.0)


def test_angular_derivative_does_not_spike_across_pi() -> None:
    pid = Pid(PidGains(kp=0.0, kd=1.0), angular=True)
    pid.update(math.pi - 0.01, 0.1)
    assert abs(pid.update(-math.pi + 0.01, 0.1)) == pytest.approx(0.2)


def test_reset_clears_state() -> None:
    pid = Pid(PidGains(kp=0.0, ki=1.0, kd=1.0))
    pid.update(1.0, 0.1)
    pid.update(2.0, 0.1)
    pid.reset()
    assert pid.integral == 0.0
    assert pid.update(1.0, 0.1) == pytest.approx(0.1)  # no derivative on the first step after reset


@pytest.mark.parametrize("dt", [0.0, -0.1, math.nan, math.inf])
def test_bad_dt_raises(dt: float) -> None:
    with pytest.raises(ControlTimeError):
        Pid(PidGains(kp=1.0)).update(1.0, dt)


@pytest.mark.parametrize(
    "kwargs", [{"kp": -1.0}, {"kp": 1.0, "ki": math.nan}, {"kp": 1.0, "out_min": 1.0, "out_max": 1.0}]
)
def test_bad_gains_raise(kwargs: dict) -> None:
    with pytest.raises(ControllerConfigError):
        PidGains(**kwargs)
