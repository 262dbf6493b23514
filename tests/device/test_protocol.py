"""Wire protocol: vectors both ways, round trips, encode-time validation, every decoder counter."""

from __future__ import annotations

import json
import math
import re
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from device import codec
from device.frames import CommandFrame, SensorFrame, safe_command
from device.framing import FLAG, MAX_PAYLOAD, build_frame
from device.protocol import (
    BOARD_RX_TYPES,
    CRC_CHECK,
    HOST_RX_TYPES,
    AckMsg,
    AckResult,
    BoardIdentity,
    CommandMsg,
    Decoder,
    DecoderStats,
    FaultMsg,
    HelloMsg,
    IdentifyMsg,
    Message,
    MsgType,
    SensorMsg,
    crc16_mcrf4xx,
    encode,
    encode_ack,
    encode_command,
    encode_fault,
    encode_hello,
    encode_identify,
    encode_sensor,
)

DEVICE = Path(__file__).resolve().parents[2] / "device"
VECTORS = json.loads((DEVICE / "protocol_vectors.json").read_text(encoding="utf-8"))
FRAME_VECTORS = {v["name"]: v for v in VECTORS["frames"]}


# --- an independent reference encoder (bit-wise CRC, byte-wise stuffing, int.to_bytes) ---


def ref_crc(data: bytes) -> int:
    crc = 0xFFFF
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = (crc >> 1) ^ 0x8408 if crc & 1 else crc >> 1
    return crc


def ref_frame(seq: int, msg_type: int, payload: bytes) -> bytes:
    body = bytes([len(payload)]) + seq.to_bytes(2, "little") + bytes([msg_type]) + payload
    body += ref_crc(body).to_bytes(2, "little")
    out = bytearray([0x7E])
    for byte in body:
        out += bytes([0x7D, byte ^ 0x20]) if byte in (0x7D, 0x7E) else bytes([byte])
    return bytes(out)


def ref_payload(msg_type: str, w: dict[str, Any]) -> bytes:
    def u(value: int, n: int) -> bytes:
        return value.to_bytes(n, "little")

    def s(value: int, n: int) -> bytes:
        return value.to_bytes(n, "little", signed=True)

    if msg_type == "HELLO":
        return u(w["protocol_version"], 1)
    if msg_type == "IDENTIFY":
        return (
            u(w["protocol_version"], 1)
            + bytes(w["firmware"])
            + bytes.fromhex(w["board_id"])
            + b"".join(
                u(w[k], 2)
                for k in ("capabilities", "sensor_period_us", "deadman_ms", "force_ceiling_mn")
            )
        )
    if msg_type == "SENSOR":
        return (
            b"".join(u(x, 2) for x in w["raw"])
            + b"".join(s(x, 2) for x in w["force_mn"])
            + b"".join(u(x, 2) for x in w["position_um"])
            + b"".join(s(x, 2) for x in w["angle_cdeg"])
            + u(w["supply_dkpa"], 2)
            + u(w["board_time_us"], 4)
            + u(w["status"], 2)
            + u(w["faults"], 2)
            + u(w["cmd_seq"], 2)
        )
    if msg_type == "COMMAND":
        return u(w["valve_mv"], 2) + u(w["solenoid_mask"], 1) + s(w["lift"], 1) + u(w["flags"], 1)
    if msg_type == "FAULT":
        return u(w["board_time_us"], 4) + u(w["faults"], 2) + u(w["code"], 2) + w["text"].encode()
    assert msg_type == "ACK"
    return u(w["ref_seq"], 2) + u(w["ref_type"], 1) + u(w["result"], 1) + u(w["status"], 2)


class SpecReceiver:
    """PROTOCOL.md §4's byte-wise C state machine, transcribed line by line."""

    def __init__(self, accept: frozenset[int] | None = None) -> None:
        self.stats = DecoderStats().as_dict()
        self.out: list[Message] = []
        self.accept = accept
        self.in_frame = self.esc = self.quiet = False
        self.buf = bytearray()
        self.w = 0
        self.last: int | None = None

    def feed(self, data: bytes) -> list[Message]:
        for b in data:
            self.rx_byte(b)
        out, self.out = self.out, []
        return out

    def drop(self) -> None:
        self.stats["bytes_discarded"] += self.w
        self.in_frame, self.quiet = False, True

    def rx_byte(self, b: int) -> None:
        st = self.stats
        st["bytes_received"] += 1
        if b == 0x7E:
            if self.in_frame:
                if self.buf or self.esc:
                    st["length_errors"] += 1
                st["bytes_discarded"] += self.w
            self.in_frame, self.esc, self.quiet, self.w = True, False, False, 1
            self.buf.clear()
            return
        if not self.in_frame:
            st["bytes_discarded"] += 1
            if not self.quiet:
                st["garbage_runs"] += 1
                self.quiet = True
            return
        self.w += 1
        if self.esc:
            if b not in (0x5D, 0x5E):
                st["length_errors"] += 1
                self.drop()
                return
            b ^= 0x20
            self.esc = False
        elif b == 0x7D:
            self.esc = True
            return
        self.buf.append(b)
        if len(self.buf) == 1 and b > 64:
            st["length_errors"] += 1
            self.drop()
        elif len(self.buf) == self.buf[0] + 6:
            self.handle_frame(bytes(self.buf))

    def handle_frame(self, body: bytes) -> None:
        st = self.stats
        if ref_crc(body[:-2]) != body[-2] | body[-1] << 8:
            st["crc_errors"] += 1
            return self.drop()
        seq, msg_type = body[1] | body[2] << 8, body[3]
        if self.last is not None and (gap := (seq - self.last - 1) % 65536):
            st["sequence_errors"] += 1
            st["frames_missed"] += gap if gap < 32768 else 0
        self.last = seq
        if msg_type not in set(MsgType):
            st["unknown_type"] += 1
            return self.drop()
        if self.accept is not None and msg_type not in self.accept:
            st["unexpected_type"] += 1
            return self.drop()
        msg = codec.PAYLOAD_DECODERS[msg_type](seq, body[4:-2])
        if msg is None:
            st["bad_payload"] += 1
            return self.drop()
        st["frames_ok"] += 1
        st["bytes_ok"] += self.w
        self.in_frame, self.quiet = False, False
        self.out.append(msg)
        return None


def msg_from_vector(v: dict[str, Any]) -> Message:
    f, seq = v["fields"], v["seq"]
    kind = v["type"]
    if kind == "HELLO":
        return HelloMsg(seq, f["protocol_version"])
    if kind == "IDENTIFY":
        identity = BoardIdentity(
            tuple(f["firmware"]),
            bytes.fromhex(f["board_id"]),
            f["capabilities"],
            f["protocol_version"],
            f["sensor_period_us"],
            f["deadman_ms"],
            f["force_ceiling_mn"],
        )
        return IdentifyMsg(seq, identity)
    if kind == "SENSOR":
        frame = SensorFrame(
            tuple(f["raw"]),
            tuple(math.nan if x is None else x for x in f["force_n"]),
            tuple(f["position_mm"]),
            tuple(f["angle_deg"]),
            f["supply_kpa"],
            f["board_time_us"],
            f["status"],
            f["faults"],
            f["cmd_seq"],
        )
        return SensorMsg(seq, frame)
    if kind == "COMMAND":
        cmd = CommandFrame(
            f["valve_v"], f["solenoid_mask"], f["lift"], f["estop"], seq, f["ack_faults"]
        )
        return CommandMsg(seq, cmd)
    if kind == "FAULT":
        return FaultMsg(seq, f["board_time_us"], f["faults"], f["code"], f["text"])
    return AckMsg(seq, f["ref_seq"], MsgType[f["ref_type"]], AckResult[f["result"]], f["status"])


def decode_all(data: bytes, **kwargs: Any) -> tuple[list[Message], Decoder]:
    decoder = Decoder(**kwargs)
    return decoder.feed(data), decoder


# --- CRC and vectors ---


def test_crc_check_value() -> None:
    assert crc16_mcrf4xx(b"123456789") == ref_crc(b"123456789") == CRC_CHECK == 0x6F91
    assert VECTORS["crc"]["check"] == "0x6F91"


def test_vectors_cover_every_type_and_stuffing() -> None:
    assert {v["type"] for v in VECTORS["frames"]} == {t.name for t in MsgType}
    wire = [bytes.fromhex(v["hex"]) for v in VECTORS["frames"]]
    assert any(b"\x7d\x5e" in w for w in wire) and any(b"\x7d\x5d" in w for w in wire)
    assert any(None in v["fields"].get("force_n", []) for v in VECTORS["frames"])
    assert FRAME_VECTORS["command_estop"]["fields"]["estop"] is True


@pytest.mark.parametrize("name", FRAME_VECTORS)
def test_vector_encode_decode_and_reference(name: str) -> None:
    v = FRAME_VECTORS[name]
    wire = bytes.fromhex(v["hex"])
    payload = bytes.fromhex(v["payload"])
    msg = msg_from_vector(v)
    assert encode(msg) == wire
    assert ref_payload(v["type"], v["wire"]) == payload
    assert ref_frame(v["seq"], MsgType[v["type"]], payload) == wire
    got, decoder = decode_all(wire)
    assert got == [msg], f"{got!r} != {msg!r}"
    assert decoder.stats.frames_ok == 1 and decoder.stats.frame_errors == 0


def test_vectors_are_in_protocol_md() -> None:
    text = re.sub(r"\s", "", (DEVICE / "PROTOCOL.md").read_text(encoding="utf-8")).lower()
    for v in VECTORS["frames"] + VECTORS["streams"]:
        assert v["hex"] in text, v["name"]
    assert "0x6f91" in text


@pytest.mark.parametrize("stream", VECTORS["streams"], ids=lambda s: s["name"])
def test_stream_vectors(stream: dict[str, Any]) -> None:
    data = bytes.fromhex(stream["hex"])
    got, decoder = decode_all(data)
    assert [{"type": codec_type(m), "seq": m.seq} for m in got] == stream["messages"]
    assert {k: v for k, v in decoder.stats.as_dict().items() if v} == stream["stats"]
    one_by_one = Decoder()
    assert [m for b in data for m in one_by_one.feed(bytes([b]))] == got
    assert one_by_one.stats == decoder.stats
    spec = SpecReceiver()
    assert spec.feed(data) == got and spec.stats == decoder.stats.as_dict()


def codec_type(msg: Message) -> str:
    return type(msg).__name__.removesuffix("Msg").upper()


# --- round trips and edge values ---


def _sensor_vector() -> SensorMsg:
    msg = msg_from_vector(FRAME_VECTORS["sensor_nan"])
    assert isinstance(msg, SensorMsg)
    return msg


SENSOR = _sensor_vector()
EDGE_FRAME = SensorFrame(
    raw=(0, 4095, 0x7E, 0x7D, 0x7D7, 1, 2),
    force_n=(-32.768, 32.766, math.nan, math.nan, 0.0, -0.001, 0.001),
    position_mm=(0.0, 65.535, 0.126, 32.125),
    angle_deg=(-327.68, 327.67, -0.01, 0.0),
    supply_kpa=6553.5,
    board_time_us=0xFFFF_FFFF,
    status=0xFFFF,
    faults=0xFFFF,
    cmd_seq=0xFFFF,
)
ROUND_TRIP: list[Message] = [
    HelloMsg(0),
    HelloMsg(0xFFFF, 255),
    IdentifyMsg(7, BoardIdentity((255, 0, 9), bytes(range(0x74, 0x80)), 0xFFFF, 3, 1, 65535, 0)),
    SENSOR,
    SensorMsg(0x7E7D, EDGE_FRAME),
    CommandMsg(0, safe_command(0)),
    CommandMsg(0x7E7E, CommandFrame(10.0, 0x0F, -1, True, 0x7E7E, True)),
    CommandMsg(1, CommandFrame(0.0, 0, 1, False, 1)),
    FaultMsg(9, 0, 0, 0, ""),
    FaultMsg(9, 0xFFFF_FFFF, 0xFFFF, 0xFFFF, "~" * 40),
    AckMsg(3, 0xFFFF, MsgType.COMMAND, AckResult.FAULT_PRESENT, 0xFFFF),
]


@pytest.mark.parametrize("msg", ROUND_TRIP, ids=lambda m: f"{type(m).__name__}-{m.seq}")
def test_round_trip(msg: Message) -> None:
    wire = encode(msg)
    assert wire[0] == FLAG and FLAG not in wire[1:]
    got, decoder = decode_all(wire)
    assert got == [msg], f"{got!r} != {msg!r}"
    assert decoder.stats.bytes_ok == len(wire)


def test_encoders_match_encode() -> None:
    assert encode_hello(4) == encode(HelloMsg(4))
    assert encode_sensor(SENSOR.frame, 2) == encode(SENSOR)
    ident = BoardIdentity((1, 0, 0), bytes(12))
    assert encode_identify(ident, 1) == encode(IdentifyMsg(1, ident))
    assert encode_command(safe_command(5, estop=True)) == encode(
        CommandMsg(5, safe_command(5, estop=True))
    )
    assert encode_fault(2, faults=1, code=1, text="x") == encode(FaultMsg(2, 0, 1, 1, "x"))
    assert encode_ack(1, 0, MsgType.HELLO) == encode(AckMsg(1, 0, MsgType.HELLO, AckResult.OK, 0))


def test_nan_force_is_the_reserved_value_and_comes_back_nan() -> None:
    wire = encode(SENSOR)
    v = FRAME_VECTORS["sensor_nan"]
    assert v["wire"]["force_mn"][2] == 0x7FFF
    (got,) = Decoder().feed(wire)
    assert isinstance(got, SensorMsg) and math.isnan(got.frame.force_n[2])
    assert not any(math.isnan(f) for i, f in enumerate(got.frame.force_n) if i != 2)


def test_board_time_wraps_modulo_2_32() -> None:
    (got,) = Decoder().feed(encode_sensor(_sensor(board_time_us=(1 << 32) + 5), 0))
    assert isinstance(got, SensorMsg) and got.frame.board_time_us == 5


def test_rounding_is_half_away_from_zero() -> None:
    round_ = codec._round_half_away
    ties = (0.5, 1.5, 2.5, -0.5, -2.5, 2.4999, -2.4999)
    assert [round_(x) for x in ties] == [1, 2, 3, -1, -3, 2, -2]
    (got,) = Decoder().feed(encode_command(CommandFrame(5.0004, 1, 0, False, 1)))
    assert isinstance(got, CommandMsg) and got.frame.valve_v == 5.0


# --- encode-time validation ---


def _sensor(**changes: Any) -> SensorFrame:
    return replace(SENSOR.frame, **changes)


@pytest.mark.parametrize(
    "make",
    [
        lambda: encode_command(CommandFrame(10.001, 0, 0, False, 0)),
        lambda: encode_command(CommandFrame(-0.001, 0, 0, False, 0)),
        lambda: encode_command(CommandFrame(math.nan, 0, 0, False, 0)),
        lambda: encode_command(CommandFrame(5.0, 0x10, 0, False, 0)),
        lambda: encode_command(CommandFrame(5.0, 0, 2, False, 0)),
        lambda: encode_command(CommandFrame(5.0, 0, 0, False, 0x10000)),
        lambda: encode_command(CommandFrame(5.0, 0, 0, False, -1)),
        lambda: encode_sensor(SENSOR.frame, 0x10000),
        lambda: encode_sensor(_sensor(raw=(4096, 0, 0, 0, 0, 0, 0)), 0),
        lambda: encode_sensor(_sensor(raw=(0,) * 6), 0),
        lambda: encode_sensor(_sensor(force_n=(32.767,) * 7), 0),
        lambda: encode_sensor(_sensor(force_n=(-32.769,) * 7), 0),
        lambda: encode_sensor(_sensor(force_n=(math.inf,) * 7), 0),
        lambda: encode_sensor(_sensor(position_mm=(-0.001, 0, 0, 0)), 0),
        lambda: encode_sensor(_sensor(position_mm=(65.536, 0, 0, 0)), 0),
        lambda: encode_sensor(_sensor(position_mm=(math.nan, 0, 0, 0)), 0),
        lambda: encode_sensor(_sensor(angle_deg=(327.68, 0, 0, 0)), 0),
        lambda: encode_sensor(_sensor(angle_deg=(0, 0, 0)), 0),
        lambda: encode_sensor(_sensor(supply_kpa=-0.1), 0),
        lambda: encode_sensor(_sensor(board_time_us=-1), 0),
        lambda: encode_sensor(_sensor(status=0x10000), 0),
        lambda: encode_sensor(_sensor(faults=-1), 0),
        lambda: encode_sensor(_sensor(cmd_seq=0x10000), 0),
        lambda: encode_hello(0, 256),
        lambda: encode_identify(BoardIdentity((1, 2, 3), bytes(11)), 0),
        lambda: encode_identify(BoardIdentity((1, 2, 256), bytes(12)), 0),
        lambda: encode_identify(BoardIdentity((1, 2, 3), bytes(12), capabilities=0x10000), 0),
        lambda: encode_fault(0, faults=0, code=0, text="é"),
        lambda: encode_fault(0, faults=0, code=0, text="line\n"),
        lambda: encode_fault(0, faults=0, code=0, text="x" * 41),
        lambda: encode_fault(0, faults=0x10000, code=0),
        lambda: encode_fault(0, faults=0, code=0, board_time_us=-1),
        lambda: encode_ack(0, 0, MsgType.SENSOR),
        lambda: encode_ack(0, 0x10000, MsgType.HELLO),
        lambda: encode(CommandMsg(1, safe_command(2))),
        lambda: build_frame(0, 0x55, bytes(MAX_PAYLOAD + 1)),
    ],
)
def test_encode_rejects_out_of_range(make: Any) -> None:
    with pytest.raises(ValueError):
        make()


def test_encode_rejects_non_integers() -> None:
    with pytest.raises(TypeError):
        encode_sensor(_sensor(raw=(1.5, 0, 0, 0, 0, 0, 0)), 0)


# --- decoder counters ---


def _payload_of(name: str) -> bytes:
    return bytes.fromhex(FRAME_VECTORS[name]["payload"])


HELLO = encode_hello(5)


def test_any_corrupted_byte_counted_once_and_next_frame_found() -> None:
    for i in range(1, len(HELLO)):
        bad = bytearray(HELLO)
        bad[i] ^= 0x04 if bad[i] not in (0x7A, 0x79) else 0x01  # never forge 7D/7E
        got, d = decode_all(bytes(bad) + HELLO)
        assert got == [HelloMsg(5)]
        assert d.stats.frame_errors == 1 and d.stats.bytes_discarded == len(bad)


@pytest.mark.parametrize(
    ("data", "counter"),
    [
        (bytes([0x7E, MAX_PAYLOAD + 1, 0, 0]), "length_errors"),  # LEN too big: at once
        (HELLO[:-1], "length_errors"),  # cut short by the next flag
        (bytes.fromhex("7e0105007d"), "length_errors"),  # lone escape before a flag
        (bytes.fromhex("7e01050001017d7d00"), "length_errors"),  # 7D 7D
        (bytes.fromhex("7e0105007d00"), "length_errors"),  # 7D then an unescapable byte
        (build_frame(4, 0x55, b"x"), "unknown_type"),
        (build_frame(4, 0x00, b""), "unknown_type"),
        (encode_command(safe_command(4)), "unexpected_type"),
        (b"\x00\x01\x02", "garbage_runs"),
    ],
)
def test_framing_counters(data: bytes, counter: str) -> None:
    got, d = decode_all(data + HELLO, accept=HOST_RX_TYPES | {MsgType.HELLO})
    assert got == [HelloMsg(5)]
    stats = d.stats.as_dict()
    assert stats[counter] == 1 and d.stats.frame_errors == 1
    assert stats["bytes_discarded"] == len(data)


def _sensor_payload(**wire: Any) -> bytes:
    w = {**FRAME_VECTORS["sensor_nan"]["wire"], **wire}
    return ref_payload("SENSOR", w)


@pytest.mark.parametrize(
    ("msg_type", "payload"),
    [
        (MsgType.HELLO, b""),
        (MsgType.HELLO, b"\x01\x00"),
        (MsgType.IDENTIFY, _payload_of("identify")[:-1]),
        (MsgType.SENSOR, _payload_of("sensor_nan") + b"\x00"),
        (MsgType.SENSOR, _sensor_payload(raw=[4096, 0, 0, 0, 0, 0, 0])),
        (MsgType.SENSOR, _sensor_payload(raw=[0, 0, 0, 0, 0, 0, 0xFFFF])),
        (MsgType.COMMAND, bytes.fromhex("1127000000")),  # 10.001 V
        (MsgType.COMMAND, bytes.fromhex("8813100000")),  # mask bit 4
        (MsgType.COMMAND, bytes.fromhex("8813000200")),  # lift 2
        (MsgType.COMMAND, bytes.fromhex("881300fe00")),  # lift -2
        (MsgType.COMMAND, bytes.fromhex("8813000004")),  # reserved flag bit
        (MsgType.COMMAND, bytes.fromhex("88130000")),  # short
        (MsgType.FAULT, bytes(7)),
        (MsgType.FAULT, bytes(8) + b"x" * 41),
        (MsgType.FAULT, bytes(8) + b"tab\t"),
        (MsgType.FAULT, bytes(8) + "é".encode()),
        (MsgType.ACK, bytes.fromhex("000020000000")),  # ref_type SENSOR
        (MsgType.ACK, bytes.fromhex("000001030000")),  # unknown result
        (MsgType.ACK, bytes.fromhex("0000010000")),  # short
    ],
)
def test_bad_payload_counted(msg_type: MsgType, payload: bytes) -> None:
    bad = build_frame(4, msg_type, payload)
    got, d = decode_all(bad + HELLO)
    assert got == [HelloMsg(5)]
    assert d.stats.bad_payload == 1 and d.stats.frame_errors == 1
    assert d.stats.sequence_errors == 0  # a CRC-good frame still takes its place in SEQ order


def test_sequence_gaps_duplicates_and_wrap() -> None:
    d = Decoder()
    seqs = [0xFFFE, 0xFFFF, 0, 1, 4, 4, 3, 0x8004]
    for seq in seqs:
        assert d.feed(encode_hello(seq)) == [HelloMsg(seq)]
    assert d.stats.sequence_errors == 4  # 1→4, 4→4, 4→3, 3→0x8004
    assert d.stats.frames_missed == 2  # only the forward gap 2, 3; backward / huge jumps not
    d.reset_sequence()
    d.feed(encode_hello(100))
    assert d.stats.sequence_errors == 4


def test_accept_sets() -> None:
    cmd = encode_command(safe_command(1))
    ident = bytes.fromhex(FRAME_VECTORS["identify"]["hex"])
    got, d = decode_all(cmd + ident, accept=HOST_RX_TYPES)
    assert [type(m) for m in got] == [IdentifyMsg] and d.stats.unexpected_type == 1
    got, d = decode_all(cmd + ident, accept=BOARD_RX_TYPES)
    assert [type(m) for m in got] == [CommandMsg] and d.stats.unexpected_type == 1


# --- resynchronisation, split feeds, concatenation, accounting ---

ALL_VECTORS = b"".join(bytes.fromhex(v["hex"]) for v in VECTORS["frames"])
ALL_MSGS = [msg_from_vector(v) for v in VECTORS["frames"]]


def test_concatenated_frames_in_one_feed() -> None:
    got, d = decode_all(ALL_VECTORS)
    assert got == ALL_MSGS
    assert d.stats.bytes_ok == len(ALL_VECTORS) and d.stats.bytes_discarded == 0


@pytest.mark.parametrize("chunk", [1, 2, 3, 7, 64])
def test_split_feeds_give_the_same_result(chunk: int) -> None:
    data = b"\x01\x7e\x7d" + ALL_VECTORS + HELLO[:5] + b"\xaa" + ALL_VECTORS
    whole, reference = decode_all(data)
    d = Decoder()
    got = [m for i in range(0, len(data), chunk) for m in d.feed(data[i : i + chunk])]
    assert got == whole == ALL_MSGS + ALL_MSGS
    assert d.stats == reference.stats


def test_frame_found_right_after_garbage_with_flags_and_escapes() -> None:
    garbages = (b"\x7e", b"\x7e\x05", b"\x7d", b"\x7e\x7d", b"\x7e\x3f\x00\x7d\x5e", bytes(200))
    for garbage in garbages:
        d = Decoder()
        assert d.feed(garbage) == []
        assert d.feed(HELLO) == [HelloMsg(5)], garbage.hex()
        assert d.pending_bytes == 0


def test_garbage_after_a_good_frame_is_one_run() -> None:
    d = Decoder()
    assert d.feed(HELLO + b"\x01\x02") == [HelloMsg(5)]
    assert d.feed(b"\x03") == []
    assert d.feed(encode_hello(6)) == [HelloMsg(6)]
    assert d.stats.garbage_runs == 1 and d.stats.bytes_discarded == 3


def test_byte_accounting_and_pending() -> None:
    d = Decoder()
    part = ALL_VECTORS[:-5]
    d.feed(b"\x00" + part)
    assert d.pending_bytes > 0
    s = d.stats
    assert s.bytes_received == s.bytes_ok + s.bytes_discarded + d.pending_bytes


def test_feed_accepts_buffers_and_empty_input() -> None:
    d = Decoder()
    assert d.feed(b"") == []
    assert d.feed(bytearray(HELLO[:3])) == []
    assert d.feed(memoryview(HELLO[3:])) == [HelloMsg(5)]


def test_stats_snapshot_is_a_copy() -> None:
    d = Decoder()
    d.feed(HELLO)
    snap = d.stats.snapshot()
    d.feed(HELLO)
    assert snap.frames_ok == 1 and d.stats.frames_ok == 2


def test_decode_throughput_is_ample() -> None:
    """The host needs 200 SENSOR frames/s; demand 50× that even on a loaded shared core."""
    frame = encode(SENSOR)
    d = Decoder()
    n = 5000
    start = time.perf_counter()
    for _ in range(n):
        d.feed(frame)
    rate = n / (time.perf_counter() - start)
    assert d.stats.frames_ok == n
    assert rate > 10_000, f"{rate:.0f} frames/s"
