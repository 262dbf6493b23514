"""The hold's re-trim rate against its band (backend/experiments/hold_trims.py, docs/CONTROL.md
§2 "Hold"): a wider band re-trims less, and bad arguments are refused with a clear message."""

from __future__ import annotations

import json

import pytest

from backend.experiments import hold_trims as ht
from device.sim.patients import get_patient


def test_a_wider_band_retrims_less_and_keeps_the_hold_within_0_3_n() -> None:
    narrow, wide = ht.table((0.065, 0.2), 20.0, [get_patient("person2")], workers=1)
    for row in (narrow, wide):
        assert row["fitted"] == 1
        assert row["max_err_first_10_s_n"] <= 0.3  # type: ignore[operator]
    assert narrow["trims_per_min_mean"] > 2 * wide["trims_per_min_mean"]  # type: ignore[operator]
    assert narrow["valve_busy_mean"] > wide["valve_busy_mean"]  # type: ignore[operator]
    assert narrow["rms_err_n_mean"] < wide["rms_err_n_mean"]  # type: ignore[operator]


def test_the_figures_of_one_run_are_consistent() -> None:
    r = ht.hold_figures((get_patient("person1"), 0.065, 10.0, 0))
    assert r["outcome"] == "fitted"
    assert 0.0 < r["valve_busy"] <= 1.0  # type: ignore[operator]
    assert r["trims_per_min"] > 0.0  # type: ignore[operator]
    assert r["rms_err_n"] <= r["max_err_first_n"] <= r["max_err_n"]  # type: ignore[operator]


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
    (["--patients", "0"], "--patients must be"),
])
def test_bad_arguments_are_refused(args: list[str], message: str,
                                   capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        ht.main(args)
    assert exc.value.code == 2
    assert message in capsys.readouterr().err
