"""The strategy comparison of the training page: one patient, each strategy, the curves
(each joint's true feedback force, 50 Hz) and the metric table — the paper's Fig. 7 and 8.

Runs in a worker process (backend/api/training_routes.py), never in the service's own.
"""

from __future__ import annotations

import math
from typing import Any

from backend.control.params import Strategy
from backend.experiments.compare import RunSettings, fit_record
from backend.experiments.run import run_fit
from device.frames import N_JOINTS
from device.sim.patients import VirtualPatient

EVERY = 4  #: one point in four: 50 Hz curves


def _finite(x: float) -> float | None:
    return round(x, 4) if math.isfinite(x) else None


def compare_curves(patient: VirtualPatient, strategies: list[str], target_n: float,
                   hold_s: float) -> dict[str, Any]:
    """Run each strategy on ``patient``; JSON-ready curves and metrics."""
    settings = RunSettings(target_n=target_n, hold_s=hold_s)
    runs = []
    for name in strategies:
        strategy = Strategy(name)
        run = run_fit(patient, settings.control_params(strategy), settings.plant_config(),
                      hold_s=hold_s, record=False)
        rec = fit_record(run, 0.0)
        t = run.t_s[::EVERY]
        curves = [[_finite(float(v)) for v in run.joint_true_force(j)[::EVERY]]
                  for j in range(1, N_JOINTS + 1)]
        runs.append({
            "strategy": name, "outcome": rec["outcome"], "t_fitted_s": rec["t_fitted_s"],
            "max_sensor_n": rec["max_sensor_n"],
            "joints": [{k: (_finite(v) if isinstance(v, float) else v) for k, v in j.items()}
                       for j in rec["joints"]],
            "t_s": [round(float(x), 3) for x in t], "force_n": curves,
        })
    return {"patient": {"id": patient.id, "bmi": patient.bmi}, "target_n": target_n,
            "hold_s": hold_s, "runs": runs}
