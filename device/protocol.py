"""The host ↔ board wire protocol: encoders of every message and a streaming, never-raising Decoder.

Byte layout, rules and test vectors: device/PROTOCOL.md (vectors also in protocol_vectors.json).

    >>> frame = encode_hello(seq=0)
    >>> [type(m).__name__ for m in Decoder().feed(b"garbage" + frame)]
    ['HelloMsg']
"""

from __future__ import annotations

import struct
from collections.abc import Iterable
from dataclasses import asdict, dataclass, replace

from device.codec import (
    PAYLOAD_DECODERS,
    encode,
    encode_ack,
    encode_command,
    encode_fault,
    encode_hello,
    encode_identify,
    encode_sensor,
)
from device.framing import (
    CRC_CHECK,
    ESC,
    ESC_BYTE,
    FLAG_BYTE,
    HEADER,
    HEADER_SIZE,
    MAX_PAYLOAD,
    OVERHEAD,
    SEQ_MODULO,
    crc16_mcrf4xx,
    unstuff_prefix,
)
from device.messages import (
    BOARD_RX_TYPES,
    HOST_RX_TYPES,
    MESSAGE_TYPES,
    PROTOCOL_VERSION,
    AckMsg,
    AckResult,
    BoardIdentity,
    Capability,
    CommandFlag,
    CommandMsg,
    FaultCode,
    FaultMsg,
    HelloMsg,
    IdentifyMsg,
    Message,
    MsgType,
    SensorMsg,
)

__all__ = [
    "BOARD_RX_TYPES",
    "CRC_CHECK",
    "HOST_RX_TYPES",
    "MESSAGE_TYPES",
    "PROTOCOL_VERSION",
    "AckMsg",
    "AckResult",
    "BoardIdentity",
    "Capability",
    "CommandFlag",
    "CommandMsg",
    "Decoder",
    "DecoderStats",
    "FaultCode",
    "FaultMsg",
    "HelloMsg",
    "IdentifyMsg",
    "Message",
    "MsgType",
    "SensorMsg",
    "crc16_mcrf4xx",
    "encode",
    "encode_ack",
    "encode_command",
    "encode_fault",
    "encode_hello",
    "encode_identify",
    "encode_sensor",
]

_NEED_MORE = -1
_HALF_SEQ = SEQ_MODULO // 2


@dataclass(slots=True)
class DecoderStats:
    """Counters of one Decoder (one direction of the link). Every byte received ends up in
    ``bytes_ok`` (part of a good frame, flag included), ``bytes_discarded`` or pending."""

    frames_ok: int = 0
    bytes_received: int = 0
    bytes_ok: int = 0
    bytes_discarded: int = 0
    crc_errors: int = 0  #: a complete frame whose CRC does not match
    length_errors: int = 0  #: framing: LEN > 64, a frame cut short by a 0x7E, a bad escape
    unknown_type: int = 0  #: CRC good, TYPE not defined by this protocol version
    unexpected_type: int = 0  #: CRC good, a TYPE this side does not receive
    bad_payload: int = 0  #: CRC good, payload size or a field out of range for its TYPE
    garbage_runs: int = 0  #: runs of bytes outside any frame skipped to find the next 0x7E
    sequence_errors: int = 0  #: CRC-good frames whose SEQ is not the previous one + 1
    frames_missed: int = 0  #: sum of the forward SEQ gaps (frames the sender sent, we lost)

    @property
    def frame_errors(self) -> int:
        """Every corrupt, truncated, unknown or unexpected frame and every garbage run."""
        return (
            self.crc_errors
            + self.length_errors
            + self.unknown_type
            + self.unexpected_type
            + self.bad_payload
            + self.garbage_runs
        )

    def snapshot(self) -> DecoderStats:
        """A copy, for another thread to read."""
        return replace(self)

    def as_dict(self) -> dict[str, int]:
        """The counters by name."""
        return asdict(self)


class Decoder:
    """Streaming frame decoder: ``feed`` it any bytes, get the good messages back.

    It never raises on input. A good frame is returned as soon as its last byte arrives, even
    right after garbage: a 0x7E always starts a new frame (the body is byte-stuffed), and an
    incomplete frame interrupted by a 0x7E is counted as a length error. ``accept`` limits the
    message types this side takes (e.g. HOST_RX_TYPES); others count as ``unexpected_type``.
    """

    __slots__ = ("_accept", "_body", "_in_frame", "_last_seq", "_quiet", "stats")

    def __init__(self, accept: Iterable[int] | None = None) -> None:
        self.stats = DecoderStats()
        self._accept = None if accept is None else frozenset(int(t) for t in accept)
        self._body = b""  #: wire bytes after the current frame's flag, awaiting more
        self._in_frame = False
        self._quiet = False  #: garbage now belongs to the bad frame just dropped
        self._last_seq: int | None = None

    @property
    def pending_bytes(self) -> int:
        """Bytes held for an incomplete frame (its flag included)."""
        return 1 + len(self._body) if self._in_frame else 0

    def reset_sequence(self) -> None:
        """Forget the last SEQ (after a new HELLO or a reconnect): the next frame sets it."""
        self._last_seq = None

    def feed(self, data: bytes | bytearray | memoryview) -> list[Message]:
        """Consume ``data``; return the messages of the frames completed by it, in order."""
        if type(data) is not bytes:
            data = bytes(data)
        out: list[Message] = []
        self.stats.bytes_received += len(data)
        if self._in_frame and self._body:
            data = self._body + data
            self._body = b""
        pos, end = 0, len(data)
        while pos < end:
            if not self._in_frame:
                flag = data.find(FLAG_BYTE, pos)
                stop = end if flag < 0 else flag
                if stop > pos:
                    self._garbage(stop - pos)
                if flag < 0:
                    break
                pos = flag + 1
                self._in_frame = True
                self._quiet = False
                continue
            nxt = data.find(FLAG_BYTE, pos)
            body = data[pos:] if nxt < 0 else data[pos:nxt]
            used = self._frame(body, nxt >= 0, out)
            if used == _NEED_MORE:
                self._body = body
                break
            pos += used
        return out

    def _garbage(self, n: int) -> None:
        self.stats.bytes_discarded += n
        if not self._quiet:
            self.stats.garbage_runs += 1
            self._quiet = True

    def _drop(self, used: int) -> int:
        """End the current frame as bad: its flag and ``used`` body bytes are discarded."""
        self.stats.bytes_discarded += 1 + used
        self._in_frame = False
        self._quiet = True
        return used

    def _frame(self, body: bytes, bounded: bool, out: list[Message]) -> int:
        """Judge the frame whose wire body (after the flag) starts ``body``.

        ``bounded``: a 0x7E follows ``body``. Returns the body bytes the frame took (the frame
        is over, good or bad) or _NEED_MORE.
        """
        stats = self.stats
        if not body:
            if not bounded:
                return _NEED_MORE
            stats.bytes_discarded += 1  # an idle flag: legal, not an error
            self._in_frame = False
            return 0
        length = body[0]
        if length == ESC:
            # LEN is never stuffed (it is at most 64), so this frame is bad whatever comes next
            # — but, as in §4 (and the firmware), it is judged when the escaped byte arrives:
            # the counters then agree with a byte-by-byte receiver at every point of a stream
            if len(body) < 2:
                if not bounded:
                    return _NEED_MORE
                stats.length_errors += 1  # cut short by the next flag
                return self._drop(1)
            stats.length_errors += 1  # an escaped LEN (0x7D / 0x7E > 64) or a bad escape
            return self._drop(2)
        if length > MAX_PAYLOAD:
            stats.length_errors += 1
            return self._drop(1)
        need = length + OVERHEAD
        frame: bytes | None = None
        used = 0
        # ``need`` body bytes take at most 2·need wire bytes; with an escape in sight, look at
        # once, so a bad escape is dropped when it arrives (PROTOCOL.md §4), not later
        if len(body) >= need or ESC_BYTE in body:
            frame, used = unstuff_prefix(body[: 2 * need], need)
        if frame is None:
            if used < 0:  # bad escape
                stats.length_errors += 1
                return self._drop(len(body))
            if not bounded:
                return _NEED_MORE
            stats.length_errors += 1  # cut short by the next flag
            return self._drop(len(body))
        if crc16_mcrf4xx(frame[:-2]) != frame[-2] | (frame[-1] << 8):
            stats.crc_errors += 1
            return self._drop(used)
        _, seq, msg_type = HEADER.unpack_from(frame)
        self._check_sequence(seq)
        decode = PAYLOAD_DECODERS.get(msg_type)
        if decode is None:
            stats.unknown_type += 1
            return self._drop(used)
        if self._accept is not None and msg_type not in self._accept:
            stats.unexpected_type += 1
            return self._drop(used)
        try:
            msg = decode(seq, frame[HEADER_SIZE:-2])
        except (ValueError, struct.error):  # defensive: the payload decoders check first
            msg = None
        if msg is None:
            stats.bad_payload += 1
            return self._drop(used)
        stats.frames_ok += 1
        stats.bytes_ok += 1 + used
        self._in_frame = False
        self._quiet = False
        out.append(msg)
        return used

    def _check_sequence(self, seq: int) -> None:
        last = self._last_seq
        if last is not None:
            gap = (seq - last - 1) % SEQ_MODULO
            if gap:
                self.stats.sequence_errors += 1
                if gap < _HALF_SEQ:
                    self.stats.frames_missed += gap
        self._last_seq = seq
