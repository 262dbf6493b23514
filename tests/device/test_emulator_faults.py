"""The emulator's wire faults and its control-channel commands, without a pty."""

from __future__ import annotations

import json
import random

import pytest

from device.emulator import Emulator, EmulatorConfig
from device.emulator_control import apply_command
from device.emulator_faults import WireFaults, check_count, corrupt_crc, drop_byte
from device.frames import CommandFrame
from device.framing import FLAG
from device.messages import BoardIdentity
from device.protocol import HOST_RX_TYPES, Decoder, encode_identify, encode_sensor
from device.sim.patients import get_patient
from device.sim.plant import ShieldPlant
from device.sim_board import SOFTWARE_FIRMWARE


def sensor_frames(n: int) -> list[bytes]:
    plant = ShieldPlant(get_patient("person1"))
    return [encode_sensor(plant.step(CommandFrame(5.0, 0, 0, False, k)), k) for k in range(n)]


def test_corrupt_crc_is_a_crc_error_and_drop_byte_a_length_error() -> None:
    frames = sensor_frames(4)
    # an id with both escapes: the corruption re-stuffs correctly
    ident = encode_identify(BoardIdentity(SOFTWARE_FIRMWARE, bytes(range(0x70, 0x7C))), 9)
    dec = Decoder(HOST_RX_TYPES)
    out = dec.feed(corrupt_crc(frames[0]) + frames[1] + drop_byte(frames[2]) + frames[3]
                   + corrupt_crc(ident) + ident)
    assert [m.seq for m in out] == [1, 3, 9]
    assert (dec.stats.crc_errors, dec.stats.length_errors, dec.stats.garbage_runs) == (2, 1, 0)


def test_wire_faults_schedule() -> None:
    faults = WireFaults(random.Random(1))
    frames = sensor_frames(12)
    faults.set_corrupt(3, every=2)
    sent = [faults.outgoing(f, sensor=True, now_s=0.0) for f in frames]
    assert [s != f for s, f in zip(sent, frames, strict=True)] == [True, False] * 3 + [False] * 6
    faults.add_garbage(100)
    out = faults.outgoing(frames[0], sensor=False, now_s=0.0)
    assert out is not None and len(out) == 100 + len(frames[0]) and FLAG not in out[:100]
    faults.set_stall(5.0)
    assert faults.outgoing(frames[0], sensor=True, now_s=4.9) is None
    assert faults.outgoing(frames[0], sensor=True, now_s=5.0) == frames[0]
    faults.silent = True
    assert faults.outgoing(frames[0], sensor=False, now_s=9.0) is None
    for bad in ((-1, 1), (1, 0), (1.5, 1)):
        with pytest.raises(ValueError):
            check_count(*bad)


def test_control_commands_parse_and_refuse_clearly() -> None:
    emu = Emulator(EmulatorConfig())  # no pty needed: commands queue for the next cycle
    for line in ("garbage 10", "garbage hex:7e00ff", "drop 3", "corrupt 4 2", "silent on",
                 "stall 30", "disconnect 200", "disconnect", "reconnect", "sensor 2 nan",
                 "sensor 2 clear", "supply 50", "hatch closed", "leak 1 2.5", "shift 4 -1"):
        assert apply_command(emu, line) == "ok", line
    status = apply_command(emu, "status")
    assert status.startswith("ok ") and json.loads(status[3:])["session"] is False
    for line, why in (("", "empty"), ("fly", "unknown command"), ("drop", "usage: drop N"),
                      ("drop 1 0", "every"), ("silent maybe", "on or off"),
                      ("sensor 9 nan", "0–6"), ("sensor 1 wet", "unknown sensor fault"),
                      ("leak 5 1", "joint must be 1–4"), ("stall -3", "milliseconds")):
        with pytest.raises(ValueError, match=why):
            apply_command(emu, line)
