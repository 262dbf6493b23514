"""Payload codecs of every message type: validated encoders and non-raising payload decoders.

Encoders raise ValueError for a value outside its wire range (TypeError for a non-integer where
an integer is required). Payload decoders return None for a payload that is not valid for its
type (wrong size, field out of range); the Decoder counts that as ``bad_payload``.
Layouts, units and ranges: device/PROTOCOL.md §5.
"""

from __future__ import annotations

import math
import operator
import struct
from collections.abc import Callable, Sequence

from device.calibration import ADC_MAX
from device.frames import N_JOINTS, N_SENSORS, CommandFrame, SensorFrame
from device.framing import build_frame
from device.messages import (
    BOARD_ID_SIZE,
    MAX_FAULT_TEXT,
    PROTOCOL_VERSION,
    AckMsg,
    AckResult,
    BoardIdentity,
    CommandFlag,
    CommandMsg,
    FaultMsg,
    HelloMsg,
    IdentifyMsg,
    Message,
    MsgType,
    SensorMsg,
)

HELLO = struct.Struct("<B")
IDENTIFY = struct.Struct(f"<B3B{BOARD_ID_SIZE}sHHHH")
COMMAND = struct.Struct("<HBbB")
SENSOR = struct.Struct(f"<{N_SENSORS}H{N_SENSORS}h{N_JOINTS}H{N_JOINTS}hHIHHH")
FAULT_HEAD = struct.Struct("<IHH")
ACK = struct.Struct("<HBBH")

U8_MAX, U16_MAX, U32_MAX = 0xFF, 0xFFFF, 0xFFFF_FFFF
I16_MIN, I16_MAX = -0x8000, 0x7FFF
FORCE_NAN = 0x7FFF  #: int16 force value reserved for "no valid reading" (NaN)
FORCE_MN_PER_N = 1000  #: forces in mN
POSITION_UM_PER_MM = 1000  #: cylinder positions in 0.001 mm
ANGLE_PER_DEG = 100  #: joint angles in 0.01°
SUPPLY_PER_KPA = 10  #: supply pressure in 0.1 kPa
VALVE_MV_PER_V = 1000
VALVE_MV_MAX = 10000
SOLENOID_MASK_MAX = (1 << N_JOINTS) - 1
LIFT_VALUES = (-1, 0, 1)
COMMAND_FLAGS_MASK = int(CommandFlag.ESTOP | CommandFlag.ACK_FAULTS)
ACK_REF_TYPES = (MsgType.HELLO, MsgType.COMMAND)
ACK_RESULTS = frozenset(int(result) for result in AckResult)
_I_FORCE = N_SENSORS
_I_POS = 2 * N_SENSORS
_I_ANGLE = _I_POS + N_JOINTS
_I_REST = _I_ANGLE + N_JOINTS


def _int(name: str, value: int, lo: int, hi: int) -> int:
    number = operator.index(value)
    if not lo <= number <= hi:
        raise ValueError(f"{name} = {number} outside {lo}…{hi}")
    return number


def _round_half_away(x: float) -> int:
    """Nearest integer, ties away from zero (C's lround), the rounding the protocol specifies."""
    return int(math.copysign(math.floor(abs(x) + 0.5), x))


def _fixed(name: str, value: float, scale: int, lo: int, hi: int) -> int:
    x = float(value)
    if not math.isfinite(x):
        raise ValueError(f"{name} = {x} is not finite")
    q = _round_half_away(x * scale)
    if not lo <= q <= hi:
        raise ValueError(f"{name} = {x} outside {lo / scale}…{hi / scale} on the wire")
    return q


def _force_mn(name: str, force_n: float) -> int:
    if math.isnan(force_n):
        return FORCE_NAN
    return _fixed(name, force_n, FORCE_MN_PER_N, I16_MIN, FORCE_NAN - 1)


def _exactly(name: str, values: Sequence[object], n: int) -> None:
    if len(values) != n:
        raise ValueError(f"{name} has {len(values)} values, expected {n}")


def encode_hello(seq: int, protocol_version: int = PROTOCOL_VERSION) -> bytes:
    """HELLO frame (host → board)."""
    payload = HELLO.pack(_int("protocol_version", protocol_version, 0, U8_MAX))
    return build_frame(seq, MsgType.HELLO, payload)


def encode_identify(identity: BoardIdentity, seq: int) -> bytes:
    """IDENTIFY frame (board → host)."""
    _exactly("firmware", identity.firmware, 3)
    if len(identity.board_id) != BOARD_ID_SIZE:
        raise ValueError(f"board_id must be {BOARD_ID_SIZE} bytes")
    payload = IDENTIFY.pack(
        _int("protocol_version", identity.protocol_version, 0, U8_MAX),
        *(_int("firmware", part, 0, U8_MAX) for part in identity.firmware),
        bytes(identity.board_id),
        _int("capabilities", identity.capabilities, 0, U16_MAX),
        _int("sensor_period_us", identity.sensor_period_us, 0, U16_MAX),
        _int("deadman_ms", identity.deadman_ms, 0, U16_MAX),
        _int("force_ceiling_mn", identity.force_ceiling_mn, 0, U16_MAX),
    )
    return build_frame(seq, MsgType.IDENTIFY, payload)


def encode_command(cmd: CommandFrame) -> bytes:
    """COMMAND frame (host → board); the frame SEQ is ``cmd.seq``."""
    flags = (CommandFlag.ESTOP if cmd.estop else 0) | (
        CommandFlag.ACK_FAULTS if cmd.ack_faults else 0
    )
    lift = _int("lift", cmd.lift, -1, 1)
    payload = COMMAND.pack(
        _fixed("valve_v", cmd.valve_v, VALVE_MV_PER_V, 0, VALVE_MV_MAX),
        _int("solenoid_mask", cmd.solenoid_mask, 0, SOLENOID_MASK_MAX),
        lift,
        int(flags),
    )
    return build_frame(_int("seq", cmd.seq, 0, U16_MAX), MsgType.COMMAND, payload)


def encode_sensor(frame: SensorFrame, seq: int) -> bytes:
    """SENSOR frame (board → host); ``board_time_us`` goes on the wire modulo 2³²."""
    _exactly("raw", frame.raw, N_SENSORS)
    _exactly("force_n", frame.force_n, N_SENSORS)
    _exactly("position_mm", frame.position_mm, N_JOINTS)
    _exactly("angle_deg", frame.angle_deg, N_JOINTS)
    if frame.board_time_us < 0:
        raise ValueError("board_time_us must not be negative")
    payload = SENSOR.pack(
        *(_int("raw", counts, 0, ADC_MAX) for counts in frame.raw),
        *(_force_mn("force_n", force) for force in frame.force_n),
        *(_fixed("position_mm", p, POSITION_UM_PER_MM, 0, U16_MAX) for p in frame.position_mm),
        *(_fixed("angle_deg", a, ANGLE_PER_DEG, I16_MIN, I16_MAX) for a in frame.angle_deg),
        _fixed("supply_kpa", frame.supply_kpa, SUPPLY_PER_KPA, 0, U16_MAX),
        operator.index(frame.board_time_us) & U32_MAX,
        _int("status", frame.status, 0, U16_MAX),
        _int("faults", frame.faults, 0, U16_MAX),
        _int("cmd_seq", frame.cmd_seq, 0, U16_MAX),
    )
    return build_frame(seq, MsgType.SENSOR, payload)


def encode_fault(
    seq: int, *, faults: int, code: int, text: str = "", board_time_us: int = 0
) -> bytes:
    """FAULT frame (board → host); ``text`` is printable ASCII, at most MAX_FAULT_TEXT bytes."""
    if not (text.isascii() and text.isprintable()):
        raise ValueError("fault text must be printable ASCII")
    if len(text) > MAX_FAULT_TEXT:
        raise ValueError(f"fault text longer than {MAX_FAULT_TEXT} characters")
    if board_time_us < 0:
        raise ValueError("board_time_us must not be negative")
    head = FAULT_HEAD.pack(
        operator.index(board_time_us) & U32_MAX,
        _int("faults", faults, 0, U16_MAX),
        _int("code", code, 0, U16_MAX),
    )
    return build_frame(seq, MsgType.FAULT, head + text.encode("ascii"))


def encode_ack(
    seq: int, ref_seq: int, ref_type: MsgType, result: AckResult = AckResult.OK, status: int = 0
) -> bytes:
    """ACK frame (board → host) for the frame ``ref_seq`` of type ``ref_type``."""
    if ref_type not in ACK_REF_TYPES:
        raise ValueError(f"ACK answers HELLO or COMMAND, not {ref_type!r}")
    payload = ACK.pack(
        _int("ref_seq", ref_seq, 0, U16_MAX),
        int(ref_type),
        int(AckResult(result)),
        _int("status", status, 0, U16_MAX),
    )
    return build_frame(seq, MsgType.ACK, payload)


def encode(msg: Message) -> bytes:
    """The wire frame of any message (dispatch on its class)."""
    if isinstance(msg, SensorMsg):
        return encode_sensor(msg.frame, msg.seq)
    if isinstance(msg, CommandMsg):
        if msg.frame.seq != msg.seq:
            raise ValueError("CommandMsg.seq must equal its frame's seq")
        return encode_command(msg.frame)
    if isinstance(msg, HelloMsg):
        return encode_hello(msg.seq, msg.protocol_version)
    if isinstance(msg, IdentifyMsg):
        return encode_identify(msg.identity, msg.seq)
    if isinstance(msg, FaultMsg):
        return encode_fault(
            msg.seq,
            faults=msg.faults,
            code=msg.code,
            text=msg.text,
            board_time_us=msg.board_time_us,
        )
    return encode_ack(msg.seq, msg.ref_seq, msg.ref_type, msg.result, msg.status)


# --- payload decoders: (frame seq, payload) → message, or None when the payload is invalid ---


def _decode_hello(seq: int, payload: bytes) -> HelloMsg | None:
    if len(payload) != HELLO.size:
        return None
    return HelloMsg(seq, payload[0])


def _decode_identify(seq: int, payload: bytes) -> IdentifyMsg | None:
    if len(payload) != IDENTIFY.size:
        return None
    version, major, minor, patch, board_id, caps, period, deadman, ceiling = IDENTIFY.unpack(
        payload
    )
    identity = BoardIdentity(
        (major, minor, patch), board_id, caps, version, period, deadman, ceiling
    )
    return IdentifyMsg(seq, identity)


def _decode_command(seq: int, payload: bytes) -> CommandMsg | None:
    if len(payload) != COMMAND.size:
        return None
    valve_mv, mask, lift, flags = COMMAND.unpack(payload)
    if (
        valve_mv > VALVE_MV_MAX
        or mask > SOLENOID_MASK_MAX
        or lift not in LIFT_VALUES
        or flags & ~COMMAND_FLAGS_MASK
    ):
        return None
    estop = bool(flags & CommandFlag.ESTOP)
    ack = bool(flags & CommandFlag.ACK_FAULTS)
    return CommandMsg(seq, CommandFrame(valve_mv / VALVE_MV_PER_V, mask, lift, estop, seq, ack))


def _decode_sensor(seq: int, payload: bytes) -> SensorMsg | None:
    if len(payload) != SENSOR.size:
        return None
    v = SENSOR.unpack(payload)
    raw = v[:_I_FORCE]
    if max(raw) > ADC_MAX:
        return None
    nan = math.nan
    frame = SensorFrame(
        raw,
        tuple([nan if f == FORCE_NAN else f / FORCE_MN_PER_N for f in v[_I_FORCE:_I_POS]]),
        tuple([p / POSITION_UM_PER_MM for p in v[_I_POS:_I_ANGLE]]),
        tuple([a / ANGLE_PER_DEG for a in v[_I_ANGLE:_I_REST]]),
        v[_I_REST] / SUPPLY_PER_KPA,
        v[_I_REST + 1],
        v[_I_REST + 2],
        v[_I_REST + 3],
        v[_I_REST + 4],
    )
    return SensorMsg(seq, frame)


def _decode_fault(seq: int, payload: bytes) -> FaultMsg | None:
    size = len(payload) - FAULT_HEAD.size
    if not 0 <= size <= MAX_FAULT_TEXT:
        return None
    text = payload[FAULT_HEAD.size :].decode("latin-1")
    if not (text.isascii() and text.isprintable()):
        return None
    board_time_us, faults, code = FAULT_HEAD.unpack_from(payload)
    return FaultMsg(seq, board_time_us, faults, code, text)


def _decode_ack(seq: int, payload: bytes) -> AckMsg | None:
    if len(payload) != ACK.size:
        return None
    ref_seq, ref_type, result, status = ACK.unpack(payload)
    if ref_type not in ACK_REF_TYPES or result not in ACK_RESULTS:
        return None
    return AckMsg(seq, ref_seq, MsgType(ref_type), AckResult(result), status)


PayloadDecoder = Callable[[int, bytes], Message | None]
PAYLOAD_DECODERS: dict[int, PayloadDecoder] = {
    MsgType.HELLO: _decode_hello,
    MsgType.IDENTIFY: _decode_identify,
    MsgType.COMMAND: _decode_command,
    MsgType.SENSOR: _decode_sensor,
    MsgType.FAULT: _decode_fault,
    MsgType.ACK: _decode_ack,
}
