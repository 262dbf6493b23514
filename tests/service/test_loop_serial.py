"""The control loop on the serial path: SerialBoard over a real pseudo-terminal to the board
emulator (the same bytes as the STM32), run as its own process — as the real board has its own
CPU — and driven through its control socket. Start-up handshake, the whole raise/fit, E-STOP on
the wire, link loss that latches FAULT and never resumes by itself, garbage on the line."""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import tempfile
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


Scenario = Callable[[ControlLoop, EmulatorProcess], None]
ATTEMPTS = 3


@pytest.fixture
def serial_loop(tmp_path: Path) -> Callable[[Scenario], None]:
    """Run a scenario against a fresh emulator and control loop.

    The emulator stands in for a board with its own CPU, but it is a program on a shared
    machine: descheduled for over 15 ms, it sends no frame and the host rightly declares the
    link lost. An attempt that fails while the emulator itself reports a late cycle is void and
    is run again (at most ATTEMPTS in all, each noted as a warning); any other failure — or the
    last attempt's — fails the test, with the link's, the loop's and the emulator's figures.
    """

    def run(scenario: Scenario) -> None:
        for attempt in range(1, ATTEMPTS + 1):
            tmp = Path(tempfile.mkdtemp(prefix=f"attempt{attempt}-", dir=tmp_path))
            emu = EmulatorProcess(tmp)
            config = LoopConfig(sim_bmi=get_patient("person1").bmi)
            loop = ControlLoop(SerialBoard(emu.link), config)
            try:
                loop.start()
                try:
                    scenario(loop, emu)
                    return
                except AssertionError as exc:
                    stats = emu.status()
                    figures = (f"emulator late_cycles={stats['late_cycles']} "
                               f"max_cycle_gap_ms={stats['max_cycle_gap_ms']}; "
                               f"loop missed={loop.timing.missed}; link={loop.link}")
                    if stats["late_cycles"] == 0 or attempt == ATTEMPTS:
                        raise AssertionError(f"{exc}\n(attempt {attempt}: {figures})") from exc
                    warnings.warn(f"attempt {attempt} void, the emulator stalled: {figures}",
                                  stacklevel=1)
            finally:
                loop.stop()
                emu.stop()

    return run


def test_serial_start_raise_fit_and_estop(serial_loop: Callable[[Scenario], None]) -> None:
    def scenario(loop: ControlLoop, _emu: EmulatorProcess) -> None:
        wait_state(loop, "stowed", 2.0)
        end = time.monotonic() + 2.0
        while loop.snapshot.board_needs_ack and time.monotonic() < end:
            time.sleep(0.02)
        assert not loop.snapshot.board_needs_ack, "the start-up acknowledgement was not confirmed"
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
        wait_state(loop, "stowed", 2.0)
        time.sleep(0.2)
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
        fit_to_joint_2(loop, raised_within_s=6.0)
        for _ in range(5):
            emu.send("garbage 200")
            time.sleep(0.05)
        wait_state(loop, "fitted", 15.0)
        assert loop.snapshot.fault is None
        link = loop.link
        assert link is not None and link.garbage_runs + link.crc_errors + link.length_errors > 0

    serial_loop(scenario)


def test_only_an_attempt_the_emulator_stalled_is_run_again(
    serial_loop: Callable[[Scenario], None],
) -> None:
    """The harness itself: an attempt in which the emulator was descheduled (SIGSTOP, 60 ms: the
    host loses the link) is void and run again; a failure with a steady emulator is not."""
    attempts: list[str] = []

    def stalled_once(loop: ControlLoop, emu: EmulatorProcess) -> None:
        attempts.append(loop.snapshot.state)
        wait_state(loop, "stowed", 2.0)
        if len(attempts) == 1:
            emu.proc.send_signal(signal.SIGSTOP)
            time.sleep(0.06)
            emu.proc.send_signal(signal.SIGCONT)
            wait_state(loop, "fault", 2.0)  # the host saw 15 ms of silence: link lost
        assert loop.snapshot.fault is None, loop.snapshot.fault

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        serial_loop(stalled_once)
    void = [str(w.message) for w in caught if "void, the emulator stalled" in str(w.message)]
    assert void and void[0].startswith("attempt 1 void"), void
    assert len(attempts) == 1 + len(void)  # the last attempt passed

    def always_fails(loop: ControlLoop, emu: EmulatorProcess) -> None:
        attempts.append("failing")
        raise AssertionError("a real failure")

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with pytest.raises(AssertionError, match=r"a real failure\n\(attempt \d: emulator"):
            serial_loop(always_fails)
    void = [str(w.message) for w in caught if "void, the emulator stalled" in str(w.message)]
    # not run again unless the machine really stalled the emulator meanwhile, and then each void
    # attempt names the late cycles it saw
    assert attempts.count("failing") == 1 + len(void)
    assert all(int(re.findall(r"late_cycles=(\d+)", v)[0]) > 0 for v in void), void
