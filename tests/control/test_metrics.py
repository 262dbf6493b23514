"""Fit metrics against synthetic force records with hand-computed answers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from backend.control.metrics import (
    JointMetrics,
    Summary,
    hold_metrics,
    joint_metrics,
    summarise,
)

DT_S = 0.01
TARGET_N = 6.0


def times(duration_s: float, dt_s: float = DT_S) -> np.ndarray:
    """Sample times n·dt over [0, duration_s]."""
    return np.arange(round(duration_s / dt_s) + 1) * dt_s


def approx(x: float) -> object:
    return pytest.approx(x, abs=1e-9)


def assert_steady_nan(m: JointMetrics) -> None:
    for name in ("steady_start_s", "settling_time_s", "rmse_n", "steady_window_s"):
        assert math.isnan(getattr(m, name)), name


# --- step ----------------------------------------------------------------------------------------
def test_step_is_instant_contact_and_settling() -> None:
    t = times(3.0)
    f = np.where(t >= 0.5 - 1e-9, TARGET_N, 0.0)
    m = joint_metrics(t, f, TARGET_N, move_start_s=0.2, end_s=2.5)
    assert m.contacted
    assert m.contact_s == approx(0.5)
    assert m.time_to_contact_s == approx(0.3)
    assert m.steady_start_s == approx(0.5)
    assert m.settling_time_s == approx(0.0)
    assert m.rmse_n == approx(0.0)
    assert m.rmse_contact_n == approx(0.0)
    assert m.f_ss_n == approx(6.0)
    assert m.f_max_n == approx(6.0)
    assert m.overshoot_pct == approx(0.0)
    assert m.peak_n == approx(6.0)
    assert m.fit_time_s == approx(2.3)
    assert m.steady_window_s == approx(2.0)


def test_step_with_spike_gives_known_overshoot_and_rmse() -> None:
    t = times(3.0)
    f = np.where(t >= 0.5 - 1e-9, TARGET_N, 0.0)
    f[50:60] = 7.2  # 0.50 … 0.59 s: 20 % above the target
    m = joint_metrics(t, f, TARGET_N, move_start_s=0.0, end_s=2.5)
    assert m.contact_s == approx(0.5)
    assert m.f_max_n == approx(7.2)
    assert m.overshoot_pct == approx(20.0)
    assert m.steady_start_s == approx(0.6)
    assert m.settling_time_s == approx(0.1)
    assert m.rmse_n == approx(0.0)
    # [0.5, 2.5] holds 201 samples, 10 of them 1.2 N off
    assert m.rmse_contact_n == approx(math.sqrt(10 * 1.2**2 / 201))


# --- first-order responses -----------------------------------------------------------------------
def test_first_order_rise_contact_settling_and_no_overshoot() -> None:
    tau_s, t0_s = 0.1, 0.3
    t = times(4.0, 0.005)
    f = np.where(t > t0_s, TARGET_N * (1.0 - np.exp(-(t - t0_s) / tau_s)), 0.0)
    m = joint_metrics(t, f, TARGET_N, move_start_s=0.0, end_s=4.0)
    # contact: first sample with 6(1 − e^(−x/τ)) > 0.15 → x > −τ·ln(1 − 0.025)
    x_contact = -tau_s * math.log(1.0 - 0.15 / TARGET_N)
    expect_contact = math.ceil((t0_s + x_contact) / 0.005) * 0.005
    assert m.contact_s == approx(expect_contact)
    # band: 6·e^(−x/τ) ≤ 0.12 → x ≥ τ·ln 50, and it stays in band from there on
    expect_steady = math.ceil((t0_s + tau_s * math.log(50.0)) / 0.005) * 0.005
    assert m.steady_start_s == approx(expect_steady)
    assert m.settling_time_s == approx(expect_steady - expect_contact)
    assert m.overshoot_pct == pytest.approx(0.0, abs=1e-6)
    assert m.f_ss_n == pytest.approx(TARGET_N, abs=1e-6)
    assert m.rmse_n <= 0.12


def test_first_order_decay_from_known_peak() -> None:
    """Linear rise to 7.5 N at 0.5 s, then 6 + 1.5·e^(−(t−0.5)/τ): overshoot 25 %."""
    tau_s, tp_s = 0.05, 0.5
    t = times(3.0)
    rise = 7.5 * (t - 0.2) / (tp_s - 0.2)
    f = np.where(t < 0.2, 0.0, np.where(t <= tp_s, rise, 6.0 + 1.5 * np.exp(-(t - tp_s) / tau_s)))
    m = joint_metrics(t, f, TARGET_N, move_start_s=0.0, end_s=3.0)
    assert m.contact_s == approx(0.21)  # 7.5·0.01/0.3 = 0.25 N > 0.15 N
    assert m.f_max_n == approx(7.5)
    assert m.f_ss_n == pytest.approx(6.0, abs=1e-12)
    assert m.overshoot_pct == pytest.approx(25.0, abs=1e-9)
    # band: 1.5·e^(−x/τ) ≤ 0.12 → x ≥ τ·ln 12.5 = 0.1263 s → first sample 0.63 s
    assert m.steady_start_s == approx(0.63)
    assert m.settling_time_s == approx(0.42)


# --- ramps ---------------------------------------------------------------------------------------
def test_noise_free_ramp_to_target() -> None:
    slope_n_s, t0_s = 10.0, 0.5
    t = times(3.0)
    f = np.clip(slope_n_s * (t - t0_s), 0.0, TARGET_N)
    m = joint_metrics(t, f, TARGET_N, move_start_s=0.4, end_s=2.0)
    assert m.contact_s == approx(0.52)  # 0.1 N at 0.51 s, 0.2 N at 0.52 s
    assert m.time_to_contact_s == approx(0.12)
    assert m.steady_start_s == approx(1.09)  # 5.9 N ≥ 5.88 N
    assert m.settling_time_s == approx(0.57)
    n_steady = 92  # 1.09 … 2.00 s
    assert m.rmse_n == approx(math.sqrt(0.1**2 / n_steady))
    assert m.overshoot_pct == approx(0.0)
    assert m.peak_n == approx(6.0)
    assert m.steady_window_s == approx(0.91)


def test_ramp_that_stops_below_the_band_never_settles() -> None:
    t = times(3.0)
    f = np.clip(10.0 * (t - 0.5), 0.0, 5.0)
    m = joint_metrics(t, f, TARGET_N, move_start_s=0.0, end_s=3.0)
    assert m.contacted
    assert_steady_nan(m)
    assert m.f_ss_n == approx(5.0)
    assert m.overshoot_pct == approx(0.0)
    assert m.rmse_contact_n > 1.0


# --- no contact, never settles -------------------------------------------------------------------
def test_no_contact_gives_nan_contact_fields_and_none_in_dict() -> None:
    t = times(2.0)
    f = np.full_like(t, 0.1)
    f[[30, 60, 61]] = 1.0  # one and two samples above the threshold are not a contact
    m = joint_metrics(t, f, TARGET_N, move_start_s=0.0, end_s=2.0)
    assert not m.contacted
    for name in (
        "contact_s",
        "time_to_contact_s",
        "rmse_contact_n",
        "f_max_n",
        "overshoot_pct",
    ):
        assert math.isnan(getattr(m, name)), name
    assert_steady_nan(m)
    assert m.peak_n == approx(1.0)
    assert m.fit_time_s == approx(2.0)
    d = m.as_dict()
    assert d["contacted"] is False
    assert d["contact_s"] is None and d["rmse_n"] is None
    assert d["peak_n"] == pytest.approx(1.0)
    assert all(v is None or type(v) in (float, bool) for v in d.values())


def test_contact_needs_three_samples_and_ignores_before_move_start() -> None:
    t = times(2.0)
    f = np.zeros_like(t)
    f[5:20] = 2.0  # touching before the joint moved: not this joint's contact
    f[30] = 1.0  # single spike
    f[40:42] = 1.0  # two samples
    f[50:] = TARGET_N
    m = joint_metrics(t, f, TARGET_N, move_start_s=0.25, end_s=2.0)
    assert m.contact_s == approx(0.5)


def test_oscillation_never_settles() -> None:
    t = times(3.0)
    f = TARGET_N + 0.5 * np.sin(2.0 * np.pi * 2.0 * t)
    m = joint_metrics(t, f, TARGET_N, move_start_s=0.0, end_s=3.0)
    assert m.contacted and m.contact_s == approx(0.0)
    assert_steady_nan(m)
    assert m.rmse_contact_n == pytest.approx(0.5 / math.sqrt(2.0), rel=1e-2)


# --- window edges --------------------------------------------------------------------------------
def test_band_held_exactly_to_end_counts_shorter_does_not() -> None:
    t = times(3.0)
    f = np.full_like(t, 5.0)
    f[180:] = TARGET_N  # in band from 1.80 s
    exact = joint_metrics(t, f, TARGET_N, move_start_s=0.0, end_s=2.0)
    assert exact.steady_start_s == approx(1.8)
    assert exact.steady_window_s == approx(0.2)
    assert exact.rmse_n == approx(0.0)
    short = joint_metrics(t, f, TARGET_N, move_start_s=0.0, end_s=1.99)
    assert_steady_nan(short)


def test_one_bad_sample_at_the_hold_edge_delays_settling() -> None:
    t = times(3.0)
    f = np.full_like(t, TARGET_N)
    f[:10] = 0.0
    f[30] = 5.0  # out of band at 0.30 s: any hold starting ≤ 0.30 contains it
    m = joint_metrics(t, f, TARGET_N, move_start_s=0.0, end_s=2.0)
    assert m.contact_s == approx(0.1)
    assert m.steady_start_s == approx(0.31)


def test_samples_after_end_are_ignored_and_ss_window_is_closed() -> None:
    t = times(3.0)
    f = np.where(t >= 0.2 - 1e-9, TARGET_N, 0.0)
    f[150] = 6.05  # exactly at end − ss_window (1.5 s): inside F_ss's window
    f[149] = 6.10  # just before it: outside
    f[201:] = 11.0  # after end_s = 2.0
    m = joint_metrics(t, f, TARGET_N, move_start_s=0.0, end_s=2.0)
    assert m.f_ss_n == approx((50 * 6.0 + 6.05) / 51)
    assert m.f_max_n == approx(6.10)
    assert m.peak_n == approx(6.10)


def test_overshoot_is_floored_at_zero_when_f_ss_exceeds_f_max() -> None:
    t = times(2.0)
    f = np.zeros_like(t)
    f[170:172] = 12.0  # a 2-sample spike in F_ss's window: not a contact
    f[198:] = 0.2  # contact 20 ms before the end
    m = joint_metrics(t, f, TARGET_N, move_start_s=0.0, end_s=2.0)
    assert m.contact_s == approx(1.98) and m.f_max_n == approx(0.2)
    assert m.f_ss_n == approx((2 * 12.0 + 3 * 0.2) / 51) and m.f_ss_n > m.f_max_n
    assert m.overshoot_pct == 0.0


def test_end_at_move_start_is_a_single_sample() -> None:
    t = times(1.0)
    f = np.full_like(t, TARGET_N)
    m = joint_metrics(t, f, TARGET_N, move_start_s=0.5, end_s=0.5)
    assert not m.contacted
    assert m.peak_n == approx(6.0)
    assert m.fit_time_s == 0.0


@pytest.mark.parametrize(
    ("t", "f", "kwargs"),
    [
        ([0.0, 0.1], [1.0], {}),
        ([0.0, 0.0, 0.1], [1.0, 1.0, 1.0], {}),
        ([0.0, 0.1, 0.2], [1.0, math.nan, 1.0], {}),
        ([], [], {}),
        ([0.0, 0.1, 0.2], [1.0, 1.0, 1.0], {"target_n": 0.0}),
        ([0.0, 0.1, 0.2], [1.0, 1.0, 1.0], {"end_s": -1.0}),
    ],
)
def test_bad_input_raises(t: list[float], f: list[float], kwargs: dict[str, float]) -> None:
    args = {"target_n": TARGET_N, "move_start_s": 0.0, "end_s": 0.2} | kwargs
    with pytest.raises(ValueError):
        joint_metrics(t, f, **args)


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.floats(0.0, 12.0), min_size=1, max_size=80),
    st.floats(3.0, 8.0),
    st.integers(0, 79),
)
def test_invariants_on_random_records(values: list[float], target: float, start: int) -> None:
    f = np.array(values)
    t = np.arange(f.size) * 0.005
    start_s = float(t[min(start, f.size - 1)])
    m = joint_metrics(t, f, target, move_start_s=start_s, end_s=float(t[-1]))
    assert m.peak_n >= 0.0
    if m.contacted:
        assert m.f_max_n <= m.peak_n
        assert m.time_to_contact_s >= 0.0
        assert m.overshoot_pct >= 0.0 or math.isnan(m.overshoot_pct)
        assert m.rmse_contact_n >= 0.0
        if not math.isnan(m.steady_start_s):
            assert m.settling_time_s >= 0.0
            assert m.steady_window_s >= 0.2 - 1e-9
            assert m.rmse_n >= 0.0
    else:
        assert math.isnan(m.contact_s) and math.isnan(m.steady_start_s)


# --- hold metrics and summaries ------------------------------------------------------------------
def test_hold_metrics_known_values() -> None:
    t = times(10.0)
    f = np.full_like(t, TARGET_N)
    f[300] = 6.5
    f[400] = 5.2
    f[5] = 11.0  # before the hold
    h = hold_metrics(t, f, TARGET_N, start_s=1.0, end_s=9.0)
    assert h.max_abs_error_n == approx(0.8)
    assert h.min_n == approx(5.2)
    assert h.max_n == approx(6.5)
    assert h.rmse_n == approx(math.sqrt((0.25 + 0.64) / 801))
    assert set(h.as_dict()) == {"max_abs_error_n", "min_n", "max_n", "rmse_n"}


def test_hold_metrics_empty_window_is_nan() -> None:
    t = times(1.0)
    h = hold_metrics(t, np.ones_like(t), TARGET_N, start_s=2.0, end_s=3.0)
    assert all(v is None for v in h.as_dict().values())


def test_summarise_ignores_nan_and_none() -> None:
    s = summarise([1.0, math.nan, 3.0, None, 2.0])
    assert s == Summary(mean=2.0, max=3.0, count=3)
    assert s.as_dict() == {"mean": 2.0, "max": 3.0, "count": 3}


def test_summarise_nothing_finite() -> None:
    s = summarise([math.nan, None])
    assert s.count == 0 and math.isnan(s.mean) and math.isnan(s.max)
    assert summarise([]).as_dict() == {"mean": None, "max": None, "count": 0}
