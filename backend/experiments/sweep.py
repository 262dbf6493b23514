"""``shieldcare sweep``: how the strategies hold up beyond Table 2 (docs/CONTROL.md, the sweep).

The plant is varied along three axes — tissue stiffness (× every patient's), breathing
amplitude (×) and sensor noise (N rms) — one axis at a time from the default point, plus the
two worst corners (stiffest and softest tissue, each with the strongest breathing and the
noisiest sensors); ``--grid full`` runs the whole product instead. Every point runs every
strategy on every patient, all in one worker pool.

Issue 2's bounds, reported per point: FAVIC's overshoot below 5 % on tissue ×0.3 … ×2 and below
30 % beyond (×3), and no sensor ever above 8 N whatever the strategy.

Runtime (2 cores, 2 workers, 10 s hold): the default axes grid is 10 points × 10 patients = 100
FAVIC fits, ~19 s of CPU (~10 s wall on an idle machine); ``--grid full`` is 30 points, 300
fits, ~49 s of CPU. Each strategy added multiplies that.
"""

from __future__ import annotations

import dataclasses
import itertools
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from backend.control.params import Strategy
from backend.experiments.compare import (
    DEFAULT_NOISE_RMS_N,
    DEFAULT_WORKERS,
    FitResult,
    FitTask,
    RunSettings,
    plural,
    run_tasks,
    summarise_records,
)
from device.sim.patients import VirtualPatient

DEFAULT_TISSUE: tuple[float, ...] = (0.3, 0.5, 1.0, 2.0, 3.0)
DEFAULT_BREATHING: tuple[float, ...] = (1.0, 3.0)
DEFAULT_NOISE: tuple[float, ...] = (0.1, 0.3, 0.5)
FORCE_BOUND_N = 8.0  #: the supervisor's limit: no sensor above it, whatever happens
SOFT_TISSUE_MAX = 2.0  #: up to this tissue scale FAVIC must stay below 5 % overshoot
OVERSHOOT_BOUND_PCT = 5.0
OVERSHOOT_BOUND_STIFF_PCT = 30.0  #: beyond SOFT_TISSUE_MAX (×3)


@dataclass(frozen=True, slots=True)
class SweepAxes:
    """The values of each axis; the default point is (1, 1, the plant's default noise)."""

    tissue: tuple[float, ...] = DEFAULT_TISSUE
    breathing: tuple[float, ...] = DEFAULT_BREATHING
    noise: tuple[float, ...] = DEFAULT_NOISE


@dataclass(frozen=True, slots=True)
class SweepPoint:
    """One plant variation; ``axis`` says why it is in the grid."""

    axis: str
    tissue_scale: float
    breathing_scale: float
    noise_rms_n: float

    @property
    def key(self) -> tuple[float, float, float]:
        return (self.tissue_scale, self.breathing_scale, self.noise_rms_n)


DEFAULT_POINT = SweepPoint("default", 1.0, 1.0, DEFAULT_NOISE_RMS_N)


def axes_grid(
    axes: SweepAxes = SweepAxes(), default: SweepPoint = DEFAULT_POINT
) -> list[SweepPoint]:
    """The default point, each axis varied alone, and the stiff and soft worst corners."""
    d = default
    pts = [d]
    pts += [SweepPoint("tissue", x, d.breathing_scale, d.noise_rms_n) for x in axes.tissue]
    pts += [SweepPoint("breathing", d.tissue_scale, x, d.noise_rms_n) for x in axes.breathing]
    pts += [SweepPoint("noise", d.tissue_scale, d.breathing_scale, x) for x in axes.noise]
    b, n = max(axes.breathing), max(axes.noise)
    pts.append(SweepPoint("corner", max(axes.tissue), b, n))
    pts.append(SweepPoint("corner", min(axes.tissue), b, n))
    seen: set[tuple[float, float, float]] = set()
    out: list[SweepPoint] = []
    for p in pts:
        if p.key not in seen:
            seen.add(p.key)
            out.append(p)
    return out


def full_grid(axes: SweepAxes = SweepAxes()) -> list[SweepPoint]:
    """Every combination of the axes' values."""
    return [
        SweepPoint("grid", t, b, n)
        for t, b, n in itertools.product(axes.tissue, axes.breathing, axes.noise)
    ]


def overshoot_bound_pct(tissue_scale: float) -> float:
    """Issue 2's FAVIC overshoot bound at a tissue scale."""
    return OVERSHOOT_BOUND_PCT if tissue_scale <= SOFT_TISSUE_MAX else OVERSHOOT_BOUND_STIFF_PCT


def point_row(
    point: SweepPoint, strategy: Strategy, records: list[dict[str, Any]]
) -> dict[str, Any]:
    """One line of the sweep: a strategy at a point, over the patients."""
    summ = summarise_records(records)
    max_over = summ["overshoot_pct"]["max"]
    max_force = summ["max_sensor_n"]["max"]
    bound = overshoot_bound_pct(point.tissue_scale) if strategy is Strategy.FAVIC else None
    force_ok = max_force is not None and max_force <= FORCE_BOUND_N
    over_ok = None if bound is None else (max_over is not None and max_over < bound)
    return {
        "strategy": strategy.value,
        **dataclasses.asdict(point),
        "runs": summ["runs"],
        "fitted": summ["outcomes"].get("fitted", 0),
        "outcomes": summ["outcomes"],
        "not_fitted": summ["not_fitted"],
        "overshoot_pct": summ["overshoot_pct"],
        "rmse_n": summ["rmse_n"],
        "rmse_contact_n": summ["rmse_contact_n"],
        "fit_time_s": summ["fit_time_s"],
        "max_sensor_n": max_force,
        "hold_max_abs_error_n": summ["hold_max_abs_error_n"]["max"],
        "worst_overshoot": summ["worst_overshoot"],
        "overshoot_bound_pct": bound,
        "force_bound_n": FORCE_BOUND_N,
        "within_bounds": force_ok and over_ok is not False,
    }


@dataclass
class SweepReport:
    settings: RunSettings
    strategies: tuple[Strategy, ...]
    patients: tuple[VirtualPatient, ...]
    patients_source: str
    points: list[SweepPoint]
    rows: list[dict[str, Any]]
    workers: int
    elapsed_s: float
    errors: list[dict[str, Any]] = field(default_factory=list)

    def to_document(self) -> dict[str, Any]:
        return {
            "points": self.rows,
            "errors": self.errors,
            "config": {
                "target_n": self.settings.target_n,
                "hold_s": self.settings.hold_s,
                "seed": self.settings.seed,
                "strategies": [s.value for s in self.strategies],
                "patients": [p.id for p in self.patients],
                "patients_source": self.patients_source,
                "grid": [dataclasses.asdict(p) for p in self.points],
                "workers": self.workers,
                "fits": len(self.points) * len(self.strategies) * len(self.patients),
            },
            "elapsed_s": self.elapsed_s,
        }


def sweep(
    patients: Sequence[VirtualPatient],
    strategies: Sequence[Strategy],
    points: Sequence[SweepPoint],
    base: RunSettings | None = None,
    workers: int = DEFAULT_WORKERS,
    patients_source: str = "table2",
) -> SweepReport:
    """Run every strategy on every patient at every point (target, hold, seed from ``base``)."""
    base = base or RunSettings()
    t0 = time.perf_counter()
    tasks: list[FitTask] = []
    where: list[tuple[int, Strategy]] = []
    for ip, pt in enumerate(points):
        settings = dataclasses.replace(
            base,
            tissue_scale=pt.tissue_scale,
            breathing_scale=pt.breathing_scale,
            noise_rms_n=pt.noise_rms_n,
        )
        for p in patients:
            for s in strategies:
                tasks.append(FitTask(len(tasks), s, p, settings))
                where.append((ip, s))
    results: list[FitResult] = run_tasks(tasks, workers)
    rows: list[dict[str, Any]] = []
    for ip, pt in enumerate(points):
        for s in strategies:
            recs = [r.record for r in results if where[r.index] == (ip, s)]
            rows.append(point_row(pt, s, recs))
    errors = [
        {
            **dataclasses.asdict(points[where[r.index][0]]),
            "strategy": r.record["strategy"],
            "patient": r.record["patient"],
            "error": r.record["abort_reason"],
        }
        for r in results
        if r.record["outcome"] == "error"
    ]
    return SweepReport(
        settings=base,
        strategies=tuple(strategies),
        patients=tuple(patients),
        patients_source=patients_source,
        points=list(points),
        rows=rows,
        workers=min(max(workers, 1), max(len(tasks), 1)),
        elapsed_s=time.perf_counter() - t0,
        errors=errors,
    )


def _f(v: object, digits: int) -> str:
    return f"{v:.{digits}f}" if isinstance(v, int | float) and not isinstance(v, bool) else "-"


def format_sweep(report: SweepReport) -> str:
    """The text table of a sweep, then the points outside issue 2's bounds."""
    s = report.settings
    out = [
        f"shieldcare sweep: {plural(len(report.patients), 'patient')} "
        f"({report.patients_source}) x {plural(len(report.strategies), 'strategy')} x "
        f"{plural(len(report.points), 'point')}; target "
        f"{s.target_n:g} N, hold {s.hold_s:g} s, seed {s.seed}",
        "overshoot, rmse: over every joint of every patient; force: max true sensor force",
        "",
        f"{'strategy':<10}{'axis':<10}{'tissue':>7}{'breath':>7}{'noise':>7}{'fitted':>8}"
        f"{'os mean':>9}{'os max':>8}{'rmse_n':>8}{'max F N':>9}{'hold err':>9}{'bound':>7}  ok",
    ]
    for r in report.rows:
        bound = "-" if r["overshoot_bound_pct"] is None else f"{r['overshoot_bound_pct']:g}%"
        out.append(
            f"{r['strategy']:<10}{r['axis']:<10}{r['tissue_scale']:>7g}{r['breathing_scale']:>7g}"
            f"{r['noise_rms_n']:>7g}{str(r['fitted']) + '/' + str(r['runs']):>8}"
            f"{_f(r['overshoot_pct']['mean'], 2):>9}{_f(r['overshoot_pct']['max'], 2):>8}"
            f"{_f(r['rmse_n']['mean'], 3):>8}{_f(r['max_sensor_n'], 2):>9}"
            f"{_f(r['hold_max_abs_error_n'], 3):>9}{bound:>7}  "
            f"{'yes' if r['within_bounds'] else 'NO'}"
        )
    broken = [r for r in report.rows if not r["within_bounds"] or r["fitted"] < r["runs"]]
    out.append("")
    if broken:
        out.append("where it breaks (outside the bounds, or not every patient fitted):")
        for r in broken:
            worst = r["worst_overshoot"]
            w = (
                f"worst overshoot {_f(worst['overshoot_pct'], 2)} % ({worst['patient']} joint "
                f"{worst['joint']})"
                if worst
                else "no overshoot figure"
            )
            reasons = "; ".join(
                f"{nf['patient']}: {nf['reason'] or nf['outcome']}" for nf in r["not_fitted"]
            )
            out.append(
                f"  {r['strategy']} tissue x{r['tissue_scale']:g} breathing "
                f"x{r['breathing_scale']:g} noise {r['noise_rms_n']:g} N: {w}, max force "
                f"{_f(r['max_sensor_n'], 2)} N" + (f"; not fitted: {reasons}" if reasons else "")
            )
    else:
        out.append("every point within the bounds, every patient fitted")
    for e in report.errors:
        out.append(f"  error: {e['strategy']} on {e['patient']}: {e['error']}")
    out.append(
        f"{report.to_document()['config']['fits']} fits in {report.elapsed_s:.1f} s wall "
        f"({report.workers} workers)"
    )
    return "\n".join(out)
