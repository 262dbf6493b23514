"""Benchmark the serial link: sensor-to-command round trip over a pty at 200 Hz, and codec speed.

Run: ``.venv/bin/python bench/serial_link.py [--seconds S] [--warmup-s S] [--phases N]
[--batches N] [--batch-frames N]``.

Part 1 starts the board emulator (``device.emulator.Emulator``, paced real time: a board cycle
every 5 ms) in a thread on a pseudo-terminal, connects a ``SerialBoard`` to it and acknowledges,
so that control is on. A host loop then runs at 200 Hz on absolute deadlines
(``time.perf_counter``) for ``--seconds``: each cycle ``read_latest()``, then ``write()`` a
command with a new SEQ. The *round trip* of command N is the time from writing it to the
arrival (decoded on the SerialBoard's I/O thread) of the first SENSOR frame whose ``cmd_seq`` is
N — the board applied it: host write → pty → the emulator's next board cycle takes it → its
SENSOR report → pty → host decode. So it is the wait for the board's next cycle (set by the
phase between the host's and the board's 5 ms clocks; both run on this machine's clock, so it
stays put during a run) plus the transport. The handshake leaves the host writing soon after a
board cycle — most of a period to wait; ``--phases N`` sweeps the host grid over N phases.
Also reported: when the loop itself saw that frame (``read_latest()``, so quantised to its 5 ms
cycle), frames received against the 200 Hz expected, and the link's error counters.

Part 2 times the codec, one frame at a time: ``encode_sensor``, ``Decoder.feed`` of one SENSOR
frame, ``encode_command`` — frames per second, the median of several timed batches.

Prints readable lines, then one JSON object as the last line. Exit status 1 if no round trip
was measured or the link was lost.
"""

from __future__ import annotations

import argparse
import datetime
import json
import statistics
import sys
import threading
import time
from pathlib import Path
from typing import Any

_REPO_ROOT = Path(__file__).resolve().parents[1]
if str(_REPO_ROOT) not in sys.path:  # run as a script: make `device` importable
    sys.path.insert(0, str(_REPO_ROOT))

from bench.machine import describe as describe_machine  # noqa: E402
from device.board import LinkStats  # noqa: E402
from device.emulator import Emulator, EmulatorConfig  # noqa: E402
from device.frames import VALVE_CENTRE_V, CommandFrame, SensorFrame  # noqa: E402
from device.protocol import (  # noqa: E402
    HOST_RX_TYPES,
    Decoder,
    Message,
    SensorMsg,
    encode_command,
    encode_sensor,
)
from device.serial_board import PERIOD_S, SerialBoard  # noqa: E402
from device.sim.pacing import Pacer  # noqa: E402
from device.sim.patients import get_patient  # noqa: E402
from device.sim.plant import PlantConfig, ShieldPlant  # noqa: E402

SEQ_MASK = 0xFFFF
ACK_TIMEOUT_S = 2.0  #: control must be on this long after acknowledge()
_THREAD_NAMES = ("board-emulator", "serial-board-io")


class _TimedBoard(SerialBoard):
    """A SerialBoard that timestamps every SENSOR frame its I/O thread decodes.

    ``pending`` maps a command SEQ to the ``perf_counter`` time it was written; the first SENSOR
    frame echoing that SEQ (``cmd_seq``) closes its round trip.
    """

    def __init__(self, port: str) -> None:
        super().__init__(port)
        self.rtt_lock = threading.Lock()
        self.pending: dict[int, float] = {}
        self.rtts_s: list[float] = []
        self.sensor_arrivals = 0

    def _on_message(self, msg: Message, now: float) -> None:
        if isinstance(msg, SensorMsg):
            t = time.perf_counter()
            with self.rtt_lock:
                self.sensor_arrivals += 1
                t_write = self.pending.pop(msg.frame.cmd_seq, None)
                if t_write is not None:
                    self.rtts_s.append(t - t_write)
        super()._on_message(msg, now)


def _hold_command(seq: int) -> CommandFrame:
    """A harmless command: valve at its closed centre, every cylinder locked, lift held."""
    return CommandFrame(VALVE_CENTRE_V, 0, 0, False, seq & SEQ_MASK)


def _percentile(values: list[float], q: float) -> float:
    """The ``q``-quantile (0–1) by linear interpolation; NaN for no values."""
    if not values:
        return float("nan")
    s = sorted(values)
    pos = q * (len(s) - 1)
    lo = int(pos)
    hi = min(lo + 1, len(s) - 1)
    return s[lo] + (s[hi] - s[lo]) * (pos - lo)


def _link_errors(link: LinkStats) -> dict[str, int]:
    """The link's error counters by name."""
    return {
        "crc_errors": link.crc_errors,
        "length_errors": link.length_errors,
        "other_errors": link.other_errors,
        "garbage_runs": link.garbage_runs,
        "sequence_errors": link.sequence_errors,
        "frames_missed": link.frames_missed,
        "write_errors": link.write_errors,
        "link_losses": link.link_losses,
    }


def _threads_left() -> list[str]:
    return [t.name for t in threading.enumerate() if t.name in _THREAD_NAMES and t.is_alive()]


def link_round_trip(seconds: float = 10.0, warmup_s: float = 0.5, phases: int = 1
                    ) -> dict[str, Any]:
    """Part 1: the emulator on a pty, a SerialBoard, a 200 Hz host loop; the figures.

    ``phases`` > 1 splits the window into that many equal parts and shifts the host's 5 ms grid
    by period / ``phases`` before each, so the round trips cover every phase between the two
    clocks instead of the one the handshake left.
    """
    emu = Emulator(EmulatorConfig(speed=1.0))
    board: _TimedBoard | None = None
    try:
        path = emu.start()
        board = _TimedBoard(path)
        t = time.perf_counter()
        board.connect()
        connect_s = time.perf_counter() - t
        seq = 0
        pacer = Pacer(PERIOD_S)

        # acknowledge: control comes on when the board answers the ACK_FAULTS command
        board.acknowledge()
        pacer.start()
        t = time.perf_counter()
        while board.link.needs_ack:
            if time.perf_counter() - t > ACK_TIMEOUT_S:
                raise RuntimeError(f"control still off {ACK_TIMEOUT_S:g} s after acknowledge()")
            board.read_latest()
            seq += 1
            board.write(_hold_command(seq))
            pacer.wait()
        ack_s = time.perf_counter() - t
        for _ in range(round(warmup_s / PERIOD_S)):  # settle before measuring
            board.read_latest()
            seq += 1
            board.write(_hold_command(seq))
            pacer.wait()

        # the measured window
        before = board.link
        loop_pending: dict[int, float] = {}
        loop_rtts_s: list[float] = []
        commands = 0
        n_cycles = round(seconds / PERIOD_S)
        segment = -(-n_cycles // phases)
        pacer = Pacer(PERIOD_S)
        pacer.start()
        t_start = time.perf_counter()
        for i in range(n_cycles):
            if i and i % segment == 0:  # shift the host grid by 1/phases of a period
                time.sleep(PERIOD_S / phases)
                pacer.start()
            frame: SensorFrame | None = board.read_latest()
            now = time.perf_counter()
            if frame is not None:
                t_write = loop_pending.pop(frame.cmd_seq, None)
                if t_write is not None:
                    loop_rtts_s.append(now - t_write)
            seq = (seq + 1) & SEQ_MASK
            t_write = time.perf_counter()
            with board.rtt_lock:
                board.pending[seq] = t_write
            loop_pending[seq] = t_write
            board.write(_hold_command(seq))
            commands += 1
            pacer.wait()
        window_s = time.perf_counter() - t_start
        at_end = board.link
        time.sleep(2 * PERIOD_S)  # let the last commands' reports arrive
        after = board.link
        with board.rtt_lock:
            rtts_s = list(board.rtts_s)
        emu_stats = emu.stats
        host_pacing = pacer.stats
    finally:
        if board is not None:
            board.close()
        emu.stop()
    rtts_ms = [r * 1e3 for r in rtts_s]
    loop_ms = [r * 1e3 for r in loop_rtts_s]
    errors = _link_errors(after)
    link_errors = sum(v for k, v in errors.items() if k != "frames_missed")
    return {
        "seconds": seconds,
        "phases": phases,
        "period_ms": PERIOD_S * 1e3,
        "connect_s": connect_s,
        "ack_s": ack_s,
        "commands": commands,
        "round_trips": len(rtts_ms),
        "commands_unmatched": commands - len(rtts_ms),
        "rtt_p50_ms": _percentile(rtts_ms, 0.50),
        "rtt_p99_ms": _percentile(rtts_ms, 0.99),
        "rtt_max_ms": max(rtts_ms, default=float("nan")),
        "rtt_min_ms": min(rtts_ms, default=float("nan")),
        "loop_seen_p50_ms": _percentile(loop_ms, 0.50),
        "loop_seen_max_ms": max(loop_ms, default=float("nan")),
        "frames_expected": round(window_s / PERIOD_S),
        "frames_received": at_end.frames_received - before.frames_received,
        "frames_superseded": at_end.frames_superseded - before.frames_superseded,
        "link_errors": link_errors,
        "link_error_counts": errors,
        "host_late_cycles": host_pacing.late_cycles,
        "host_max_lateness_ms": host_pacing.max_lateness_s * 1e3,
        "emulator_sensor_frames": emu_stats.sensor_frames,
        "emulator_commands": emu_stats.commands,
        "emulator_rx_frame_errors": emu_stats.rx_frame_errors,
        "emulator_overflow": emu_stats.overflow,
        "pty": path,
        "threads_left": _threads_left(),
    }


def _sample_frame() -> SensorFrame:
    """A realistic SENSOR frame: the software plant after a few cycles."""
    plant = ShieldPlant(get_patient("person1"), PlantConfig(seed=0))
    frame = plant.step(_hold_command(0))
    for i in range(1, 20):
        frame = plant.step(_hold_command(i))
    return frame


def codec_throughput(batches: int = 7, batch_frames: int = 5000) -> dict[str, Any]:
    """Part 2: frames per second of the codec, one frame per call; median of ``batches``."""
    frame = _sample_frame()
    seqs = [i & SEQ_MASK for i in range(batch_frames)]
    wires = [encode_sensor(frame, s) for s in seqs]
    cmds = [_hold_command(s) for s in seqs]
    enc_s, dec_s, cmd_s = [], [], []
    for _ in range(batches):
        t = time.perf_counter()
        for s in seqs:
            encode_sensor(frame, s)
        enc_s.append(time.perf_counter() - t)

        decoder = Decoder(HOST_RX_TYPES)
        feed = decoder.feed
        got = 0
        t = time.perf_counter()
        for w in wires:
            got += len(feed(w))
        dec_s.append(time.perf_counter() - t)
        if got != batch_frames or decoder.stats.frame_errors or decoder.stats.sequence_errors:
            raise RuntimeError(f"decoder took {got} of {batch_frames} frames: {decoder.stats}")

        t = time.perf_counter()
        for c in cmds:
            encode_command(c)
        cmd_s.append(time.perf_counter() - t)
    return {
        "codec_batches": batches,
        "codec_batch_frames": batch_frames,
        "sensor_frame_bytes": len(wires[0]),
        "command_frame_bytes": len(encode_command(cmds[0])),
        "sensor_encode_fps": batch_frames / statistics.median(enc_s),
        "sensor_decode_fps": batch_frames / statistics.median(dec_s),
        "command_encode_fps": batch_frames / statistics.median(cmd_s),
    }


def run(seconds: float = 10.0, warmup_s: float = 0.5, batches: int = 7,
        batch_frames: int = 5000, phases: int = 1) -> dict[str, Any]:
    """Both parts; the figures as one dict."""
    out = link_round_trip(seconds, warmup_s, phases)
    out.update(codec_throughput(batches, batch_frames))
    out["date"] = datetime.date.today().isoformat()
    out["machine"] = describe_machine()
    return out


def main(argv: list[str] | None = None) -> int:
    """Parse arguments, run, print the report; exit status 1 on no round trip or a lost link."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    p.add_argument("--seconds", type=float, default=10.0, help="measured host-loop time (s)")
    p.add_argument("--warmup-s", type=float, default=0.5, help="host loop before measuring (s)")
    p.add_argument("--batches", type=int, default=7, help="timed codec batches (median)")
    p.add_argument("--batch-frames", type=int, default=5000, help="frames per codec batch")
    p.add_argument("--phases", type=int, default=1,
                   help="sweep the host grid over N phases of the board's 5 ms clock (default "
                   "1: the phase the handshake leaves, writes just after a board cycle)")
    a = p.parse_args(argv)
    if not a.seconds > 0 or a.warmup_s < 0 or min(a.batches, a.batch_frames, a.phases) < 1:
        p.error("--seconds must be > 0, --warmup-s ≥ 0, --batches, --batch-frames and "
                "--phases ≥ 1")
    try:
        r = run(a.seconds, a.warmup_s, a.batches, a.batch_frames, a.phases)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    print(f"emulator on {r['pty']} (paced, {r['period_ms']:g} ms board cycle); SerialBoard "
          f"connected in {r['connect_s'] * 1e3:.0f} ms, control on {r['ack_s'] * 1e3:.0f} ms "
          f"after acknowledge()")
    sweep = f", over {r['phases']} phases" if r["phases"] > 1 else ""
    print(f"host loop {r['seconds']:g} s at 200 Hz{sweep}: {r['commands']} commands, "
          f"{r['round_trips']} round trips measured ({r['commands_unmatched']} commands never "
          f"echoed: superseded in the same board cycle); {r['host_late_cycles']} cycles "
          f"overran their deadline (worst by {r['host_max_lateness_ms']:.2f} ms)")
    print(f"  round trip (write → first SENSOR with its cmd_seq, on the I/O thread): "
          f"p50 {r['rtt_p50_ms']:.2f} ms, p99 {r['rtt_p99_ms']:.2f} ms, "
          f"max {r['rtt_max_ms']:.2f} ms (min {r['rtt_min_ms']:.2f})")
    print(f"  as the loop saw it (read_latest, 5 ms cycles): p50 {r['loop_seen_p50_ms']:.2f} ms, "
          f"max {r['loop_seen_max_ms']:.2f} ms")
    print(f"  sensor frames {r['frames_received']} of {r['frames_expected']} expected "
          f"({r['frames_superseded']} superseded before read_latest); link errors "
          f"{r['link_errors']}"
          + (f" {r['link_error_counts']}" if r["link_errors"] else ""))
    print(f"  emulator: {r['emulator_sensor_frames']} SENSOR sent, {r['emulator_commands']} "
          f"COMMANDs taken, {r['emulator_rx_frame_errors']} bad host frames, "
          f"{r['emulator_overflow']} overflows")
    print(f"codec, one frame a call, median of {r['codec_batches']} × {r['codec_batch_frames']}: "
          f"encode_sensor {r['sensor_encode_fps']:,.0f}/s, Decoder.feed (SENSOR, "
          f"{r['sensor_frame_bytes']} B) {r['sensor_decode_fps']:,.0f}/s, encode_command "
          f"{r['command_encode_fps']:,.0f}/s")
    if r["threads_left"]:
        print(f"THREADS LEFT RUNNING: {r['threads_left']}")
    ok = r["round_trips"] > 0 and r["link_error_counts"]["link_losses"] == 0
    print("ok" if ok else "NO ROUND TRIP MEASURED OR LINK LOST")
    print(json.dumps(r))
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
