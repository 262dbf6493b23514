"""The soak's judgement of its missed deadlines (bench/soak.py): the stall probe sees a real
stall of the machine, and a miss counts as the machine's only when the loop resumed with it."""

from __future__ import annotations

import os
import shutil
import signal
import time
from pathlib import Path

from bench.soak import _machine_stall, _start_probe, _stop_probe, _unexplained
from tests.firmware.conftest import missing


def _miss(deadline_s: float, late_ms: float, skipped: int = 1) -> dict[str, object]:
    return {"deadline_s": deadline_s, "late_ms": late_ms, "skipped": skipped}


def test_a_stall_the_loop_resumed_with_explains_the_miss() -> None:
    # the machine stopped 1 ms before the deadline for 7 ms; the loop woke 6 ms late
    stalls = [(1, 99.999, 7.0)]
    assert _machine_stall(_miss(100.0, 6.0), stalls) == "cpu 1: 7.0 ms from -1.0 ms"
    # a stall that ended 3 ms before the loop woke leaves the rest of the delay unexplained
    assert _machine_stall(_miss(100.0, 9.0), [(0, 99.999, 7.0)]) is None
    # one that began after the loop woke has nothing to do with it
    assert _machine_stall(_miss(100.0, 6.0), [(0, 100.007, 7.0)]) is None
    # nor one long before
    assert _machine_stall(_miss(100.0, 6.0), [(0, 98.0, 7.0)]) is None


def test_unexplained_counts_skipped_deadlines_and_those_beyond_the_records() -> None:
    explained = {**_miss(1.0, 6.0), "machine_stall": "cpu 0: 7.0 ms from -1.0 ms"}
    lone = {**_miss(2.0, 11.0, skipped=2), "machine_stall": None}
    assert _unexplained([explained], 1) == 0
    assert _unexplained([explained, lone], 3) == 2  # a record of 2 skipped deadlines
    assert _unexplained([explained], 4) == 3  # 3 missed with no record kept: not judged


def test_the_probe_sees_the_machine_stop(tmp_path: Path) -> None:
    if shutil.which("cc") is None and shutil.which("gcc") is None:
        missing("no C compiler for bench/stallprobe.c")  # fails under `make test`
    probe = _start_probe(tmp_path)
    assert probe is not None
    try:
        time.sleep(0.3)  # running on its 1 ms grid
        stopped = time.monotonic()
        os.kill(probe.pid, signal.SIGSTOP)  # as a hypervisor would: every thread, at once
        sent = time.monotonic()  # this thread may itself be held off between the two readings
        time.sleep(0.05)
        resumed = time.monotonic()
        os.kill(probe.pid, signal.SIGCONT)
        time.sleep(0.2)
    finally:
        report = _stop_probe(probe)
    assert report is not None and probe.returncode == 0
    cpus = report["cpus"]
    assert len(cpus) == os.cpu_count() and all(c["wakeups"] > 200 for c in cpus)
    seen = [s for s in report["stalls"] if s[2] >= 40.0]  # ~50 ms, on the probe's clock
    assert {s[0] for s in seen} == {c["cpu"] for c in cpus}  # every CPU's thread saw it
    # when it happened: each stall (from the deadline it missed to its late wake-up) spans the
    # stop — begun by the time SIGSTOP was sent, not over before SIGCONT
    assert all(at <= sent + 0.002 and at + late / 1e3 >= resumed for _, at, late in seen), (
        stopped, sent, resumed, seen)
    assert all(c["max_ms"] >= 40.0 and c["over_5ms"] >= 1 for c in cpus)
