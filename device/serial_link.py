"""Host-side pieces of the serial link used by device/serial_board.py.

Opening a port exclusively, never-waiting writes, the HELLO handshake and its verdict, and the
ACK_FAULTS bookkeeping (device/PROTOCOL.md §9).
"""

from __future__ import annotations

import select
import time
from collections.abc import Callable

import serial

from device.board import BoardError, BoardInfo, ProtocolVersionError
from device.board_logic import LATCHES
from device.framing import FLAG_BYTE
from device.protocol import (
    AckMsg,
    AckResult,
    BoardIdentity,
    Decoder,
    IdentifyMsg,
    Message,
    MsgType,
)

READ_TIMEOUT_S = 0.0025  #: the I/O thread's longest wait for a byte
EXPECTED_PERIOD_US = 5000  #: the SENSOR period the host is built for
MAX_DEADMAN_MS = 50  #: the longest board deadman the host accepts
ACK_RETRY_S = 0.1  #: ACK_FAULTS is repeated at this interval until the board answers
_LATCHES = int(LATCHES)
#: what a failing port may raise (pyserial wraps most, not all, OS errors)
PORT_ERRORS = (serial.SerialException, OSError, TypeError, ValueError)


def open_port(port: str, baudrate: int) -> serial.Serial:
    """Open ``port`` exclusively (a second opener is refused); BoardError with the reason."""
    try:
        # write_timeout=0: pyserial's write is then a single os.write (see write_now)
        return serial.Serial(
            port, baudrate=baudrate, timeout=READ_TIMEOUT_S, write_timeout=0, exclusive=True
        )
    except (serial.SerialException, OSError, ValueError) as exc:
        text = str(exc)
        if "exclusively lock" in text:
            raise BoardError(f"serial port {port} is in use by another program") from None
        raise BoardError(f"cannot open serial port {port}: {text}") from None


def write_now(ser: serial.Serial, data: bytes) -> bool:
    """Write ``data`` if the port takes it now, never waiting; False if it could not (the
    board is not reading). pyserial's non-blocking write spins on EAGAIN, hence the select
    first. Port errors propagate."""
    _, writable, _ = select.select([], [ser.fd], [], 0.0)
    if not writable:
        return False
    return bool(ser.write(data) == len(data))


class Handshake:
    """One HELLO exchange: the HELLO seqs sent, and the IDENTIFY and ACK that answer them."""

    def __init__(self) -> None:
        self.seqs: set[int] = set()
        self.attempts = 0
        self.next_hello_t = 0.0  #: when the next HELLO is due (time.monotonic())
        self.identity: BoardIdentity | None = None
        self.ack: AckMsg | None = None

    def on(self, msg: Message) -> None:
        """Take a received message: an IDENTIFY, or the ACK of one of our HELLOs."""
        if isinstance(msg, IdentifyMsg):
            self.identity = msg.identity
        elif isinstance(msg, AckMsg) and msg.ref_type is MsgType.HELLO and msg.ref_seq in self.seqs:
            self.ack = msg

    @property
    def answered(self) -> bool:
        """Both the IDENTIFY and the ACK arrived."""
        return self.identity is not None and self.ack is not None


def judge(hs: Handshake, host_version: int) -> BoardIdentity:
    """The verdict on an answered handshake: the board's identity, or why it is refused
    (ProtocolVersionError naming both versions; BoardError for a wrong period or deadman)."""
    identity, ack = hs.identity, hs.ack
    if identity is None or ack is None:
        raise BoardError("handshake not answered")
    if identity.protocol_version != host_version or ack.result is AckResult.VERSION_MISMATCH:
        raise ProtocolVersionError(identity.protocol_version, host_version)
    if identity.sensor_period_us != EXPECTED_PERIOD_US:
        raise BoardError(
            f"board reports every {identity.sensor_period_us} µs, expected {EXPECTED_PERIOD_US} µs"
        )
    if identity.deadman_ms > MAX_DEADMAN_MS:
        raise BoardError(
            f"board deadman is {identity.deadman_ms} ms, at most {MAX_DEADMAN_MS} ms allowed"
        )
    return identity


def board_info(identity: BoardIdentity, port: str) -> BoardInfo:
    """The Board interface's identity of a serial board."""
    return BoardInfo(
        kind="serial",
        protocol_version=identity.protocol_version,
        firmware=identity.firmware,
        board_id=identity.board_id.hex(),
        capabilities=identity.capabilities,
        sensor_period_us=identity.sensor_period_us,
        deadman_ms=identity.deadman_ms,
        force_ceiling_mn=identity.force_ceiling_mn,
        port=port,
    )


class AckTracker:
    """ACK_FAULTS bookkeeping: a person asked → sent with the next command, again every
    ``retry_s`` → answered by the board's ACK of one of those commands."""

    def __init__(self, retry_s: float = ACK_RETRY_S) -> None:
        self.retry_s = retry_s
        self.requested = False
        self._seqs: set[int] = set()
        self._next_t = 0.0

    def request(self) -> None:
        """A person acknowledged: start asking."""
        self.requested = True
        self._seqs.clear()
        self._next_t = 0.0

    def cancel(self) -> None:
        """Stop asking (the link was lost: a new acknowledgement is needed)."""
        self.requested = False

    def due(self, seq: int, now_s: float) -> bool:
        """Whether the command ``seq`` sent now carries ACK_FAULTS."""
        if not self.requested or now_s < self._next_t:
            return False
        self._next_t = now_s + self.retry_s
        self._seqs.add(seq)
        return True

    def answer(self, ack: AckMsg) -> AckResult | None:
        """The verdict of a COMMAND ACK: OK (every latch cleared), FAULT_PRESENT, or None when it
        does not answer our ACK_FAULTS (another command's, or the OK of an E-STOP edge whose
        status still shows a latch — the ACK_FAULTS answer follows it)."""
        if not (self.requested and ack.ref_seq in self._seqs):
            return None
        if ack.result is AckResult.OK and not ack.status & _LATCHES:
            self.requested = False
            return AckResult.OK
        if ack.result is AckResult.FAULT_PRESENT:
            self.requested = False
            return AckResult.FAULT_PRESENT
        return None


def blocking_handshake(
    ser: serial.Serial,
    decoder: Decoder,
    send_hello: Callable[[Handshake], None],
    *,
    attempts: int,
    timeout_s: float,
    host_version: int,
) -> BoardIdentity:
    """connect()'s handshake in the caller's thread: up to ``attempts`` HELLOs (sent by
    ``send_hello``), ``timeout_s`` each, then :func:`judge`. BoardError if nothing answers."""
    ser.reset_input_buffer()
    write_now(ser, FLAG_BYTE)  # flush the board's receiver
    hs = Handshake()
    for _ in range(attempts):
        send_hello(hs)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for msg in decoder.feed(ser.read(max(1, ser.in_waiting))):
                hs.on(msg)
            if hs.answered:
                return judge(hs, host_version)
    raise BoardError(
        f"no answer from a board on {ser.port}: {attempts} HELLOs, {timeout_s * 1e3:g} ms each "
        "(wrong port, baud rate or firmware?)"
    )
