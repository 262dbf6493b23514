"""The loop's deadlines on a clock the test drives: lateness, missed deadlines and what is
remembered about each miss (GET /health → loop.recent_misses)."""

from __future__ import annotations

import gc

import pytest

from backend.service.timing import GC_WATCH, RECENT_MISSES, Deadlines


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t

    def sleep(self, s: float) -> None:
        self.t += s


def test_on_time_cycles_miss_nothing() -> None:
    clock = Clock()
    d = Deadlines(0.005, clock=clock, sleep=clock.sleep)
    d.start()
    for _ in range(10):
        assert d.wait() == pytest.approx(0.0)
    assert d.missed == 0 and not d.recent_misses and d.cycles == 10


def test_a_long_stall_counts_the_deadlines_slept_through_and_says_when() -> None:
    GC_WATCH.install()
    gc.collect(0)  # so that "the last collection" is known
    clock = Clock()
    d = Deadlines(0.005, clock=clock, sleep=clock.sleep)
    d.start()
    d.wait()
    clock.t += 0.0135  # the body overran: 13.5 ms, 8.5 ms past the next deadline
    late = d.wait()
    assert d.missed == 1  # one whole period slept through, skipped on the grid
    assert late == pytest.approx(0.0035)  # lateness relative to the deadline it ran at
    (miss,) = d.recent_misses
    assert miss["skipped"] == 1 and miss["late_ms"] == pytest.approx(8.5, abs=0.01)
    assert miss["previous_body_ms"] == pytest.approx(13.5, abs=0.01)
    assert miss["deadline_s"] == pytest.approx(100.010, abs=1e-6)  # the loop's clock
    assert {"wall", "gc_gen", "gc_ms", "gc_thread", "gc_ended_ms_before"} <= miss.keys()
    assert isinstance(miss["gc_thread"], str) and miss["gc_thread"]
    assert float(miss["gc_ended_ms_before"]) >= 0


def test_only_the_last_misses_are_kept() -> None:
    clock = Clock()
    d = Deadlines(0.005, clock=clock, sleep=clock.sleep)
    d.start()
    for _ in range(RECENT_MISSES + 6):
        d.wait()
        clock.t += 0.0105  # every cycle body overruns by more than a period
    assert d.missed >= RECENT_MISSES + 5  # every wait but the first skips a deadline or two
    assert len(d.recent_misses) == RECENT_MISSES
