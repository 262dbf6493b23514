"""SimBoard behind the Board interface, and make_board.

Determinism, control off until acknowledged, the deadman, read_latest semantics.
"""

from __future__ import annotations

import math
from typing import Any

import pytest

from device.board import Board, BoardError, make_board
from device.board_logic import VENT_MASK, vent_command
from device.frames import CommandFrame, Fault, Status
from device.messages import FaultCode
from device.serial_board import SerialBoard
from device.sim.patients import get_patient
from device.sim.plant import PlantConfig
from device.sim_board import SimBoard


def extend(seq: int) -> CommandFrame:
    return CommandFrame(6.5, 0b0001, 0, False, seq)


def sim(seed: int = 0) -> SimBoard:
    board = make_board("sim", patient_id="person3", seed=seed)
    assert isinstance(board, SimBoard)
    board.connect()
    return board


def run(board: SimBoard, n: int, first_seq: int = 1) -> list[tuple[Any, ...]]:
    out: list[tuple[Any, ...]] = []
    for k in range(n):
        board.write(extend(first_seq + k))
        f = board.read_latest()
        assert f is not None
        out.append((f.raw, f.force_n, f.angle_deg, f.status, f.cmd_seq, f.board_time_us))
    return out


def test_make_board_chooses_by_kind_with_a_clear_error() -> None:
    board = make_board("sim")
    assert isinstance(board, SimBoard) and isinstance(board, Board)
    serial = make_board("serial", serial_port="/dev/ttyACM7")
    assert isinstance(serial, SerialBoard) and isinstance(serial, Board)
    with pytest.raises(ValueError, match="unknown board kind 'usb': choose one of sim, serial"):
        make_board("usb")
    with pytest.raises(BoardError, match="unknown virtual patient"):
        make_board("sim", patient_id="nobody")


def test_identity_and_use_before_connect() -> None:
    board = make_board("sim", seed=4)
    with pytest.raises(BoardError, match="not connected"):
        board.write(extend(1))
    assert board.identity is None
    board.connect()
    info = board.identity
    assert info is not None
    assert (info.kind, info.board_id, info.deadman_ms, info.force_ceiling_mn) == (
        "sim", "sim:person1:seed4", 50, 9000,
    )


def test_deterministic_for_a_seed() -> None:
    a, b = sim(7), sim(7)
    for board in (a, b):
        board.acknowledge()
    assert run(a, 200) == run(b, 200)
    assert run(sim(8), 5) != run(sim(7), 5)


def test_control_stays_off_until_acknowledged() -> None:
    board = sim()
    assert board.link.needs_ack
    run(board, 20)
    assert board.applied == vent_command(20)  # the loop's commands are replaced by vent
    f = board.read_latest()
    assert f is None  # already read
    board.write(extend(21))
    f = board.read_latest()
    assert f is not None and f.status & Status.DEADMAN and f.angle_deg[0] == 0.0
    assert board.acknowledge()
    board.write(extend(22))
    assert not board.link.needs_ack
    assert [e.kind for e in board.take_events()][-2:] == ["acknowledged", "board_info"]
    run(board, 40, first_seq=23)
    assert board.applied == CommandFrame(6.5, 1, 0, False, 62)
    assert board.plant.cylinders[0].stroke_mm > 1.0  # the joint moved


def test_deadman_after_ten_idle_cycles_vents() -> None:
    board = sim()
    board.acknowledge()
    run(board, 30)
    board.take_events()
    board.idle(9)
    f = board.read_latest()
    assert f is not None and not f.status & Status.DEADMAN
    board.idle(1)  # 50 ms without a command
    f = board.read_latest()
    assert f is not None and f.status & Status.DEADMAN
    assert board.applied.solenoid_mask == VENT_MASK
    assert [e.code for e in board.take_events()] == [FaultCode.DEADMAN]
    stroke = board.plant.cylinders[0].stroke_mm
    board.idle(40)
    assert board.plant.cylinders[0].stroke_mm < stroke  # retracting, not frozen


def test_read_latest_never_blocks_and_counts() -> None:
    board = sim()
    assert board.read_latest() is None and board.read_latest() is None
    assert board.link.silent_cycles == 2
    board.write(extend(1))
    board.write(extend(2))
    f = board.read_latest()
    assert f is not None and f.cmd_seq == 2
    link = board.link
    assert (link.frames_received, link.frames_superseded, link.silent_cycles) == (2, 1, 0)
    assert link.connected and link.commands_sent == 2 and link.link_losses == 0


def test_sensor_faults_through_the_plant() -> None:
    board = SimBoard(get_patient("person2"), PlantConfig(seed=1))
    board.connect()
    board.plant.inject_sensor_fault(5, "nan")
    board.write(extend(1))
    f = board.read_latest()
    assert f is not None and math.isnan(f.force_n[5]) and f.faults == Fault.SENSOR_5
