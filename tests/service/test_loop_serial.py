"""The control loop on the serial path: SerialBoard over a real pseudo-terminal to the board
emulator (the same bytes as the STM32), run as its own process — as the real board has its own
CPU — and driven through its control socket. Start-up handshake, the whole raise/fit, E-STOP on
the wire, link loss that latches FAULT and never resumes by itself, garbage on the line."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import tempfile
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
from tests.service.test_loop import cmd, fit_to_joint_2, wait_state


class EmulatorProcess:
    """``shieldcare emulator`` in a subprocess: its pty (through a stable symlink) and its
    control socket."""

    def __init__(self, tmp: Path) -> None:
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
    """A thread of the test process that sleeps 2 ms at a time and records how late it wakes:
    the machine or the interpreter lock keeping this process's threads — the serial I/O thread
    among them — from running. (The loop thread may run at a real-time priority; this one, like
    the I/O thread, does not.)"""

    def __init__(self) -> None:
        self.max_gap_ms = 0.0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="host-stalls", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        last = time.perf_counter()
        while not self._stop.wait(0.002):
            now = time.perf_counter()
            self.max_gap_ms = max(self.max_gap_ms, (now - last) * 1e3)
            last = now

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()


def ready(loop: ControlLoop, timeout_s: float = 3.0) -> None:
    """Until the loop has cycled, stowed, and the board confirmed the start-up acknowledgement
    (a new Snapshot says "stowed" before the first cycle)."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        snap = loop.snapshot
        if snap.cycles > 0 and snap.state == "stowed" and not snap.board_needs_ack:
            return
        time.sleep(0.01)
    raise AssertionError(f"not ready after {timeout_s} s: {loop.snapshot}")


Scenario = Callable[[ControlLoop, EmulatorProcess], None]
ATTEMPTS = 3
STALL_MS = 10.0  #: a gap this long on either side, plus a few ms more, and 15 ms pass silently


@pytest.fixture
def serial_loop(tmp_path: Path) -> Callable[[Scenario], None]:
    """Run a scenario against a fresh emulator and control loop.

    The emulator stands in for a board with its own CPU, but both it and the test process are
    programs on a shared machine. Either one held off for 15 ms, and no SENSOR frame reaches the
    loop in time: the host rightly declares the link lost (50 ms, and the board's deadman vents).
    An attempt that fails while a stall of STALL_MS or more was measured — the emulator's
    ``max_cycle_gap_ms``, or HostStalls in this process — is void and is run again (at most
    ATTEMPTS in all, each noted as a warning); any other failure, or the last attempt's, fails
    the test, with the emulator's, the host's, the loop's and the link's figures.
    """

    def run(scenario: Scenario) -> None:
        for attempt in range(1, ATTEMPTS + 1):
            tmp = Path(tempfile.mkdtemp(prefix=f"attempt{attempt}-", dir=tmp_path))
            emu = EmulatorProcess(tmp)
            config = LoopConfig(sim_bmi=get_patient("person1").bmi)
            loop = ControlLoop(SerialBoard(emu.link), config)
            host = HostStalls()
            try:
                loop.start()
                try:
                    scenario(loop, emu)
                    return
                except AssertionError as exc:
                    emu_gap = float(emu.status()["max_cycle_gap_ms"])
                    figures = (f"emulator max_cycle_gap_ms={emu_gap:.1f}; "
                               f"host max_gap_ms={host.max_gap_ms:.1f}; "
                               f"loop missed={loop.timing.missed}; link={loop.link}")
                    stalled = max(emu_gap, host.max_gap_ms) >= STALL_MS
                    if not stalled or attempt == ATTEMPTS:
                        raise AssertionError(f"{exc}\n(attempt {attempt}: {figures})") from exc
                    warnings.warn(f"attempt {attempt} void, the machine stalled: {figures}",
                                  stacklevel=1)
            finally:
                host.stop()
                loop.stop()
                emu.stop()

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
    subprocess.run(["sh", "-c", f"kill -STOP {os.getpid()}; sleep {s}; kill -CONT {os.getpid()}"],
                   check=True)


@pytest.mark.parametrize("side", ["emulator", "host"])
def test_only_an_attempt_the_machine_stalled_is_run_again(
    serial_loop: Callable[[Scenario], None], side: str,
) -> None:
    """The harness itself: an attempt in which the machine stopped the emulator, or the test
    process, for 60 ms (the link is lost, or the board's deadman vents) is void and run again;
    a failure with both steady is not."""
    attempts: list[str] = []

    def stalled_once(loop: ControlLoop, emu: EmulatorProcess) -> None:
        attempts.append(loop.snapshot.state)
        ready(loop)
        if len(attempts) == 1:
            if side == "emulator":
                emu.proc.send_signal(signal.SIGSTOP)
                time.sleep(0.06)
                emu.proc.send_signal(signal.SIGCONT)
            else:
                _stop_this_process(0.06)
            wait_state(loop, "fault", 2.0)
        assert loop.snapshot.fault is None, loop.snapshot.fault

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        serial_loop(stalled_once)
    void = _void_warnings(caught)
    assert void and void[0].startswith("attempt 1 void"), void
    assert _stall_ms(void[0], side) >= 55.0, void
    assert len(attempts) == 1 + len(void)  # the last attempt passed

    def always_fails(loop: ControlLoop, emu: EmulatorProcess) -> None:
        attempts.append("failing")
        ready(loop)
        raise AssertionError("a real failure")

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with pytest.raises(AssertionError, match=r"a real failure\n\(attempt \d: emulator"):
            serial_loop(always_fails)
    void = _void_warnings(caught)
    # run again only if the machine really stalled one side meanwhile, and then it says by how
    # much
    assert attempts.count("failing") == 1 + len(void)
    assert all(_stall_ms(v) >= STALL_MS for v in void), void
