"""The board seam: the one interface the control loop uses to talk to the shield, and its factory.

Two implementations, chosen by a setting (``SHIELDCARE_BOARD``): :class:`device.sim_board.SimBoard`
(the software plant in-process, behind the board's own safety logic) and
:class:`device.serial_board.SerialBoard` (the STM32 — or the emulator — over pyserial).

The contract (docs/DEVICE.md):

* ``connect()`` once; ``read_latest()`` and ``write()`` once per 5 ms control cycle; ``close()``.
* ``read_latest()`` never blocks: the newest sensor frame since the previous call, else None.
* Control is off after ``connect()`` and after every link loss (``link.needs_ack``): the Board
  sends the safe *vent* command in place of the loop's until ``acknowledge()`` — a person's
  acknowledgement — has been confirmed by the board. It never resumes control by itself.
* ``link.link_losses`` grows by one on every link loss: the loop latches FAULT when it does.
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, runtime_checkable

from device.frames import CommandFrame, SensorFrame

if TYPE_CHECKING:
    from device.sim.plant import PlantConfig

BOARD_KINDS = ("sim", "serial")
MAX_EVENTS = 256  #: events kept for take_events(); older ones are dropped first


class BoardError(RuntimeError):
    """A board could not be used: not found, busy, not answering, or not connected."""


class ProtocolVersionError(BoardError):
    """The board speaks another protocol version than this service: refused, never commanded."""

    def __init__(self, board_version: int, host_version: int) -> None:
        super().__init__(
            f"board speaks protocol {board_version}, this service {host_version}: "
            "update the firmware or the service"
        )
        self.board_version = board_version
        self.host_version = host_version


@dataclass(frozen=True, slots=True)
class BoardInfo:
    """Who the board is: from its IDENTIFY (serial) or built in (sim)."""

    kind: str  #: "sim" or "serial"
    protocol_version: int
    firmware: tuple[int, int, int]
    board_id: str  #: hex of the 96-bit unique id (serial), or a name (sim)
    capabilities: int = 0  #: device.messages.Capability bits
    sensor_period_us: int = 5000
    deadman_ms: int = 50
    force_ceiling_mn: int = 9000
    port: str | None = None  #: the serial port it was opened on

    @property
    def firmware_version(self) -> str:
        """``major.minor.patch``."""
        return ".".join(str(part) for part in self.firmware)


@dataclass(frozen=True, slots=True)
class LinkStats:
    """Link health and counters, a snapshot (safe to hand to another thread)."""

    connected: bool  #: handshake done and sensor frames arriving
    needs_ack: bool  #: control is off until acknowledge() is confirmed (after connect, link loss)
    frames_received: int = 0  #: valid SENSOR frames
    frames_superseded: int = 0  #: valid SENSOR frames replaced by a newer one before read_latest
    crc_errors: int = 0
    length_errors: int = 0
    sequence_errors: int = 0
    frames_missed: int = 0  #: board frames lost on the way, from the SEQ gaps
    other_errors: int = 0  #: unknown / unexpected type, bad payload
    garbage_runs: int = 0
    last_frame_age_s: float = math.inf  #: since the last valid SENSOR frame (inf: none yet)
    silent_cycles: int = 0  #: consecutive read_latest() calls that found no new frame
    link_losses: int = 0  #: times the link was declared lost (silent, unplugged): latch FAULT
    reconnects: int = 0  #: successful handshakes after a loss
    commands_sent: int = 0
    write_errors: int = 0  #: commands not sent (port gone, output buffer full)
    last_error: str = ""


@dataclass(frozen=True, slots=True)
class BoardEvent:
    """Something the audit trail should record (source: board)."""

    kind: str  #: connected, link_lost, reconnected, acknowledged, ack_refused, board_fault, refused
    message: str
    t_s: float  #: time.monotonic() when it was noticed
    code: int | None = None  #: the FAULT code (board_fault) or ACK result (ack_*)


class EventLog:
    """A bounded, drainable list of BoardEvents (callers hold their own lock if threaded)."""

    def __init__(self, maxlen: int = MAX_EVENTS) -> None:
        self._events: deque[BoardEvent] = deque(maxlen=maxlen)

    def add(self, kind: str, message: str, code: int | None = None) -> None:
        """Record an event now."""
        self._events.append(BoardEvent(kind, message, time.monotonic(), code))

    def take(self) -> list[BoardEvent]:
        """The events since the last take, oldest first."""
        out = list(self._events)
        self._events.clear()
        return out


@runtime_checkable
class Board(Protocol):
    """What the control loop (and only the loop) uses. Methods are called from one thread."""

    def connect(self) -> None:
        """Open the link and identify the board; raises BoardError (ProtocolVersionError)."""
        ...

    def read_latest(self) -> SensorFrame | None:
        """The newest sensor frame since the previous call, None if none arrived. Never blocks."""
        ...

    def write(self, cmd: CommandFrame) -> None:
        """Send one command (the vent command instead while ``link.needs_ack``). Never raises
        for a link problem: it is counted and shows in ``link``."""
        ...

    def acknowledge(self) -> bool:
        """A person acknowledged: ask the board to clear its latches (the next writes carry
        ACK_FAULTS) and give control back once it confirms. False if the link is down."""
        ...

    def take_events(self) -> list[BoardEvent]:
        """Link and board events since the last call."""
        ...

    @property
    def identity(self) -> BoardInfo | None:
        """Who the board is; None until connect() succeeded."""
        ...

    @property
    def link(self) -> LinkStats:
        """Health and counters now."""
        ...

    def close(self) -> None:
        """Stop and release everything (idempotent)."""
        ...


def make_board(
    kind: str,
    *,
    patient_id: str = "person1",
    seed: int = 0,
    plant_config: PlantConfig | None = None,
    serial_port: str | None = None,
    vid_pid: str | None = None,
    serial_number: str | None = None,
    baudrate: int | None = None,
) -> Board:
    """The board for a ``kind`` setting, not yet connected.

    ``sim``: the software plant with ``patient_id`` and ``seed`` (or a full ``plant_config``).
    ``serial``: the port named by ``serial_port`` (a device or /dev/serial/by-id/ path), else the
    board found by ``vid_pid`` ("0483:5740") and/or ``serial_number``, else the STM32's default
    VID:PID. Options of the other kind are ignored.
    """
    name = kind.strip().lower()
    if name == "sim":
        from device.sim.patients import get_patient
        from device.sim.plant import PlantConfig
        from device.sim_board import SimBoard

        try:
            patient = get_patient(patient_id)
        except KeyError as exc:
            raise BoardError(exc.args[0]) from None
        return SimBoard(patient, plant_config or PlantConfig(seed=seed))
    if name == "serial":
        from device.serial_board import DEFAULT_BAUDRATE, SerialBoard

        return SerialBoard(
            serial_port,
            vid_pid=vid_pid,
            serial_number=serial_number,
            baudrate=baudrate or DEFAULT_BAUDRATE,
        )
    raise ValueError(f"unknown board kind {kind!r}: choose one of {', '.join(BOARD_KINDS)}")
