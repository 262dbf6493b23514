"""The host build of the firmware's main loop against the service's SerialBoard over a pty.

The same C code as on the STM32 (protocol, board logic, session, 200 Hz cycle) with the
simulated hardware layer of device/firmware/host/hal_host.c: the handshake, SENSOR at 200 Hz
with clean counters, commands applied and echoed, E-STOP, the deadman, the board's own force
ceiling (a force injected into the simulated sensors), sensor, supply and watchdog faults, and
the refusal of another protocol version.
"""

from __future__ import annotations

import itertools
import statistics
import time
from collections.abc import Callable

import pytest
import serial

from device.board import ProtocolVersionError
from device.frames import CommandFrame, Fault, Status
from device.messages import Capability, FaultCode
from device.protocol import (
    HOST_RX_TYPES,
    AckMsg,
    AckResult,
    Decoder,
    IdentifyMsg,
    Message,
    MsgType,
    encode_hello,
)
from device.serial_board import SerialBoard
from tests.device.board_helpers import PERIOD_S, Host, hold
from tests.firmware.conftest import HostFirmware

FwFactory = Callable[..., HostFirmware]
BoardFactory = Callable[..., SerialBoard]
FIRMWARE_CAPS = (Capability.HATCH_INPUT | Capability.LIFT_LIMITS | Capability.SUPPLY_SENSOR
                 | Capability.FORCE_CEILING)


def extend(seq: int) -> CommandFrame:
    """Joint 1 open, valve 7.5 V: its cylinder extends (50 µm per cycle in the plant)."""
    return CommandFrame(7.5, 0b0001, 0, False, seq)


def estop(seq: int) -> CommandFrame:
    return CommandFrame(5.0, 0, 0, True, seq)


def events(board: SerialBoard, kind: str) -> list[int | None]:
    return [e.code for e in board.take_events() if e.kind == kind]


def connected(firmware: FwFactory, serial_board: BoardFactory, *args: str
              ) -> tuple[HostFirmware, SerialBoard, Host]:
    fw = firmware(*args)
    board = serial_board(fw.path)
    return fw, board, Host(board)


def test_silent_until_hello_then_identify_and_ack(firmware: FwFactory) -> None:
    fw = firmware()
    with serial.Serial(fw.path, 921_600, timeout=0.15) as port:
        assert port.read(200) == b""  # §8: nothing is sent before a HELLO
        port.write(b"\x7e" + encode_hello(41))
        decoder = Decoder(HOST_RX_TYPES)
        msgs: list[Message] = []
        deadline = time.monotonic() + 2.0
        while len(msgs) < 2 and time.monotonic() < deadline:
            msgs += decoder.feed(port.read(64))
    identify, ack = msgs[:2]
    assert isinstance(identify, IdentifyMsg) and identify.seq == 0  # the board's SEQ starts at 0
    assert isinstance(ack, AckMsg) and ack.seq == 1
    assert (ack.ref_seq, ack.ref_type, ack.result) == (41, MsgType.HELLO, AckResult.OK)
    assert ack.status & Status.DEADMAN  # latched from reset
    assert decoder.stats.frame_errors == 0


def test_handshake_identity_and_sensor_frames_at_200_hz(
    firmware: FwFactory, serial_board: BoardFactory
) -> None:
    fw, board, host = connected(firmware, serial_board)
    info = board.identity
    assert info is not None
    assert (info.protocol_version, info.sensor_period_us, info.deadman_ms) == (1, 5000, 50)
    assert info.force_ceiling_mn == 9000 and info.firmware_version == "1.0.0"
    assert info.capabilities == FIRMWARE_CAPS and not info.capabilities & Capability.EMULATOR
    assert bytes.fromhex(info.board_id).startswith(b"FWHOST")
    assert board.link.needs_ack  # DEADMAN latched since reset: control off until acknowledged
    host.acknowledge()
    start_frames, t0 = board.link.frames_received, time.perf_counter()
    host.frames.clear()
    host.run(300)  # 1.5 s
    elapsed = time.perf_counter() - t0
    link = board.link
    got = link.frames_received - start_frames
    assert got >= 0.9 * elapsed / PERIOD_S, (got, elapsed)
    assert link.crc_errors == link.length_errors == link.other_errors == link.garbage_runs == 0
    assert link.frames_missed == 0 and link.link_losses == 0
    # cmd_seq follows the host's SEQ: the board applies each command within a cycle or two
    lags = [cycle - 1 - (host.cycle - host.seq) - f.cmd_seq for cycle, f in host.frames]
    assert statistics.median(lags) <= 2 and min(lags) >= 0
    times = [f.board_time_us for _, f in host.frames]
    assert all(b > a for a, b in itertools.pairwise(times))
    last = host.last
    assert not last.status & (Status.DEADMAN | Status.ESTOP | Status.CEILING)
    assert last.faults == 0 and last.supply_kpa == pytest.approx(118.3, abs=0.2)
    assert all(abs(f) < 0.1 for f in last.force_n)  # nothing pressed yet
    stats = fw.stats()
    assert stats["crc_errors"] == stats["length_errors"] == stats["bad_payload"] == 0
    assert stats["commands"] >= link.commands_sent - 2


def test_a_valve_command_moves_the_open_cylinder_only(
    firmware: FwFactory, serial_board: BoardFactory
) -> None:
    fw, _board, host = connected(firmware, serial_board)
    host.acknowledge()
    host.run(5)
    before = host.last.position_mm
    host.run(100, extend)  # 0.5 s at 7.5 V: about 4 mm on joint 1
    stats = fw.stats()
    assert (stats["valve_mv"], stats["mask"]) == (7500, 1)
    after = host.last.position_mm
    assert after[0] - before[0] > 2.0
    assert after[1:] == before[1:] == (0.0, 0.0, 0.0)  # locked joints hold
    assert host.last.angle_deg[0] > 0.0
    # past the contact point (25 mm) the keel presses: force rises on joint 1's sensors
    host.run(600, lambda s: CommandFrame(10.0, 0b0001, 0, False, s),
             until=lambda h: h.last.force_n[0] > 1.0)
    assert host.last.force_n[0] > 1.0 and host.last.force_n[2] < 0.1


def test_estop_latches_vents_and_clears_only_when_acknowledged(
    firmware: FwFactory, serial_board: BoardFactory
) -> None:
    fw, board, host = connected(firmware, serial_board)
    host.acknowledge()
    board.take_events()
    assert host.run(20, estop, until=lambda h: bool(h.last.status & Status.ESTOP))
    host.run(5, estop)
    stats = fw.stats()
    assert (stats["valve_mv"], stats["mask"], stats["lift"]) == (0, 0x0F, 0)  # vented
    assert FaultCode.ESTOP in events(board, "board_fault")
    host.run(10, extend)  # the host releases E-STOP: still latched on the board
    assert host.last.status & Status.ESTOP and fw.stats()["valve_mv"] == 0
    host.acknowledge(command=extend)
    host.run(3, extend)
    assert not host.last.status & Status.ESTOP and fw.stats()["valve_mv"] == 7500


def test_deadman_latches_when_the_host_stops_and_ack_faults_clears_it(
    firmware: FwFactory, serial_board: BoardFactory
) -> None:
    fw, board, host = connected(firmware, serial_board)
    host.acknowledge(command=extend)
    host.run(5, extend)
    assert fw.stats()["valve_mv"] == 7500
    board.take_events()
    last_seq = host.seq
    host.frames.clear()
    # the host still reads, but sends nothing: ten cycles later the board vents by itself.
    # 50 ms + a few cycles of link and scheduling latency (not 200 ms: a 190 ms deadman fails)
    assert host.run(20, write=False, until=lambda h: bool(h.last.status & Status.DEADMAN))
    stats = fw.stats()
    assert (stats["valve_mv"], stats["mask"]) == (0, 0x0F)
    # on the board's own clock: from the first report that had applied the last command to the
    # first with DEADMAN, 50 ms (the tenth cycle); frames the host skipped only shorten it
    applied = [f.board_time_us for _, f in host.frames if f.cmd_seq == last_seq]
    tripped = next(f for _, f in host.frames if f.status & Status.DEADMAN)
    assert applied, "the last command's echo was not seen"
    assert 0 < tripped.board_time_us - applied[0] <= 60_000, tripped.board_time_us - applied[0]
    host.run(2, write=False)
    assert FaultCode.DEADMAN in events(board, "board_fault")
    host.run(10, extend)  # commands again: the latch holds until acknowledged
    assert host.last.status & Status.DEADMAN and fw.stats()["valve_mv"] == 0
    host.acknowledge(command=extend)
    host.run(3, extend)
    assert not host.last.status & Status.DEADMAN and fw.stats()["valve_mv"] == 7500


def test_board_force_ceiling_trips_on_an_injected_force(
    firmware: FwFactory, serial_board: BoardFactory
) -> None:
    fw, board, host = connected(firmware, serial_board)
    host.acknowledge(command=extend)
    board.take_events()
    fw.inject("force 2 8.9")  # below the ceiling (9.000 N itself: tests/test_board_logic.c)
    host.run(10, extend)
    assert not host.last.status & Status.CEILING
    assert host.last.force_n[2] == pytest.approx(8.9, abs=0.02)
    fw.watch(True)
    fw.inject("force 2 9.5")
    assert host.run(20, extend, until=lambda h: bool(h.last.status & Status.CEILING))
    # what the host sees: every SENSOR frame with the 9.5 N sample already shows CEILING (the
    # frame of the tripping cycle is the first of them; the host may skip frames, not reorder)
    for _, f in host.frames:
        if f.force_n[2] > 9.0:
            assert f.status & Status.CEILING, f
    # and the board's own record of each cycle: the one whose sample tripped (the first at
    # 9.5 N) reported CEILING and already drove the safe state, not the host's 7.5 V command
    cycles = fw.cycles()
    trip = next(c for c in cycles if c["f2"] > 9000)
    assert trip["status"] & Status.CEILING and trip["latched"] & Status.CEILING
    assert (trip["valve_mv"], trip["mask"], trip["lift"]) == (0, 0x0F, 0), trip
    before = [c for c in cycles if c["time"] < trip["time"]]
    assert before and before[-1]["valve_mv"] == 7500  # the command was on until then
    faults = [e for e in board.take_events() if e.kind == "board_fault"]
    assert any(e.code == FaultCode.FORCE_CEILING and e.message == "P2,1 9.5 N: vented"
               for e in faults), faults
    board.acknowledge()  # refused while the force is still there
    host.run(10, extend)
    assert AckResult.FAULT_PRESENT in events(board, "ack_refused")
    assert host.last.status & Status.CEILING
    fw.inject("clear")
    host.acknowledge(command=extend)
    host.run(3, extend)
    assert not host.last.status & Status.CEILING and fw.stats()["valve_mv"] == 7500
    fw.inject("raw 4 4095")  # saturated: an overload as far as the board knows
    assert host.run(20, extend, until=lambda h: bool(h.last.status & Status.CEILING))
    assert host.last.faults & Fault.SENSOR_4 and host.last.force_n[4] != host.last.force_n[4]


def test_sensor_and_supply_faults_are_live_bits_with_fault_reports(
    firmware: FwFactory, serial_board: BoardFactory
) -> None:
    fw, board, host = connected(firmware, serial_board)
    host.acknowledge()
    board.take_events()
    fw.inject("raw 3 0")  # unplugged
    assert host.run(20, until=lambda h: bool(h.last.faults & Fault.SENSOR_3))
    assert host.last.force_n[3] != host.last.force_n[3]  # NaN, never 0 N
    fw.inject("supply 40")
    assert host.run(20, until=lambda h: bool(h.last.faults & Fault.SUPPLY))
    host.run(3)
    codes = events(board, "board_fault")
    assert FaultCode.SENSOR_RANGE in codes and FaultCode.SUPPLY_RANGE in codes
    assert not host.last.status & (Status.CEILING | Status.DEADMAN)  # the host decides
    fw.inject("clear")
    fw.inject("supply 118.3")
    assert host.run(20, until=lambda h: h.last.faults == 0)


def test_hatch_interlock_holds_raising_only(
    firmware: FwFactory, serial_board: BoardFactory
) -> None:
    fw, _board, host = connected(firmware, serial_board)
    host.acknowledge()
    fw.inject("hatch 0")
    host.run(5, lambda s: CommandFrame(5.0, 0, 1, False, s))
    assert fw.stats()["lift"] == 0 and not host.last.status & Status.HATCH_OPEN
    fw.inject("hatch 1")
    host.run(20, lambda s: CommandFrame(5.0, 0, 1, False, s))
    assert fw.stats()["lift"] == 1 and host.last.status & Status.LIFT_MOVING
    assert not host.last.status & Status.LIFT_DOWN  # raised off the bottom switch
    fw.inject("hatch 0")
    host.run(4, lambda s: CommandFrame(5.0, 0, 1, False, s))
    assert fw.stats()["lift"] == 0  # raising held again: the hatch reads closed
    # lowering is applied with the hatch closed (the interlock holds raising only) ...
    def lower(s: int) -> CommandFrame:
        return CommandFrame(5.0, 0, -1, False, s)

    assert not host.last.status & Status.LIFT_MOVING  # held (the reports lag a cycle or two)
    assert host.run(10, lower, until=lambda h: bool(h.last.status & Status.LIFT_MOVING))
    assert fw.stats()["lift"] == -1 and not host.last.status & Status.HATCH_OPEN
    # ... until the bottom end switch stops it (the board's own interlock)
    assert host.run(60, lower, until=lambda h: bool(h.last.status & Status.LIFT_DOWN))
    host.run(2, lower)
    assert fw.stats()["lift"] == 0 and not host.last.status & Status.LIFT_MOVING


def test_a_watchdog_restart_is_reported_until_acknowledged(
    firmware: FwFactory, serial_board: BoardFactory
) -> None:
    _fw, board, host = connected(firmware, serial_board, "--watchdog-reset")
    host.run(5)
    assert host.last.faults & Fault.WATCHDOG  # in every SENSOR frame until acknowledged
    assert FaultCode.WATCHDOG_RESET in events(board, "board_fault")  # once, at the 1st command
    host.acknowledge()
    host.run(3, hold)
    assert not host.last.faults & Fault.WATCHDOG


def test_another_protocol_version_is_refused(firmware: FwFactory) -> None:
    fw = firmware()
    board = SerialBoard(fw.path, protocol_version=2)
    with pytest.raises(ProtocolVersionError, match="board speaks protocol 1, this service 2"):
        board.connect()
    board.close()
    time.sleep(0.05)
    stats = fw.stats()
    assert stats["hellos"] >= 1 and stats["session"] == 0 and stats["commands"] == 0
