"""Per-joint fit metrics of a recorded session, from its stored samples and sequencer events.

The figures are those of :func:`backend.control.metrics.joint_metrics` (eq. 8 RMSE, eq. 9
overshoot), taken here on the MEASURED forces — the service has no true force; the experiments
(backend/experiments/run.py) use the simulator's true one. Each joint's feedback force is the
smaller of its two sensors (``JOINT_SENSORS``: P1/P2, P3/P4, P5/P6; joint 4 has the seventh
sensor alone), ignoring a sensor that gave no reading; a sample where neither did is left out.

The windows, on the loop's clock (every figure is then stored relative to the session start):

* **care end** — the last sample in state ``fitting`` or ``fitted``: afterwards the shield is
  releasing (retract, fault) and the force falls on purpose. Samples after it are not used.
* **move start** of joint j — its sequencer event ``joint_started``, else its first sample as
  the joint being driven; a joint that never moved gets a row of NULLs.
* **end** of joint j — its first ``joint_fitted`` event (the joint locked), else the care end.
* ``rmse_contact_n`` runs from the contact to the care end (through the hold), and the steady
  window of ``rmse_n`` lasts at least ``STEADY_WINDOW_MIN_S`` — both as in the experiments.

The measured feedback is first smoothed by a centred moving average of ``SMOOTH_SAMPLES`` (21
samples, 0.105 s at 200 Hz; shorter at the record's ends). The sensors' noise (0.1 N rms on the
simulator) alone would put most samples outside the ±2 % band (±0.12 N at 6 N), so no joint
would ever count as settled, and it would add about +0.3 N to every peak (overshoot) and its
own 0.1 N to every RMSE: figures about the sensor, not the fit. Smoothed, the noise is ~0.02 N.
The stored samples themselves are the raw readings.

The sequencer's events carry the loop time they were published at, at most one 5 ms cycle
after the sequencer's own instant.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import numpy as np

from backend.control.metrics import joint_metrics
from backend.experiments.run import STEADY_WINDOW_MIN_S
from backend.storage.samples import STATE_CODES, SampleBlock
from device.frames import JOINT_SENSORS, N_JOINTS

SMOOTH_SAMPLES = 21  #: the moving average over the measured feedback (odd: centred)
CARE_STATES = (STATE_CODES.index("fitting"), STATE_CODES.index("fitted"))
#: figures that are instants on the clock (stored relative to the session start)
_INSTANTS = ("contact_s", "steady_start_s")
METRIC_FIELDS = ("contacted", "contact_s", "time_to_contact_s", "steady_start_s",
                 "settling_time_s", "rmse_n", "rmse_contact_n", "f_ss_n", "f_max_n",
                 "overshoot_pct", "peak_n", "fit_time_s", "steady_window_s")


def feedback_n(block: SampleBlock, joint: int) -> np.ndarray:
    """Joint ``joint`` (1–4)'s feedback force per sample: the min of its sensors, NaN ignored
    (NaN only where every sensor of the joint gave no reading)."""
    cols = block.force_n[:, list(JOINT_SENSORS[joint - 1])].astype(np.float64)
    if cols.shape[1] == 1:
        return cols[:, 0]
    return np.fmin.reduce(cols, axis=1)


def smooth(values: np.ndarray, window: int = SMOOTH_SAMPLES) -> np.ndarray:
    """Centred moving average over ``window`` samples (fewer at the ends); finite input."""
    n = values.shape[0]
    half = window // 2
    if n == 0 or half == 0:
        return values
    c = np.concatenate(([0.0], np.cumsum(values, dtype=np.float64)))
    i = np.arange(n)
    lo = np.maximum(0, i - half)
    hi = np.minimum(n, i + half + 1)
    out: np.ndarray = (c[hi] - c[lo]) / (hi - lo)
    return out


def _sequencer_times(events: Iterable[dict[str, Any]], kind: str) -> dict[int | None, float]:
    """The loop time of the first sequencer event ``kind`` per joint."""
    out: dict[int | None, float] = {}
    for detail in events:
        if detail.get("event") != kind:
            continue
        t = detail.get("t_s")
        joint = detail.get("joint")
        if isinstance(t, int | float) and joint not in out:
            out[joint] = float(t)
    return out


def fit_time_s(events: Iterable[dict[str, Any]], loop_t0_s: float) -> float | None:
    """Seconds from the session start to "all four joints fitted", None if never."""
    t = _sequencer_times(events, "fitted").get(None)
    return None if t is None else round(t - loop_t0_s, 4)


def _null_row(joint: int) -> dict[str, Any]:
    row: dict[str, Any] = dict.fromkeys(METRIC_FIELDS)
    row.update(joint=joint, contacted=False, move_start_s=None, end_s=None)
    return row


def _plain(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def joint_rows(
    block: SampleBlock, events: list[dict[str, Any]], target_n: float, loop_t0_s: float
) -> list[dict[str, Any]]:
    """One row per joint (1–4) of ``joint_metrics`` columns; ``events`` are the details of the
    session's ``sequencer`` audit events (``event``, ``joint``, ``t_s``)."""
    care = np.flatnonzero(np.isin(block.state, CARE_STATES))
    if care.size == 0 or not (math.isfinite(target_n) and target_n > 0):
        return [_null_row(j) for j in range(1, N_JOINTS + 1)]
    care_end = float(block.t_s[care[-1]])
    started = _sequencer_times(events, "joint_started")
    fitted = _sequencer_times(events, "joint_fitted")
    rows = []
    for j in range(1, N_JOINTS + 1):
        force = feedback_n(block, j)
        t = block.t_s
        keep = np.isfinite(force) & (t <= care_end)
        t, force = t[keep], force[keep]
        if t.size > 1:  # strictly increasing, as the metrics need
            inc = np.concatenate(([True], np.diff(t) > 0))
            t, force = t[inc], force[inc]
        force = smooth(force)
        start = started.get(j)
        if start is None:
            driven = np.flatnonzero(block.joint == j)
            start = float(block.t_s[driven[0]]) if driven.size else None
        if start is None or t.size == 0 or start > care_end:
            rows.append(_null_row(j))
            continue
        end = min(fitted.get(j, care_end), care_end)
        end = max(end, start)
        m = joint_metrics(t, force, target_n, start, end, contact_end_s=care_end,
                          min_steady_window_s=STEADY_WINDOW_MIN_S).as_dict()
        for key in _INSTANTS:
            if m[key] is not None:
                m[key] = float(m[key]) - loop_t0_s  # type: ignore[arg-type]
        row = {k: _plain(m[k]) for k in METRIC_FIELDS}
        row.update(joint=j, contacted=bool(m["contacted"]), move_start_s=start - loop_t0_s,
                   end_s=end - loop_t0_s)
        rows.append(row)
    return rows
