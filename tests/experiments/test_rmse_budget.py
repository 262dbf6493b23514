"""`rmse_n` taken apart (backend/experiments/rmse_budget.py): the parts add up to the metric,
and the floor it reports comes from the sensors, as docs/CONTROL.md §5 says."""

from __future__ import annotations

import json
import math

import pytest

from backend.experiments import rmse_budget as rb
from backend.experiments.run import run_fit
from device.sim.patients import get_patient


def test_the_window_parts_add_up_to_each_joints_rmse_n() -> None:
    run = run_fit(get_patient("person3"), rb._favic(), rb.Condition("default").plant_config(0),
                  record=False)
    for j in range(1, 5):
        parts = rb.window_parts(run, j)
        assert parts is not None and len(parts) == len(rb.PART_NAMES)
        assert all(p >= 0.0 for p in parts)
        assert math.sqrt(sum(parts)) == pytest.approx(run.joints[j - 1].rmse_n, rel=1e-9)
        # the joint locks after its first 0.2 s in the band, so every part has samples
        assert parts[0] > 0.0 and parts[3] > 0.0


def test_a_joint_that_never_settled_has_no_parts() -> None:
    run = run_fit(get_patient("person1"), rb._favic(), rb.Condition("default").plant_config(0),
                  record=False)
    run.joint_locked_s[0] = None
    assert rb.window_parts(run, 1) is None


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
