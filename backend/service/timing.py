"""The control loop's own clock: absolute deadlines and how late each cycle started.

Deadlines are ``t0 + k·period`` on the monotonic clock, so a slow cycle never pushes the later
ones back. A cycle that starts more than one period late has *missed* the deadlines it slept
through: they are counted, and the grid skips them (a real board cannot be commanded in the
past). The lateness of the last ``window`` cycles is kept for percentiles, which are computed by
the reader (the API thread), never by the loop.
"""

from __future__ import annotations

import math
import threading
import time
from array import array
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

WINDOW = 12_000  #: 60 s at 200 Hz


@dataclass(frozen=True, slots=True)
class LoopTiming:
    """How well the loop kept time (ms, counts)."""

    rate_hz: float  #: cycles per second over the window
    late_p50_ms: float
    late_p99_ms: float
    late_max_ms: float
    cycles: int  #: cycles run since start
    missed: int  #: deadlines skipped since start (cycles that never ran)
    late_cycles: int  #: cycles that started more than 1 ms late
    overrun_ms_max: float  #: the longest cycle body since start

    def as_dict(self) -> dict[str, float | int]:
        """JSON-ready."""
        return {
            "rate_hz": round(self.rate_hz, 2),
            "late_p50_ms": round(self.late_p50_ms, 4),
            "late_p99_ms": round(self.late_p99_ms, 4),
            "late_max_ms": round(self.late_max_ms, 4),
            "cycles": self.cycles,
            "missed": self.missed,
            "late_cycles": self.late_cycles,
            "cycle_max_ms": round(self.overrun_ms_max, 4),
        }


class Deadlines:
    """Waits for the next absolute deadline and records the lateness (loop thread only)."""

    def __init__(
        self,
        period_s: float,
        window: int = WINDOW,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self.period_s = period_s
        self._clock = clock
        self._sleep = sleep
        self._window = window
        self._late = array("d", [0.0] * window)
        self._starts = array("d", [0.0] * window)
        self._n = 0
        self.cycles = 0
        self.missed = 0
        self.late_cycles = 0
        self.max_body_s = 0.0
        self._next = 0.0
        self._cycle_start = 0.0
        self._lock = threading.Lock()  # only for a consistent snapshot; the loop holds it ~µs

    def start(self) -> None:
        """The grid starts now."""
        self._next = self._clock() + self.period_s

    def wait(self) -> float:
        """Sleep until the next deadline; return the lateness (s) of this cycle's start."""
        now = self._clock()
        body = now - self._cycle_start if self.cycles else 0.0
        if body > self.max_body_s:
            self.max_body_s = body
        remaining = self._next - now
        if remaining > 0:
            self._sleep(remaining)
            now = self._clock()
        late = now - self._next
        if late >= self.period_s:
            # the deadlines slept through are lost: count them, resume on the grid
            skipped = math.floor(late / self.period_s)
            self.missed += skipped
            self._next += skipped * self.period_s
            late -= skipped * self.period_s
        late = max(late, 0.0)
        self._next += self.period_s
        i = self._n % self._window
        with self._lock:
            self._late[i] = late
            self._starts[i] = now
            self._n += 1
        self.cycles += 1
        if late > 0.001:
            self.late_cycles += 1
        self._cycle_start = now
        return late

    def snapshot(self) -> LoopTiming:
        """Percentiles over the last window (call from any thread)."""
        with self._lock:
            n = min(self._n, self._window)
            late = np.frombuffer(self._late, dtype=np.float64)[:n].copy()
            starts = np.frombuffer(self._starts, dtype=np.float64)[:n].copy()
        if n == 0:
            return LoopTiming(0.0, 0.0, 0.0, 0.0, 0, self.missed, 0, 0.0)
        span = float(starts.max() - starts.min())
        rate = (n - 1) / span if span > 0 else 0.0
        p50, p99 = np.percentile(late, [50, 99]) * 1e3
        return LoopTiming(
            rate_hz=rate,
            late_p50_ms=float(p50),
            late_p99_ms=float(p99),
            late_max_ms=float(late.max() * 1e3),
            cycles=self.cycles,
            missed=self.missed,
            late_cycles=self.late_cycles,
            overrun_ms_max=self.max_body_s * 1e3,
        )

    def reset_stats(self) -> None:
        """Forget the window and counters (a benchmark's phase boundary)."""
        with self._lock:
            self._n = 0
        self.missed = 0
        self.late_cycles = 0
        self.max_body_s = 0.0
