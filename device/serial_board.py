"""SerialBoard: the STM32 (or the emulator) over pyserial, behind the Board interface.

``connect()`` opens the port exclusively and does the HELLO → IDENTIFY + ACK handshake
(device/PROTOCOL.md §9), refusing another protocol version. Then one I/O thread reads: it
decodes with :class:`device.protocol.Decoder` (which resynchronises after garbage and counts
every bad frame), keeps only the newest SENSOR frame, and watches the link. The link is *lost*
when no valid SENSOR frame came for ``silent_cycles`` cycles (3 × 5 ms: counted both by the
loop's ``read_latest()`` calls and by the thread's clock) or the port fails (unplugged). The
thread then reconnects in the background — HELLO again, reopening the port if it went, with
backoff — but control stays off (``link.needs_ack``, the vent command sent instead of the loop's)
until ``acknowledge()`` is confirmed by the board's ACK.
"""

from __future__ import annotations

import contextlib
import threading
import time
from dataclasses import replace

import serial

from device.board import BoardError, BoardEvent, BoardInfo, EventLog, LinkStats
from device.board_logic import vent_command
from device.frames import CommandFrame, SensorFrame
from device.framing import FLAG_BYTE
from device.ports import DEFAULT_VID_PID, find_port
from device.protocol import (
    HOST_RX_TYPES,
    PROTOCOL_VERSION,
    AckMsg,
    AckResult,
    Decoder,
    DecoderStats,
    FaultMsg,
    Message,
    MsgType,
    SensorMsg,
    encode_command,
    encode_hello,
)
from device.serial_link import (
    PORT_ERRORS,
    AckTracker,
    Handshake,
    blocking_handshake,
    board_info,
    judge,
    open_port,
    write_now,
)

DEFAULT_BAUDRATE = 921_600  #: PROTOCOL.md §1
PERIOD_S = 0.005  #: the control and sensor period
SILENT_CYCLES = 3  #: cycles without a valid SENSOR frame → link lost (PROTOCOL.md §9)
HELLO_TIMEOUT_S = 0.1  #: wait for IDENTIFY + ACK after each HELLO
HELLO_ATTEMPTS = 10  #: HELLOs per handshake before giving up (connect) or reopening (reconnect)
BACKOFF_INITIAL_S = 0.05  #: first delay between reconnection attempts …
BACKOFF_MAX_S = 1.0  #: … doubling up to this


class SerialBoard:
    """The board over a serial port: handshake, I/O thread, link watch, background reconnect."""

    kind = "serial"

    def __init__(
        self,
        port: str | None = None,
        *,
        vid_pid: str | None = None,
        serial_number: str | None = None,
        baudrate: int = DEFAULT_BAUDRATE,
        period_s: float = PERIOD_S,
        silent_cycles: int = SILENT_CYCLES,
        hello_timeout_s: float = HELLO_TIMEOUT_S,
        hello_attempts: int = HELLO_ATTEMPTS,
        backoff_max_s: float = BACKOFF_MAX_S,
        protocol_version: int = PROTOCOL_VERSION,
    ) -> None:
        if port is None and vid_pid is None and serial_number is None:
            vid_pid = DEFAULT_VID_PID
        self._where = (vid_pid, serial_number, port)
        self.baudrate = baudrate
        self.period_s = period_s
        self.silent_cycles = silent_cycles
        self.hello_timeout_s = hello_timeout_s
        self.hello_attempts = hello_attempts
        self.backoff_max_s = backoff_max_s
        self.protocol_version = protocol_version
        self._lock = threading.Lock()  # the state below, shared by the loop and the I/O thread
        self._write_lock = threading.Lock()  # the port: writes, and its replacement
        self._ser: serial.Serial | None = None
        self._port = ""
        self._identity: BoardInfo | None = None
        self._events = EventLog()
        self._up = False
        self._needs_ack = True
        self._ack = AckTracker()
        self._latest: SensorFrame | None = None
        self._last_frame_t = -float("inf")
        self._counts = {"frames": 0, "superseded": 0, "silent": 0, "losses": 0, "reconnects": 0,
                        "sent": 0, "write_errors": 0}
        self._last_error = ""
        self._write_failure = ""
        self._last_seq_written = 0xFFFF  # so the first HELLO has SEQ 0
        self._rx: DecoderStats = DecoderStats()
        # the I/O thread's own
        self._decoder = Decoder(HOST_RX_TYPES)
        self._hs: Handshake | None = None
        self._next_open_t = 0.0
        self._backoff_s = BACKOFF_INITIAL_S
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # -- the Board interface -----------------------------------------------------------------
    def connect(self) -> None:
        """Find and open the port, identify the board; then start the I/O thread."""
        if self._thread is not None:
            raise BoardError("already connected")
        vid_pid, serial_number, path = self._where
        port = find_port(vid_pid, serial_number, path)
        ser = open_port(port, self.baudrate)
        try:
            identity = blocking_handshake(
                ser,
                self._decoder,
                lambda hs: self._send_hello(ser, hs),
                attempts=self.hello_attempts,
                timeout_s=self.hello_timeout_s,
                host_version=self.protocol_version,
            )
        except BaseException:
            ser.close()
            raise
        with self._lock:
            self._ser, self._port, self._up, self._needs_ack = ser, port, True, True
            self._identity = board_info(identity, self._port)
            self._last_frame_t = time.monotonic()
            self._events.add("connected", f"board {self._identity.board_id} on {port}")
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="serial-board-io", daemon=True)
        self._thread.start()

    def read_latest(self) -> SensorFrame | None:
        """The newest SENSOR frame since the previous call, or None (counted as a silent cycle)."""
        with self._lock:
            frame, self._latest = self._latest, None
            c = self._counts
            c["silent"] = 0 if frame is not None else c["silent"] + 1
            silent = self._up and c["silent"] >= self.silent_cycles
        if silent:
            self._lose(f"no sensor frame for {self.silent_cycles} cycles")
        return frame

    def write(self, cmd: CommandFrame) -> None:
        """Send ``cmd`` — or the vent command while control is off; ACK_FAULTS only when asked."""
        if self._thread is None:
            raise BoardError("board not connected: call connect() first")
        now = time.monotonic()
        with self._lock:
            ack = self._ack.due(cmd.seq, now)
            out = cmd if not self._needs_ack else vent_command(cmd.seq, cmd.estop)
            self._last_seq_written = cmd.seq
        if out.ack_faults != ack:
            out = replace(out, ack_faults=ack)
        frame = encode_command(out)  # ValueError for a malformed command: the caller's bug
        error = ""
        with self._write_lock:
            ser = self._ser
            try:
                ok = ser is not None and write_now(ser, frame)
            except PORT_ERRORS as exc:
                ok, error = False, f"write failed: {exc}"
        with self._lock:
            self._counts["sent" if ok else "write_errors"] += 1
            if error and not self._write_failure:
                self._write_failure = error

    def acknowledge(self) -> bool:
        """Ask the board to clear its latches; control returns when it answers OK. False (and
        nothing asked) while the link is down: an acknowledgement needs a board to confirm it."""
        with self._lock:
            if not self._up:
                return False
            self._ack.request()
            return True

    def take_events(self) -> list[BoardEvent]:
        """Link and board events since the last call."""
        with self._lock:
            return self._events.take()

    @property
    def identity(self) -> BoardInfo | None:
        """From the board's IDENTIFY; None until connected."""
        with self._lock:
            return self._identity

    @property
    def link(self) -> LinkStats:
        """Health and counters now."""
        with self._lock:
            rx, c = self._rx, self._counts
            return LinkStats(
                connected=self._up,
                needs_ack=self._needs_ack,
                frames_received=c["frames"],
                frames_superseded=c["superseded"],
                crc_errors=rx.crc_errors,
                length_errors=rx.length_errors,
                sequence_errors=rx.sequence_errors,
                frames_missed=rx.frames_missed,
                other_errors=rx.unknown_type + rx.unexpected_type + rx.bad_payload,
                garbage_runs=rx.garbage_runs,
                last_frame_age_s=time.monotonic() - self._last_frame_t,
                silent_cycles=c["silent"],
                link_losses=c["losses"],
                reconnects=c["reconnects"],
                commands_sent=c["sent"],
                write_errors=c["write_errors"],
                last_error=self._last_error,
            )

    def close(self) -> None:
        """Stop the I/O thread (joined) and close the port."""
        self._stop.set()
        thread, self._thread = self._thread, None
        ser = self._ser
        if ser is not None:
            with contextlib.suppress(*PORT_ERRORS):
                ser.cancel_read()
        if thread is not None:
            thread.join(timeout=2.0)
        with self._write_lock:
            self._close_port()
        with self._lock:
            self._up = False

    def _send_hello(self, ser: serial.Serial, hs: Handshake) -> None:
        with self._lock:
            seq = (self._last_seq_written + 1) & 0xFFFF
        hs.seqs.add(seq)
        hs.attempts += 1
        self._decoder.reset_sequence()
        write_now(ser, encode_hello(seq, self.protocol_version))

    # -- the I/O thread ----------------------------------------------------------------------
    def _run(self) -> None:
        while not self._stop.is_set():
            ser = self._ser
            if ser is None:
                self._reopen()
                continue
            try:
                data = ser.read(max(1, ser.in_waiting))
            except PORT_ERRORS as exc:
                self._port_failed(f"read failed: {exc}")
                continue
            if self._write_failure:
                self._port_failed(self._write_failure)
                continue
            now = time.monotonic()
            if data:
                for msg in self._decoder.feed(data):
                    self._on_message(msg, now)
                with self._lock:
                    self._rx = self._decoder.stats.snapshot()
            with self._lock:
                silent = self._up and now - self._last_frame_t > self.silent_cycles * self.period_s
            if silent:
                self._lose(f"no sensor frame for {self.silent_cycles * self.period_s * 1e3:g} ms")
            if not self._up:
                self._reconnect_step(ser, now)

    def _on_message(self, msg: Message, now: float) -> None:
        if self._hs is not None:
            self._hs.on(msg)
        if isinstance(msg, SensorMsg):
            with self._lock:
                c = self._counts
                if self._latest is not None:
                    c["superseded"] += 1
                self._latest = msg.frame
                c["frames"] += 1
                self._last_frame_t = now
        elif isinstance(msg, FaultMsg):  # code NONE: informational (e.g. latches acknowledged)
            kind = "board_fault" if msg.code else "board_info"
            with self._lock:
                self._events.add(kind, msg.text or f"fault 0x{msg.code:04x}", msg.code)
        elif isinstance(msg, AckMsg) and msg.ref_type is MsgType.COMMAND:
            self._on_command_ack(msg)

    def _on_command_ack(self, ack: AckMsg) -> None:
        with self._lock:
            verdict = self._ack.answer(ack)
            if verdict is AckResult.OK:
                self._needs_ack = False
                self._events.add("acknowledged", "board latches cleared: control on", verdict)
            elif verdict is AckResult.FAULT_PRESENT:
                status = f"status 0x{ack.status:04x}"
                self._events.add("ack_refused", f"board still latched ({status})", verdict)

    def _lose(self, reason: str) -> None:
        """Declare the link lost (once per loss): control off, FAULT for the loop."""
        with self._lock:
            if not self._up:
                return
            self._up = False
            self._needs_ack = True
            self._ack.cancel()
            self._counts["losses"] += 1
            self._last_error = reason
            self._events.add("link_lost", reason)

    def _reconnect_step(self, ser: serial.Serial, now: float) -> None:
        """While the link is down and the port open: HELLO with backoff until answered."""
        hs = self._hs
        if hs is None:
            hs = self._hs = Handshake()
        if hs.answered:
            self._hs = None
            try:
                identity = judge(hs, self.protocol_version)
            except BoardError as exc:
                with self._lock:
                    self._last_error = str(exc)
                    self._events.add("refused", str(exc))
                self._next_open_t = now + self.backoff_max_s
                self._port_failed(str(exc), count=False)
                return
            with self._lock:
                info = board_info(identity, self._port)
                if self._identity is not None and info.board_id != self._identity.board_id:
                    self._events.add("board_changed", f"now board {info.board_id}")
                self._identity = info
                self._up = True
                self._last_frame_t = now
                self._counts["reconnects"] += 1
                self._counts["silent"] = 0
                self._events.add("reconnected", f"board {info.board_id}: control off until ack")
            self._backoff_s = BACKOFF_INITIAL_S
            return
        if now < hs.next_hello_t:
            return
        if hs.attempts >= self.hello_attempts:  # the port answers nothing: open it afresh
            self._hs = None
            self._port_failed(f"no answer to {hs.attempts} HELLOs", count=False)
            return
        try:
            with self._write_lock:
                if hs.attempts == 0:
                    write_now(ser, FLAG_BYTE)
                self._send_hello(ser, hs)
        except PORT_ERRORS as exc:
            self._port_failed(f"write failed: {exc}")
            return
        interval = self.hello_timeout_s * 2 ** min(hs.attempts - 1, 8)
        hs.next_hello_t = now + min(interval, max(self.backoff_max_s, self.hello_timeout_s))

    def _port_failed(self, reason: str, *, count: bool = True) -> None:
        """Close the port; the thread reopens it (with backoff). ``count``: a link loss."""
        if count:
            self._lose(reason)
        with self._write_lock:
            self._close_port()
        with self._lock:
            self._write_failure = ""
        self._hs = None
        self._next_open_t = max(self._next_open_t, time.monotonic())

    def _reopen(self) -> None:
        now = time.monotonic()
        if now < self._next_open_t:
            self._stop.wait(min(self._next_open_t - now, self.period_s))
            return
        vid_pid, serial_number, path = self._where
        try:
            ser = open_port(find_port(vid_pid, serial_number, path), self.baudrate)
            ser.reset_input_buffer()
        except (BoardError, *PORT_ERRORS) as exc:
            with self._lock:
                self._last_error = str(exc)
            self._next_open_t = now + self._backoff_s
            self._backoff_s = min(2.0 * self._backoff_s, self.backoff_max_s)
            return
        with self._write_lock:
            self._ser = ser
            self._port = str(ser.port)

    def _close_port(self) -> None:
        ser, self._ser = self._ser, None
        if ser is not None:
            with contextlib.suppress(*PORT_ERRORS):
                ser.close()
