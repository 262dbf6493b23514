"""``shieldcare compare``: the paper's CIC / AVIC / FAVIC comparison on the virtual patients.

Every strategy runs on every patient (:func:`backend.experiments.run.run_fit`: the four joints
fitted in turn, then a hold) in a pool of worker processes. A worker gets plain data (a
:class:`FitTask`) and returns plain data (a JSON-ready record, plus a small :class:`Trace` only
when figures are asked for); each worker builds its fuzzy evaluator once. All runs share the
plant seed, so every strategy meets the same sensor noise and bias (common random numbers).

A fit that ends ``aborted`` (no contact, could not settle …) is reported with its reason; a run
that raises is reported as ``error`` with the exception, and the comparison goes on.

Runtime (2 cores, 2 workers): the default 4 strategies × 10 patients with a 10 s hold take
~7.5 s of CPU, 3.6–4 s wall on an idle machine; ``--plot`` adds ~0.6 s of CPU a figure.
"""

from __future__ import annotations

import dataclasses
import json
import math
import multiprocessing
import multiprocessing.pool
import sys
import time
import traceback
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from backend.control.fuzzy_rules import FuzzySpec
from backend.control.metrics import summarise
from backend.control.params import ControlParams, Strategy
from backend.experiments.paper import PAPER_FIGURES, PAPER_NOTES, paper_document, paper_figure
from backend.experiments.run import FitRun, run_fit, shared_fuzzy
from backend.experiments.traces import Trace
from device.frames import N_JOINTS
from device.sim.patients import TABLE2_PATIENTS, PatientFileError, VirtualPatient, load_patients
from device.sim.plant import PlantConfig
from device.sim.sensors import SensorModel

#: the paper's three laws, and AVIC with the fuzzy loop's damping ceiling (the honest baseline)
DEFAULT_STRATEGIES: tuple[Strategy, ...] = (
    Strategy.CIC,
    Strategy.AVIC,
    Strategy.FAVIC,
    Strategy.AVIC_HIGH_B,
)
DEFAULT_WORKERS = 2
DEFAULT_HOLD_S = 10.0
DEFAULT_TARGET_N = float(ControlParams().sequencer.target_n)
DEFAULT_NOISE_RMS_N = float(SensorModel().noise_rms_n)
TARGET_RANGE_N = (3.0, 8.0)  #: the sequencer's admissible target (SequencerParams.target_n)

#: per-joint figures summarised across runs, in the order of the text table
TABLE_FIGURES: tuple[tuple[str, str, int], ...] = (
    ("overshoot_pct", "overshoot %", 2),
    ("rmse_n", "rmse_n N", 3),
    ("rmse_contact_n", "rmse_contact_n N", 3),
    ("peak_n", "peak N", 2),
    ("fit_time_s", "fit time s", 2),
)
SUMMARY_FIGURES: tuple[str, ...] = (
    *(f for f, _, _ in TABLE_FIGURES),
    "time_to_contact_s",
    "settling_time_s",
)

#: issue 2's acceptance figures for FAVIC (Table-2 patients, 6 N, default plant); informational
ISSUE2_FAVIC: tuple[tuple[str, str, float], ...] = (
    ("mean overshoot %", "overshoot_pct.mean", 1.5),
    ("max overshoot %", "overshoot_pct.max", 5.0),
    ("max sensor force N", "max_sensor_n.max", 7.8),
    ("max fit time s", "fit_time_s.max", 2.5),
    ("mean rmse_n N", "rmse_n.mean", 0.024),
    ("mean rmse_contact_n N", "rmse_contact_n.mean", 0.25),
    ("max hold |F - target| N", "hold_max_abs_error_n.max", 0.3),
)


# -- settings and tasks ---------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class RunSettings:
    """What every run of one comparison shares (forces N, times s)."""

    target_n: float = DEFAULT_TARGET_N
    hold_s: float = DEFAULT_HOLD_S
    seed: int = 0
    noise_rms_n: float = DEFAULT_NOISE_RMS_N
    tissue_scale: float = 1.0
    breathing_scale: float = 1.0
    lag_predictor: bool = True  #: the sequencer's lag predictor (off: the paper's bare laws)

    def plant_config(self) -> PlantConfig:
        """The simulated world: shield raised, this seed, noise and tissue/breathing scales."""
        return PlantConfig(
            seed=self.seed,
            sensors=dataclasses.replace(SensorModel(), noise_rms_n=self.noise_rms_n),
            tissue_scale=self.tissue_scale,
            breathing_scale=self.breathing_scale,
            start_raised=True,
        )

    def control_params(self, strategy: Strategy) -> ControlParams:
        """The default control settings with this strategy and target (and the lag predictor
        off if asked; nothing else changed)."""
        base = ControlParams()
        update: dict[str, Any] = {"target_n": self.target_n}
        if not self.lag_predictor:
            update["predict_gain"] = 0.0
        seq = base.sequencer.model_copy(update=update)
        return base.model_copy(update={"strategy": strategy, "sequencer": seq})

    def as_dict(self) -> dict[str, Any]:
        """The settings as JSON."""
        return dataclasses.asdict(self)


@dataclass(frozen=True, slots=True)
class FitTask:
    """One fit to run in a worker: plain, picklable data."""

    index: int
    strategy: Strategy
    patient: VirtualPatient
    settings: RunSettings
    trace: bool = False


@dataclass(slots=True)
class FitResult:
    """What a worker sends back: the JSON record, and the trace when figures were asked for."""

    index: int
    record: dict[str, Any]
    trace: Trace | None = None


def fit_record(run: FitRun, wall_s: float) -> dict[str, Any]:
    """The JSON record of one fit: outcome, per-joint metrics (every JointMetrics field), hold."""
    joints = [
        {"joint": j, "started": bool(m.fit_time_s > 0.0), **m.as_dict()}
        for j, m in enumerate(run.joints, start=1)
    ]
    hold = [{"joint": j, **h} for j, h in enumerate(run.hold, start=1)]
    hold_err = [v for h in hold if (v := h["max_abs_error_n"]) is not None and math.isfinite(v)]
    return {
        "strategy": run.strategy,
        "patient": run.patient,
        "outcome": run.outcome,
        "abort_reason": run.abort_reason,
        "t_fitted_s": run.t_fitted_s,
        "trims": run.trims,
        "sim_time_s": float(run.t_s[-1]) if run.t_s.size else 0.0,
        "wall_time_s": wall_s,
        "max_sensor_n": run.max_sensor_n,
        "hold_max_abs_error_n": max(hold_err) if hold_err else None,
        "joints": joints,
        "hold": hold,
    }


def error_record(task: FitTask, exc: BaseException, wall_s: float) -> dict[str, Any]:
    """The record of a run that raised: reported, not fatal."""
    return {
        "strategy": task.strategy.value,
        "patient": task.patient.id,
        "outcome": "error",
        "abort_reason": f"{type(exc).__name__}: {exc}",
        "t_fitted_s": None,
        "trims": 0,
        "sim_time_s": None,
        "wall_time_s": wall_s,
        "max_sensor_n": None,
        "hold_max_abs_error_n": None,
        "joints": [],
        "hold": [],
    }


def run_task(task: FitTask) -> FitResult:
    """Run one fit (in a worker or in-process); never raises for a failing controller."""
    t0 = time.perf_counter()
    try:
        run = run_fit(
            task.patient,
            task.settings.control_params(task.strategy),
            task.settings.plant_config(),
            hold_s=task.settings.hold_s,
            record=task.trace,  # the full traces only when figures are drawn
        )
    except Exception as exc:  # a controller bug is reported with the run, not fatal
        print(
            f"shieldcare: {task.strategy.value} on {task.patient.id} raised:\n"
            + traceback.format_exc(),
            file=sys.stderr,
        )
        return FitResult(task.index, error_record(task, exc, time.perf_counter() - t0))
    record = fit_record(run, time.perf_counter() - t0)
    trace = Trace.from_run(run, task.settings.target_n) if task.trace else None
    return FitResult(task.index, record, trace)


def _init_worker(specs: tuple[FuzzySpec, ...]) -> None:
    """Pool initializer: build each fuzzy evaluator once per worker (~0.4 s each)."""
    for spec in specs:
        shared_fuzzy(spec)


def fuzzy_specs(tasks: Iterable[FitTask]) -> tuple[FuzzySpec, ...]:
    """The fuzzy systems the tasks will need (FAVIC only)."""
    specs: dict[FuzzySpec, None] = {}
    for t in tasks:
        if t.strategy is Strategy.FAVIC:
            specs[t.settings.control_params(t.strategy).impedance.fuzzy_spec()] = None
    return tuple(specs)


_T = TypeVar("_T")
_R = TypeVar("_R")


class Runner:
    """Runs tasks in a process pool (or in-process for one worker), results in input order."""

    def __init__(self, workers: int, specs: tuple[FuzzySpec, ...] = ()) -> None:
        self.workers = max(1, int(workers))
        self._specs = specs
        self._pool: multiprocessing.pool.Pool | None = None

    def __enter__(self) -> Runner:
        if self.workers > 1:
            methods = multiprocessing.get_all_start_methods()
            ctx = multiprocessing.get_context("fork" if "fork" in methods else "spawn")
            self._pool = ctx.Pool(self.workers, initializer=_init_worker, initargs=(self._specs,))
        return self

    def __exit__(self, *exc: object) -> None:
        if self._pool is not None:
            if exc[0] is not None:  # interrupted or failed: do not wait for the queue
                self._pool.terminate()
            else:
                self._pool.close()
            self._pool.join()
            self._pool = None

    def map(self, fn: Callable[[_T], _R], items: Sequence[_T]) -> list[_R]:
        """``[fn(x) for x in items]``, spread over the workers when there is more than one."""
        if self._pool is None or len(items) <= 1:
            return [fn(x) for x in items]
        return list(self._pool.imap(fn, items, chunksize=1))


def run_tasks(tasks: Sequence[FitTask], workers: int = DEFAULT_WORKERS) -> list[FitResult]:
    """Run the fits, ``workers`` at a time; results in task order."""
    n = min(max(workers, 1), max(len(tasks), 1))
    with Runner(n, fuzzy_specs(tasks)) as runner:
        results = runner.map(run_task, tasks)
    return sorted(results, key=lambda r: r.index)


# -- patients and arguments -----------------------------------------------------------------
class CompareError(ValueError):
    """A problem with what was asked for (bad patients file, unknown id …): a one-line message."""


def parse_strategies(text: str) -> tuple[Strategy, ...]:
    """``"cic,avic"`` → strategies (case-insensitive, duplicates dropped, ``all`` for every one)."""
    names = [s.strip().lower() for s in text.split(",") if s.strip()]
    if not names:
        raise CompareError("no strategy given")
    if names == ["all"]:
        return tuple(Strategy)
    valid = {s.value: s for s in Strategy}
    out: list[Strategy] = []
    for name in names:
        if name not in valid:
            raise CompareError(
                f"unknown strategy {name!r}; choose from {', '.join(valid)} (or all)"
            )
        if valid[name] not in out:
            out.append(valid[name])
    return tuple(out)


def select_patients(patients_file: str | None, only: str | None) -> tuple[VirtualPatient, ...]:
    """The patients to run: Table 2's ten, or a custom file's; ``only`` picks ids from those."""
    if patients_file is None:
        patients: tuple[VirtualPatient, ...] = TABLE2_PATIENTS
    else:
        try:
            patients = tuple(load_patients(patients_file))
        except PatientFileError as exc:
            raise CompareError(str(exc)) from exc
        except IsADirectoryError as exc:
            raise CompareError(f"{patients_file}: is a directory, not a patients file") from exc
        except UnicodeDecodeError as exc:
            raise CompareError(f"{patients_file}: not UTF-8 text ({exc.reason})") from exc
        except OSError as exc:
            raise CompareError(f"{patients_file}: cannot read ({exc.strerror or exc})") from exc
    if only:
        wanted = [s.strip() for s in only.split(",") if s.strip()]
        by_id = {p.id: p for p in patients}
        unknown = [w for w in wanted if w not in by_id]
        if unknown or not wanted:
            raise CompareError(
                f"unknown patient id {', '.join(map(repr, unknown)) or '(none given)'}; "
                f"available: {', '.join(by_id)}"
            )
        patients = tuple(by_id[w] for w in dict.fromkeys(wanted))
    return patients


# -- summaries ------------------------------------------------------------------------------
def _finite(v: object) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def summarise_records(records: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Mean/max of every figure over the started joints of ``records`` (one strategy's runs)."""
    joints = [(r, jd) for r in records for jd in r["joints"] if jd["started"]]
    out: dict[str, Any] = {
        "runs": len(records),
        "outcomes": dict(Counter(r["outcome"] for r in records)),
        "not_fitted": [
            {"patient": r["patient"], "outcome": r["outcome"], "reason": r["abort_reason"]}
            for r in records
            if r["outcome"] != "fitted"
        ],
    }
    for fig in SUMMARY_FIGURES:
        out[fig] = summarise(jd[fig] for _, jd in joints).as_dict()
    out["per_joint"] = [
        {
            "joint": j,
            **{
                fig: summarise(jd[fig] for _, jd in joints if jd["joint"] == j).as_dict()
                for fig in SUMMARY_FIGURES
            },
        }
        for j in range(1, N_JOINTS + 1)
    ]
    out["hold_max_abs_error_n"] = summarise(r["hold_max_abs_error_n"] for r in records).as_dict()
    out["max_sensor_n"] = summarise(r["max_sensor_n"] for r in records).as_dict()
    worst = max(
        ((r, jd) for r, jd in joints if _finite(jd["overshoot_pct"])),
        key=lambda x: x[1]["overshoot_pct"],
        default=None,
    )
    out["worst_overshoot"] = (
        None
        if worst is None
        else {
            "patient": worst[0]["patient"],
            "joint": worst[1]["joint"],
            "overshoot_pct": worst[1]["overshoot_pct"],
        }
    )
    return out


def lookup(summary: dict[str, Any], dotted: str) -> float | None:
    """``lookup(s, "overshoot_pct.mean")`` → the number or None."""
    v: Any = summary
    for part in dotted.split("."):
        if not isinstance(v, dict) or part not in v:
            return None
        v = v[part]
    return float(v) if _finite(v) else None


# -- the comparison -------------------------------------------------------------------------
@dataclass
class CompareReport:
    """The outcome of one ``compare``: the records, summaries and where the figures went."""

    settings: RunSettings
    strategies: tuple[Strategy, ...]
    patients: tuple[VirtualPatient, ...]
    patients_source: str
    workers: int
    results: list[FitResult]
    elapsed_s: float
    figures: list[str] = field(default_factory=list)

    @property
    def records(self) -> list[dict[str, Any]]:
        return [r.record for r in self.results]

    def summary(self) -> dict[str, dict[str, Any]]:
        """Per strategy (in the order asked), the summary of its runs."""
        return {
            s.value: summarise_records([r for r in self.records if r["strategy"] == s.value])
            for s in self.strategies
        }

    def is_default(self) -> bool:
        """Table 2's patients on the default plant at the default target (issue 2's setting)."""
        return (
            self.settings == dataclasses.replace(RunSettings(), hold_s=self.settings.hold_s)
            and self.patients_source == "table2"
            and self.settings.hold_s >= DEFAULT_HOLD_S
            and len(self.patients) == len(TABLE2_PATIENTS)
        )

    def config(self) -> dict[str, Any]:
        return {
            **self.settings.as_dict(),
            "strategies": [s.value for s in self.strategies],
            "patients": [p.id for p in self.patients],
            "patients_source": self.patients_source,
            "workers": self.workers,
        }

    def to_document(self) -> dict[str, Any]:
        """The ``--json`` document (NaN already None wherever metrics produced it)."""
        return {
            "results": self.records,
            "summary": self.summary(),
            "paper": paper_document(),
            "config": self.config(),
            "elapsed_s": self.elapsed_s,
            "figures": self.figures,
        }


def build_tasks(
    patients: Sequence[VirtualPatient],
    strategies: Sequence[Strategy],
    settings: RunSettings,
    traces: bool = False,
) -> list[FitTask]:
    """Every strategy on every patient, patient-major (the pool interleaves the strategies)."""
    pairs = [(p, s) for p in patients for s in strategies]
    return [FitTask(i, s, p, settings, traces) for i, (p, s) in enumerate(pairs)]


def per_joint_means(summary: dict[str, dict[str, Any]]) -> dict[str, dict[str, list[float | None]]]:
    """``{strategy: {figure: [mean of joint 1 … 4]}}`` for the Fig. 8 bars."""
    return {
        s: {
            fig: [pj[fig]["mean"] for pj in summ["per_joint"]]
            for fig in ("overshoot_pct", "rmse_n", "rmse_contact_n")
        }
        for s, summ in summary.items()
    }


def _plot_patient(job: tuple[str, list[Trace], str]) -> str:
    """Worker job: one patient's Fig. 7 (all strategies overlaid)."""
    from backend.experiments.plots import plot_tracking

    path, traces, title = job
    return str(plot_tracking(traces, Path(path), title))


def compare(
    patients: Sequence[VirtualPatient],
    strategies: Sequence[Strategy] = DEFAULT_STRATEGIES,
    settings: RunSettings | None = None,
    workers: int = DEFAULT_WORKERS,
    plot_dir: Path | None = None,
    patients_source: str = "table2",
) -> CompareReport:
    """Run every strategy on every patient; with ``plot_dir``, write fig7_<patient>.png and
    fig8_bars.png there (the traces are collected only then)."""
    settings = settings or RunSettings()
    t0 = time.perf_counter()
    tasks = build_tasks(patients, strategies, settings, traces=plot_dir is not None)
    n_workers = min(max(workers, 1), max(len(tasks), 1))
    figures: list[str] = []
    with Runner(n_workers, fuzzy_specs(tasks)) as runner:
        results = sorted(runner.map(run_task, tasks), key=lambda r: r.index)
        report = CompareReport(
            settings=settings,
            strategies=tuple(strategies),
            patients=tuple(patients),
            patients_source=patients_source,
            workers=n_workers,
            results=results,
            elapsed_s=0.0,
        )
        if plot_dir is not None:
            # drawing is ~0.5 s a figure: spread it over the same workers
            from backend.experiments.plots import plot_bars

            jobs = []
            for p in patients:
                traces = [
                    r.trace for r in results if r.trace is not None and r.trace.patient == p.id
                ]
                title = (
                    f"{p.label} ({p.id}), BMI {p.bmi:g}: force tracking and joint angle, "
                    f"target {settings.target_n:g} N"
                )
                jobs.append((str(plot_dir / f"fig7_{p.id}.png"), traces, title))
            figures = runner.map(_plot_patient, jobs)
            bars = plot_bars(
                per_joint_means(report.summary()),
                plot_dir / "fig8_bars.png",
                PAPER_FIGURES,
                title=f"mean over {len(patients)} patients",
            )
            figures.append(str(bars))
            for r in results:  # the traces are not part of the report
                r.trace = None
    report.figures = figures
    report.elapsed_s = time.perf_counter() - t0
    return report


# -- output ---------------------------------------------------------------------------------
def plural(n: int, word: str) -> str:
    """``3 runs``, ``1 run``, ``2 strategies``."""
    if n == 1:
        return f"1 {word}"
    return f"{n} {word[:-1] + 'ies' if word.endswith('y') else word + 's'}"


def _fmt(v: object, digits: int) -> str:
    return f"{float(v):.{digits}f}" if _finite(v) else "-"  # type: ignore[arg-type]


def _json_safe(obj: Any) -> Any:
    """NaN/inf → None, numpy scalars → Python, tuples → lists, enums → values."""
    if isinstance(obj, dict):
        return {str(k): _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, Enum):
        return obj.value
    if isinstance(obj, bool | np.bool_):
        return bool(obj)
    if isinstance(obj, int | np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, Path):
        return str(obj)
    return obj


def dumps_json(doc: dict[str, Any]) -> str:
    """One strict JSON document (no NaN tokens)."""
    return json.dumps(_json_safe(doc), indent=2, allow_nan=False)


def _outcome_text(summ: dict[str, Any]) -> str:
    parts = [f"{n} {k}" for k, n in sorted(summ["outcomes"].items(), key=lambda kv: kv[0])]
    return ", ".join(parts) if parts else "no runs"


def format_strategy_table(strategy: str, summ: dict[str, Any]) -> list[str]:
    """The per-joint table of one strategy: mean and max over the patients."""
    lines = [f"{strategy.upper()}: {plural(summ['runs'], 'run')}, {_outcome_text(summ)}"]
    head1 = "  joint " + "".join(f"{title:>17} " for _, title, _ in TABLE_FIGURES)
    head2 = "        " + "".join(f"{'mean':>8} {'max':>8} " for _ in TABLE_FIGURES)
    lines += [head1.rstrip(), head2.rstrip()]
    rows = [(str(pj["joint"]), pj) for pj in summ["per_joint"]] + [("all", summ)]
    for name, src in rows:
        cells = "".join(
            f"{_fmt(src[fig]['mean'], d):>8} {_fmt(src[fig]['max'], d):>8} "
            for fig, _, d in TABLE_FIGURES
        )
        lines.append(f"  {name:<6}{cells}".rstrip())
    hold = summ["hold_max_abs_error_n"]
    sensor = summ["max_sensor_n"]
    lines.append(
        f"  hold: max |F - target| {_fmt(hold['max'], 3)} N (mean over runs {_fmt(hold['mean'], 3)}"
        f", {hold['count']} held); max sensor force over the run {_fmt(sensor['max'], 2)} N"
    )
    worst = summ["worst_overshoot"]
    if worst is not None:
        lines.append(
            f"  worst overshoot {_fmt(worst['overshoot_pct'], 2)} % ({worst['patient']}, "
            f"joint {worst['joint']})"
        )
    for nf in summ["not_fitted"]:
        lines.append(f"  not fitted: {nf['patient']} ({nf['outcome']}: {nf['reason'] or '?'})")
    return lines


def format_paper_table(summary: dict[str, dict[str, Any]]) -> list[str]:
    """Ours beside the paper's means (overshoot and RMSE, simulation and experiment)."""
    lines = [
        "Against the paper (ours: mean over joints and patients; paper: mean of its Fig. 8 "
        "simulation / experiment)",
        f"  {'strategy':<10}{'overshoot %':<32}RMSE N",
        f"  {'':<10}{'ours':>8}{'sim':>8}{'exp':>8}{'':<8}"
        f"{'rmse_n':>8}{'contact':>9}{'sim':>8}{'exp':>8}",
    ]
    for s, summ in summary.items():
        sim_rmse = paper_figure("simulation", s, "rmse_n")
        lines.append(
            f"  {s.upper():<10}"
            f"{_fmt(summ['overshoot_pct']['mean'], 3):>8}"
            f"{_fmt(paper_figure('simulation', s, 'overshoot_pct'), 3):>8}"
            f"{_fmt(paper_figure('experiment', s, 'overshoot_pct'), 3):>8}{'':<8}"
            f"{_fmt(summ['rmse_n']['mean'], 3):>8}"
            f"{_fmt(summ['rmse_contact_n']['mean'], 3):>9}"
            + (f"{_fmt(sim_rmse, 4) + '*':>8}" if s == "favic" else f"{_fmt(sim_rmse, 3):>8}")
            + f"{_fmt(paper_figure('experiment', s, 'rmse_n'), 3):>8}"
        )
    lines.append(
        "  rmse_n: steady window (from the first 0.2 s within +-2 % of the target to the lock, "
        "at least 1 s; '-': never held that band); contact: first contact to the end of the hold"
    )
    if "favic" in summary:
        lines.append("  * paper's FAVIC simulation RMSE " + PAPER_NOTES["simulation.favic.rmse_n"])
    if "avic_b110" in summary:
        lines.append("  AVIC_B110: " + PAPER_NOTES["avic_b110"])
    return lines


def format_checks(summary: dict[str, dict[str, Any]], default_setting: bool) -> list[str]:
    """The paper's ordering, and (in issue 2's setting) FAVIC against its targets."""
    lines: list[str] = []
    ov = {s: lookup(summary.get(s, {}), "overshoot_pct.mean") for s in ("cic", "avic", "favic")}
    if all(v is not None for v in ov.values()):
        holds = ov["cic"] > ov["avic"] > ov["favic"]  # type: ignore[operator]
        lines.append(
            f"  mean overshoot CIC > AVIC > FAVIC: {'holds' if holds else 'does NOT hold'} "
            f"({_fmt(ov['cic'], 2)} / {_fmt(ov['avic'], 2)} / {_fmt(ov['favic'], 2)} %)"
        )
        rm = {s: lookup(summary[s], "rmse_n.mean") for s in ov}
        unsettled = [s.upper() for s, v in rm.items() if v is None]
        if unsettled:
            lines.append(
                f"  largest steady error: {', '.join(unsettled)} (never held the +-2 % band; "
                "the paper: CIC)"
            )
        else:
            largest = max(rm, key=lambda s: rm[s] or 0.0)
            lines.append(
                f"  largest steady error (rmse_n): {largest.upper()}"
                + (" (as in the paper)" if largest == "cic" else " (the paper: CIC)")
            )
    if "favic" in summary and "avic_b110" in summary:
        f, b = (lookup(summary[s], "overshoot_pct.mean") for s in ("favic", "avic_b110"))
        if f is not None and b is not None:
            lines.append(
                f"  fuzzy loop's own contribution: FAVIC {_fmt(f, 2)} % vs AVIC with b0+b_l "
                f"{_fmt(b, 2)} % mean overshoot"
            )
    if default_setting and "favic" in summary:
        fv = summary["favic"]
        for name, key, limit in ISSUE2_FAVIC:
            v = lookup(fv, key)
            verdict = "-" if v is None else ("ok" if v <= limit else "ABOVE")
            lines.append(f"  FAVIC {name:<26}{_fmt(v, 3):>8}  target <= {limit:g}  {verdict}")
        n_fit = fv["outcomes"].get("fitted", 0)
        lines.append(f"  FAVIC fitted {n_fit}/{fv['runs']}")
    return (["Checks (informational)", *lines]) if lines else []


def format_report(report: CompareReport) -> str:
    """The text output of ``compare``."""
    s = report.settings
    summary = report.summary()
    out = [
        f"shieldcare compare: {plural(len(report.patients), 'patient')} "
        f"({report.patients_source}) x {plural(len(report.strategies), 'strategy')}; "
        f"target {s.target_n:g} N, hold {s.hold_s:g} s, "
        f"seed {s.seed}, sensor noise {s.noise_rms_n:g} N rms, tissue x{s.tissue_scale:g}, "
        f"breathing x{s.breathing_scale:g}",
        "per joint: mean and max over the patients; 'all' pools every joint of every run",
        "",
    ]
    for strat, summ in summary.items():
        out += [*format_strategy_table(strat, summ), ""]
    out += [*format_paper_table(summary), ""]
    checks = format_checks(summary, report.is_default())
    if checks:
        out += [*checks, ""]
    if report.figures:
        out.append(f"figures: {', '.join(report.figures)}")
    out.append(
        f"{len(report.results)} fits in {report.elapsed_s:.1f} s wall ({report.workers} workers)"
    )
    return "\n".join(out)
