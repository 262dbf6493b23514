"""The control loop on the serial path: SerialBoard over a real pseudo-terminal to the board
emulator (the same bytes as the STM32), run as its own process — as the real board has its own
CPU — and driven through its control socket. Start-up handshake, the whole raise/fit, E-STOP on
the wire, link loss that latches FAULT and never resumes by itself, garbage on the line."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from collections.abc import Iterator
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


@pytest.fixture
def serial_loop(tmp_path: Path) -> Iterator[tuple[ControlLoop, EmulatorProcess]]:
    emu = EmulatorProcess(tmp_path)
    board = SerialBoard(emu.link)
    loop = ControlLoop(board, LoopConfig(sim_bmi=get_patient("person1").bmi))
    try:
        loop.start()
        yield loop, emu
    finally:
        loop.stop()
        emu.stop()


def test_serial_start_raise_fit_and_estop(serial_loop: tuple[ControlLoop, EmulatorProcess]) -> None:
    loop, _emu = serial_loop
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


def test_link_loss_latches_fault_and_needs_a_person(
    serial_loop: tuple[ControlLoop, EmulatorProcess],
) -> None:
    loop, emu = serial_loop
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


def test_unplugged_during_a_fit_the_board_vents_by_itself(
    serial_loop: tuple[ControlLoop, EmulatorProcess],
) -> None:
    """Serial unplug during a fit: the board vents on its deadman 50 ms after the last command
    it got, the host latches FAULT after 3 silent cycles; nothing resumes when it is back."""
    loop, emu = serial_loop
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


def test_garbage_on_the_line_during_a_fit_changes_nothing(
    serial_loop: tuple[ControlLoop, EmulatorProcess],
) -> None:
    """Garbage on the line: skipped and counted, no fault, the fit goes on."""
    loop, emu = serial_loop
    fit_to_joint_2(loop, raised_within_s=6.0)
    for _ in range(5):
        emu.send("garbage 200")
        time.sleep(0.05)
    wait_state(loop, "fitted", 15.0)
    assert loop.snapshot.fault is None
    link = loop.link
    assert link is not None and link.garbage_runs + link.crc_errors + link.length_errors > 0
