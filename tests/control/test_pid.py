"""Inner position PID: gains, output clamp, anti-windup."""

from backend.control.params import PidParams
from backend.control.pid import PositionPid


def test_proportional_part_uses_kp_in_volts_per_mm():
    pid = PositionPid(PidParams())
    out = pid.update(0.5, 0.005)
    # first sample: no derivative history; integral of one sample is tiny
    assert abs(out - (3.5 * 0.5 + 0.01 * 0.5 * 0.005)) < 1e-9


def test_output_is_clamped_to_the_valve_range():
    pid = PositionPid(PidParams())
    assert pid.update(100.0, 0.005) == 5.0
    assert pid.update(-100.0, 0.005) == -5.0


def test_integral_does_not_wind_up_while_saturated():
    pid = PositionPid(PidParams(ki=10.0))
    for _ in range(1000):
        pid.update(10.0, 0.005)  # saturated the whole time
    # had it integrated, 1000 × 10 mm × 5 ms × 10 = 500 V worth of integral would remain
    out = pid.update(-0.1, 0.005)
    assert out < 0.0


def test_derivative_acts_on_error_change():
    pid = PositionPid(PidParams(kp=0.0, ki=0.0, kd=1.0))
    pid.update(0.0, 0.01)
    assert abs(pid.update(0.01, 0.01) - 1.0) < 1e-9
    pid.reset()
    assert pid.update(1.0, 0.01) == 0.0


def test_a_nan_position_does_not_poison_the_integral():
    pid = PositionPid(PidParams(ki=1.0))
    pid.update(0.2, 0.005)
    assert pid.update(float("nan"), 0.005) == 0.0
    out = pid.update(0.2, 0.005)
    assert out == out and abs(out) < 5.0  # finite again at once
