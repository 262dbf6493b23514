"""Where FAVIC's ``rmse_n`` comes from: its window taken apart, and the floor the sensors set.

Run: ``.venv/bin/python -m backend.experiments.rmse_budget [--patients N] [--workers N]``.
Prints two tables, then one JSON object as the last line (docs/CONTROL.md §5 quotes them):

* **window** — each joint's ``rmse_n`` (eq. 8 on the true force, docs/CONTROL.md §3) is
  ``sqrt(Σ parts)``, the parts being the squared error summed over a stretch of its window and
  divided by the window's samples: the first 0.1 s after the force settles in ±2 %, 0.1–0.2 s,
  0.2 s to the lock, and the locked rest of the (at least 1 s) window; and what ``rmse_n``
  would be with the first 0.2 s at zero error (a perfect approach). Taken under each plant
  condition of the floor table, and with sensors as quiet as the paper's measured RMSE suggests
  (0.02 N rms, no bias or gain error — an assumption), with and without breathing.
* **floor** — the same law held in regulation far longer than it ever is (a 3 s lock dwell) and
  measured over the last 1.5 s before its lock, long after the approach: the error left by the
  sensors and the breathing alone, under each plant condition (default; no breathing; no sensor
  noise; neither; and ideal sensors — no noise, bias nor gain error — without breathing). The
  law regulates what its sensors read, while ``rmse_n`` is taken on the true force, so a
  sensor's gain and bias error (±0.5 %, ±0.02 N: ``SensorModel``) pass straight into it.

Everything is deterministic for the seed; the figures are the same on any machine.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from backend.control.params import ControlParams, Strategy
from backend.experiments.compare import Runner
from backend.experiments.run import FitRun, run_fit, shared_fuzzy
from device.frames import N_JOINTS
from device.sim.patients import TABLE2_PATIENTS, VirtualPatient
from device.sim.plant import PlantConfig
from device.sim.sensors import SensorModel

#: the window's stretches, seconds after the settling moment (then "to the lock", "locked")
PART_EDGES_S = (0.1, 0.2)
PART_NAMES = ("first 0.1 s", "0.1-0.2 s", "0.2 s to the lock", "locked rest")
FLOOR_DWELL_S = 3.0  #: lock dwell of the floor runs (the default is 0.6 s)
FLOOR_TAIL_S = 1.5  #: the floor is measured over this last stretch before the lock
_EPS = 1e-9
TARGET_N = ControlParams().sequencer.target_n  #: the default 6 N every run here uses


@dataclass(frozen=True, slots=True)
class Condition:
    """One plant condition of the floor table."""

    name: str
    breathing: bool = True
    noise_rms_n: float | None = None  #: the sensors' noise, N rms (None: SensorModel's 0.1 N)
    calibration_errors: bool = True  #: each sensor's bias and gain error

    def plant_config(self, seed: int) -> PlantConfig:
        """The default plant (shield raised) with the parts this condition turns off."""
        sensors = SensorModel()
        if self.noise_rms_n is not None:
            sensors = dataclasses.replace(sensors, noise_rms_n=self.noise_rms_n)
        if not self.calibration_errors:
            sensors = dataclasses.replace(sensors, bias_max_n=0.0, gain_err_max=0.0)
        return PlantConfig(seed=seed, sensors=sensors, start_raised=True,
                           breathing_scale=1.0 if self.breathing else 0.0)


CONDITIONS = (
    Condition("default"),
    Condition("no breathing", breathing=False),
    Condition("no noise", noise_rms_n=0.0),
    Condition("no noise, no breathing", breathing=False, noise_rms_n=0.0),
    Condition("ideal sensors, no breathing", breathing=False, noise_rms_n=0.0,
              calibration_errors=False),
)
#: the window table's conditions: the floor's, then sensors as quiet as the paper's measured
#: RMSE suggests (0.02 N rms, no calibration error; an assumption, the paper gives no noise
#: figure), with and without breathing
WINDOW_CONDITIONS = (
    *CONDITIONS,
    Condition("quiet calibrated sensors", noise_rms_n=0.02, calibration_errors=False),
    Condition("quiet calibrated sensors, no breathing", breathing=False, noise_rms_n=0.02,
              calibration_errors=False),
)


def window_parts(run: FitRun, joint: int) -> list[float] | None:
    """The four parts of a joint's ``rmse_n``² (N², sum = rmse_n²), None if it never settled
    (``rmse_n`` NaN).

    Same window and samples as ``metrics.joint_metrics``: from the settling moment to
    max(end of regulation, settling + 1 s), both ends included; the end of regulation is the
    lock, or the end of the record for a joint that never locked (as ``run_fit`` takes it).
    """
    m = run.joints[joint - 1]
    if not math.isfinite(m.steady_start_s) or not math.isfinite(m.rmse_n):
        return None
    locked = run.joint_locked_s[joint - 1]
    end_of_regulation = locked if locked is not None else float(run.t_s[-1])
    t = run.t_s - m.steady_start_s
    err = run.joint_true_force(joint) - TARGET_N
    lock = end_of_regulation - m.steady_start_s
    end = m.steady_window_s
    inside = (t >= -_EPS) & (t <= end + _EPS)
    n = int(inside.sum())
    cuts = (-_EPS, *PART_EDGES_S, max(lock, PART_EDGES_S[-1]))
    parts = []
    for a, b in itertools.pairwise(cuts):
        sel = inside & (t >= a - _EPS) & (t < b - _EPS)
        parts.append(float((err[sel] ** 2).sum()) / n)
    rest = inside & (t >= cuts[-1] - _EPS)
    parts.append(float((err[rest] ** 2).sum()) / n)
    return parts


def steady_errors(run: FitRun, tail_s: float = FLOOR_TAIL_S) -> list[tuple[float, float, float]]:
    """Per joint, the true-force error over the last ``tail_s`` before its lock: (rms, mean,
    std) in N; NaN for a joint that did not lock."""
    out = []
    for j in range(1, N_JOINTS + 1):
        locked = run.joint_locked_s[j - 1]
        if locked is None:
            out.append((math.nan, math.nan, math.nan))
            continue
        sel = (run.t_s >= locked - tail_s - _EPS) & (run.t_s <= locked + _EPS)
        e = run.joint_true_force(j)[sel] - TARGET_N
        out.append((float(np.sqrt(np.mean(e**2))), float(e.mean()), float(e.std())))
    return out


def _favic() -> ControlParams:
    """The default settings, whose strategy is FAVIC."""
    params = ControlParams()
    assert params.strategy is Strategy.FAVIC
    return params


def floor_params() -> ControlParams:
    """FAVIC held in regulation for ``FLOOR_DWELL_S`` before each lock."""
    base = _favic()
    seq = base.sequencer.model_copy(update={
        "lock_dwell_s": FLOOR_DWELL_S, "regulate_timeout_s": FLOOR_DWELL_S + 1.0})
    return base.model_copy(update={"sequencer": seq})


def _window_task(job: tuple[VirtualPatient, int, Condition]) -> list[list[float] | None]:
    patient, seed, cond = job
    run = run_fit(patient, _favic(), cond.plant_config(seed), record=False)
    return [window_parts(run, j) for j in range(1, N_JOINTS + 1)]


def _floor_task(job: tuple[VirtualPatient, int, Condition]) -> list[tuple[float, float, float]]:
    patient, seed, cond = job
    run = run_fit(patient, floor_params(), cond.plant_config(seed), hold_s=0.5,
                  max_fit_s=30.0, record=False)
    return steady_errors(run)


def _window_summary(parts: np.ndarray) -> dict[str, object]:
    """Means over the joints of one window table: rmse_n (N), each part (N²) and its share;
    the figures are None when no joint settled."""
    if parts.size == 0:
        return {"joints": 0, "rmse_n_mean": None, "parts_mse_n2": None, "parts_share": None,
                "rmse_n_mean_without_first_0_2_s": None}
    mean_parts = parts.mean(axis=0)
    total = float(mean_parts.sum())
    return {
        "joints": len(parts),
        "rmse_n_mean": float(np.sqrt(parts.sum(axis=1)).mean()),
        "parts_mse_n2": dict(zip(PART_NAMES, map(float, mean_parts), strict=True)),
        "parts_share": dict(zip(PART_NAMES, (float(x) / total if total > 0 else 0.0
                                             for x in mean_parts), strict=True)),
        # mean rmse_n were the first 0.2 s of every window at zero error (a perfect approach)
        "rmse_n_mean_without_first_0_2_s": float(np.sqrt(parts[:, 2:].sum(axis=1)).mean()),
    }


def _floor_summary(rows: Sequence[tuple[float, float, float]]) -> dict[str, object]:
    """Means over the joints of one floor row (N), None when no joint locked."""
    if not rows:
        return {"joints": 0, "rms_n": None, "abs_mean_n": None, "std_n": None}
    a = np.asarray(rows)
    return {"joints": len(a), "rms_n": float(a[:, 0].mean()),
            "abs_mean_n": float(np.abs(a[:, 1]).mean()), "std_n": float(a[:, 2].mean())}


def budget(patients: Sequence[VirtualPatient] = TABLE2_PATIENTS, seed: int = 0,
           workers: int = 2) -> dict[str, object]:
    """Both tables as plain data (means over the joints of ``patients``)."""
    spec = _favic().impedance.fuzzy_spec()
    shared_fuzzy(spec)
    with Runner(workers, (spec,)) as runner:
        parts_by_condition = {
            c.name: [p for rows in runner.map(_window_task, [(p, seed, c) for p in patients])
                     for p in rows if p is not None]
            for c in WINDOW_CONDITIONS
        }
        floors = {
            c.name: [e for rows in runner.map(_floor_task, [(p, seed, c) for p in patients])
                     for e in rows if math.isfinite(e[0])]
            for c in CONDITIONS
        }
    window = {name: _window_summary(np.asarray(rows)) for name, rows in parts_by_condition.items()}
    floor = {name: _floor_summary(rows) for name, rows in floors.items()}
    return {"seed": seed, "patients": [p.id for p in patients], "window": window,
            "floor": floor, "floor_dwell_s": FLOOR_DWELL_S, "floor_tail_s": FLOOR_TAIL_S}


def _f(value: object, fmt: str) -> str:
    return format(value, fmt) if isinstance(value, float) else "—"


def main(argv: list[str] | None = None) -> int:
    """Print both tables, then the JSON object as the last line."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--patients", type=int, default=len(TABLE2_PATIENTS),
                    help="the first N of the ten Table-2 patients (default all)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args(argv)
    if not 1 <= a.patients <= len(TABLE2_PATIENTS):
        ap.error(f"--patients must be 1…{len(TABLE2_PATIENTS)}")
    out = budget(TABLE2_PATIENTS[: a.patients], a.seed, a.workers)
    windows = out["window"]
    assert isinstance(windows, dict)
    print("FAVIC rmse_n (N, mean over the joints) and its window's parts (N², mean):")
    print(f"  {'plant':40s} {'joints':>6s} {'rmse_n':>7s}  "
          + "  ".join(f"{n:>17s}" for n in PART_NAMES) + "  first 0.2 s at zero")
    for cond, w in windows.items():
        parts = w["parts_mse_n2"] or {}
        print(f"  {cond:40s} {w['joints']:6d} {_f(w['rmse_n_mean'], '7.4f')}  "
              + "  ".join(f"{_f(parts.get(n), '17.6f')}" for n in PART_NAMES)
              + f"  {_f(w['rmse_n_mean_without_first_0_2_s'], '.4f')}")
    print(f"The regulated law's floor (last {FLOOR_TAIL_S:g} s of a {FLOOR_DWELL_S:g} s dwell, "
          "true force, N):")
    floor = out["floor"]
    assert isinstance(floor, dict)
    for name, f in floor.items():
        print(f"  {name:28s} joints {f['joints']:2d}  rms {_f(f['rms_n'], '.4f')}  "
              f"|mean| {_f(f['abs_mean_n'], '.4f')}  std {_f(f['std_n'], '.4f')}")
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
