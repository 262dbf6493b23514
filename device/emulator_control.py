"""The emulator's control channel: text commands over a UNIX socket, for tests and training mode.

One command per line; the answer is one line, ``ok …`` or ``error: …``. ``shieldcare emulator
--control PATH`` serves it; :func:`send_control` is the client::

    garbage N | garbage hex:7e00ff   random non-flag bytes, or exact bytes, before the next frame
    drop N [EVERY]                   drop a byte of the next N SENSOR frames (one in EVERY)
    corrupt N [EVERY]                flip a CRC bit of the next N SENSOR frames (one in EVERY)
    silent on|off                    stop / resume sending (still receiving)
    stall MS                         nothing in or out for MS ms
    disconnect [MS]                  close the pty, re-create it after MS ms (none: at reconnect)
    reconnect                        re-create the pty now
    sensor I stuck|nan|out_of_range|dropout|clear
    supply KPA | hatch open|closed | leak J TAU_S | shift J MM
    status                           the board's state as JSON
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import sys
import threading
from dataclasses import asdict
from typing import TextIO

from device.emulator import Emulator

ACCEPT_POLL_S = 0.2  #: how often the server checks that it should stop
MAX_LINE = 1024
_ON_OFF = {"on": True, "off": False}
_HATCH = {"open": True, "closed": False}


def _args(words: list[str], n_min: int, n_max: int, usage: str) -> list[str]:
    if not n_min <= len(words) <= n_max:
        raise ValueError(f"usage: {usage}")
    return words


def apply_command(emu: Emulator, line: str) -> str:
    """Carry out one control line on ``emu``; its answer (ValueError: a bad line)."""
    words = line.split()
    if not words:
        raise ValueError("empty command")
    cmd, rest = words[0].lower(), words[1:]
    if cmd == "garbage":
        (arg,) = _args(rest, 1, 1, "garbage N | garbage hex:BYTES")
        emu.send_garbage(bytes.fromhex(arg[4:]) if arg.startswith("hex:") else int(arg))
    elif cmd in ("drop", "corrupt"):
        a = _args(rest, 1, 2, f"{cmd} N [EVERY]")
        fn = emu.drop_bytes if cmd == "drop" else emu.corrupt_crc
        fn(int(a[0]), int(a[1]) if len(a) > 1 else 1)
    elif cmd == "silent":
        (arg,) = _args(rest, 1, 1, "silent on|off")
        emu.set_silent(_choice(arg, _ON_OFF))
    elif cmd == "stall":
        (arg,) = _args(rest, 1, 1, "stall MS")
        emu.stall(_positive(arg))
    elif cmd == "disconnect":
        a = _args(rest, 0, 1, "disconnect [MS]")
        emu.disconnect(_positive(a[0]) if a else None)
    elif cmd == "reconnect":
        _args(rest, 0, 0, "reconnect")
        emu.reconnect()
    elif cmd == "sensor":
        i, kind = _args(rest, 2, 2, "sensor I stuck|nan|out_of_range|dropout|clear")
        emu.sensor_fault(int(i), None if kind == "clear" else kind)
    elif cmd == "supply":
        (arg,) = _args(rest, 1, 1, "supply KPA")
        emu.set_supply(float(arg))
    elif cmd == "hatch":
        (arg,) = _args(rest, 1, 1, "hatch open|closed")
        emu.set_hatch(_choice(arg, _HATCH))
    elif cmd in ("leak", "shift"):
        j, x = _args(rest, 2, 2, f"{cmd} J {'TAU_S' if cmd == 'leak' else 'MM'}")
        (emu.set_leak if cmd == "leak" else emu.shift)(_joint(j), float(x))
    elif cmd == "status":
        _args(rest, 0, 0, "status")
        return "ok " + json.dumps(_status(emu))
    else:
        raise ValueError(f"unknown command {cmd!r} (see device/emulator_control.py)")
    return "ok"


def _choice(word: str, options: dict[str, bool]) -> bool:
    try:
        return options[word.lower()]
    except KeyError:
        raise ValueError(f"expected {' or '.join(options)}, got {word!r}") from None


def _positive(word: str) -> float:
    value = float(word)
    if not 0.0 <= value < 1e7:
        raise ValueError(f"expected milliseconds ≥ 0, got {word}")
    return value


def _joint(word: str) -> int:
    j = int(word)
    if not 1 <= j <= 4:
        raise ValueError(f"joint must be 1–4, got {j}")
    return j


def _status(emu: Emulator) -> dict[str, object]:
    report = emu.last_report
    return {
        "path": emu.path,
        "status": report.status if report is not None else None,
        "faults": report.faults if report is not None else None,
        "cmd_seq": emu.logic.cmd_seq,
        "applied": asdict(emu.applied),
        "true_force_n": list(emu.plant.true_force_n),
        **asdict(emu.stats),
    }


class ControlServer:
    """Serves :func:`apply_command` on a UNIX stream socket from a thread; ``close()`` joins."""

    def __init__(self, emu: Emulator, path: str) -> None:
        self.emu = emu
        self.path = path
        with contextlib.suppress(FileNotFoundError):
            os.unlink(path)
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self._sock.bind(path)
        self._sock.listen(4)
        self._sock.settimeout(ACCEPT_POLL_S)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, name="emulator-control", daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self._sock.accept()
            except (TimeoutError, OSError):
                continue
            with conn:
                conn.settimeout(ACCEPT_POLL_S)
                self._session(conn)

    def _session(self, conn: socket.socket) -> None:
        buf = b""
        while not self._stop.is_set():
            try:
                chunk = conn.recv(MAX_LINE)
            except TimeoutError:
                continue
            except OSError:
                return
            if not chunk:
                return
            buf += chunk
            while b"\n" in buf:
                raw, buf = buf.split(b"\n", 1)
                try:
                    answer = apply_command(self.emu, raw.decode("utf-8", "replace"))
                except (ValueError, TypeError) as exc:
                    answer = f"error: {exc}"
                with contextlib.suppress(OSError):
                    conn.sendall(answer.encode("utf-8") + b"\n")

    def close(self) -> None:
        """Stop serving and remove the socket."""
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._sock.close()
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.path)


def send_control(path: str, line: str, timeout_s: float = 2.0) -> str:
    """Send one control line to an emulator's socket; its answer (without the newline)."""
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as sock:
        sock.settimeout(timeout_s)
        sock.connect(path)
        sock.sendall(line.strip().encode("utf-8") + b"\n")
        data = b""
        while not data.endswith(b"\n"):
            chunk = sock.recv(MAX_LINE)
            if not chunk:
                break
            data += chunk
    return data.decode("utf-8").strip()


def _realtime() -> None:
    """The real board has a CPU of its own; the emulator process stands in for it, so it asks
    for a real-time priority where allowed (root, CAP_SYS_NICE or an rtprio limit), else
    runs as it is: on a busy host its 5 ms frames can then come late."""
    with contextlib.suppress(OSError, AttributeError):
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(20))


def serve(emu: Emulator, control_path: str | None = None, out: TextIO | None = None) -> int:
    """Run ``emu`` as a process: the pty path on the first line of ``out`` (flushed), then serve
    until SIGINT or SIGTERM; returns 0 after a clean stop."""
    out = out or sys.stdout
    previous = {sig: signal.signal(sig, lambda *_: emu.request_stop())
                for sig in (signal.SIGINT, signal.SIGTERM)}
    server = None
    try:
        _realtime()
        path = emu.open()
        server = ControlServer(emu, control_path) if control_path else None
        print(path, file=out, flush=True)
        emu.on_path = lambda p: print(f"emulator: re-plugged as {p}", file=sys.stderr, flush=True)
        emu.run()
    finally:
        if server is not None:
            server.close()
        emu.stop()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return 0
