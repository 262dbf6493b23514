"""The messages of the host ↔ board wire protocol: type codes, enumerations and typed dataclasses.

Every decoded message carries ``seq``, the SEQ of the frame it came in (device/PROTOCOL.md §4).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum, IntFlag

from device.frames import CommandFrame, SensorFrame

#: bumped on any change of the bytes on the wire; host and board must match exactly
PROTOCOL_VERSION = 1
BOARD_ID_SIZE = 12  #: the STM32's 96-bit unique device id
MAX_FAULT_TEXT = 40  #: bytes of printable ASCII in a FAULT report


class MsgType(IntEnum):
    """The TYPE byte of a frame."""

    HELLO = 0x01  #: host → board: open a session, carries the host's protocol version
    IDENTIFY = 0x02  #: board → host: who the board is (answer to HELLO)
    COMMAND = 0x10  #: host → board: valve, solenoids, lift, flags (200 Hz)
    SENSOR = 0x20  #: board → host: one sensor report (200 Hz)
    FAULT = 0x21  #: board → host: a fault event with a code and a short text
    ACK = 0x30  #: board → host: the verdict on a HELLO or on a COMMAND's flags


#: what each side may receive; anything else is counted as unexpected and dropped
HOST_RX_TYPES = frozenset({MsgType.IDENTIFY, MsgType.SENSOR, MsgType.FAULT, MsgType.ACK})
BOARD_RX_TYPES = frozenset({MsgType.HELLO, MsgType.COMMAND})


class CommandFlag(IntFlag):
    """The COMMAND flags byte."""

    ESTOP = 0x01  #: latch E-STOP on the board (repeated in every command while it holds)
    ACK_FAULTS = 0x02  #: acknowledge the board's latched DEADMAN / CEILING / ESTOP state


class Capability(IntFlag):
    """IDENTIFY capability bits: what this board has wired and enabled."""

    HATCH_INPUT = 0x0001  #: the bed's hip-hatch input is wired (Status.HATCH_OPEN is real)
    LIFT_LIMITS = 0x0002  #: lift end switches are wired (Status.LIFT_UP / LIFT_DOWN are real)
    SUPPLY_SENSOR = 0x0004  #: supply pressure is measured (else the field reads 0)
    FORCE_CEILING = 0x0008  #: the board-side force ceiling is active
    EMULATOR = 0x8000  #: the software board emulator, not hardware


class AckResult(IntEnum):
    """The result byte of an ACK."""

    OK = 0
    VERSION_MISMATCH = 1  #: HELLO refused: the host speaks another protocol version
    FAULT_PRESENT = 2  #: ACK_FAULTS refused: a cause is still present (force, E-STOP flag)


class FaultCode(IntEnum):
    """Known FAULT report codes; a receiver passes unknown codes through as plain ints."""

    NONE = 0x0000  #: informational (e.g. the latched state was acknowledged)
    SENSOR_RANGE = 0x0001  #: a sensor reads outside its valid range (force sent as NaN)
    SENSOR_STUCK = 0x0002  #: a sensor reading has not changed for too long
    SUPPLY_RANGE = 0x0003  #: supply pressure out of range
    WATCHDOG_RESET = 0x0004  #: the board restarted from its watchdog
    CYCLE_OVERRUN = 0x0005  #: the board's 5 ms cycle overran
    FORCE_CEILING = 0x0006  #: the board-side force ceiling tripped: the board vented
    DEADMAN = 0x0007  #: no valid command within the deadman time: the board vented
    ESTOP = 0x0008  #: E-STOP latched
    LIFT = 0x0009  #: the lift did not reach its end switch in time


@dataclass(frozen=True, slots=True)
class BoardIdentity:
    """What a board says about itself in IDENTIFY.

    ``firmware`` is (major, minor, patch); ``board_id`` the 12-byte unique id;
    ``capabilities`` Capability bits; ``sensor_period_us`` the SENSOR report period;
    ``deadman_ms`` the board's deadman time; ``force_ceiling_mn`` its own force ceiling.
    """

    firmware: tuple[int, int, int]
    board_id: bytes
    capabilities: int = 0
    protocol_version: int = PROTOCOL_VERSION
    sensor_period_us: int = 5000
    deadman_ms: int = 50
    force_ceiling_mn: int = 10000


@dataclass(frozen=True, slots=True)
class HelloMsg:
    """HELLO: the host opens a session."""

    seq: int
    protocol_version: int = PROTOCOL_VERSION


@dataclass(frozen=True, slots=True)
class IdentifyMsg:
    """IDENTIFY: the board's answer to HELLO."""

    seq: int
    identity: BoardIdentity


@dataclass(frozen=True, slots=True)
class SensorMsg:
    """SENSOR: one board report."""

    seq: int
    frame: SensorFrame


@dataclass(frozen=True, slots=True)
class CommandMsg:
    """COMMAND: one host command; ``frame.seq`` equals ``seq``."""

    seq: int
    frame: CommandFrame


@dataclass(frozen=True, slots=True)
class FaultMsg:
    """FAULT: a board fault event; ``faults`` are the Fault bits after the event."""

    seq: int
    board_time_us: int
    faults: int
    code: int
    text: str


@dataclass(frozen=True, slots=True)
class AckMsg:
    """ACK: the board's verdict on the frame ``ref_seq`` of type ``ref_type``."""

    seq: int
    ref_seq: int
    ref_type: MsgType
    result: AckResult
    status: int  #: the board's Status bits after handling that frame


Message = HelloMsg | IdentifyMsg | SensorMsg | CommandMsg | FaultMsg | AckMsg

#: the TYPE of each message class
MESSAGE_TYPES: dict[type, MsgType] = {
    HelloMsg: MsgType.HELLO,
    IdentifyMsg: MsgType.IDENTIFY,
    SensorMsg: MsgType.SENSOR,
    CommandMsg: MsgType.COMMAND,
    FaultMsg: MsgType.FAULT,
    AckMsg: MsgType.ACK,
}
