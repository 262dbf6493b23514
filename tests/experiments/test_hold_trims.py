"""The hold's re-trim rate against its band (backend/experiments/hold_trims.py, docs/CONTROL.md
§2 "Hold"): a wider band re-trims less, and bad arguments are refused with a clear message."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest

from backend.experiments import hold_trims as ht
from backend.experiments.run import FitRun, run_fit
from device.sim.patients import get_patient
from device.sim.plant import PlantConfig


def test_a_wider_band_retrims_less_and_keeps_the_hold_within_0_3_n() -> None:
    narrow, wide = ht.table((0.065, 0.2), 20.0, [get_patient("person2")], workers=1)
    for row in (narrow, wide):
        assert row["fitted"] == 1
        assert row["max_err_first_10_s_n"] <= 0.3  # type: ignore[operator]
    assert narrow["trims_per_min_mean"] > 2 * wide["trims_per_min_mean"]  # type: ignore[operator]
    assert narrow["valve_busy_mean"] > wide["valve_busy_mean"]  # type: ignore[operator]
    assert narrow["rms_err_n_mean"] < wide["rms_err_n_mean"]  # type: ignore[operator]


def test_the_figures_of_one_run_are_what_its_record_says() -> None:
    patient = get_patient("person1")
    r = ht.hold_figures((patient, 0.065, 10.0, 0, 1.0))
    assert r["outcome"] == "fitted"
    # the same run, recomputed from its record
    run = run_fit(patient, ht.params(0.065), PlantConfig(seed=0, start_raised=True), hold_s=10.0)
    assert run.t_fitted_s is not None
    hold = run.t_s >= run.t_fitted_s - 1e-9
    held_s = float(run.t_s[hold][-1] - run.t_s[hold][0])
    assert held_s == pytest.approx(10.0, abs=0.006)
    assert r["trims_per_min"] == pytest.approx(run.trims / held_s * 60.0)
    assert run.trims > 0
    assert r["valve_busy"] == pytest.approx(float(np.mean(run.active[hold] > 0)))
    errs = np.abs(np.stack([run.joint_true_force(j) for j in range(1, 5)]) - 6.0)[:, hold]
    assert r["max_err_n"] == pytest.approx(float(errs.max()))
    assert r["rms_err_n"] == pytest.approx(float(np.sqrt(np.mean(errs**2))))


def test_a_fit_that_vents_during_its_hold_is_counted_out(
        monkeypatch: pytest.MonkeyPatch) -> None:
    # a fit that reached "fitted" and then vented in its hold (3 failed re-trims) has
    # t_fitted_s set but ends "aborted": its vent must not be averaged into the row
    real = ht.run_fit

    def vented(*args: Any, **kwargs: Any) -> FitRun:
        run = real(*args, **kwargs)
        assert run.t_fitted_s is not None
        run.outcome = "aborted"
        return run

    monkeypatch.setattr(ht, "run_fit", vented)
    r = ht.hold_figures((get_patient("person1"), 0.065, 10.0, 0, 1.0))
    assert r == {"patient": "person1", "outcome": "aborted"}
    row = ht.table((0.065,), 10.0, [get_patient("person1")], workers=1)[0]
    assert row["fitted"] == 0 and row["patients"] == 1
    assert row["trims_per_min_mean"] is None and row["max_err_n"] is None


def test_main_prints_the_table_then_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert ht.main(["--bands", "0.1", "--hold-s", "10", "--patients", "1",
                    "--workers", "1"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    out = json.loads(lines[-1])
    assert [r["hold_band_n"] for r in out["rows"]] == [0.1]
    assert out["rows"][0]["fitted"] == 1
    assert lines[0].startswith("FAVIC, 1 patients, 10 s hold")


@pytest.mark.parametrize(("args", "message"), [
    (["--bands", "0.1,abc"], "bands must be numbers"),
    (["--bands", "5"], "hold band 5 N is not allowed"),
    (["--bands", ","], "give at least one band"),
    (["--hold-s", "1"], "--hold-s must be 10"),
    (["--breathing", "-1"], "--breathing must be 0"),
    (["--patients", "0"], "--patients must be"),
])
def test_bad_arguments_are_refused(args: list[str], message: str,
                                   capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        ht.main(args)
    assert exc.value.code == 2
    assert message in capsys.readouterr().err
