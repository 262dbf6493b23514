"""The control loop on the serial path: SerialBoard over a real pseudo-terminal to the board
emulator (the same bytes as the STM32), run as its own process — as the real board has its own
CPU — and driven through its control socket. Start-up handshake, the whole raise/fit, E-STOP on
the wire, link loss that latches FAULT and never resumes by itself, garbage on the line."""

from __future__ import annotations

import contextlib
import itertools
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from backend.service.loop import ControlLoop, LoopConfig
from device.emulator_control import send_control
from device.frames import Status
from device.serial_board import SerialBoard
from device.sim.patients import get_patient
from tests.service.test_loop import cmd, fit_to_joint_2, ready, wait_state


class EmulatorProcess:
    """``shieldcare emulator`` in a subprocess: its pty (through a stable symlink) and its
    control socket. ``clock`` (set by the fixture: the loop's time) stamps ``injected_at``, the
    first command other than ``status`` — the first fault the test injected itself."""

    def __init__(self, tmp: Path) -> None:
        self.clock: Callable[[], float] | None = None
        self.injected_at: float | None = None
        self.link = str(tmp / "board")
        self.control = str(tmp / "control.sock")
        exe = str(Path(sys.executable).parent / "shieldcare")
        self.proc = subprocess.Popen(
            [exe, "emulator", "--patient", "person1", "--seed", "0", "--link", self.link,
             "--control", self.control],
            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        assert self.proc.stdout is not None
        self.first_path = self.proc.stdout.readline().strip()
        end = time.monotonic() + 10
        while not Path(self.control).exists():
            assert time.monotonic() < end, "the emulator's control socket did not appear"
            time.sleep(0.02)

    def send(self, line: str) -> str:
        if self.injected_at is None and self.clock is not None and line.split()[0] != "status":
            self.injected_at = self.clock()
        answer = send_control(self.control, line)
        assert answer.startswith("ok"), answer
        return answer

    def status(self) -> dict[str, Any]:
        data: dict[str, Any] = json.loads(self.send("status")[3:])
        return data

    def stop(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(5)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        if self.proc.stdout is not None:
            self.proc.stdout.close()


class HostStalls:
    """A thread of the test process that sleeps 5 ms at a time and records the longest gap
    between its wake-ups during which the process itself hardly ran (CPU time advanced by less
    than half the gap): the machine keeping this process — the serial I/O thread with it — off
    the CPUs. A gap the process spent computing (a collection, a thread holding the interpreter
    lock) is the host's own and does not count."""

    def __init__(self) -> None:
        self.max_gap_ms = 0.0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="host-stalls", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        last, last_cpu = time.perf_counter(), time.process_time()
        while not self._stop.wait(0.005):
            now, cpu = time.perf_counter(), time.process_time()
            gap = now - last
            if cpu - last_cpu < gap / 2:
                self.max_gap_ms = max(self.max_gap_ms, gap * 1e3)
            last, last_cpu = now, cpu

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()


Scenario = Callable[[ControlLoop, EmulatorProcess], None]
ATTEMPTS = 3
#: a 10 ms gap where 5 were expected, on either side, plus a few ms more, and 15 ms pass silently
STALL_MS = 10.0
#: the faults a stall of either side causes: the host's silence rules, the board's deadman
TIMING_FAULTS = frozenset({"link_lost", "no_frames", "STALE_DATA", "LOOP_OVERRUN",
                           "BOARD_DEADMAN"})


def _timing_faults(loop: ControlLoop, before_t: float | None) -> list[str]:
    """The timing faults the loop latched before loop time ``before_t`` (None: at any time)."""
    events, _, _ = loop.events.read(0)
    return [str(e.data.get("code")) for e in events
            if e.kind == "fault" and e.data.get("code") in TIMING_FAULTS
            and (before_t is None or e.t_s < before_t)]


@pytest.fixture
def serial_loop(tmp_path: Path) -> Callable[[Scenario], None]:
    """Run a scenario against a fresh emulator and control loop.

    The emulator stands in for a board with its own CPU, but both it and the test process are
    programs on a shared machine. Either one kept off the CPUs for 15 ms, and no SENSOR frame
    reaches the loop in time: the host rightly declares the link lost (at 50 ms the board's
    deadman vents). An attempt is void, and run again (ATTEMPTS in all, each void one a warning
    with its failure), only when both hold: a stall of STALL_MS was measured — the emulator's
    ``max_cycle_gap_ms``, or HostStalls here — and a timing fault latched before the test
    injected anything itself. Any other failure, or the last attempt's, fails the test, with the
    emulator's, the host's, the loop's and the link's figures.
    """
    runs = itertools.count(1)

    def run(scenario: Scenario) -> None:
        run_no = next(runs)
        for attempt in range(1, ATTEMPTS + 1):
            tmp = tmp_path / f"r{run_no}a{attempt}"  # short: a UNIX socket path has 108 bytes
            tmp.mkdir()
            with contextlib.ExitStack() as stack:
                emu = EmulatorProcess(tmp)
                stack.callback(emu.stop)
                loop = ControlLoop(SerialBoard(emu.link),
                                   LoopConfig(sim_bmi=get_patient("person1").bmi))
                loop.start()
                stack.callback(loop.stop)
                emu.clock = lambda loop=loop: loop.snapshot.t_s
                host = HostStalls()  # after start(): its collection holds the lock ~30 ms
                stack.callback(host.stop)
                try:
                    scenario(loop, emu)
                    return
                except AssertionError as exc:
                    emu_gap = float(emu.status()["max_cycle_gap_ms"])
                    timing = _timing_faults(loop, emu.injected_at)
                    figures = (f"emulator max_cycle_gap_ms={emu_gap:.1f}; "
                               f"host max_gap_ms={host.max_gap_ms:.1f}; timing faults {timing}; "
                               f"loop missed={loop.timing.missed}; link={loop.link}")
                    stalled = max(emu_gap, host.max_gap_ms) >= STALL_MS
                    if not (stalled and timing) or attempt == ATTEMPTS:
                        raise AssertionError(f"{exc}\n(attempt {attempt}: {figures})") from exc
                    warnings.warn(f"attempt {attempt} void, the machine stalled: {figures}; "
                                  f"it failed with: {exc}", stacklevel=1)

    return run


def test_serial_start_raise_fit_and_estop(serial_loop: Callable[[Scenario], None]) -> None:
    def scenario(loop: ControlLoop, _emu: EmulatorProcess) -> None:
        ready(loop)  # the start-up acknowledgement confirmed
        assert cmd(loop, "hatch", open=True).ok
        assert cmd(loop, "raise").ok
        wait_state(loop, "raised", 6.0)
        assert cmd(loop, "fit", target_n=6.0).ok
        time.sleep(1.0)
        assert loop.snapshot.state == "fitting" and loop.snapshot.fault is None
        assert cmd(loop, "estop").ok
        end = time.monotonic() + 1.0
        while not loop.snapshot.board_status & Status.ESTOP and time.monotonic() < end:
            time.sleep(0.01)
        assert loop.snapshot.board_status & Status.ESTOP, "the board did not latch the E-STOP"
        assert cmd(loop, "reset").ok
        wait_state(loop, "stowed", 8.0)

    serial_loop(scenario)


def test_link_loss_latches_fault_and_needs_a_person(
    serial_loop: Callable[[Scenario], None],
) -> None:
    def scenario(loop: ControlLoop, emu: EmulatorProcess) -> None:
        ready(loop)
        emu.send("disconnect")  # the cable is pulled
        wait_state(loop, "fault", 2.0)
        fault = loop.snapshot.fault
        assert fault is not None and fault["source"] in ("board", "safety")
        assert not cmd(loop, "reset").ok  # the board is still gone: refused
        emu.send("reconnect")
        time.sleep(1.0)  # the link comes back …
        assert loop.snapshot.state == "fault"  # … but nothing resumes by itself
        end = time.monotonic() + 3.0
        while True:
            reply = cmd(loop, "reset")
            if reply.ok or time.monotonic() > end:
                break
            time.sleep(0.2)
        assert reply.ok, reply.reason
        wait_state(loop, "stowed", 8.0)

    serial_loop(scenario)


def test_unplugged_during_a_fit_the_board_vents_by_itself(
    serial_loop: Callable[[Scenario], None],
) -> None:
    """Serial unplug during a fit: the board vents on its deadman 50 ms after the last command
    it got, the host latches FAULT after 3 silent cycles; nothing resumes when it is back."""
    def scenario(loop: ControlLoop, emu: EmulatorProcess) -> None:
        ready(loop)
        fit_to_joint_2(loop, raised_within_s=6.0)
        emu.send("disconnect")
        wait_state(loop, "fault", 2.0)
        fault = loop.snapshot.fault
        assert fault is not None and fault["code"] in ("link_lost", "STALE_DATA"), fault
        time.sleep(0.2)  # 4 × the deadman
        out = emu.status()["applied"]
        assert out["valve_v"] == 0.0 and out["solenoid_mask"] == 0b1111, out  # venting on its own
        time.sleep(1.0)
        assert max(emu.status()["true_force_n"]) < 0.5  # released
        emu.send("reconnect")
        time.sleep(1.0)
        assert loop.snapshot.state == "fault"

    serial_loop(scenario)


def test_garbage_on_the_line_during_a_fit_changes_nothing(
    serial_loop: Callable[[Scenario], None],
) -> None:
    """Garbage on the line: skipped and counted, no fault, the fit goes on."""
    def scenario(loop: ControlLoop, emu: EmulatorProcess) -> None:
        ready(loop)
        fit_to_joint_2(loop, raised_within_s=6.0)
        for _ in range(5):
            emu.send("garbage 200")
            time.sleep(0.05)
        wait_state(loop, "fitted", 15.0)
        assert loop.snapshot.fault is None
        link = loop.link
        assert link is not None and link.garbage_runs + link.crc_errors + link.length_errors > 0

    serial_loop(scenario)


def _void_warnings(caught: list[warnings.WarningMessage]) -> list[str]:
    return [str(w.message) for w in caught if "void, the machine stalled" in str(w.message)]


def _stall_ms(void: str, side: str | None = None) -> float:
    """The gap a void attempt's warning names for ``side`` (emulator, host; None: the longer)."""
    gaps = {k: float(v) for k, v in re.findall(r"(emulator|host) max_\w*gap_ms=([0-9.]+)", void)}
    return gaps[side] if side is not None else max(gaps.values())


def _stop_this_process(s: float) -> None:
    """Have the machine stop every thread of this process for ``s`` seconds (SIGSTOP, SIGCONT
    from a child: the process cannot wake itself)."""
    if os.isatty(0) and os.getpgrp() == os.getpid():
        # run straight from an interactive shell, the shell would take a stopped pytest for a
        # stopped job and leave it in the background
        pytest.skip("stops its own process: run it through `make test`, or not from a terminal")
    subprocess.run(["sh", "-c", f"kill -STOP {os.getpid()}; sleep {s}; kill -CONT {os.getpid()}"],
                   check=True)


def _stop_the_emulator(emu: EmulatorProcess, s: float) -> None:
    emu.proc.send_signal(signal.SIGSTOP)
    try:
        time.sleep(s)
    finally:
        emu.proc.send_signal(signal.SIGCONT)


def _attempts(serial_loop: Callable[[Scenario], None], scenario: Scenario) -> list[str]:
    """Run ``scenario`` through the harness; the void warnings it gave."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        serial_loop(scenario)
    return _void_warnings(caught)


@pytest.mark.parametrize("side", ["emulator", "host"])
def test_only_an_attempt_the_machine_stalled_is_run_again(
    serial_loop: Callable[[Scenario], None], side: str,
) -> None:
    """The harness itself. Void and run again: an attempt in which the machine stopped the
    emulator, or the test process, for 60 ms before the test injected anything (the link is
    lost, or the board's deadman vents). Not void: a failure with both sides steady, and one
    whose timing fault came after the test's own injection."""
    attempts: list[str] = []

    def stalled_once(loop: ControlLoop, emu: EmulatorProcess) -> None:
        attempts.append("stalled")
        ready(loop)
        if len(attempts) == 1:
            if side == "emulator":
                _stop_the_emulator(emu, 0.06)
            else:
                _stop_this_process(0.06)
            wait_state(loop, "fault", 2.0)
        assert loop.snapshot.fault is None, loop.snapshot.fault

    void = _attempts(serial_loop, stalled_once)
    assert void and void[0].startswith("attempt 1 void"), void
    assert _stall_ms(void[0], side) >= 55.0, void
    assert "it failed with: " in void[0], void  # what the void attempt failed on is kept
    assert len(attempts) == 1 + len(void)  # the last attempt passed

    def always_fails(loop: ControlLoop, emu: EmulatorProcess) -> None:
        attempts.append("failing")
        ready(loop)
        raise AssertionError("a real failure")

    with pytest.raises(AssertionError, match=r"a real failure\n\(attempt \d: emulator"):
        void = _attempts(serial_loop, always_fails)
    # never run again unless the machine, meanwhile, really stalled one side into a timing fault
    assert attempts.count("failing") == 1

    def fails_after_its_own_injection(loop: ControlLoop, emu: EmulatorProcess) -> None:
        attempts.append("injected")
        ready(loop)
        emu.send("supply 118")  # the test's first injection: from here, faults are its own
        _stop_the_emulator(emu, 0.06)
        wait_state(loop, "fault", 2.0)
        raise AssertionError("a failure after the test's own fault")

    with pytest.raises(AssertionError, match=r"own fault\n\(attempt 1: emulator") as failed:
        _attempts(serial_loop, fails_after_its_own_injection)
    assert attempts.count("injected") == 1
    assert _stall_ms(str(failed.value), "emulator") >= 55.0, failed.value
