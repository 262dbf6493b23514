"""Benchmark one simulated fit: 4-joint FAVIC fit plus a 10 s hold, controller and plant together.

Run: ``.venv/bin/python bench/simulate.py [--patient ID] [--repeats N] [--hold-s S] [--profile]``.
Times ``backend.experiments.run.run_fit`` (sequencer, FAVIC, the safety supervisor, the software
plant, and the recording the metrics need — time and true forces; ``record=False``, as the
comparison runs when it draws no figures) on one Table-2 patient, N times; reports the median
wall time, the simulated time and ``x_realtime`` = simulated ÷ wall (target ≥ 200). Then
replays the run's own commands into a fresh plant to time ``ShieldPlant.step`` alone
(``plant_step_us``). With ``--profile``, or when the target is missed, one run is profiled and
its time split into plant, controller and recording. Prints readable lines, then one JSON
object as the last line.
"""

from __future__ import annotations

import argparse
import cProfile
import datetime
import json
import pstats
import statistics
import sys
import time
from pathlib import Path
from typing import Any

_REPO_ROOT = Path(__file__).resolve().parents[1]
if str(_REPO_ROOT) not in sys.path:  # run as a script: make `backend` importable
    sys.path.insert(0, str(_REPO_ROOT))

import backend.experiments.run as run_mod  # noqa: E402
from backend.control.params import ControlParams  # noqa: E402
from bench.machine import describe as describe_machine  # noqa: E402
from device.frames import CommandFrame, SensorFrame  # noqa: E402
from device.sim.patients import get_patient  # noqa: E402
from device.sim.plant import DT_S, PlantConfig, ShieldPlant  # noqa: E402

TARGET_X_REALTIME = 200.0


class _RecordingPlant(ShieldPlant):
    """A ShieldPlant that keeps every command it is given (to replay them into a bare plant)."""

    commands: list[CommandFrame]

    def step(self, cmd: CommandFrame) -> SensorFrame:
        self.commands.append(cmd)
        return super().step(cmd)


def record_commands(patient_id: str, hold_s: float) -> tuple[list[CommandFrame], PlantConfig]:
    """The commands of one run_fit, and the plant config it used."""
    commands: list[CommandFrame] = []
    made: list[ShieldPlant] = []

    class Recorder(_RecordingPlant):
        def __init__(self, *args: Any, **kwargs: Any) -> None:
            super().__init__(*args, **kwargs)
            self.commands = commands
            made.append(self)

    original = run_mod.ShieldPlant
    run_mod.ShieldPlant = Recorder  # type: ignore[misc]
    try:
        run_mod.run_fit(get_patient(patient_id), ControlParams(), hold_s=hold_s)
    finally:
        run_mod.ShieldPlant = original  # type: ignore[misc]
    return commands, made[0].config


def plant_step_us(patient_id: str, commands: list[CommandFrame], config: PlantConfig,
                  repeats: int) -> list[float]:
    """Cost (µs) of ShieldPlant.step over the recorded commands, one figure per fresh plant."""
    per_step: list[float] = []
    for _ in range(repeats):
        plant = ShieldPlant(get_patient(patient_id), config)
        step = plant.step
        t = time.perf_counter()
        for c in commands:
            step(c)
        per_step.append((time.perf_counter() - t) / len(commands) * 1e6)
    return per_step


def _area(filename: str) -> str | None:
    """The part of ShieldCare a source file belongs to; None for the stdlib and built-ins."""
    f = filename.replace("\\", "/")
    if "/device/" in f:
        return "plant"
    if f.endswith("/backend/control/sequencer.py"):
        return "sequencer"
    if f.endswith("/backend/control/safety.py"):
        return "safety"
    if "/backend/control/" in f:
        return "control laws"
    if f.endswith("/backend/experiments/run.py"):
        return "recording"
    if "/numpy/" in f:
        return "numpy"
    if str(_REPO_ROOT) in f:
        return "other"
    return None


def profile_split(patient_id: str, hold_s: float) -> dict[str, float]:
    """Share of one profiled run_fit's own time per area of the code.

    Time spent in the standard library and built-ins (IntFlag operators, generated dataclass
    ``__init__``, ``min``, ``round``…) is charged to the area that called them.
    """
    prof = cProfile.Profile()
    prof.enable()
    run_mod.run_fit(get_patient(patient_id), ControlParams(), hold_s=hold_s)
    prof.disable()
    stats: dict[Any, Any] = pstats.Stats(prof).stats  # type: ignore[attr-defined]
    memo: dict[Any, dict[str, float]] = {}

    def areas_of(func: Any, depth: int = 0) -> dict[str, float]:
        """Which areas a function's time belongs to, as fractions."""
        if func in memo:
            return memo[func]
        own = _area(func[0])
        if own is not None:
            return {own: 1.0}
        callers = stats.get(func, (0, 0, 0.0, 0.0, {}))[4]
        weights = {c: v[2] for c, v in callers.items()}
        total = sum(weights.values())
        if depth > 8 or total <= 0.0:
            return {"other": 1.0}
        out: dict[str, float] = {}
        for c, wt in weights.items():
            for area, frac in areas_of(c, depth + 1).items():
                out[area] = out.get(area, 0.0) + frac * wt / total
        memo[func] = out
        return out

    totals: dict[str, float] = {}
    for func, (_cc, _nc, tt, _ct, _callers) in stats.items():
        for area, frac in areas_of(func).items():
            totals[area] = totals.get(area, 0.0) + tt * frac
    whole = sum(totals.values()) or 1.0
    return {k: v / whole for k, v in sorted(totals.items(), key=lambda kv: -kv[1])}


def run(patient_id: str = "person1", repeats: int = 7, hold_s: float = 10.0,
        profile: bool = False) -> dict[str, Any]:
    """Time the fits and the bare plant; return the figures."""
    patient = get_patient(patient_id)
    params = ControlParams()
    t = time.perf_counter()
    # warm-up builds the fuzzy table; record=False: the fit as the loop runs it, keeping only
    # time and true forces (the metrics), not the full traces compare --plot draws
    first = run_mod.run_fit(patient, params, hold_s=hold_s, record=False)
    warmup_s = time.perf_counter() - t
    walls: list[float] = []
    for _ in range(repeats):
        t = time.perf_counter()
        r = run_mod.run_fit(patient, params, hold_s=hold_s, record=False)
        walls.append(time.perf_counter() - t)
    steps = len(r.t_s)
    sim_s = steps * DT_S
    median_wall = statistics.median(walls)
    commands, config = record_commands(patient_id, hold_s)
    plant_runs = plant_step_us(patient_id, commands, config, max(repeats, 15))
    plant_us = statistics.median(plant_runs)
    total_us = median_wall / steps * 1e6
    x_rt = sim_s / median_wall
    out: dict[str, Any] = {
        "patient": patient_id,
        "strategy": params.strategy.value,
        "outcome": r.outcome,
        "t_fitted_s": r.t_fitted_s,
        "hold_s": hold_s,
        "repeats": repeats,
        "steps": steps,
        "sim_s": sim_s,
        "median_wall_s": median_wall,
        "min_wall_s": min(walls),
        "warmup_wall_s": warmup_s,
        "x_realtime": x_rt,
        "plant_step_us": plant_us,
        "plant_step_min_us": min(plant_runs),
        "total_step_us": total_us,
        "non_plant_step_us": total_us - plant_us,
        "target_x_realtime": TARGET_X_REALTIME,
        "targets_met": x_rt >= TARGET_X_REALTIME,
        "deterministic": first.t_s.shape == r.t_s.shape
        and bool((first.true_force_n == r.true_force_n).all()),
        "date": datetime.date.today().isoformat(),
        "machine": describe_machine(),
    }
    if profile or x_rt < TARGET_X_REALTIME:
        out["profile_share"] = profile_split(patient_id, hold_s)
    return out


def main(argv: list[str] | None = None) -> int:
    """Parse arguments, run, print the report; exit status 1 if the target is missed."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    p.add_argument("--patient", default="person1", help="Table-2 patient id (person1…person10)")
    p.add_argument("--repeats", type=int, default=7)
    p.add_argument("--hold-s", type=float, default=10.0)
    p.add_argument("--profile", action="store_true", help="split one run's time by area")
    a = p.parse_args(argv)
    r = run(a.patient, a.repeats, a.hold_s, a.profile)
    print(f"FAVIC fit + {r['hold_s']:g} s hold on {r['patient']}: {r['outcome']}"
          + (f" (fitted at {r['t_fitted_s']:.2f} s)" if r["t_fitted_s"] is not None else ""))
    print(f"  {r['steps']} steps = {r['sim_s']:.2f} s simulated; wall median "
          f"{r['median_wall_s']:.3f} s (min {r['min_wall_s']:.3f} s) over {r['repeats']} runs; "
          f"warm-up {r['warmup_wall_s']:.2f} s")
    print(f"  x_realtime {r['x_realtime']:.0f} (target ≥ {TARGET_X_REALTIME:.0f})")
    print(f"  per step: {r['total_step_us']:.1f} µs in all, ShieldPlant.step "
          f"{r['plant_step_us']:.1f} µs (min {r['plant_step_min_us']:.1f}), "
          f"controller + supervisor + recording {r['non_plant_step_us']:.1f} µs")
    if "profile_share" in r:
        split = ", ".join(f"{k} {v:.0%}" for k, v in r["profile_share"].items())
        print(f"  profiled run (cProfile inflates calls): {split}")
    print("target met" if r["targets_met"] else "TARGET MISSED")
    print(json.dumps(r))
    return 0 if r["targets_met"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
