"""Decoder under abuse: ≥ 100 000 corrupted frames (seeded loop) and hypothesis properties.

What must hold: nothing raises out of the decoder; every bad segment is counted; every good frame
that follows garbage comes out as soon as its last byte is in; the result does not depend on how
the byte stream is split into reads; every byte is accounted for.
"""

from __future__ import annotations

import math
import random
import string
from collections.abc import Callable

from hypothesis import example, given, settings
from hypothesis import strategies as st

from device import codec
from device.frames import CommandFrame, SensorFrame
from device.framing import (
    ESC,
    FLAG,
    MAX_PAYLOAD,
    OVERHEAD,
    build_frame,
    crc16_mcrf4xx,
    stuff,
    stuffed_size,
    unstuff_prefix,
)
from device.protocol import (
    AckMsg,
    AckResult,
    BoardIdentity,
    CommandMsg,
    Decoder,
    FaultMsg,
    HelloMsg,
    IdentifyMsg,
    Message,
    MsgType,
    SensorMsg,
    encode,
)
from tests.device.test_protocol import SpecReceiver, ref_crc

SEED = 20240611
N_CASES = 100_000
SPEC_PREFIX_BYTES = 300_000  #: the byte-wise reference receiver is slow: check a prefix
PROPERTY = settings(max_examples=250, deadline=None, database=None)
#: the fuzzed decoder refuses HELLO, so a valid HELLO is an "unexpected" bad frame
ACCEPT = frozenset(MsgType) - {MsgType.HELLO}
UNKNOWN_TYPES = [t for t in range(256) if t not in set(MsgType)]
PRINTABLE = string.printable[:95]  # 0x20…0x7E, no whitespace controls


# --- random valid messages in exact wire units, so that decode(encode(m)) == m ---


def random_sensor(rng: random.Random, seq: int) -> SensorMsg:
    def force() -> float:
        return math.nan if rng.random() < 0.05 else rng.randrange(-32768, 32767) / 1000

    frame = SensorFrame(
        raw=tuple(rng.randrange(4096) for _ in range(7)),
        force_n=tuple(force() for _ in range(7)),
        position_mm=tuple(rng.randrange(65536) / 1000 for _ in range(4)),
        angle_deg=tuple(rng.randrange(-32768, 32768) / 100 for _ in range(4)),
        supply_kpa=rng.randrange(65536) / 10,
        board_time_us=rng.getrandbits(32),
        status=rng.getrandbits(16),
        faults=rng.getrandbits(16),
        cmd_seq=rng.getrandbits(16),
    )
    return SensorMsg(seq, frame)


def random_command(rng: random.Random, seq: int) -> CommandMsg:
    valve = rng.randrange(10001) / 1000
    lift = rng.choice((-1, 0, 1))
    estop, ack = rng.random() < 0.3, rng.random() < 0.3
    return CommandMsg(seq, CommandFrame(valve, rng.randrange(16), lift, estop, seq, ack))


def random_identify(rng: random.Random, seq: int) -> IdentifyMsg:
    firmware = (rng.randrange(256), rng.randrange(256), rng.randrange(256))
    fields = [rng.getrandbits(16) for _ in range(4)]
    identity = BoardIdentity(
        firmware, rng.randbytes(12), fields[0], rng.randrange(256), *fields[1:]
    )
    return IdentifyMsg(seq, identity)


def random_fault(rng: random.Random, seq: int) -> FaultMsg:
    text = "".join(rng.choices(PRINTABLE, k=rng.randrange(41)))
    return FaultMsg(seq, rng.getrandbits(32), rng.getrandbits(16), rng.getrandbits(16), text)


def random_ack(rng: random.Random, seq: int) -> AckMsg:
    ref_type = rng.choice((MsgType.HELLO, MsgType.COMMAND))
    return AckMsg(
        seq, rng.getrandbits(16), ref_type, rng.choice(list(AckResult)), rng.getrandbits(16)
    )


GOOD: list[Callable[[random.Random, int], Message]] = [
    random_sensor,
    random_sensor,
    random_sensor,
    random_command,
    random_command,
    random_identify,
    random_fault,
    random_ack,
]


def random_good(rng: random.Random, seq: int) -> Message:
    return rng.choice(GOOD)(rng, seq)


# --- bad segments: each is followed by a good frame, so it must be counted by then ---


def _garbage(rng: random.Random) -> bytes:
    while True:
        n = rng.randint(1, 100)
        data = bytes(
            rng.choice((FLAG, ESC)) if rng.random() < 0.1 else rng.randrange(256) for _ in range(n)
        )
        if data.strip(bytes([FLAG])):  # a run of flags alone is legal idle fill
            return data


def _flip(frame: bytes, rng: random.Random) -> bytes:
    out = bytearray(frame)
    for bit in rng.sample(range(8 * len(frame)), rng.randint(1, 3)):
        out[bit // 8] ^= 1 << (bit % 8)
    return bytes(out)


def _insert(frame: bytes, rng: random.Random) -> bytes:
    while True:
        i, byte = rng.randint(1, len(frame) - 1), rng.randrange(256)
        out = frame[:i] + bytes([byte]) + frame[i:]
        # not the good frame plus a garbage byte, nor an idle flag plus the good frame
        if not out.startswith(frame) and not (i == 1 and byte == FLAG):
            return out


def _bad_escape(frame: bytes, rng: random.Random) -> bytes:
    i = rng.randint(1, len(frame) - 2)
    bad = rng.choice([b for b in range(256) if b not in (0x5D, 0x5E, FLAG)])
    return frame[:i] + bytes([ESC, bad]) + frame[i + 1 :]


FIXED_SIZES = {
    MsgType.HELLO: codec.HELLO.size,
    MsgType.IDENTIFY: codec.IDENTIFY.size,
    MsgType.COMMAND: codec.COMMAND.size,
    MsgType.SENSOR: codec.SENSOR.size,
    MsgType.ACK: codec.ACK.size,
}
FAULT_HEAD_SIZE = codec.FAULT_HEAD.size


def _bad_payload(rng: random.Random, seq: int) -> bytes:
    kind = rng.randrange(5)
    if kind == 0:  # a raw count above 4095
        payload = bytearray(random_sensor_payload(rng))
        i = 2 * rng.randrange(7)
        payload[i : i + 2] = rng.randrange(4096, 65536).to_bytes(2, "little")
        return build_frame(seq, MsgType.SENSOR, bytes(payload))
    if kind == 1:  # command: lift, mask, flags or valve out of range
        field = rng.randrange(4)
        valve = rng.randrange(10001, 65536) if field == 0 else 5000
        mask = rng.randrange(16, 256) if field == 1 else 0
        lift = rng.choice([v for v in range(256) if v not in (0, 1, 255)]) if field == 2 else 0
        flags = rng.randrange(4, 256) if field == 3 else 0
        return build_frame(
            seq, MsgType.COMMAND, bytes([valve & 0xFF, valve >> 8, mask, lift, flags])
        )
    if kind == 2:  # ack with an unknown result or ref_type
        return build_frame(seq, MsgType.ACK, bytes([0, 0, rng.choice((0x02, 0x20, 0x21)), 7, 0, 0]))
    if kind == 3:  # fault text with a control or non-ASCII byte
        text = bytes([rng.choice([*range(0x20), *range(0x7F, 0x100)])])
        return build_frame(seq, MsgType.FAULT, bytes(8) + text)
    msg_type = rng.choice(sorted(ACCEPT))  # wrong payload size for the type
    if msg_type == MsgType.FAULT:
        size = rng.randrange(FAULT_HEAD_SIZE)
    else:
        size = rng.choice([n for n in range(MAX_PAYLOAD + 1) if n != FIXED_SIZES[msg_type]])
    return build_frame(seq, msg_type, rng.randbytes(size))


def random_sensor_payload(rng: random.Random) -> bytes:
    frame = encode(random_sensor(rng, 0))
    body, _ = unstuff_prefix(frame[1:], codec.SENSOR.size + OVERHEAD)
    assert body is not None
    return body[4:-2]


BAD_KINDS = (
    "garbage",
    "truncate",
    "flip",
    "flip",
    "drop",
    "insert",
    "bad_escape",
    "too_long",
    "bad_payload",
    "unknown_type",
    "unexpected",
)


def make_bad(kind: str, rng: random.Random, seq: int) -> tuple[bytes, bool]:
    """A bad segment; the flag says whether it is a CRC-good frame that takes a SEQ number."""
    frame = encode(random_good(rng, rng.getrandbits(16)))
    if kind == "garbage":
        return _garbage(rng), False
    if kind == "truncate":
        return frame[: rng.randint(2, len(frame) - 1)], False
    if kind == "flip":
        return _flip(frame, rng), False
    if kind == "drop":
        i = rng.randrange(len(frame))
        return frame[:i] + frame[i + 1 :], False
    if kind == "insert":
        return _insert(frame, rng), False
    if kind == "bad_escape":
        return _bad_escape(frame, rng), False
    if kind == "too_long":
        tail = bytes(rng.randrange(FLAG) for _ in range(rng.randrange(10)))
        length = rng.choice([n for n in range(MAX_PAYLOAD + 1, 0x100) if n != FLAG])
        return bytes([FLAG, length]) + tail, False
    if kind == "bad_payload":
        return _bad_payload(rng, seq), True
    if kind == "unknown_type":
        return build_frame(seq, rng.choice(UNKNOWN_TYPES), rng.randbytes(rng.randrange(65))), True
    assert kind == "unexpected"
    return encode(HelloMsg(seq, rng.randrange(256))), True


def test_100k_corrupted_frames_counted_and_good_frames_found() -> None:
    rng = random.Random(SEED)
    decoder = Decoder(accept=ACCEPT)
    stream: list[bytes] = []
    expected: list[Message] = []
    seq = 0
    n_bad = good_bytes = bad_bytes = 0
    kinds: dict[str, int] = {}
    for _ in range(N_CASES):
        if rng.random() < 0.1:  # a burst of 2–4 good frames back to back, in one read
            burst = [random_good(rng, (seq + i) & 0xFFFF) for i in range(rng.randint(2, 4))]
            seq = (seq + len(burst)) & 0xFFFF
            data = b"".join(encode(m) for m in burst)
            assert decoder.feed(data) == burst
            stream.append(data)
            expected += burst
            good_bytes += len(data)
            continue
        kind = rng.choice(BAD_KINDS)
        kinds[kind] = kinds.get(kind, 0) + 1
        bad, takes_seq = make_bad(kind, rng, seq)
        seq = (seq + takes_seq) & 0xFFFF
        errors_before = decoder.stats.frame_errors
        assert decoder.feed(bad) == [], (kind, bad.hex())
        good = random_good(rng, seq)
        seq = (seq + 1) & 0xFFFF
        data = encode(good)
        assert decoder.feed(data) == [good], (kind, bad.hex())
        assert decoder.stats.frame_errors > errors_before, (kind, bad.hex())
        assert decoder.pending_bytes == 0
        stream += (bad, data)
        expected.append(good)
        n_bad += 1
        bad_bytes += len(bad)
        good_bytes += len(data)

    s = decoder.stats
    assert n_bad > 0.85 * N_CASES and min(kinds.values()) > 0.05 * N_CASES
    assert s.frames_ok == len(expected)
    assert s.frame_errors >= n_bad
    assert s.bytes_ok == good_bytes and s.bytes_discarded == bad_bytes
    assert s.sequence_errors == 0  # every CRC-good frame took the next SEQ
    assert s.bad_payload == kinds["bad_payload"] and s.unknown_type == kinds["unknown_type"]
    assert s.unexpected_type == kinds["unexpected"]

    # the same bytes cut into random reads give the same messages and the same counters
    whole = b"".join(stream)
    again = Decoder(accept=ACCEPT)
    got: list[Message] = []
    pos = 0
    while pos < len(whole):
        step = rng.choice((1, 2, 3, rng.randint(1, 40), rng.randint(1, 400)))
        got += again.feed(whole[pos : pos + step])
        pos += step
    assert got == expected
    assert again.stats == s

    # PROTOCOL.md's byte-wise C receiver, on a prefix of the same stream, agrees to the counter
    prefix = whole[:SPEC_PREFIX_BYTES]
    spec, ours = SpecReceiver(ACCEPT), Decoder(accept=ACCEPT)
    assert spec.feed(prefix) == ours.feed(prefix)
    assert spec.stats == ours.stats.as_dict()


# --- hypothesis: shrinking-friendly properties ---

u16 = st.integers(0, 0xFFFF)
forces = st.one_of(st.just(math.nan), st.integers(-32768, 32766).map(lambda v: v / 1000))
sensor_frames = st.builds(
    SensorFrame,
    raw=st.tuples(*[st.integers(0, 4095)] * 7),
    force_n=st.tuples(*[forces] * 7),
    position_mm=st.tuples(*[u16.map(lambda v: v / 1000)] * 4),
    angle_deg=st.tuples(*[st.integers(-32768, 32767).map(lambda v: v / 100)] * 4),
    supply_kpa=u16.map(lambda v: v / 10),
    board_time_us=st.integers(0, 0xFFFF_FFFF),
    status=u16,
    faults=u16,
    cmd_seq=u16,
)
messages: st.SearchStrategy[Message] = st.one_of(
    st.builds(HelloMsg, u16, st.integers(0, 255)),
    st.builds(SensorMsg, u16, sensor_frames),
    u16.flatmap(
        lambda seq: st.builds(
            CommandFrame,
            st.integers(0, 10000).map(lambda v: v / 1000),
            st.integers(0, 15),
            st.sampled_from((-1, 0, 1)),
            st.booleans(),
            st.just(seq),
            st.booleans(),
        ).map(lambda c: CommandMsg(c.seq, c))
    ),
    st.builds(
        IdentifyMsg,
        u16,
        st.builds(
            BoardIdentity,
            st.tuples(*[st.integers(0, 255)] * 3),
            st.binary(min_size=12, max_size=12),
            u16,
            st.integers(0, 255),
            u16,
            u16,
            u16,
        ),
    ),
    st.builds(
        FaultMsg, u16, st.integers(0, 0xFFFF_FFFF), u16, u16, st.text(PRINTABLE, max_size=40)
    ),
    st.builds(
        AckMsg,
        u16,
        u16,
        st.sampled_from((MsgType.HELLO, MsgType.COMMAND)),
        st.sampled_from(AckResult),
        u16,
    ),
)
specials = st.sampled_from([b"\x7e", b"\x7d", b"\x7d\x5e", b"\x7d\x5d", b"\x7e\x05", b"\x7e\x7e"])
fragments = st.one_of(
    st.binary(max_size=40),
    specials,
    messages.map(encode),
    st.tuples(messages.map(encode), st.integers(0, 200)).map(lambda t: t[0][: t[1]]),
)


@PROPERTY
@given(st.binary(max_size=300))
def test_crc_matches_the_bitwise_reference(data: bytes) -> None:
    assert crc16_mcrf4xx(data) == ref_crc(data)


@PROPERTY
@given(st.binary(max_size=120))
def test_stuffing_round_trips_and_hides_every_flag(body: bytes) -> None:
    wire = stuff(body)
    assert FLAG not in wire and len(wire) == stuffed_size(body)
    assert unstuff_prefix(wire, len(body)) == (body, len(wire))
    for cut in range(len(wire)):
        got, used = unstuff_prefix(wire[:cut], len(body))
        assert got is None and used == 0


@PROPERTY
@given(messages)
def test_every_message_round_trips(msg: Message) -> None:
    assert Decoder().feed(encode(msg)) == [msg]


@PROPERTY
@given(st.lists(fragments, max_size=20), st.lists(st.integers(1, 50), min_size=1))
# found by this property in a CI run: a frame whose LEN is an escape, the stream ending there
# (the decoder judged it one byte before §4's receiver does)
@example([b"~", b"}"], [1])
@example([b"~", b"}", b"]", b"\x01"], [1])
@example([b"~", b"}", b"~"], [2])
def test_arbitrary_bytes_never_raise_and_every_byte_is_accounted(
    parts: list[bytes], steps: list[int]
) -> None:
    data = b"".join(parts)
    decoder = Decoder()
    got: list[Message] = []
    pos = i = 0
    while pos < len(data):
        step = steps[i % len(steps)]
        got += decoder.feed(data[pos : pos + step])
        pos, i = pos + step, i + 1
    s = decoder.stats
    assert s.frames_ok == len(got)
    assert s.bytes_received == len(data) == s.bytes_ok + s.bytes_discarded + decoder.pending_bytes
    whole = Decoder()
    assert whole.feed(data) == got and whole.stats == s
    spec = SpecReceiver()
    assert spec.feed(data) == got and spec.stats == s.as_dict()


@PROPERTY
@given(st.lists(st.tuples(st.binary(max_size=60), messages), min_size=1, max_size=8), st.data())
def test_good_frames_after_garbage_are_all_found(
    pairs: list[tuple[bytes, Message]], data: st.DataObject
) -> None:
    stream = b"".join(g + encode(m) for g, m in pairs)
    cuts = sorted(data.draw(st.lists(st.integers(0, len(stream)), max_size=10)))
    decoder = Decoder()
    got: list[Message] = []
    for a, b in zip([0, *cuts], [*cuts, len(stream)], strict=True):
        got += decoder.feed(stream[a:b])
    assert got == [m for _, m in pairs]
    counted = sum(1 for g, _ in pairs if g.strip(b"\x7e"))
    assert decoder.stats.frame_errors >= counted
