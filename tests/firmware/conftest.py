"""Fixtures for the firmware tests: the host build (made once per session) and the host
firmware processes, each on its own pty, always stopped at teardown.

The host build is device/firmware's portable code (protocol, board logic, main loop) with the
simulated hardware layer of device/firmware/host/hal_host.c. It needs a C compiler: the tests
skip only when there is none (`make test` has one: its `firmware` target built this already).
"""

from __future__ import annotations

import os
import queue
import shutil
import subprocess
import sys
import threading
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

# the same SerialBoard factory as the emulator tests: connected, closed at teardown
from tests.device.conftest import serial_board  # noqa: F401

ROOT = Path(__file__).resolve().parents[2]
FIRMWARE = ROOT / "device" / "firmware"
HOST_BUILD = FIRMWARE / "build" / "host"
HOST_BIN = HOST_BUILD / "shieldcare-fw-host"
REPLY_TIMEOUT_S = 5.0


def make(*targets: str) -> subprocess.CompletedProcess[str]:
    """``make -C device/firmware <targets>`` (up to date: a no-op), its output captured."""
    return subprocess.run(
        ["make", "--no-print-directory", "-C", str(FIRMWARE), f"PYTHON={sys.executable}",
         *targets],
        capture_output=True, text=True, timeout=300, check=False,
    )


def missing(what: str) -> None:
    """A tool the firmware tests need is absent: a skip when pytest runs alone, a failure
    under `make test` (which installs the tools and sets SHIELDCARE_REQUIRE_FIRMWARE)."""
    if os.environ.get("SHIELDCARE_REQUIRE_FIRMWARE"):
        pytest.fail(f"SHIELDCARE_REQUIRE_FIRMWARE is set, but {what}")
    pytest.skip(what)


@pytest.fixture(scope="session")
def host_build() -> Path:
    """The host binaries, built (or found up to date); skipped only without a C compiler."""
    if shutil.which(os.environ.get("CC", "cc")) is None and shutil.which("gcc") is None:
        missing("no C compiler (cc/gcc): the firmware's host build cannot be made")
    done = make("host")
    assert done.returncode == 0, f"host build failed:\n{done.stdout}\n{done.stderr}"
    return HOST_BUILD


class HostFirmware:
    """One running host firmware: its pty path, and its stdin/stdout injection channel."""

    def __init__(self, proc: subprocess.Popen[str]) -> None:
        self.proc = proc
        self._lines: queue.Queue[str] = queue.Queue()
        self._cycles: queue.Queue[str] = queue.Queue()  #: "cycle ..." lines (watch)
        assert proc.stdout is not None
        first = proc.stdout.readline()
        assert first.startswith("PTY "), f"no pty announced: {first!r}"
        self.path = first.split(maxsplit=1)[1].strip()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            line = line.rstrip("\n")
            (self._cycles if line.startswith("cycle ") else self._lines).put(line)

    def _reply(self, prefix: str | tuple[str, ...]) -> str:
        while True:
            line = self._lines.get(timeout=REPLY_TIMEOUT_S)
            if line.startswith(prefix):
                return line

    def inject(self, line: str) -> None:
        """Send one injection command (``force 2 9.5``, ``clear``, …); waits for its ``ok``."""
        assert self.proc.stdin is not None
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()
        reply = self._reply(("ok ", "error "))
        assert reply == f"ok {line}", reply

    def stats(self) -> dict[str, int]:
        """The firmware's own counters and applied outputs (``stats`` command)."""
        assert self.proc.stdin is not None
        self.proc.stdin.write("stats\n")
        self.proc.stdin.flush()
        line = self._reply("stats ")
        return {k: int(v) for k, v in (kv.split("=") for kv in line.split()[1:])}

    def watch(self, on: bool) -> None:
        """Start/stop a ``cycle k=v ...`` line after every board cycle (``cycles()`` reads them)."""
        self.inject(f"watch {int(on)}")

    def cycles(self) -> list[dict[str, int]]:
        """Stop watching; the ``cycle`` lines printed since ``watch(True)``, each the state
        right after one board cycle: its SENSOR report and the outputs it drove."""
        self.watch(False)  # its "ok" comes after every cycle line printed before it
        out: list[dict[str, int]] = []
        while not self._cycles.empty():
            line = self._cycles.get_nowait()
            out.append({k: int(v) for k, v in (kv.split("=") for kv in line.split()[1:])})
        return out

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._reader.join(timeout=5)  # it reads to EOF: closing stdout under it would raise
        for stream in (self.proc.stdin, self.proc.stdout):
            if stream is not None:
                stream.close()


@pytest.fixture
def firmware(host_build: Path) -> Iterator[Callable[..., HostFirmware]]:
    """A factory: ``firmware(*args)`` starts the host firmware (``--watchdog-reset`` …)."""
    started: list[HostFirmware] = []

    def start(*args: str) -> HostFirmware:
        proc = subprocess.Popen(
            [str(host_build / "shieldcare-fw-host"), *args],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, bufsize=1,
        )
        fw = HostFirmware(proc)
        started.append(fw)
        return fw

    yield start
    for fw in started:
        fw.stop()
