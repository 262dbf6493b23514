"""``shieldcare emulator`` as a process: first line, control socket, clean exit, restart.

The pty path is the first line of output; SIGTERM/SIGINT exit 0; a host reconnects after the
emulator restarts, with control kept off until acknowledged.
"""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from backend.cli import main
from device.board_logic import VENT_VALVE_V
from device.emulator_control import send_control
from device.frames import CommandFrame, Status
from device.serial_board import SerialBoard
from tests.device.board_helpers import Host

REPO = Path(__file__).resolve().parents[2]
START_TIMEOUT_S = 20.0  # a cold interpreter on a loaded machine


def extend(seq: int) -> CommandFrame:
    return CommandFrame(6.5, 0b0001, 0, False, seq)


Spawn = Callable[..., tuple[subprocess.Popen[str], str]]


@pytest.fixture
def spawn(tmp_path: Path) -> Iterator[Spawn]:
    """Start ``shieldcare emulator ARGS``; returns (process, first stdout line). Teardown
    terminates and reaps whatever is still running."""
    procs: list[subprocess.Popen[str]] = []

    def start(*args: str) -> tuple[subprocess.Popen[str], str]:
        log = open(tmp_path / f"emulator{len(procs)}.err", "w")  # noqa: SIM115
        proc = subprocess.Popen(
            [sys.executable, "-m", "backend.cli", "emulator", *args],
            cwd=REPO, stdout=subprocess.PIPE, stderr=log, text=True,
        )
        log.close()
        procs.append(proc)
        assert proc.stdout is not None
        ready, _, _ = select.select([proc.stdout], [], [], START_TIMEOUT_S)
        assert ready, "emulator printed nothing"
        return proc, proc.stdout.readline().strip()

    yield start
    for proc in procs:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        if proc.stdout is not None:
            proc.stdout.close()


def test_first_line_is_the_pty_control_socket_works_and_sigterm_exits_0(
    spawn: Spawn, tmp_path: Path
) -> None:
    link, ctl = str(tmp_path / "board"), str(tmp_path / "ctl")
    proc, path = spawn("--seed", "3", "--link", link, "--control", ctl)
    assert path.startswith("/dev/pts/") and os.readlink(link) == path
    board = SerialBoard(path)
    try:
        board.connect()
        host = Host(board)
        host.run(10)
        assert json.loads(send_control(ctl, "status")[3:])["session"] is True
        assert send_control(ctl, "corrupt 3 2") == "ok"
        assert host.run(60, until=lambda h: h.board.link.crc_errors == 3)
        assert send_control(ctl, "fly away").startswith("error: unknown command")
    finally:
        board.close()
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=10) == 0
    assert not os.path.lexists(link) and not os.path.exists(ctl)  # cleaned up


def test_host_reconnects_after_the_emulator_restarts_but_control_stays_off(
    spawn: Spawn, tmp_path: Path
) -> None:
    link, ctl = str(tmp_path / "board"), str(tmp_path / "ctl")
    first, _ = spawn("--link", link)
    board = SerialBoard(link, backoff_max_s=0.2)
    try:
        board.connect()
        host = Host(board)
        host.acknowledge(command=extend)
        host.run(20, command=extend)
        first.send_signal(signal.SIGTERM)
        assert first.wait(timeout=10) == 0
        assert host.run(200, command=extend, until=lambda h: not h.board.link.connected)
        assert board.link.needs_ack
        second, _ = spawn("--link", link, "--control", ctl)  # a new board on a new pty
        assert host.run(
            2000, command=extend, until=lambda h: h.board.link.reconnects >= 1
        ), board.link
        assert host.run(100, command=extend, until=lambda h: h.board.link.connected)
        n_frames = len(host.frames)
        host.run(40, command=extend)
        assert len(host.frames) >= n_frames + 30  # frames flow again …
        status = json.loads(send_control(ctl, "status")[3:])
        assert board.link.needs_ack and status["applied"]["valve_v"] == VENT_VALVE_V  # … no control
        assert host.last.status & Status.DEADMAN  # the new board booted latched
        info = board.identity
        assert info is not None and info.port == link
        host.acknowledge(command=extend)  # a person acknowledges: control is back
        host.run(10, command=extend)
        status = json.loads(send_control(ctl, "status")[3:])
        assert status["applied"]["valve_v"] == 6.5 and not host.last.status & Status.DEADMAN
    finally:
        board.close()
    second.send_signal(signal.SIGINT)
    assert second.wait(timeout=10) == 0


def test_a_stall_of_the_emulator_itself_is_counted(spawn: Spawn, tmp_path: Path) -> None:
    """The machine, not a fault injection, keeps the emulator from running (SIGSTOP for 60 ms):
    its status says so — late_cycles and max_cycle_gap_ms — so that a test can tell a link
    loss the emulated board caused by stalling (a real board has its own CPU) from one the host
    caused."""
    ctl = str(tmp_path / "ctl")
    proc, _ = spawn("--fast", "--control", ctl)

    def status() -> dict[str, float]:
        data: dict[str, float] = json.loads(send_control(ctl, "status")[3:])
        return data

    end = time.monotonic() + 5.0
    while not status()["max_cycle_gap_ms"] and time.monotonic() < end:
        time.sleep(0.01)  # until the board has cycled twice: the stop falls between two cycles
    before = status()
    proc.send_signal(signal.SIGSTOP)
    try:
        time.sleep(0.06)
    finally:
        proc.send_signal(signal.SIGCONT)
    end = time.monotonic() + 5.0
    while status()["late_cycles"] == before["late_cycles"] and time.monotonic() < end:
        time.sleep(0.01)
    after = status()
    assert after["late_cycles"] >= before["late_cycles"] + 1, after
    assert after["max_cycle_gap_ms"] >= 55.0, after


def test_cli_arguments(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["emulator", "--help"]) == 0
    assert "/dev/pts/N" in capsys.readouterr().out
    assert main(["emulator", "--fast", "--realtime"]) == 2
    assert main(["emulator", "--patient", "nobody"]) == 2
    assert "unknown virtual patient 'nobody'" in capsys.readouterr().err
    assert main(["emulator", "--force-ceiling", "12"]) == 2
    assert main(["compare", "--help"]) == 0 and main(["sweep", "--help"]) == 0
