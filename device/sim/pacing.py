"""Real-time pacing of the software plant: the service's simulator mode (DESIGN.md §3).

:class:`ShieldPlant` never sleeps, so batch runs go as fast as the CPU allows. When it stands in
for the board, :func:`run_paced` steps it once per sample period against absolute deadlines
``t0 + k·period`` on the monotonic clock: a slow cycle does not push the later ones back (no
drift), the simulated time never runs ahead of the wall clock, and every cycle's lateness is
recorded. A loop that falls behind catches up by running its missed cycles back to back (the
plant's time stays in step with the wall clock); if it is more than ``max_catchup_s`` behind
(a stalled process, a suspended VM) it drops the backlog and restarts the grid from now, and
counts a *resync*.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

from device.frames import CommandFrame, SensorFrame
from device.sim.plant import ShieldPlant

#: a command source: the last sensor frame (None before the first step) → the next command
CommandSource = Callable[[SensorFrame | None], CommandFrame]


@dataclass(frozen=True, slots=True)
class PacerStats:
    """How well a paced loop kept time (seconds)."""

    period_s: float
    cycles: int  #: deadlines waited for
    late_cycles: int  #: cycles that reached their deadline later than the tolerance
    max_lateness_s: float  #: the worst lateness of any cycle
    mean_lateness_s: float  #: mean over all cycles (on-time cycles count as 0)
    resyncs: int  #: times the backlog exceeded max_catchup_s and the grid restarted
    elapsed_s: float  #: wall time from start() to the last deadline reached

    def __str__(self) -> str:
        return (
            f"{self.cycles} cycles of {self.period_s * 1e3:g} ms in {self.elapsed_s:.3f} s: "
            f"{self.late_cycles} late (max {self.max_lateness_s * 1e3:.2f} ms, "
            f"mean {self.mean_lateness_s * 1e3:.3f} ms), {self.resyncs} resyncs"
        )


class Pacer:
    """Waits for absolute deadlines ``t0 + k·period_s`` on a monotonic clock.

    ``wait()`` returns at (or after) the next deadline and records how late it was. A cycle is
    *late* when its deadline had already passed by more than ``late_tolerance_s`` (default: a
    fifth of the period) — the few tens of µs a sleep overshoots are not lateness. ``clock``
    and ``sleep`` can be replaced (tests use a fake clock).
    """

    def __init__(
        self,
        period_s: float = 0.005,
        *,
        late_tolerance_s: float | None = None,
        max_catchup_s: float = 0.25,
        clock: Callable[[], float] = time.perf_counter,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        if not (period_s > 0.0 and math.isfinite(period_s)):
            raise ValueError(f"period_s must be a positive number of seconds, got {period_s!r}")
        self.period_s = period_s
        self.late_tolerance_s = period_s / 5.0 if late_tolerance_s is None else late_tolerance_s
        self.max_catchup_s = max_catchup_s
        self._clock = clock
        self._sleep = sleep
        self._t0: float | None = None
        self._k = 0  # deadlines reached since the grid (re)started at _t0
        self.cycles = 0
        self.late_cycles = 0
        self.resyncs = 0
        self.max_lateness_s = 0.0
        self._sum_lateness_s = 0.0
        self._t_start = 0.0
        self._t_last = 0.0

    def start(self) -> None:
        """Start the grid now: the first deadline is one period from now."""
        self._t0 = self._t_start = self._t_last = self._clock()
        self._k = 0

    def wait(self) -> float:
        """Sleep until the next deadline; returns this cycle's lateness (s, 0 when on time)."""
        if self._t0 is None:
            self.start()
        assert self._t0 is not None
        self._k += 1
        # the deadline from t0 and the cycle count, never from the previous wake-up: no drift
        deadline = self._t0 + self._k * self.period_s
        now = self._clock()
        lateness = 0.0
        if now < deadline:
            while now < deadline:  # loop: a sleep may return early (signals, clock granularity)
                self._sleep(deadline - now)
                now = self._clock()
        else:
            lateness = now - deadline
            if lateness > self.max_catchup_s:
                # too far behind to catch up: drop the backlog, restart the grid from now
                self.resyncs += 1
                self._t0 = now
                self._k = 0
        self.cycles += 1
        if lateness > self.late_tolerance_s:
            self.late_cycles += 1
        self.max_lateness_s = max(self.max_lateness_s, lateness)
        self._sum_lateness_s += lateness
        self._t_last = now
        return lateness

    @property
    def stats(self) -> PacerStats:
        """The figures so far."""
        return PacerStats(
            period_s=self.period_s,
            cycles=self.cycles,
            late_cycles=self.late_cycles,
            max_lateness_s=self.max_lateness_s,
            mean_lateness_s=self._sum_lateness_s / self.cycles if self.cycles else 0.0,
            resyncs=self.resyncs,
            elapsed_s=self._t_last - self._t_start,
        )


def run_paced(
    plant: ShieldPlant,
    command_source: CommandSource,
    n_steps: int,
    *,
    speed: float | None = 1.0,
    on_frame: Callable[[SensorFrame], None] | None = None,
    pacer: Pacer | None = None,
) -> PacerStats:
    """Step ``plant`` ``n_steps`` times, each on its own deadline, as the board would.

    Each cycle asks ``command_source`` for a command (given the last frame), steps the plant,
    waits for the end of the sample period and then hands the frame to ``on_frame`` — so a frame
    is delivered no earlier than the wall-clock time it describes. ``speed`` scales the pace
    (2.0: twice real time); ``None`` runs unpaced, as fast as possible. Returns the timing.
    """
    if pacer is None:
        if speed is not None and not speed > 0.0:
            raise ValueError(f"speed must be > 0 or None (unpaced), got {speed!r}")
        period = plant.config.dt_s / speed if speed is not None else 0.0
        pacer = Pacer(period) if period > 0.0 else None
    frame: SensorFrame | None = None
    if pacer is None:  # unpaced: batch speed, timing reported for symmetry
        t0 = time.perf_counter()
        for _ in range(n_steps):
            frame = plant.step(command_source(frame))
            if on_frame is not None:
                on_frame(frame)
        return PacerStats(0.0, n_steps, 0, 0.0, 0.0, 0, time.perf_counter() - t0)
    pacer.start()
    for _ in range(n_steps):
        frame = plant.step(command_source(frame))
        pacer.wait()
        if on_frame is not None:
            on_frame(frame)
    return pacer.stats
