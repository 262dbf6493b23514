"""SerialBoard against the emulator over a real pty (both in this process, pyserial on one side).

Round trip at 200 Hz, every injected fault and what the host does, the deadman, E-STOP,
reconnection with control kept off until acknowledged, version refusal.
"""

from __future__ import annotations

import math
import os
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import pytest
import serial

from device.board import Board, BoardError, ProtocolVersionError
from device.board_logic import VENT_MASK, VENT_VALVE_V
from device.emulator import Emulator
from device.frames import CommandFrame, Fault, Status
from device.framing import FLAG_BYTE
from device.messages import Capability, FaultCode
from device.ports import BoardNotFoundError
from device.protocol import (
    HOST_RX_TYPES,
    AckMsg,
    AckResult,
    Decoder,
    IdentifyMsg,
    Message,
    MsgType,
    SensorMsg,
    encode_command,
    encode_hello,
)
from device.serial_board import SerialBoard
from tests.device.board_helpers import PERIOD_S, Host, wait_for

EmuFactory = Callable[..., Emulator]
BoardFactory = Callable[..., SerialBoard]


def extend(seq: int) -> CommandFrame:
    """Joint 1 open, valve a little above centre: the keel bends slowly towards the body."""
    return CommandFrame(6.5, 0b0001, 0, False, seq)


def test_handshake_identity_and_round_trip_at_200_hz(
    emulator: EmuFactory, serial_board: BoardFactory
) -> None:
    emu = emulator()
    board = serial_board(emu.path)
    assert isinstance(board, Board)
    info = board.identity
    assert info is not None
    assert (info.kind, info.protocol_version, info.port) == ("serial", 1, emu.path)
    assert info.capabilities & Capability.EMULATOR and info.deadman_ms == 50
    assert info.force_ceiling_mn == 9000 and info.firmware_version == "0.1.0"
    assert board.link.connected and board.link.needs_ack  # control is off until acknowledged
    host = Host(board)
    host.acknowledge()
    start_frames, t0 = board.link.frames_received, time.perf_counter()
    host.frames.clear()
    host.run(300)  # 1.5 s
    elapsed = time.perf_counter() - t0
    link = board.link
    got = link.frames_received - start_frames
    assert got >= 0.95 * elapsed / PERIOD_S, (got, elapsed)
    assert len(host.frames) >= 0.95 * 300 - link.frames_superseded
    # the board echoes the commands it applied: a round trip of a cycle or two
    lags = [host_seq_at(host, cycle) - f.cmd_seq for cycle, f in host.frames]
    assert statistics.median(lags) <= 2 and min(lags) >= 0
    assert link.crc_errors == link.length_errors == link.other_errors == link.garbage_runs == 0
    assert link.frames_missed == 0 and emu.stats.rx_frame_errors == 0
    assert emu.stats.commands >= link.commands_sent - 2  # every command arrived (bar in-flight)


def host_seq_at(host: Host, cycle: int) -> int:
    """The SEQ of the last command the host had written before reading in ``cycle``."""
    return cycle - 1 - (host.cycle - host.seq)


def test_garbage_is_skipped_and_counted(emulator: EmuFactory, serial_board: BoardFactory) -> None:
    emu = emulator()
    board = serial_board(emu.path)
    host = Host(board)
    host.run(10)
    emu.send_garbage(40)  # 40 random bytes, never a flag: one garbage run
    assert host.run(40, until=lambda h: h.board.link.garbage_runs == 1)
    emu.send_garbage(b"\x7e\x05\x01\x7d")  # a flag and a frame cut short by the next one
    assert host.run(40, until=lambda h: h.board.link.length_errors == 1)
    before = board.link.frames_received
    host.run(20)
    link = board.link
    assert link.frames_received >= before + 15  # resynchronised at once
    assert (link.garbage_runs, link.length_errors, link.crc_errors) == (1, 1, 0)


def test_corrupt_crcs_and_dropped_bytes_are_counted(
    emulator: EmuFactory, serial_board: BoardFactory
) -> None:
    emu = emulator()
    board = serial_board(emu.path)
    host = Host(board)
    host.run(10)
    emu.corrupt_crc(6, every=3)  # two good frames between bad ones: the link stays up
    assert host.run(60, until=lambda h: h.board.link.crc_errors == 6)
    host.run(5)  # (two bad frames in a row could already be 3 empty cycles: see below)
    emu.drop_bytes(4, every=2)
    assert host.run(60, until=lambda h: h.board.link.length_errors == 4)
    host.run(10)
    link = board.link
    assert (link.crc_errors, link.length_errors) == (6, 4)
    if link.link_losses == 0:  # (a loaded machine may starve the emulator: a re-HELLO resets
        assert link.frames_missed == 10  # the SEQ check, and the gaps before it go uncounted)
    # five bad frames in a row are 25 ms without a valid one: that is a silent link
    losses = link.link_losses
    emu.corrupt_crc(5)
    assert host.run(60, until=lambda h: h.board.link.link_losses > losses)
    assert host.run(400, until=lambda h: h.board.link.connected)
    assert board.link.needs_ack  # reconnected, but control stays off


def test_silent_link_is_lost_within_3_cycles_and_control_stays_off_until_ack(
    emulator: EmuFactory, serial_board: BoardFactory
) -> None:
    emu = emulator()
    board = serial_board(emu.path, backoff_max_s=0.2)
    host = Host(board)
    host.acknowledge(command=extend)
    host.run(20, command=extend)
    board.take_events()
    losses, reconnects = board.link.link_losses, board.link.reconnects
    emu.set_silent(True)
    assert host.run(100, command=extend, until=lambda h: h.board.link.link_losses > losses)
    last_frame_cycle = host.frames[-1][0]
    assert host.cycle - last_frame_cycle <= 3  # 3 cycles (15 ms) without a frame: lost
    link = board.link
    assert link.needs_ack and not link.connected and link.silent_cycles >= 1
    assert [e.kind for e in board.take_events()] == ["link_lost"]
    # the board still hears the host, which now sends the vent command instead of the loop's
    assert wait_for(lambda: emu.applied.solenoid_mask == VENT_MASK, 1.0)
    assert emu.applied.valve_v == VENT_VALVE_V
    emu.set_silent(False)
    assert host.run(400, command=extend, until=lambda h: h.board.link.connected)
    n_frames = len(host.frames)
    host.run(30, command=extend)
    assert len(host.frames) >= n_frames + 20  # frames again …
    link = board.link
    assert link.reconnects > reconnects and link.needs_ack  # … but never control by itself
    assert emu.applied.valve_v == VENT_VALVE_V
    assert "reconnected" in [e.kind for e in board.take_events()]
    host.acknowledge(command=extend)
    host.run(5, command=extend)
    assert emu.applied.valve_v == pytest.approx(6.5) and emu.applied.solenoid_mask == 1


def test_stall_loses_the_link_trips_the_deadman_and_needs_ack(
    emulator: EmuFactory, serial_board: BoardFactory
) -> None:
    emu = emulator()
    board = serial_board(emu.path, backoff_max_s=0.2)
    host = Host(board)
    host.acknowledge()
    host.run(10)
    emu.stall(100)  # nothing in or out for 100 ms: longer than the board's 50 ms deadman
    assert host.run(100, until=lambda h: not h.board.link.connected)
    assert host.run(400, until=lambda h: h.board.link.connected)
    assert host.run(40, until=lambda h: bool(h.frames and h.last.status & Status.DEADMAN))
    assert board.link.needs_ack and board.link.link_losses >= 1
    host.acknowledge()
    assert host.run(40, until=lambda h: not h.last.status & Status.DEADMAN)


def test_disconnect_then_background_reconnect_keeps_control_off(
    emulator: EmuFactory, serial_board: BoardFactory, tmp_path: Path
) -> None:
    link_path = str(tmp_path / "board")
    emu = emulator(link_path=link_path)
    board = serial_board(link_path, backoff_max_s=0.2)
    host = Host(board)
    host.acknowledge(command=extend)
    host.run(10, command=extend)
    board.take_events()
    reconnects = board.link.reconnects
    emu.disconnect(300)  # unplugged for 300 ms; the board keeps running without commands
    assert host.run(100, command=extend, until=lambda h: not h.board.link.connected)
    assert host.cycle - host.frames[-1][0] <= 3
    lost = [e for e in board.take_events() if e.kind == "link_lost"]
    assert lost and "read failed" in lost[0].message  # the unplugged port, at once
    assert host.run(600, command=extend, until=lambda h: h.board.link.reconnects > reconnects)
    assert host.run(100, command=extend, until=lambda h: h.board.link.connected)
    link = board.link
    assert link.needs_ack
    host.run(20, command=extend)
    assert host.last.status & Status.DEADMAN  # the board vented while unplugged
    assert emu.applied.valve_v == VENT_VALVE_V
    host.acknowledge(command=extend)
    host.run(5, command=extend)
    assert not host.last.status & Status.DEADMAN and emu.applied.valve_v == pytest.approx(6.5)


def test_deadman_fires_50_ms_after_the_host_stops_and_vents(
    emulator: EmuFactory, serial_board: BoardFactory
) -> None:
    emu = emulator()
    board = serial_board(emu.path)
    host = Host(board)
    host.acknowledge(command=extend)
    host.run(40, command=extend)  # joint 1 bends a few degrees
    last_seq = host.seq
    board.take_events()
    t_stop = time.monotonic()
    assert host.run(200, write=False, until=lambda h: h.last.status & Status.DEADMAN != 0)
    t_seen = time.monotonic() - t_stop
    frames = [f for _, f in host.frames]
    echo = next(f for f in frames if f.cmd_seq == last_seq)
    tripped = frames[-1]
    dt_ms = (tripped.board_time_us - echo.board_time_us) / 1000
    assert 40 <= dt_ms <= 100, dt_ms  # 50 ms on the board's clock
    assert t_seen < 0.35  # and the host saw it promptly (5× slack)
    assert emu.applied.valve_v == VENT_VALVE_V and emu.applied.solenoid_mask == VENT_MASK
    assert any(e.code == FaultCode.DEADMAN for e in board.take_events())
    angle = tripped.angle_deg[0]
    assert angle > 0.5
    host.run(60, write=False)
    assert host.last.angle_deg[0] < angle - 0.3  # retracting: force released, not frozen


def test_estop_latches_on_the_board_until_acknowledged_without_the_flag(
    emulator: EmuFactory, serial_board: BoardFactory
) -> None:
    emu = emulator()
    board = serial_board(emu.path)
    host = Host(board)
    host.acknowledge(command=extend)
    host.run(10, command=extend)

    def estop(seq: int) -> CommandFrame:
        return CommandFrame(6.5, 1, 0, True, seq)

    assert host.run(20, command=estop, until=lambda h: h.last.status & Status.ESTOP != 0)
    host.run(20, command=extend)  # E-STOP released by the host: still latched on the board
    assert host.last.status & Status.ESTOP
    assert emu.applied.valve_v == VENT_VALVE_V
    refused: list[str] = []

    def ack_answered(h: Host) -> bool:
        refused.extend(e.kind for e in h.board.take_events() if e.kind == "ack_refused")
        return bool(refused)

    assert board.acknowledge()  # while the host still holds E-STOP: refused
    assert host.run(60, command=estop, until=ack_answered)
    assert host.last.status & Status.ESTOP
    host.acknowledge(command=extend)  # without the flag: cleared
    host.run(3, command=extend)
    assert not host.last.status & Status.ESTOP and emu.applied.valve_v == pytest.approx(6.5)


def test_sensor_faults_reach_the_host_as_nan_and_fault_bits(
    emulator: EmuFactory, serial_board: BoardFactory
) -> None:
    emu = emulator()
    board = serial_board(emu.path)
    host = Host(board)
    host.run(5)
    emu.sensor_fault(2, "nan")
    assert host.run(20, until=lambda h: h.last.faults & Fault.SENSOR_2 != 0)
    assert math.isnan(host.last.force_n[2])  # NaN on the wire, never 0 N
    assert any(e.code == FaultCode.SENSOR_RANGE for e in board.take_events())
    emu.sensor_fault(2, None)
    emu.sensor_fault(0, "stuck")
    host.run(5)
    stuck = [f.raw[0] for _, f in host.frames[-3:]]
    host.run(20)
    assert {f.raw[0] for _, f in host.frames[-20:]} == {stuck[-1]}
    assert not host.last.faults & Fault.SENSOR_2
    emu.sensor_fault(4, "out_of_range")  # saturated: the board treats it as an overload
    assert host.run(20, until=lambda h: h.last.status & Status.CEILING != 0)
    assert host.last.raw[4] == 4095 and host.last.faults & Fault.SENSOR_4
    emu.set_supply(20.0)
    assert host.run(20, until=lambda h: h.last.faults & Fault.SUPPLY != 0)


def test_wrong_protocol_version_is_refused(emulator: EmuFactory) -> None:
    emu = emulator(protocol_version=2)
    board = SerialBoard(emu.path)
    with pytest.raises(ProtocolVersionError, match="board speaks protocol 2, this service 1"):
        board.connect()
    board.close()
    assert emu.stats.hellos == 1 and emu.stats.commands == emu.stats.commands_ignored == 0
    assert not emu.stats.session


def test_port_is_opened_exclusively(emulator: EmuFactory, serial_board: BoardFactory) -> None:
    emu = emulator()
    serial_board(emu.path)
    with pytest.raises(BoardError, match="in use by another program"):
        SerialBoard(emu.path).connect()


def test_fast_mode_steps_once_per_command(
    emulator: EmuFactory, serial_board: BoardFactory
) -> None:
    emu = emulator(speed=None)
    # this host polls as fast as it can, not once per 5 ms: no cycle-counted silence
    board = serial_board(emu.path, silent_cycles=1000)
    t0 = time.perf_counter()
    echoed: list[int] = []

    def answered(seq: int) -> bool:
        frame = board.read_latest()
        echoed.append(-1 if frame is None else frame.cmd_seq)
        return echoed[-1] == seq

    for seq in range(1, 101):
        board.write(CommandFrame(5.0, 0, 0, False, seq))
        assert wait_for(lambda s=seq: answered(s), 1.0), echoed  # type: ignore[misc]
    assert time.perf_counter() - t0 < 5.0
    assert emu.stats.commands == 100


def test_the_emulator_is_silent_until_hello_then_reports_at_200_hz(
    emulator: EmuFactory,
) -> None:
    emu = emulator()
    with serial.Serial(emu.path, 921_600, timeout=0.06) as raw:
        raw.write(encode_command(CommandFrame(7.0, 1, 0, False, 3)))  # outside a session
        assert raw.read(1) == b""  # nothing for 60 ms: silent until a HELLO
        assert wait_for(lambda: emu.stats.commands_ignored == 1, 1.0)
        raw.write(FLAG_BYTE + encode_hello(4))
        dec = Decoder(HOST_RX_TYPES)
        msgs: list[Message] = []
        t0 = time.monotonic()
        while time.monotonic() - t0 < 0.3:
            msgs += dec.feed(raw.read(max(1, raw.in_waiting)))
    ident, ack = msgs[0], msgs[1]
    assert isinstance(ident, IdentifyMsg) and ident.seq == 0  # the board's first frame
    assert isinstance(ack, AckMsg) and (ack.ref_seq, ack.ref_type, ack.result) == (
        4, MsgType.HELLO, AckResult.OK,
    )
    assert ack.status & Status.DEADMAN  # latched from boot; a HELLO does not clear it
    sensors = [m for m in msgs if isinstance(m, SensorMsg)]
    assert 0.3 / PERIOD_S * 0.8 <= len(sensors) <= 0.3 / PERIOD_S + 3
    assert [m.seq for m in sensors] == list(range(2, 2 + len(sensors)))
    assert dec.stats.frame_errors == 0 and emu.stats.commands == 0


def test_no_board_missing_port_and_use_before_connect() -> None:
    with pytest.raises(BoardError, match="not connected"):
        SerialBoard("/dev/pts/nope").write(CommandFrame(5.0, 0, 0, False, 1))
    with pytest.raises(BoardNotFoundError, match="/dev/pts/nope does not exist"):
        SerialBoard("/dev/pts/nope").connect()
    master, slave = os.openpty()  # a pty with nothing behind it
    try:
        board = SerialBoard(os.ttyname(slave), hello_attempts=2, hello_timeout_s=0.05)
        with pytest.raises(BoardError, match=r"no answer from a board .* 2 HELLOs, 50 ms each"):
            board.connect()
        board.close()
    finally:
        os.close(master)
        os.close(slave)
