"""Regenerates device/protocol_vectors.json.

Usage: ``.venv/bin/python -m tests.device.gen_protocol_vectors``.
Run it only after a deliberate change of the wire format (and bump PROTOCOL_VERSION); the tests
check the file against the encoder, the decoder and an independent reference encoder.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

from device.calibration import DEFAULT_CALIBRATION
from device.frames import CommandFrame, Fault, SensorFrame, Status
from device.framing import CRC_SIZE, ESCAPED_ESC, ESCAPED_FLAG, HEADER_SIZE, build_frame
from device.protocol import (
    CRC_CHECK,
    MESSAGE_TYPES,
    PROTOCOL_VERSION,
    AckMsg,
    AckResult,
    BoardIdentity,
    Capability,
    CommandMsg,
    Decoder,
    FaultCode,
    FaultMsg,
    HelloMsg,
    IdentifyMsg,
    Message,
    MsgType,
    SensorMsg,
    encode,
)

VECTORS_PATH = Path(__file__).resolve().parents[2] / "device" / "protocol_vectors.json"


def unstuff(body: bytes) -> bytes:
    """Undo the stuffing of a whole, valid body."""
    return body.replace(ESCAPED_FLAG, b"\x7e").replace(ESCAPED_ESC, b"\x7d")


def _board_force(raw: int) -> float:
    """What the board reports for a raw reading: the calibration, to whole mN (NaN kept)."""
    force = DEFAULT_CALIBRATION.to_force(raw)
    return force if math.isnan(force) else round(force * 1000) / 1000


def sensor_example() -> SensorFrame:
    """Joint 1 locked near 6 N, joint 2 fitting with P2,1 saturated (NaN), joints 3–4 free."""
    raw = (2009, 2027, 4095, 1950, 845, 839, 836)
    return SensorFrame(
        raw=raw,
        force_n=tuple(_board_force(r) for r in raw),
        position_mm=(12.345, 20.0, 0.5, 0.0),
        angle_deg=(8.5, 6.25, 0.0, 0.0),
        supply_kpa=118.3,
        board_time_us=123_456_789,
        status=int(Status.LIFT_UP | Status.HATCH_OPEN),
        faults=int(Fault.SENSOR_2),
        cmd_seq=16,
    )


IDENTITY = BoardIdentity(
    firmware=(1, 2, 3),
    board_id=bytes.fromhex("3400470012517e3337347d30"),  # holds 0x7E and 0x7D: shows stuffing
    capabilities=int(
        Capability.HATCH_INPUT
        | Capability.LIFT_LIMITS
        | Capability.SUPPLY_SENSOR
        | Capability.FORCE_CEILING
    ),
)

FRAMES: list[tuple[str, str, Message]] = [
    ("hello", "host → board: open a session, protocol version 1", HelloMsg(0)),
    ("identify", "board → host: firmware 1.2.3, UID with 7E/7D in it", IdentifyMsg(0, IDENTITY)),
    (
        "ack_hello",
        "board → host: HELLO accepted; DEADMAN still latched from boot",
        AckMsg(1, 0, MsgType.HELLO, AckResult.OK, int(Status.DEADMAN)),
    ),
    (
        "ack_version_mismatch",
        "board → host: a HELLO with version 2 refused",
        AckMsg(1, 0, MsgType.HELLO, AckResult.VERSION_MISMATCH, int(Status.DEADMAN)),
    ),
    (
        "sensor_nan",
        "board → host: a report with P2,1 saturated (NaN)",
        SensorMsg(2, sensor_example()),
    ),
    (
        "command_move",
        "host → board: joint 1 open, valve 6.25 V (extend)",
        CommandMsg(16, CommandFrame(6.25, 0b0001, 0, False, 16)),
    ),
    (
        "command_estop",
        "host → board: E-STOP, valve centred, all locked",
        CommandMsg(17, CommandFrame(5.0, 0, 0, True, 17)),
    ),
    (
        "command_ack_faults",
        "host → board: acknowledge latched faults, lift lowering",
        CommandMsg(18, CommandFrame(5.0, 0, -1, False, 18, ack_faults=True)),
    ),
    (
        "ack_estop",
        "board → host: E-STOP latched",
        AckMsg(4, 17, MsgType.COMMAND, AckResult.OK, int(Status.LIFT_UP | Status.ESTOP)),
    ),
    (
        "fault",
        "board → host: P2,1 out of range",
        FaultMsg(3, 123_456_789, int(Fault.SENSOR_2), FaultCode.SENSOR_RANGE, "P2,1 out of range"),
    ),
]


def fields_of(msg: Message) -> dict[str, Any]:
    """A message's fields in the JSON form of the vectors (NaN → null, bytes → hex)."""
    if isinstance(msg, HelloMsg):
        return {"protocol_version": msg.protocol_version}
    if isinstance(msg, IdentifyMsg):
        ident = msg.identity
        return {
            "protocol_version": ident.protocol_version,
            "firmware": list(ident.firmware),
            "board_id": ident.board_id.hex(),
            "capabilities": ident.capabilities,
            "sensor_period_us": ident.sensor_period_us,
            "deadman_ms": ident.deadman_ms,
            "force_ceiling_mn": ident.force_ceiling_mn,
        }
    if isinstance(msg, SensorMsg):
        f = msg.frame
        return {
            "raw": list(f.raw),
            "force_n": [None if math.isnan(x) else x for x in f.force_n],
            "position_mm": list(f.position_mm),
            "angle_deg": list(f.angle_deg),
            "supply_kpa": f.supply_kpa,
            "board_time_us": f.board_time_us,
            "status": f.status,
            "faults": f.faults,
            "cmd_seq": f.cmd_seq,
        }
    if isinstance(msg, CommandMsg):
        c = msg.frame
        return {
            "valve_v": c.valve_v,
            "solenoid_mask": c.solenoid_mask,
            "lift": c.lift,
            "estop": c.estop,
            "ack_faults": c.ack_faults,
        }
    if isinstance(msg, FaultMsg):
        return {
            "board_time_us": msg.board_time_us,
            "faults": msg.faults,
            "code": int(msg.code),
            "text": msg.text,
        }
    return {
        "ref_seq": msg.ref_seq,
        "ref_type": msg.ref_type.name,
        "result": msg.result.name,
        "status": msg.status,
    }


def wire_of(msg: Message) -> dict[str, Any]:
    """The integers on the wire, by PROTOCOL.md field name (units converted)."""
    fields = fields_of(msg)
    if isinstance(msg, SensorMsg):
        f = msg.frame
        return {
            "raw": list(f.raw),
            "force_mn": [0x7FFF if math.isnan(x) else round(x * 1000) for x in f.force_n],
            "position_um": [round(p * 1000) for p in f.position_mm],
            "angle_cdeg": [round(a * 100) for a in f.angle_deg],
            "supply_dkpa": round(f.supply_kpa * 10),
            "board_time_us": f.board_time_us,
            "status": f.status,
            "faults": f.faults,
            "cmd_seq": f.cmd_seq,
        }
    if isinstance(msg, CommandMsg):
        c = msg.frame
        return {
            "valve_mv": round(c.valve_v * 1000),
            "solenoid_mask": c.solenoid_mask,
            "lift": c.lift,
            "flags": int(c.estop) | int(c.ack_faults) << 1,
        }
    if isinstance(msg, AckMsg):
        fields.update(ref_type=int(msg.ref_type), result=int(msg.result))
    return fields


def _stream(name: str, what: str, data: bytes) -> dict[str, Any]:
    decoder = Decoder()
    msgs = decoder.feed(data)
    stats = {k: v for k, v in decoder.stats.as_dict().items() if v}
    return {
        "name": name,
        "description": what,
        "hex": data.hex(),
        "messages": [{"type": MESSAGE_TYPES[type(m)].name, "seq": m.seq} for m in msgs],
        "stats": stats,
    }


def streams() -> list[dict[str, Any]]:
    """Byte streams with the decoder's expected output and counters."""
    hello = encode(HelloMsg(5))
    sensor = encode(SensorMsg(2, sensor_example()))
    cmd = encode(CommandMsg(6, CommandFrame(5.0, 0, 0, False, 6)))
    bad_crc = hello[:-1] + bytes([hello[-1] ^ 0x01])
    return [
        _stream("garbage_then_frame", "noise, then a HELLO", bytes.fromhex("00ff7d5e13") + hello),
        _stream("idle_flags", "two idle flags, then a HELLO", b"\x7e\x7e" + hello),
        _stream(
            "crc_error", "a HELLO with its last CRC bit flipped, then a COMMAND", bad_crc + cmd
        ),
        _stream("truncated", "the first 20 bytes of a SENSOR, then a COMMAND", sensor[:20] + cmd),
        _stream(
            "length_error", "LEN = 0x7C (> 64), then a HELLO", bytes.fromhex("7e7c0000") + hello
        ),
        _stream(
            "bad_escape", "7D followed by 0x00, then a HELLO", bytes.fromhex("7e017d00") + hello
        ),
        _stream(
            "bad_payload",
            "a CRC-good COMMAND with lift = 2, then a HELLO",
            build_frame(4, MsgType.COMMAND, bytes.fromhex("8813000200")) + hello,
        ),
        _stream(
            "unknown_type",
            "a CRC-good frame of TYPE 0x55, then a HELLO",
            build_frame(4, 0x55, b"") + hello,
        ),
        _stream(
            "sequence_gap",
            "HELLO seq 5, COMMAND seq 6, then HELLO seq 9 (7 and 8 lost)",
            hello + cmd + encode(HelloMsg(9)),
        ),
    ]


def vectors() -> dict[str, Any]:
    """The whole vectors document."""
    frames = []
    for name, what, msg in FRAMES:
        data = encode(msg)
        frames.append(
            {
                "name": name,
                "description": what,
                "type": MESSAGE_TYPES[type(msg)].name,
                "seq": msg.seq,
                "fields": fields_of(msg),
                "wire": wire_of(msg),
                "payload": unstuff(data[1:])[HEADER_SIZE:-CRC_SIZE].hex(),
                "hex": data.hex(),
            }
        )
    return {
        "protocol_version": PROTOCOL_VERSION,
        "crc": {
            "name": "CRC-16/MCRF4XX",
            "poly": "0x1021 (reflected 0x8408)",
            "init": "0xFFFF",
            "refin": True,
            "refout": True,
            "xorout": "0x0000",
            "check_input": "123456789",
            "check": f"0x{CRC_CHECK:04X}",
        },
        "frames": frames,
        "streams": streams(),
    }


def dumps(document: dict[str, Any]) -> str:
    """JSON with every list of plain values on one line."""
    text = json.dumps(document, indent=1, ensure_ascii=False)
    return re.sub(r"\[\s*([^\[\]{}]*?)\s*\]", lambda m: "[" + re.sub(r"\s+", " ", m[1]) + "]", text)


if __name__ == "__main__":
    VECTORS_PATH.write_text(dumps(vectors()) + "\n", encoding="utf-8")
    print(f"wrote {VECTORS_PATH}")
