"""Fit metrics of one joint's contact force: contact, settling, RMSE (eq. 8), overshoot (eq. 9).

Pure numpy functions over a sampled force record. Every window is closed, ``[a, b]``: a sample at
time t belongs to it when ``a − ε ≤ t ≤ b + ε`` with ε = ``WINDOW_EPS_S`` (1 ns), so that sample
times built as ``n·dt`` land on the edges they were meant to. Samples after ``end_s`` are never
used. Which window each figure is taken over (DESIGN.md §2, "say over which window"):

=================  ===================================  ===============================
figure             definition                           window
=================  ===================================  ===============================
contact_s          first of 3 samples in a row > thr    [move_start_s, end_s]
steady_start_s     first t with every sample in band    [t, t + band_hold_s] ⊆ [contact_s, end_s]
rmse_n             eq. 8                                [steady_start_s, end_s], ≥ min window
rmse_contact_n     eq. 8                                [contact_s, contact_end_s or end_s]
f_ss_n             mean force                           [end_s − ss_window_s, end_s]
f_max_n            max force                            [contact_s, end_s]
overshoot_pct      eq. 9, floored at 0                  f_max_n and f_ss_n
peak_n             max force                            [move_start_s, end_s]
=================  ===================================  ===============================

The band is ``|F − target| ≤ band_frac · target``. Figures that need contact are NaN when the
joint never touched; figures that need the band are NaN when it was never held long enough.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, fields

import numpy as np
import numpy.typing as npt

CONTACT_THRESHOLD_N = 0.15  #: force above which a sample counts as touching (DESIGN.md §2)
CONTACT_SAMPLES = 3  #: consecutive samples above the threshold that make a contact
BAND_FRAC = 0.02  #: settling band half-width as a fraction of the target (±2 %)
BAND_HOLD_S = 0.2  #: the band must hold this long to count as settled
SS_WINDOW_S = 0.5  #: steady-state force F_ss of eq. 9 is the mean over this last stretch
WINDOW_EPS_S = 1e-9  #: tolerance on window edges (sample times are floats)
_BAND_TOL_N = 1e-12  #: absolute slack on the band test, for round-off only

FloatArray = npt.NDArray[np.float64]


def _plain(value: float) -> float | int | None:
    """A JSON-friendly scalar: bools and ints stay as they are, NaN becomes None."""
    if isinstance(value, bool | int):
        return value
    number = float(value)
    return None if math.isnan(number) else number


class _AsDict:
    """Mixin: ``as_dict()`` of a dataclass of floats with NaN → None."""

    __slots__ = ()

    def as_dict(self) -> dict[str, float | int | None]:
        """The fields as plain Python scalars, NaN replaced by None."""
        return {f.name: _plain(getattr(self, f.name)) for f in fields(self)}  # type: ignore[arg-type]


@dataclass(frozen=True, slots=True)
class JointMetrics(_AsDict):
    """How one joint's fit went (all times in s, absolute on the record's clock; forces in N)."""

    contacted: bool  #: a contact was found in [move_start_s, end_s]
    contact_s: float  #: time of first contact
    time_to_contact_s: float  #: contact_s − move_start_s
    steady_start_s: float  #: first time the band then held for band_hold_s
    settling_time_s: float  #: steady_start_s − contact_s
    rmse_n: float  #: eq. 8 over [steady_start_s, end_s]
    rmse_contact_n: float  #: eq. 8 over [contact_s, end_s]
    f_ss_n: float  #: mean force over the last ss_window_s
    f_max_n: float  #: max force over [contact_s, end_s]
    overshoot_pct: float  #: eq. 9, max(0, (f_max − f_ss) / f_ss · 100)
    peak_n: float  #: max force over [move_start_s, end_s]
    fit_time_s: float  #: end_s − move_start_s
    steady_window_s: float  #: end_s − steady_start_s


@dataclass(frozen=True, slots=True)
class HoldMetrics(_AsDict):
    """How well a (locked or re-trimmed) joint held its force over a hold window (N)."""

    max_abs_error_n: float  #: max |F − target|
    min_n: float
    max_n: float
    rmse_n: float  #: eq. 8 over the hold


@dataclass(frozen=True, slots=True)
class Summary(_AsDict):
    """Mean and max of a figure across joints or runs, NaN/None ignored."""

    mean: float
    max: float
    count: int  #: how many finite values went in


def _as_record(t_s: npt.ArrayLike, force_n: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Validate a force record: 1-D, same length, finite, strictly increasing times."""
    t = np.asarray(t_s, dtype=np.float64)
    f = np.asarray(force_n, dtype=np.float64)
    if t.ndim != 1 or f.ndim != 1 or t.shape != f.shape:
        raise ValueError(f"t_s and force_n must be 1-D of equal length, got {t.shape}, {f.shape}")
    if t.size == 0:
        raise ValueError("the force record is empty")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(f))):
        raise ValueError("t_s and force_n must be finite (metrics are taken on the true force)")
    if t.size > 1 and not np.all(np.diff(t) > 0.0):
        raise ValueError("t_s must be strictly increasing")
    return t, f


def _check_window(start_s: float, end_s: float, target_n: float) -> None:
    """Reject a reversed window or a non-positive target."""
    if not (math.isfinite(start_s) and math.isfinite(end_s) and end_s >= start_s):
        raise ValueError(f"need a finite window with end ≥ start, got [{start_s}, {end_s}]")
    if not (math.isfinite(target_n) and target_n > 0.0):
        raise ValueError(f"target_n must be a positive force, got {target_n}")


def _window(t: FloatArray, start_s: float, end_s: float) -> slice:
    """Index slice of the samples with start_s ≤ t ≤ end_s (edges ± WINDOW_EPS_S)."""
    lo = int(np.searchsorted(t, start_s - WINDOW_EPS_S, side="left"))
    hi = int(np.searchsorted(t, end_s + WINDOW_EPS_S, side="right"))
    return slice(lo, max(lo, hi))


def _rmse(error_n: FloatArray) -> float:
    """Eq. 8: sqrt(mean(e²)); NaN for an empty window."""
    return float(np.sqrt(np.mean(error_n * error_n))) if error_n.size else math.nan


def _max(values: FloatArray) -> float:
    """Max, NaN for an empty window."""
    return float(np.max(values)) if values.size else math.nan


def _find_contact(f: FloatArray, window: slice, threshold_n: float) -> int | None:
    """Index of the first of ``CONTACT_SAMPLES`` consecutive samples above ``threshold_n``."""
    above = f[window] > threshold_n
    n_runs = above.size - CONTACT_SAMPLES + 1
    if n_runs <= 0:
        return None
    run = above[:n_runs].copy()
    for k in range(1, CONTACT_SAMPLES):
        run &= above[k : k + n_runs]
    hits = np.flatnonzero(run)
    return int(window.start + hits[0]) if hits.size else None


def _find_steady_start(
    t: FloatArray,
    f: FloatArray,
    first: int,
    target_n: float,
    end_s: float,
    band_frac: float,
    band_hold_s: float,
) -> int | None:
    """First index i ≥ first such that every sample in [t_i, t_i + band_hold_s] is in the band.

    Only candidates with t_i + band_hold_s ≤ end_s count, so the hold lies inside the record.
    """
    out_of_band = ~(np.abs(f - target_n) <= band_frac * target_n + _BAND_TOL_N)
    bad_before = np.concatenate(([0], np.cumsum(out_of_band)))  # bad_before[i] = Σ out[:i]
    last = int(np.searchsorted(t, end_s - band_hold_s + WINDOW_EPS_S, side="right"))
    if last <= first:
        return None
    cand = np.arange(first, last)
    hold_end = np.searchsorted(t, t[cand] + band_hold_s + WINDOW_EPS_S, side="right")
    ok = np.flatnonzero(bad_before[hold_end] - bad_before[cand] == 0)
    return int(cand[ok[0]]) if ok.size else None


def joint_metrics(
    t_s: npt.ArrayLike,
    force_n: npt.ArrayLike,
    target_n: float,
    move_start_s: float,
    end_s: float,
    contact_threshold_n: float = CONTACT_THRESHOLD_N,
    band_frac: float = BAND_FRAC,
    band_hold_s: float = BAND_HOLD_S,
    ss_window_s: float = SS_WINDOW_S,
    contact_end_s: float | None = None,
    min_steady_window_s: float = 0.0,
) -> JointMetrics:
    """Metrics of one joint's fit from its true contact force (see the module table).

    ``move_start_s`` is when the joint started moving, ``end_s`` when its regulation ended (the
    joint locked). RMSE is eq. 8, overshoot eq. 9 with F_ss the mean of the last ``ss_window_s``.
    ``contact_end_s`` (default ``end_s``) ends the window of ``rmse_contact_n``: the fit
    comparison takes it to the end of the run, through the hold, so that it says how well the
    joint tracked from first touch to the end of care. ``min_steady_window_s``: the steady
    window of ``rmse_n`` lasts at least this long, running on past ``end_s`` (the locked joint
    still presses) when regulation ended sooner. Raises ValueError on a malformed record or
    window.
    """
    t, f = _as_record(t_s, force_n)
    _check_window(move_start_s, end_s, target_n)
    if not (band_frac > 0.0 and band_hold_s >= 0.0 and ss_window_s > 0.0):
        raise ValueError("band_frac and ss_window_s must be > 0 and band_hold_s ≥ 0")
    nan = math.nan
    move = _window(t, move_start_s, end_s)
    ss = f[_window(t, end_s - ss_window_s, end_s)]
    f_ss = float(np.mean(ss)) if ss.size else nan
    peak = _max(f[move])
    fit_time = end_s - move_start_s

    i_contact = _find_contact(f, move, contact_threshold_n)
    if i_contact is None:
        return JointMetrics(
            False, nan, nan, nan, nan, nan, nan, f_ss, nan, nan, peak, fit_time, nan
        )
    contact_s = float(t[i_contact])
    in_contact = f[i_contact : move.stop]
    f_max = _max(in_contact)
    overshoot = max(0.0, (f_max - f_ss) / f_ss * 100.0) if f_ss > 0.0 else nan
    if contact_end_s is None or contact_end_s <= end_s:
        rmse_contact = _rmse(in_contact - target_n)
    else:
        rmse_contact = _rmse(f[i_contact : _window(t, move_start_s, contact_end_s).stop] - target_n)

    i_steady = _find_steady_start(t, f, i_contact, target_n, end_s, band_frac, band_hold_s)
    if i_steady is None:
        steady_s = settling = rmse = steady_window = nan
    else:
        steady_s = float(t[i_steady])
        settling = steady_s - contact_s
        steady_end = max(end_s, steady_s + min_steady_window_s)
        stop = _window(t, move_start_s, steady_end).stop if steady_end > end_s else move.stop
        rmse = _rmse(f[i_steady:stop] - target_n)
        steady_window = float(t[stop - 1]) - steady_s
    return JointMetrics(
        contacted=True,
        contact_s=contact_s,
        time_to_contact_s=contact_s - move_start_s,
        steady_start_s=steady_s,
        settling_time_s=settling,
        rmse_n=rmse,
        rmse_contact_n=rmse_contact,
        f_ss_n=f_ss,
        f_max_n=f_max,
        overshoot_pct=overshoot,
        peak_n=peak,
        fit_time_s=fit_time,
        steady_window_s=steady_window,
    )


def hold_metrics(
    t_s: npt.ArrayLike, force_n: npt.ArrayLike, target_n: float, start_s: float, end_s: float
) -> HoldMetrics:
    """Max |F − target|, min, max and RMSE (eq. 8) of the force over [start_s, end_s].

    All NaN when no sample falls in the window.
    """
    t, f = _as_record(t_s, force_n)
    _check_window(start_s, end_s, target_n)
    hold = f[_window(t, start_s, end_s)]
    if hold.size == 0:
        return HoldMetrics(math.nan, math.nan, math.nan, math.nan)
    error = hold - target_n
    return HoldMetrics(
        max_abs_error_n=float(np.max(np.abs(error))),
        min_n=float(np.min(hold)),
        max_n=float(np.max(hold)),
        rmse_n=_rmse(error),
    )


def summarise(values: Iterable[float | None]) -> Summary:
    """Mean and max of ``values`` ignoring NaN and None (e.g. one figure over the 4 joints)."""
    finite = np.array([v for v in values if v is not None and math.isfinite(v)], dtype=np.float64)
    if finite.size == 0:
        return Summary(math.nan, math.nan, 0)
    return Summary(float(np.mean(finite)), float(np.max(finite)), int(finite.size))
