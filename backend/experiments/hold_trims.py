"""How often the hold re-trims, against the width of its watch band (docs/CONTROL.md §2 "Hold").

Run: ``.venv/bin/python -m backend.experiments.hold_trims [--bands 0.065,0.1,0.15,0.2]
[--hold-s 60] [--breathing 1] [--patients N] [--workers N]``. For each band
(``SequencerParams.hold_band_n``, ±N around the target) FAVIC fits the Table-2 patients and
holds for ``--hold-s`` seconds; it prints re-trims a minute (mean and max over the patients),
the share of the hold with a joint on the valve, the largest true-force error over the first
10 s and the whole hold, and the rms error over the hold; then one JSON object as the last
line. Only fits that end ``fitted`` count (a fit that vents during its hold is counted out, in
``fitted``). ``--breathing`` scales every patient's breathing (0: none). Deterministic for the
seed.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

import numpy as np

from backend.control.params import ControlParams, Strategy
from backend.experiments.compare import Runner
from backend.experiments.run import run_fit
from device.sim.patients import TABLE2_PATIENTS, VirtualPatient
from device.sim.plant import PlantConfig

DEFAULT_BANDS = (0.065, 0.1, 0.15, 0.2)
FIRST_S = 10.0  #: issue 2's hold window, for the first error column
_EPS = 1e-9


def params(hold_band_n: float) -> ControlParams:
    """FAVIC with the given hold band (every other setting the default); ValueError if the band
    is outside what ``SequencerParams`` accepts."""
    base = ControlParams()  # the default strategy is FAVIC
    assert base.strategy is Strategy.FAVIC
    seq = base.sequencer.model_validate({**base.sequencer.model_dump(), "hold_band_n": hold_band_n})
    return base.model_copy(update={"sequencer": seq})


def hold_figures(job: tuple[VirtualPatient, float, float, int, float]) -> dict[str, object]:
    """One patient's fit and hold with one band (±N), hold length (s), seed and breathing scale:
    its outcome and, for a fit that ended ``fitted``, ``trims_per_min`` (re-trims a minute of
    hold), ``valve_busy`` (share 0…1 of the hold samples with a joint's solenoid open) and the
    true-force errors ``max_err_first_n`` (first 10 s), ``max_err_n`` and ``rms_err_n`` (the
    whole hold, all four joints), in N."""
    patient, band, hold_s, seed, breathing = job
    p = params(band)
    cfg = PlantConfig(seed=seed, start_raised=True, breathing_scale=breathing)
    run = run_fit(patient, p, cfg, hold_s=hold_s, record=True)
    if run.t_fitted_s is None or run.outcome != "fitted":
        return {"patient": patient.id, "outcome": run.outcome}
    target = p.sequencer.target_n
    t = run.t_s
    hold = t >= run.t_fitted_s - _EPS
    first = hold & (t <= run.t_fitted_s + FIRST_S + _EPS)
    errs = np.abs(np.stack([run.joint_true_force(j) for j in range(1, 5)]) - target)
    held_s = float(t[hold][-1] - t[hold][0]) if hold.any() else 0.0
    return {
        "patient": patient.id,
        "outcome": run.outcome,
        "trims_per_min": run.trims / held_s * 60.0 if held_s > 0 else float("nan"),
        "valve_busy": float(np.mean(run.active[hold] > 0)),
        "max_err_first_n": float(errs[:, first].max()),
        "max_err_n": float(errs[:, hold].max()),
        "rms_err_n": float(np.sqrt(np.mean(errs[:, hold] ** 2))),
    }


def table(bands: Sequence[float], hold_s: float, patients: Sequence[VirtualPatient],
          seed: int = 0, workers: int = 2, breathing: float = 1.0) -> list[dict[str, object]]:
    """One row per band (±N): means and maxima of ``hold_figures`` over the patients whose fit
    ended ``fitted`` (re-trims a minute, valve share 0…1, errors in N)."""
    rows: list[dict[str, object]] = []
    with Runner(workers) as runner:
        for band in bands:
            runs = runner.map(hold_figures,
                              [(p, band, hold_s, seed, breathing) for p in patients])
            held = [r for r in runs if "trims_per_min" in r]
            a = {k: np.asarray([r[k] for r in held], dtype=float)
                 for k in ("trims_per_min", "valve_busy", "max_err_first_n", "max_err_n",
                           "rms_err_n")}
            rows.append({
                "hold_band_n": band,
                "fitted": len(held),
                "patients": len(runs),
                "trims_per_min_mean": float(a["trims_per_min"].mean()) if held else None,
                "trims_per_min_max": float(a["trims_per_min"].max()) if held else None,
                "valve_busy_mean": float(a["valve_busy"].mean()) if held else None,
                "max_err_first_10_s_n": float(a["max_err_first_n"].max()) if held else None,
                "max_err_n": float(a["max_err_n"].max()) if held else None,
                "rms_err_n_mean": float(a["rms_err_n"].mean()) if held else None,
            })
    return rows


def _bands(text: str) -> tuple[float, ...]:
    try:
        bands = tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError as exc:
        raise argparse.ArgumentTypeError(
            f"bands must be numbers in N, e.g. 0.065,0.1: {exc}") from None
    if not bands:
        raise argparse.ArgumentTypeError("give at least one band")
    for b in bands:
        try:
            params(b)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(f"hold band {b:g} N is not allowed: {exc}") from None
    return bands


def main(argv: list[str] | None = None) -> int:
    """Print the table, then the JSON object as the last line."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--bands", type=_bands, default=DEFAULT_BANDS,
                    help="hold bands to try, ±N, comma-separated (default 0.065,0.1,0.15,0.2)")
    ap.add_argument("--hold-s", type=float, default=60.0, help="hold length, s (10…600)")
    ap.add_argument("--breathing", type=float, default=1.0,
                    help="scale of every patient's breathing, 0…5 (default 1, 0: none)")
    ap.add_argument("--patients", type=int, default=len(TABLE2_PATIENTS),
                    help="the first N of the ten Table-2 patients (default all)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args(argv)
    if not 10.0 <= a.hold_s <= 600.0:
        ap.error("--hold-s must be 10…600")
    if not 0.0 <= a.breathing <= 5.0:
        ap.error("--breathing must be 0…5")
    if not 1 <= a.patients <= len(TABLE2_PATIENTS):
        ap.error(f"--patients must be 1…{len(TABLE2_PATIENTS)}")
    rows = table(a.bands, a.hold_s, TABLE2_PATIENTS[: a.patients], a.seed, a.workers,
                 a.breathing)
    print(f"FAVIC, {a.patients} patients, {a.hold_s:g} s hold, breathing ×{a.breathing:g}")
    print("band ±N  fitted  re-trims/min mean (max)  valve busy  max err 10 s / all  rms err")
    for r in rows:
        if not r["fitted"]:
            print(f"{r['hold_band_n']:<8g} {r['fitted']}/{r['patients']}   (no fit completed)")
            continue
        print(f"{r['hold_band_n']:<8g} {r['fitted']}/{r['patients']}   "
              f"{r['trims_per_min_mean']:5.0f} ({r['trims_per_min_max']:.0f})"
              f"{'':13s}{r['valve_busy_mean']:6.0%}      "
              f"{r['max_err_first_10_s_n']:.3f} / {r['max_err_n']:.3f} N   "
              f"{r['rms_err_n_mean']:.3f} N")
    print(json.dumps({"hold_s": a.hold_s, "seed": a.seed, "breathing_scale": a.breathing,
                      "rows": rows}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
