"""The board emulator: the software plant behind the exact wire protocol, on a pseudo-terminal.

It behaves as the STM32 must (device/PROTOCOL.md §8): silent until a HELLO, IDENTIFY + ACK,
SENSOR every 5 ms on absolute deadlines (device/sim/pacing.py), the board logic of
device/board_logic.py (deadman, force ceiling, E-STOP latch) and FAULT reports on changes. Faults
are injected through the methods below (thread-safe: each takes effect at the next board cycle)
or, from another process, through device/emulator_control.py. ``shieldcare emulator`` runs it.
"""

from __future__ import annotations

import contextlib
import os
import queue
import random
import select
import sys
import threading
import time
import tty
from collections.abc import Callable
from dataclasses import dataclass, field

from device.board_logic import BoardLogic, BoardLogicConfig, RateLimiter
from device.emulator_faults import WireFaults, check_count
from device.frames import N_SENSORS, CommandFrame, SensorFrame
from device.protocol import (
    BOARD_RX_TYPES,
    PROTOCOL_VERSION,
    AckResult,
    BoardIdentity,
    CommandMsg,
    Decoder,
    HelloMsg,
    Message,
    MsgType,
    encode_ack,
    encode_fault,
    encode_identify,
    encode_sensor,
)
from device.sim.pacing import Pacer
from device.sim.patients import get_patient
from device.sim.plant import PlantConfig, ShieldPlant
from device.sim.sensors import SENSOR_FAULTS
from device.sim_board import SOFTWARE_CAPABILITIES, SOFTWARE_FIRMWARE

SESSION_TIMEOUT_S = 1.0  #: no valid host frame for this long → the session ends (stop sending)
#: a cycle that starts more than this many periods after the previous one is *late*: a host
#: that waits 3 periods for a SENSOR frame (device/serial_board.py) would have declared the link
#: lost. A real board has its own CPU; an emulator is a program the machine may deschedule.
LATE_CYCLE_PERIODS = 3
REPORTS_PER_S = 10  #: FAULT reports and COMMAND ACKs, each at most this many per second
READ_CHUNK = 4096
US_PER_S = 1_000_000
_LIFT_BITS = 0x0007  # LIFT_DOWN | LIFT_UP | LIFT_MOVING, from the plant


@dataclass(frozen=True, slots=True)
class EmulatorConfig:
    """How the emulated board is built and paced."""

    patient_id: str = "person1"
    seed: int = 0
    speed: float | None = 1.0  #: real-time pace multiplier; None: fast (lock-step with the host)
    protocol_version: int = PROTOCOL_VERSION  #: what IDENTIFY announces (another: refused)
    link_path: str | None = None  #: a symlink kept pointing at the current pty
    start_raised: bool = False
    logic: BoardLogicConfig = field(default_factory=BoardLogicConfig)


@dataclass(frozen=True, slots=True)
class EmulatorStats:
    """What the emulated board did (a snapshot)."""

    session: bool
    sensor_frames: int
    commands: int  #: valid COMMANDs taken in a session
    commands_ignored: int  #: valid COMMANDs outside a session
    hellos: int
    acks_sent: int
    faults_sent: int
    suppressed: int  #: frames not put on the wire: silent, stalled or disconnected
    overflow: int  #: frames the pty could not take (the host does not read)
    rx_frame_errors: int  #: bad frames received from the host
    late_cycles: int = 0  #: cycles that started > LATE_CYCLE_PERIODS periods after the last one
    max_cycle_gap_ms: float = 0.0  #: the longest wall-clock time between two cycles' starts


class Emulator:
    """One emulated board on a pty: ``open()`` then ``run()`` (blocking) or ``start()``."""

    def __init__(self, config: EmulatorConfig | None = None) -> None:
        self.config = cfg = config or EmulatorConfig()
        if cfg.speed is not None and not cfg.speed > 0.0:
            raise ValueError(f"speed must be > 0 (or None: fast), got {cfg.speed!r}")
        patient = get_patient(cfg.patient_id)
        self.plant = ShieldPlant(patient, PlantConfig(seed=cfg.seed, start_raised=cfg.start_raised))
        self.logic = BoardLogic(cfg.logic)
        self.identity = BoardIdentity(
            firmware=SOFTWARE_FIRMWARE,
            board_id=b"EMU" + cfg.patient_id.encode("ascii")[:5].ljust(5, b"_")
            + (cfg.seed & 0xFFFF_FFFF).to_bytes(4, "little"),
            capabilities=SOFTWARE_CAPABILITIES,
            protocol_version=cfg.protocol_version,
            sensor_period_us=round(self.plant.config.dt_s * US_PER_S),
            deadman_ms=cfg.logic.deadman_us // 1000,
            force_ceiling_mn=round(cfg.logic.force_ceiling_n * 1000),
        )
        self.faults = WireFaults(random.Random(cfg.seed ^ 0x6A55))
        self.path = ""  #: the pty's device path while open
        self.on_path: Callable[[str], None] | None = None  #: called when the pty is re-created
        self.last_report: SensorFrame | None = None
        self.applied: CommandFrame = self.logic.outputs()
        self._decoder = Decoder(BOARD_RX_TYPES)
        self._master: int | None = None
        self._slave: int | None = None
        self._session = False
        self._last_host_us = 0
        self._tx_seq = 0
        self._ack_limit = RateLimiter(REPORTS_PER_S)
        self._fault_limit = RateLimiter(REPORTS_PER_S)
        self._counts = dict.fromkeys(
            ("sensor", "commands", "ignored", "hellos", "acks", "faults", "suppressed", "overflow"),
            0,
        )
        self._actions: queue.SimpleQueue[Callable[[], None]] = queue.SimpleQueue()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._t0 = time.perf_counter()
        self._reopen_at: float | None = None
        self._last_cycle_t: float | None = None  #: perf_counter at the last cycle's start
        self._late_cycles = 0
        self._max_gap_s = 0.0

    # -- lifecycle ---------------------------------------------------------------------------
    def open(self) -> str:
        """Create the pty (raw mode), point ``link_path`` at it; returns its path."""
        master, slave = os.openpty()
        tty.setraw(slave)
        os.set_blocking(master, False)
        self._master, self._slave = master, slave
        self.path = os.ttyname(slave)
        link = self.config.link_path
        if link:
            self._point_link(link)
        return self.path

    def _point_link(self, link: str) -> None:
        """Make ``link`` a symlink to the pty, atomically; never replaces anything else."""
        if os.path.lexists(link) and not os.path.islink(link):
            raise OSError(f"--link {link}: exists and is not a symlink; not replacing it")
        tmp = f"{link}.{os.getpid()}.tmp"
        try:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
            os.symlink(self.path, tmp)
            os.replace(tmp, link)
        except OSError as exc:
            raise OSError(f"--link {link}: cannot create ({exc.strerror or exc})") from None

    def run(self) -> None:
        """Serve until stop() (or request_stop()); opens the pty first if needed."""
        if self._master is None and self._reopen_at is None:
            self.open()
        self._t0 = time.perf_counter()
        self._last_cycle_t = None  # the time between two run()s is no gap of the board's
        try:
            if self.config.speed is None:
                self._run_fast()
            else:
                self._run_paced(self.config.speed)
        finally:
            self._close_pty()

    def start(self) -> str:
        """Open the pty and serve it from a thread; returns the pty path."""
        path = self.open()
        self._stop.clear()
        self._thread = threading.Thread(target=self.run, name="board-emulator", daemon=True)
        self._thread.start()
        return path

    def request_stop(self) -> None:
        """Ask run() to return after the current cycle (signal-handler safe)."""
        self._stop.set()

    def stop(self) -> None:
        """Stop serving (the thread joined) and remove the pty and the link."""
        self._stop.set()
        thread, self._thread = self._thread, None
        if thread is not None:
            thread.join(timeout=2.0)
        self._close_pty()

    # -- fault injection and conditions (take effect at the next cycle) ------------------------
    def send_garbage(self, data: bytes | int) -> None:
        """Put ``data`` (or that many random non-flag bytes) on the wire before the next frame."""
        self._actions.put(lambda: self.faults.add_garbage(data))

    def drop_bytes(self, frames: int, every: int = 1) -> None:
        """Drop one byte of each of the next ``frames`` SENSOR frames (one in ``every``)."""
        check_count(frames, every)
        self._actions.put(lambda: self.faults.set_drop(frames, every))

    def corrupt_crc(self, frames: int, every: int = 1) -> None:
        """Flip a CRC bit of the next ``frames`` SENSOR frames (one in ``every``)."""
        check_count(frames, every)
        self._actions.put(lambda: self.faults.set_corrupt(frames, every))

    def set_silent(self, silent: bool) -> None:
        """Stop (True) or resume (False) sending; the board still receives and runs."""
        self._actions.put(lambda: setattr(self.faults, "silent", silent))

    def stall(self, ms: float) -> None:
        """Freeze the link for ``ms``: nothing received (it waits in the pty) nor sent."""
        self._actions.put(lambda: self.faults.set_stall(time.monotonic() + ms / 1000.0))

    def disconnect(self, ms: float | None = None) -> None:
        """Unplug: close the pty (and remove the link); re-create it after ``ms`` (None: never,
        until reconnect()). The board keeps running: its deadman fires."""
        self._actions.put(lambda: self._unplug(ms))

    def reconnect(self) -> None:
        """Plug back in now after disconnect() (a new pty; the link follows)."""
        self._actions.put(lambda: None if self._master is not None else self._replug())

    def sensor_fault(self, sensor: int, kind: str | None) -> None:
        """Sensor 0–6: 'stuck', 'nan', 'out_of_range', 'dropout', or None to clear."""
        if kind is not None and kind not in SENSOR_FAULTS:
            choose = ", ".join(SENSOR_FAULTS)
            raise ValueError(f"unknown sensor fault {kind!r}; choose from {choose}")
        if not 0 <= sensor < N_SENSORS:
            raise ValueError(f"sensor index must be 0–{N_SENSORS - 1}, got {sensor}")
        self._actions.put(lambda: self.plant.inject_sensor_fault(sensor, kind))

    def set_supply(self, kpa: float) -> None:
        """Set the supply pressure (kPa)."""
        self._actions.put(lambda: setattr(self.plant, "supply_kpa", float(kpa)))

    def set_hatch(self, open_: bool) -> None:
        """The bed's hip hatch input."""
        self._actions.put(lambda: setattr(self.logic, "hatch_open", open_))

    def set_leak(self, joint: int, tau_s: float) -> None:
        """Joint 1–4's locked cylinder leaks with time constant ``tau_s``."""
        self._actions.put(lambda: self.plant.set_leak(joint, tau_s))

    def shift(self, joint: int, mm: float) -> None:
        """The patient moves ``mm`` closer to keel 1–4."""
        self._actions.put(lambda: self.plant.shift(joint, mm))

    @property
    def stats(self) -> EmulatorStats:
        """What the board did so far."""
        c = self._counts
        return EmulatorStats(
            self._session, c["sensor"], c["commands"], c["ignored"], c["hellos"], c["acks"],
            c["faults"], c["suppressed"], c["overflow"], self._decoder.stats.frame_errors,
            self._late_cycles, round(self._max_gap_s * 1e3, 3),
        )

    # -- the board cycle ---------------------------------------------------------------------
    def _run_paced(self, speed: float) -> None:
        period = self.plant.config.dt_s / speed
        pacer = Pacer(period)
        pacer.start()
        while not self._stop.is_set():
            self._time_cycle(period)
            self._cycle()
            pacer.wait()

    def _run_fast(self) -> None:
        """A cycle as soon as the host sends something, or one period after the last cycle."""
        period = self.plant.config.dt_s
        deadline = time.perf_counter() + period
        while not self._stop.is_set():
            wait_s = deadline - time.perf_counter()
            if wait_s > 0.0:
                if self._master is not None and not self.faults.stalled(time.monotonic()):
                    select.select([self._master], [], [], wait_s)
                else:
                    time.sleep(wait_s)
            self._time_cycle(period)
            self._cycle()
            deadline = time.perf_counter() + period

    def _time_cycle(self, period_s: float) -> None:
        """Count this cycle late if the machine kept the emulator from it (stats: late_cycles)."""
        now = time.perf_counter()
        last, self._last_cycle_t = self._last_cycle_t, now
        if last is None:
            return
        gap = now - last
        if gap > self._max_gap_s:
            self._max_gap_s = gap
        if gap > LATE_CYCLE_PERIODS * period_s:
            self._late_cycles += 1

    def _now_us(self) -> int:
        """The board clock for the logic: the wall clock when paced, the plant's when fast."""
        if self.config.speed is None:
            return round(self.plant.t_s * US_PER_S)
        return round((time.perf_counter() - self._t0) * US_PER_S * self.config.speed)

    def _cycle(self) -> None:
        while True:
            try:
                action = self._actions.get_nowait()
            except queue.Empty:
                break
            try:
                action()
            except Exception as exc:  # a bad injection must never stop the board
                print(f"emulator: fault injection failed: {exc}", file=sys.stderr)
        now = self._now_us()
        mono = time.monotonic()
        if self._reopen_at is not None and mono >= self._reopen_at:
            self._replug()
        if self._master is not None and not self.faults.stalled(mono):
            for msg in self._decoder.feed(self._read_all()):
                self._on_host(msg, now)
        if self._session and now - self._last_host_us > SESSION_TIMEOUT_S * US_PER_S:
            self._session = False
        logic = self.logic
        logic.tick(now)
        self.applied = logic.outputs()
        report = self.last_report = logic.report(self.plant.step(self.applied))
        notices = logic.take_notices()
        if not self._session:
            return
        self._counts["sensor"] += 1
        self._send(encode_sensor(report, self._next_seq()), sensor=True)
        for n in notices:
            if self._fault_limit.allow(now):
                self._counts["faults"] += 1
                frame = encode_fault(self._next_seq(), faults=n.faults, code=n.code, text=n.text,
                                     board_time_us=report.board_time_us)
                self._send(frame)

    def _on_host(self, msg: Message, now: int) -> None:
        if isinstance(msg, HelloMsg):
            self._counts["hellos"] += 1
            ok = msg.protocol_version == self.identity.protocol_version
            self._send(encode_identify(self.identity, self._next_seq()))
            result = AckResult.OK if ok else AckResult.VERSION_MISMATCH
            self._send(encode_ack(self._next_seq(), msg.seq, MsgType.HELLO, result, self._status()))
            self._session = ok
            self._last_host_us = now
        elif isinstance(msg, CommandMsg):
            if not self._session:
                self._counts["ignored"] += 1
                return
            self._counts["commands"] += 1
            self._last_host_us = now
            for result in self.logic.on_command(msg.frame, now):
                if self._ack_limit.allow(now):
                    self._counts["acks"] += 1
                    ack = encode_ack(self._next_seq(), msg.seq, MsgType.COMMAND, result,
                                     self._status())
                    self._send(ack)

    def _status(self) -> int:
        lift = self.last_report.status & _LIFT_BITS if self.last_report is not None else 0
        return lift | self.logic.status

    def _next_seq(self) -> int:
        seq = self._tx_seq
        self._tx_seq = (seq + 1) & 0xFFFF
        return seq

    # -- the wire ----------------------------------------------------------------------------
    def _read_all(self) -> bytes:
        assert self._master is not None
        chunks: list[bytes] = []
        while True:
            try:
                chunk = os.read(self._master, READ_CHUNK)
            except (BlockingIOError, OSError):  # nothing more (EAGAIN), or no host (EIO)
                break
            if not chunk:
                break
            chunks.append(chunk)
            if len(chunk) < READ_CHUNK:
                break
        return b"".join(chunks)

    def _send(self, frame: bytes, *, sensor: bool = False) -> None:
        data = self.faults.outgoing(frame, sensor=sensor, now_s=time.monotonic())
        if self._master is None or data is None:
            self._counts["suppressed"] += 1
            return
        try:
            os.write(self._master, data)
        except OSError:  # EAGAIN: the pty is full, nobody reads it
            self._counts["overflow"] += 1

    def _unplug(self, ms: float | None) -> None:
        self._close_pty()
        self._session = False
        self._reopen_at = None if ms is None else time.monotonic() + ms / 1000.0

    def _replug(self) -> None:
        self._reopen_at = None
        try:
            path = self.open()
        except OSError as exc:  # e.g. the link's directory went: try again shortly
            self._close_pty()
            self._reopen_at = time.monotonic() + 0.5
            print(f"emulator: cannot re-plug: {exc}", file=sys.stderr)
            return
        if self.on_path is not None:
            self.on_path(path)

    def _close_pty(self) -> None:
        for fd in (self._master, self._slave):
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self._master = self._slave = None
        link = self.config.link_path
        if link and self.path and os.path.islink(link) and os.readlink(link) == self.path:
            with contextlib.suppress(OSError):
                os.unlink(link)
