"""``shieldcare compare`` / ``sweep`` through ``main([...])``: output structure and error handling.

Small subsets only (two patients, two strategies, a 1 s hold) to stay fast. The controller's
performance figures are not asserted here: they belong to the control tests.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from backend.cli import main
from backend.control.metrics import HoldMetrics, JointMetrics
from backend.experiments import compare as compare_mod
from backend.experiments.compare import dumps_json
from backend.experiments.paper import PAPER_FIGURES
from backend.experiments.sweep import DEFAULT_POINT, SweepAxes, axes_grid, full_grid

SMALL = ["--only", "person1,person2", "--strategies", "favic,cic", "--hold-s", "1"]
JOINT_FIELDS = {f.name for f in dataclasses.fields(JointMetrics)} | {
    "joint",
    "overshoot_pct",
    "rmse_n",
    "rmse_contact_n",
    "peak_n",
    "fit_time_s",
}
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"

VALID_PATIENTS = [
    {"id": "alice", "sex": "female", "age": 71, "weight_kg": 58.0, "height_cm": 162.0},
    {
        "id": "bob",
        "label": "Bob (ward 3)",
        "weight_kg": 96.0,
        "height_cm": 180.0,
        "stiffness_scale": [1.2, 1.0, 0.9, 1.1],
        "breathing_hz": 0.22,
    },
]


def _no_nan(token: str) -> Any:
    raise AssertionError(f"non-JSON constant {token} in the output")


def run_cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def parse(out: str) -> dict[str, Any]:
    """The whole of stdout must be one strict JSON document."""
    doc = json.loads(out, parse_constant=_no_nan)
    assert isinstance(doc, dict)
    return doc


# -- the JSON document ---------------------------------------------------------------------
@pytest.fixture(scope="module")
def small_doc() -> dict[str, Any]:
    """One compare run on two patients × favic,cic through the worker pool (module-wide)."""
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(["compare", *SMALL, "--workers", "2", "--json"])
    assert code == 0
    return parse(buf.getvalue())


def test_json_has_results_for_every_strategy_and_patient(small_doc: dict[str, Any]) -> None:
    results = small_doc["results"]
    pairs = {(r["strategy"], r["patient"]) for r in results}
    assert pairs == {(s, p) for s in ("favic", "cic") for p in ("person1", "person2")}
    assert len(results) == 4
    for r in results:
        assert r["outcome"] in {"fitted", "aborted"}
        assert set(r) >= {"strategy", "patient", "outcome", "abort_reason", "joints", "hold"}
        assert "max_sensor_n" in r and "hold_max_abs_error_n" in r
        assert [j["joint"] for j in r["joints"]] == [1, 2, 3, 4]
        for j in r["joints"]:
            assert set(j) >= JOINT_FIELDS
            for key in ("overshoot_pct", "rmse_n", "rmse_contact_n", "peak_n", "fit_time_s"):
                assert j[key] is None or isinstance(j[key], int | float)
        hold_fields = {f.name for f in dataclasses.fields(HoldMetrics)} | {"joint"}
        for h in r["hold"]:
            assert set(h) >= hold_fields


def test_json_summary_paper_and_config(small_doc: dict[str, Any]) -> None:
    assert list(small_doc["summary"]) == ["favic", "cic"]  # the order asked for
    for summ in small_doc["summary"].values():
        assert summ["runs"] == 2
        assert sum(summ["outcomes"].values()) == 2
        for key in ("overshoot_pct", "rmse_n", "rmse_contact_n", "peak_n", "fit_time_s"):
            assert set(summ[key]) == {"mean", "max", "count"}
        assert [pj["joint"] for pj in summ["per_joint"]] == [1, 2, 3, 4]
        assert set(summ["max_sensor_n"]) == {"mean", "max", "count"}
    assert small_doc["paper"]["figures"] == PAPER_FIGURES
    cfg = small_doc["config"]
    assert cfg["strategies"] == ["favic", "cic"]
    assert cfg["patients"] == ["person1", "person2"]
    assert cfg["hold_s"] == 1.0 and cfg["target_n"] == 6.0
    assert cfg["lag_predictor"] is True
    assert small_doc["figures"] == []


def test_no_lag_predictor_runs_the_bare_laws(capsys: pytest.CaptureFixture[str]) -> None:
    """person3 against tissue ×1.5: the bare law rings, the predictor takes it out."""
    worst = {}
    for extra in ([], ["--no-lag-predictor"]):
        argv = ["compare", "--only", "person3", "--strategies", "favic", "--hold-s", "0.5"]
        code, out, err = run_cli(capsys, *argv, "--tissue-scale", "1.5", "--json", *extra)
        assert code == 0, err
        doc = parse(out)
        worst[doc["config"]["lag_predictor"]] = doc["summary"]["favic"]["overshoot_pct"]["max"]
    assert worst[False] > 5.0 > 2.0 > worst[True]


def test_nan_becomes_null() -> None:
    text = dumps_json({"a": math.nan, "b": [np.float64("inf"), 1.5], "c": np.int64(3)})
    assert json.loads(text, parse_constant=_no_nan) == {"a": None, "b": [None, 1.5], "c": 3}


def test_text_output_has_tables_and_the_paper(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run_cli(capsys, "compare", *SMALL, "--workers", "1")
    assert code == 0, err
    for needle in (
        "FAVIC: 2 runs",
        "CIC: 2 runs",
        "overshoot %",
        "rmse_contact_n",
        "peak N",
        "fit time s",
        "hold: max |F - target|",
        "max sensor force",
        "Against the paper",
        "28.468",
        "2.122",
        "0.6903",
        "0.024",
    ):
        assert needle in out
    assert "AVIC_B110" not in out  # not asked for


# -- custom patients -----------------------------------------------------------------------
def test_custom_patients_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "patients.json"
    path.write_text(json.dumps({"patients": VALID_PATIENTS}), encoding="utf-8")
    code, out, err = run_cli(
        capsys,
        "compare",
        "--patients",
        str(path),
        "--strategies",
        "favic",
        "--hold-s",
        "1",
        "--json",
        "--workers",
        "1",
    )
    assert code == 0, err
    doc = parse(out)
    assert [r["patient"] for r in doc["results"]] == ["alice", "bob"]
    assert doc["config"]["patients_source"] == str(path)


def test_docs_example_patients_file_loads() -> None:
    from device.sim.patients import load_patients

    example = Path(__file__).resolve().parents[2] / "docs" / "examples" / "patients.json"
    patients = load_patients(example)
    assert len(patients) == 2


@pytest.mark.parametrize(
    ("content", "needle"),
    [
        ([{"id": "x", "height_cm": 170}], "weight_kg"),  # missing field
        ([{"id": "x", "weight_kg": "heavy", "height_cm": 170}], "weight_kg"),  # wrong type
        ([{"id": "x", "weight_kg": 70, "height_cm": 170, "colour": "red"}], "colour"),  # unknown
        ("{not json", "not valid JSON"),
        ([], "non-empty"),
        ([{"id": "x", "weight_kg": 70, "height_cm": 170, "contact_deg": [1, 2]}], "contact_deg"),
        ([{"id": "x", "weight_kg": 70, "height_cm": 170}] * 2, "duplicate id"),
    ],
    ids=[
        "missing-field",
        "wrong-type",
        "unknown-field",
        "bad-json",
        "empty-list",
        "bad-contact",
        "duplicate",
    ],
)
def test_invalid_patients_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: Any, needle: str
) -> None:
    path = tmp_path / "bad.json"
    path.write_text(content if isinstance(content, str) else json.dumps(content), "utf-8")
    code, out, err = run_cli(capsys, "compare", "--patients", str(path), "--json")
    assert code == 2
    assert out == ""
    assert needle in err and str(path) in err
    assert err.count("\n") == 1 and "Traceback" not in err


@pytest.mark.parametrize("kind", ["missing", "directory", "binary"])
def test_unreadable_patients_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], kind: str
) -> None:
    path = tmp_path / "p.json"
    if kind == "directory":
        path.mkdir()
    elif kind == "binary":
        path.write_bytes(b"\xff\xfe\x00garbage")
    code, _, err = run_cli(capsys, "compare", "--patients", str(path))
    assert code == 2
    assert str(path) in err and err.count("\n") == 1 and "Traceback" not in err


# -- bad arguments -------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["compare", "--target", "9"], "--target"),
        (["compare", "--target", "2.9"], "--target"),
        (["compare", "--target", "six"], "--target"),
        (["compare", "--strategies", "favic,pid"], "unknown strategy 'pid'"),
        (["compare", "--strategies", ","], "no strategy"),
        (["compare", "--hold-s", "-1"], "--hold-s"),
        (["compare", "--noise", "nan"], "--noise"),
        (["compare", "--tissue-scale", "0"], "--tissue-scale"),
        (["compare", "--breathing-scale", "inf"], "--breathing-scale"),
        (["compare", "--workers", "0"], "--workers"),
        (["compare", "--seed", "1.5"], "--seed"),
        (["compare", "--only", "person1,nobody"], "'nobody'"),
        (["compare", "--frobnicate"], "unrecognized arguments"),
        (["sweep", "--tissue", "1,-2"], "--tissue"),
        (["sweep", "--grid", "diagonal"], "--grid"),
        ([], "COMMAND"),
    ],
)
def test_bad_arguments_exit_2_with_one_line(
    capsys: pytest.CaptureFixture[str], argv: list[str], needle: str
) -> None:
    code, out, err = run_cli(capsys, *argv)
    assert code == 2
    assert out == ""
    assert needle in err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_plot_dir_that_is_a_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "figs"
    f.write_text("x")
    code, _, err = run_cli(capsys, "compare", "--plot", str(f))
    assert code == 2 and "not a directory" in err


def test_help_exits_0(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run_cli(capsys, "compare", "--help")
    assert code == 0 and "--patients" in out and "--plot" in out


# -- runs that go wrong are reported, not fatal ----------------------------------------------
def test_aborted_fit_is_reported(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    real = compare_mod.run_fit

    def aborting(*args: Any, **kwargs: Any) -> Any:
        run = real(*args, **kwargs)
        return dataclasses.replace(run, outcome="aborted", abort_reason="joint 2: no contact")

    monkeypatch.setattr(compare_mod, "run_fit", aborting)
    argv = [
        "compare",
        "--only",
        "person1",
        "--strategies",
        "cic",
        "--hold-s",
        "0",
        "--workers",
        "1",
    ]
    code, out, err = run_cli(capsys, *argv)
    assert code == 0, err
    assert "not fitted: person1 (aborted: joint 2: no contact)" in out
    code, out, _ = run_cli(capsys, *argv, "--json")
    rec = parse(out)["results"][0]
    assert rec["outcome"] == "aborted" and rec["abort_reason"] == "joint 2: no contact"


def test_run_that_raises_is_reported(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def broken(*args: Any, **kwargs: Any) -> Any:
        raise RuntimeError("controller exploded")

    monkeypatch.setattr(compare_mod, "run_fit", broken)
    code, out, err = run_cli(
        capsys,
        "compare",
        "--only",
        "person1",
        "--strategies",
        "favic,cic",
        "--json",
        "--workers",
        "1",
    )
    assert code == 1
    doc = parse(out)
    assert {r["outcome"] for r in doc["results"]} == {"error"}
    assert all("controller exploded" in r["abort_reason"] for r in doc["results"])
    assert doc["summary"]["favic"]["overshoot_pct"] == {"mean": None, "max": None, "count": 0}
    assert "RuntimeError" in err


# -- figures -------------------------------------------------------------------------------
def test_plot_writes_pngs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    figs = tmp_path / "figs" / "new"
    code, out, err = run_cli(
        capsys,
        "compare",
        "--only",
        "person2",
        "--strategies",
        "favic,cic",
        "--hold-s",
        "1",
        "--plot",
        str(figs),
        "--json",
        "--workers",
        "1",
    )
    assert code == 0, err
    doc = parse(out)
    expected = [figs / "fig7_person2.png", figs / "fig8_bars.png"]
    assert doc["figures"] == [str(p) for p in expected]
    for p in expected:
        assert p.read_bytes()[:8] == PNG_SIGNATURE


# -- sweep ---------------------------------------------------------------------------------
def test_sweep_grids() -> None:
    pts = axes_grid()
    keys = [p.key for p in pts]
    assert len(keys) == len(set(keys)) == 10
    assert keys[0] == DEFAULT_POINT.key
    assert (3.0, 3.0, 0.5) in keys and (0.3, 3.0, 0.5) in keys
    assert len(full_grid()) == 5 * 2 * 3
    assert [p.key for p in axes_grid(SweepAxes((1.0,), (1.0,), (0.1,)))] == [(1.0, 1.0, 0.1)]


def test_sweep_json(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run_cli(
        capsys,
        "sweep",
        "--only",
        "person1",
        "--hold-s",
        "1",
        "--tissue",
        "1,2",
        "--breathing",
        "1",
        "--noise",
        "0.1",
        "--json",
        "--workers",
        "1",
    )
    assert code == 0, err
    doc = parse(out)
    rows = doc["points"]
    assert [(r["strategy"], r["tissue_scale"]) for r in rows] == [("favic", 1.0), ("favic", 2.0)]
    for r in rows:
        assert r["runs"] == 1
        assert set(r) >= {
            "breathing_scale",
            "noise_rms_n",
            "fitted",
            "overshoot_pct",
            "max_sensor_n",
            "within_bounds",
            "overshoot_bound_pct",
        }
    assert doc["config"]["fits"] == 2
