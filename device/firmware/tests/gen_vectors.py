"""Emit a C header from device/protocol_vectors.json: the C tests check the firmware's codec
against the very vectors the Python codec is tested with (the JSON stays the single source).

    python3 gen_vectors.py device/protocol_vectors.json build/host/vectors.h

Standard library only: the firmware build must not need the project's virtualenv.
"""

from __future__ import annotations

import json
import sys


def c_bytes(hexstr: str) -> str:
    data = bytes.fromhex(hexstr)
    return "{" + ", ".join(f"0x{b:02x}" for b in data) + "}" if data else "{0}"


def c_str(s: str) -> str:
    return json.dumps(s)  # ASCII-safe, a valid C string literal for printable ASCII


TYPES = {"HELLO": 0x01, "IDENTIFY": 0x02, "COMMAND": 0x10, "SENSOR": 0x20, "FAULT": 0x21,
         "ACK": 0x30}


def frame(f: dict) -> list[str]:
    """One `struct vec_frame` initialiser; the wire fields as the C structs hold them."""
    w = f["wire"]
    t = f["type"]
    extra = ""
    if t == "IDENTIFY":
        extra = (
            f".identify = {{{w['protocol_version']}, {{{', '.join(map(str, w['firmware']))}}}, "
            f"{c_bytes(w['board_id'])}, {w['capabilities']}, {w['sensor_period_us']}, "
            f"{w['deadman_ms']}, {w['force_ceiling_mn']}}},"
        )
    elif t == "SENSOR":
        def arr(k: str) -> str:
            return "{" + ", ".join(map(str, w[k])) + "}"
        extra = (
            f".sensor = {{{arr('raw')}, {arr('force_mn')}, {arr('position_um')}, "
            f"{arr('angle_cdeg')}, {w['supply_dkpa']}, {w['board_time_us']}u, {w['status']}, "
            f"{w['faults']}, {w['cmd_seq']}}},"
        )
    elif t == "COMMAND":
        extra = (
            f".command = {{{f['seq']}, {w['valve_mv']}, {w['solenoid_mask']}, {w['lift']}, "
            f"{w['flags']}}},"
        )
    elif t == "ACK":
        extra = (
            f".ack = {{{w['ref_seq']}, {w['ref_type']}, {w['result']}, {w['status']}}},"
        )
    elif t == "FAULT":
        extra = (
            f".fault = {{{w['board_time_us']}u, {w['faults']}, {w['code']}, {c_str(w['text'])}}},"
        )
    elif t == "HELLO":
        extra = f".hello_version = {w['protocol_version']},"
    wire = bytes.fromhex(f["hex"])
    payload = bytes.fromhex(f["payload"])
    return [
        f"    {{.name = {c_str(f['name'])}, .type = 0x{TYPES[t]:02x}, .seq = {f['seq']}, {extra}",
        f"     .payload = {c_bytes(f['payload'])}, .payload_len = {len(payload)},",
        f"     .wire = {c_bytes(f['hex'])}, .wire_len = {len(wire)}}},",
    ]


STATS = ("frames_ok", "crc_errors", "length_errors", "unknown_type", "unexpected_type",
         "bad_payload", "garbage_runs", "sequence_errors", "frames_missed", "bytes_received",
         "bytes_ok", "bytes_discarded")


def stream(s: dict) -> list[str]:
    msgs = ", ".join(f"{{0x{TYPES[m['type']]:02x}, {m['seq']}}}" for m in s["messages"])
    stats = ", ".join(str(s["stats"].get(k, 0)) for k in STATS)
    data = bytes.fromhex(s["hex"])
    return [
        f"    {{{c_str(s['name'])}, {c_bytes(s['hex'])}, {len(data)},",
        f"     {{{msgs}}}, {len(s['messages'])}, {{{stats}}}}},",
    ]


def main(src: str, dst: str) -> None:
    with open(src, encoding="utf-8") as fh:
        vectors = json.load(fh)
    crc = vectors["crc"]
    out = [
        f"/* Generated from {src} by tests/gen_vectors.py: do not edit. */",
        "#include \"vectors_types.h\"",
        f"#define VEC_PROTOCOL_VERSION {vectors['protocol_version']}",
        f"#define VEC_CRC_CHECK_INPUT {c_str(crc['check_input'])}",
        f"#define VEC_CRC_CHECK 0x{int(str(crc['check']), 0):04x}",
        "static const struct vec_frame VEC_FRAMES[] = {",
    ]
    for f in vectors["frames"]:
        out += frame(f)
    out += ["};", "static const struct vec_stream VEC_STREAMS[] = {"]
    for s in vectors["streams"]:
        out += stream(s)
    out += ["};", ""]
    with open(dst, "w", encoding="ascii") as fh:
        fh.write("\n".join(out))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
