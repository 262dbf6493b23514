"""Wire framing of the host ↔ board link: flag byte, header, byte stuffing and CRC-16/MCRF4XX.

On the wire a frame is ``0x7E`` followed by the *stuffed* body ``LEN SEQ TYPE PAYLOAD CRC``
(see device/PROTOCOL.md §2): inside the body every ``0x7E`` is sent as ``0x7D 0x5E`` and every
``0x7D`` as ``0x7D 0x5D`` (HDLC-style), so ``0x7E`` on the wire always starts a frame.
"""

from __future__ import annotations

import binascii
import struct

FLAG = 0x7E  #: starts every frame; never appears inside a stuffed body
ESC = 0x7D  #: escape prefix inside a body: the next byte is XOR-ed with ESC_XOR
ESC_XOR = 0x20
FLAG_BYTE = bytes([FLAG])
ESC_BYTE = bytes([ESC])
ESCAPED_FLAG = bytes([ESC, FLAG ^ ESC_XOR])  #: 7D 5E
ESCAPED_ESC = bytes([ESC, ESC ^ ESC_XOR])  #: 7D 5D

#: LEN SEQ(u16 LE) TYPE — the header that starts every (unstuffed) body
HEADER = struct.Struct("<BHB")
HEADER_SIZE = HEADER.size  # 4
CRC = struct.Struct("<H")
CRC_SIZE = CRC.size  # 2
#: unstuffed body bytes besides the payload (header + CRC)
OVERHEAD = HEADER_SIZE + CRC_SIZE  # 6
#: largest payload any message may carry; keeps LEN below 0x7D, so LEN is never stuffed
MAX_PAYLOAD = 64
SEQ_MODULO = 1 << 16

CRC_INIT = 0xFFFF  #: CRC-16/MCRF4XX: poly 0x1021 reflected (0x8408), init 0xFFFF, no xorout
CRC_POLY_REFLECTED = 0x8408
CRC_CHECK = 0x6F91  #: CRC of b"123456789"

#: bit-reversal of every byte value
_REV8 = bytes(int(f"{value:08b}"[::-1], 2) for value in range(256))


def crc16_mcrf4xx(data: bytes) -> int:
    """CRC-16/MCRF4XX of ``data`` (the reflected CRC-CCITT that Klipper uses).

    The reflected CRC equals the bit-reversal of the non-reflected CRC-CCITT (binascii's
    XMODEM ``crc_hqx``) over the bit-reversed bytes; both run in C, ~0.4 µs per frame.
    """
    crc = binascii.crc_hqx(data.translate(_REV8), CRC_INIT)
    return (_REV8[crc & 0xFF] << 8) | _REV8[crc >> 8]


def stuff(body: bytes) -> bytes:
    """Escape ``0x7D`` and ``0x7E`` in a frame body (the order of the replacements matters)."""
    if ESC in body or FLAG in body:
        return body.replace(ESC_BYTE, ESCAPED_ESC).replace(FLAG_BYTE, ESCAPED_FLAG)
    return body


def stuffed_size(body: bytes) -> int:
    """How many wire bytes ``body`` takes once stuffed."""
    return len(body) + body.count(ESC) + body.count(FLAG)


def unstuff_prefix(stuffed: bytes, need: int) -> tuple[bytes | None, int]:
    """Undo the stuffing of the first ``need`` body bytes of ``stuffed`` (which holds no 0x7E).

    Returns ``(body, used)`` with ``body`` the ``need`` unstuffed bytes and ``used`` the wire
    bytes they took; ``(None, 0)`` when more bytes are needed (including a trailing lone
    escape); ``(None, -1)`` when an escape is followed by anything but 0x5D / 0x5E.
    """
    if ESC not in stuffed:
        if len(stuffed) < need:
            return None, 0
        return stuffed[:need], need
    parts = stuffed.split(ESC_BYTE)
    out = bytearray(parts[0][:need])
    used = len(out)
    for part in parts[1:]:
        if len(out) >= need:
            break
        if not part:  # 7D 7D, or a 7D that is the last byte received so far
            return (None, 0) if used + 1 == len(stuffed) else (None, -1)
        escaped = part[0] ^ ESC_XOR
        if escaped != FLAG and escaped != ESC:
            return None, -1
        out.append(escaped)
        used += 2
        rest = part[1 : 1 + need - len(out)]
        out += rest
        used += len(rest)
    if len(out) < need:
        return None, 0
    return bytes(out), used


def build_frame(seq: int, msg_type: int, payload: bytes) -> bytes:
    """One complete wire frame: flag, then the stuffed LEN SEQ TYPE PAYLOAD CRC."""
    if not 0 <= seq < SEQ_MODULO:
        raise ValueError(f"seq {seq} outside 0…65535")
    if not 0 <= msg_type <= 0xFF:
        raise ValueError(f"message type {msg_type} outside 0…255")
    if len(payload) > MAX_PAYLOAD:
        raise ValueError(f"payload of {len(payload)} bytes exceeds {MAX_PAYLOAD}")
    body = HEADER.pack(len(payload), seq, msg_type) + payload
    return FLAG_BYTE + stuff(body + CRC.pack(crc16_mcrf4xx(body)))
