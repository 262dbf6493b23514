"""`rmse_n` taken apart (backend/experiments/rmse_budget.py): the parts add up to the metric,
and the floor it reports comes from the sensors, as docs/CONTROL.md §5 says."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from backend.control.metrics import joint_metrics
from backend.experiments import rmse_budget as rb
from backend.experiments.run import STEADY_WINDOW_MIN_S, FitRun, run_fit
from device.sim.patients import get_patient


def _default_run(patient: str) -> FitRun:
    return run_fit(get_patient(patient), rb._favic(), rb.Condition("default").plant_config(0),
                   record=False)


def test_the_window_parts_add_up_to_each_joints_rmse_n() -> None:
    run = _default_run("person3")
    for j in range(1, 5):
        parts = rb.window_parts(run, j)
        assert parts is not None and len(parts) == len(rb.PART_NAMES)
        assert math.sqrt(sum(parts)) == pytest.approx(run.joints[j - 1].rmse_n, rel=1e-9)


def test_the_parts_are_cut_where_they_say() -> None:
    # rebuilt by sample index: 20 samples (0.1 s at 5 ms), 20 more, then up to the lock, then
    # the rest of the window, which ends steady_window_s after it starts
    run = _default_run("person1")
    for j in range(1, 5):
        m = run.joints[j - 1]
        lock = run.joint_locked_s[j - 1]
        assert lock is not None
        i0 = int(np.argmin(np.abs(run.t_s - m.steady_start_s)))
        i_end = int(np.argmin(np.abs(run.t_s - (m.steady_start_s + m.steady_window_s)))) + 1
        i_lock = int(np.argmin(np.abs(run.t_s - lock)))
        assert i0 + 40 < i_lock < i_end  # each part holds samples
        sq = (run.joint_true_force(j) - rb.TARGET_N) ** 2
        n = i_end - i0
        expected = [sq[i0:i0 + 20].sum() / n, sq[i0 + 20:i0 + 40].sum() / n,
                    sq[i0 + 40:i_lock].sum() / n, sq[i_lock:i_end].sum() / n]
        assert rb.window_parts(run, j) == pytest.approx(expected, rel=1e-12)


def test_a_joint_that_never_settled_has_no_parts_and_one_never_locked_runs_to_the_end() -> None:
    run = _default_run("person1")
    m = run.joints[0]
    run.joints[0] = dataclasses.replace(m, steady_start_s=math.nan, rmse_n=math.nan)
    assert rb.window_parts(run, 1) is None
    # settled but never locked (a fit that aborted): the window runs to the end of the record,
    # as run_fit's metrics take it
    run = _default_run("person1")
    j = 2
    run.joint_locked_s[j - 1] = None
    t, f = run.t_s, run.joint_true_force(j)
    start = run.joint_start_s[j - 1]
    assert start is not None
    m = joint_metrics(t, f, rb.TARGET_N, start, float(t[-1]),
                      min_steady_window_s=STEADY_WINDOW_MIN_S)
    run.joints[j - 1] = m  # what run_fit records for a joint that never locked
    parts = rb.window_parts(run, j)
    assert parts is not None
    assert math.sqrt(sum(parts)) == pytest.approx(m.rmse_n, rel=1e-9)


def test_no_joints_give_empty_figures_not_a_crash() -> None:
    assert rb._window_summary(np.asarray([]))["rmse_n_mean"] is None
    assert rb._floor_summary([])["rms_n"] is None


def test_the_floor_is_the_sensors_and_breathing_not_the_law() -> None:
    # one patient, the two ends of the floor table: the regulated law itself tracks the true
    # force within a few mN; the default sensors' errors and breathing leave several times that
    default, ideal = rb.CONDITIONS[0], rb.CONDITIONS[-1]
    assert ideal.noise_rms_n == 0.0 and not (ideal.breathing or ideal.calibration_errors)
    floors = {}
    for cond in (default, ideal):
        run = run_fit(get_patient("person1"), rb.floor_params(), cond.plant_config(0),
                      hold_s=0.5, max_fit_s=30.0, record=False)
        assert run.outcome == "fitted"
        errs = rb.steady_errors(run)
        floors[cond.name] = sum(e[0] for e in errs) / len(errs)
    assert floors[ideal.name] < 0.01
    assert floors[default.name] > 3 * floors[ideal.name]


def test_main_prints_both_tables_and_json_last(capsys: pytest.CaptureFixture[str]) -> None:
    assert rb.main(["--patients", "1", "--workers", "1"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    out = json.loads(lines[-1])
    assert out["patients"] == ["person1"]
    assert set(out["window"]) == {c.name for c in rb.WINDOW_CONDITIONS}
    for window in out["window"].values():
        assert window["joints"] == 4
        assert sum(window["parts_share"].values()) == pytest.approx(1.0)
    assert set(out["floor"]) == {c.name for c in rb.CONDITIONS}
    assert any("floor" in line for line in lines[:-1])


def test_a_bad_patient_count_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        rb.main(["--patients", "11"])
    assert exc.value.code == 2
    assert "--patients must be" in capsys.readouterr().err
