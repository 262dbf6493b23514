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
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

WINDOW = 12_000  #: 60 s at 200 Hz
RECENT_MISSES = 20  #: missed deadlines remembered with their circumstances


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
        #: the last missed deadlines, newest last (GET /health → loop.recent_misses)
        self.recent_misses: deque[dict[str, float | int | str]] = deque(maxlen=RECENT_MISSES)
        self._next = 0.0
        self._cycle_start = 0.0
        self._lock = threading.Lock()  # only for a consistent snapshot; the loop holds it ~µs

    def start(self) -> None:
        """The grid starts now."""
        self._next = self._clock() + self.period_s

    def wait(
        self, wake: threading.Event | None = None, urgent: Callable[[], None] | None = None
    ) -> float:
        """Sleep until the next deadline; return the lateness (s) of this cycle's start.

        With ``wake`` and ``urgent``: a ``wake.set()`` from another thread during the sleep
        runs ``urgent()`` at once (E-STOP), then the sleep goes on to the same deadline.
        """
        now = self._clock()
        body = now - self._cycle_start if self.cycles else 0.0
        if body > self.max_body_s:
            self.max_body_s = body
        remaining = self._next - now
        if wake is not None and urgent is not None:
            while remaining > 0:
                if wake.wait(remaining):
                    wake.clear()
                    urgent()
                now = self._clock()
                remaining = self._next - now
        elif remaining > 0:
            self._sleep(remaining)
            now = self._clock()
        late = now - self._next
        if late >= self.period_s:
            # the deadlines slept through are lost: count them, resume on the grid
            skipped = math.floor(late / self.period_s)
            self.missed += skipped
            self._record_miss(late, skipped, body, now)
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

    def _record_miss(self, late: float, skipped: int, body: float, now: float) -> None:
        """What an operator (or the soak) needs to tell why a deadline was missed: when, by
        how much, the cycle body before it, and what the garbage collector did last.

        ``deadline_s`` is the missed deadline on the loop's clock (CLOCK_MONOTONIC in the
        service, shared by every process on the machine), so that another process — the
        soak's stall probe — can say whether the whole machine stalled at that moment."""
        self.recent_misses.append({
            "wall": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "deadline_s": round(now - late, 6),
            "late_ms": round(late * 1e3, 3), "skipped": skipped,
            "previous_body_ms": round(body * 1e3, 3),
            **GC_WATCH.last_before(time.perf_counter()),
        })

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


class GcWatch:
    """The garbage collector's pauses (any thread's: they hold the GIL, so the loop waits)."""

    def __init__(self) -> None:
        self.max_ms = [0.0, 0.0, 0.0]
        self.count = [0, 0, 0]
        self._t = 0.0
        #: the last collection: generation, pause (ms), thread, perf_counter at its end
        self.last: tuple[int, float, str, float] = (0, 0.0, "", 0.0)

    def install(self) -> None:
        """Start watching (idempotent)."""
        import gc

        if self._callback not in gc.callbacks:
            gc.callbacks.append(self._callback)

    def _callback(self, phase: str, info: dict[str, int]) -> None:
        if phase == "start":
            self._t = time.perf_counter()
            return
        g = info.get("generation", 0)
        end = time.perf_counter()
        ms = (end - self._t) * 1e3
        self.count[g] += 1
        if ms > self.max_ms[g]:
            self.max_ms[g] = ms
        self.last = (g, ms, threading.current_thread().name, end)

    def last_before(self, now: float) -> dict[str, float | int | str]:
        """The last collection, and how long before ``now`` (perf_counter, s) it ended."""
        g, ms, thread, end = self.last
        return {"gc_gen": g, "gc_ms": round(ms, 3), "gc_thread": thread,
                "gc_ended_ms_before": round((now - end) * 1e3, 3) if end else -1.0}

    def as_dict(self) -> dict[str, list[float] | list[int]]:
        """JSON-ready: max pause (ms) and count per generation 0, 1, 2."""
        return {"gc_max_ms": [round(x, 3) for x in self.max_ms], "gc_count": list(self.count)}


GC_WATCH = GcWatch()


class GcPacer:
    """The loop runs the garbage collector itself, right after its write, when the rest of the
    period is slack — instead of the collector stopping every thread (GIL held) whenever some
    web thread happens to cross a threshold, which is where most missed deadlines came from.

    ``install()`` turns automatic collection off for the process; ``step()`` (loop thread, once
    per cycle) collects the young generation once ``young_limit`` objects are pending, every
    ``mid_every``-th time the middle one too, and the old one every ``full_every_s``.
    ``uninstall()`` gives collection back to the interpreter (when the loop stops).
    """

    def __init__(self, young_limit: int = 500, mid_every: int = 10,
                 full_every_s: float = 120.0) -> None:
        self.young_limit = young_limit
        self.mid_every = mid_every
        self.full_every_s = full_every_s
        self.collections = [0, 0, 0]
        self._last_full = time.monotonic()
        self._young = 0
        self._was_enabled = True

    def install(self) -> None:
        import gc

        self._was_enabled = gc.isenabled()
        gc.disable()

    def uninstall(self) -> None:
        import gc

        if self._was_enabled:
            gc.enable()

    def step(self) -> None:
        import gc

        if gc.get_count()[0] < self.young_limit:
            return
        now = time.monotonic()
        if now - self._last_full >= self.full_every_s:
            gen = 2
            self._last_full = now
        else:
            self._young += 1
            gen = 1 if self._young % self.mid_every == 0 else 0
        gc.collect(gen)
        self.collections[gen] += 1
