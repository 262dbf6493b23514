"""The caregiver UI in a real headless Chromium (Debian's /usr/bin/chromium, never a downloaded
browser) driven by Playwright, against a real ``shieldcare serve`` on a free port with a fresh
data directory and no user yet. Screenshots of every page go to test-output/ui/ (git-ignored),
named in the test summary."""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import httpx
import pytest

from tests.api.server import free_port

ROOT = Path(__file__).resolve().parents[2]
DIST = ROOT / "frontend" / "dist"
CHROMIUM = Path("/usr/bin/chromium")
SHOTS = ROOT / "test-output" / "ui"
BIN = Path(sys.executable).parent
#: what the probe of this machine found keeps Chromium quiet on a closed network
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run",
                 "--disable-quic"]
ADMIN = ("ada", "ward seven admin pass")
STARTUP_STEADY_S = 1.5


@dataclass
class Service:
    """A running ``shieldcare serve``: its URL, data directory and port (restartable)."""

    base: str
    data: Path
    port: int
    proc: subprocess.Popen[bytes] | None = None

    def start(self) -> None:
        """Start it and wait until it is up and stowed, steadily (STARTUP_STEADY_S).

        On a loaded machine a fresh service can trip LOOP_OVERRUN in its first second (its
        start-up competes with the loop): that is the service's business (docs/UI.md,
        "Tests"), not the UI's, so such a start is retried, at most twice, and said so.
        """
        for attempt in range(3):
            state = self._start_once()
            if state == "stowed":
                return
            self.stop()
            print(f"tests/ui: the service started in {state!r} (attempt {attempt + 1}); "
                  "starting it again", file=sys.stderr)
        raise RuntimeError(f"the service started in {state!r} three times: "
                           f"{self.data / 'shieldcare.db'} (audit_events) says why")

    def _start_once(self) -> str:
        env = {**os.environ, "SHIELDCARE_DATA_DIR": str(self.data),
               "SHIELDCARE_FRONTEND_DIR": str(DIST)}
        log = (self.data / "serve.log").open("ab")
        self.proc = subprocess.Popen(
            [str(BIN / "shieldcare"), "serve", "--port", str(self.port), "--log-level",
             "warning"], env=env, stdout=log, stderr=log)
        end = time.monotonic() + 30
        up_at: float | None = None
        while True:
            state = None
            with contextlib.suppress(httpx.HTTPError, ValueError, KeyError):
                state = httpx.get(f"{self.base}/api/v1/health", timeout=1).json()["state"]
            now = time.monotonic()
            if state is not None and state != "stowed":
                return str(state)
            if state == "stowed":
                up_at = up_at or now
                if now - up_at >= STARTUP_STEADY_S:
                    return "stowed"
            if self.proc.poll() is not None or now > end:
                raise RuntimeError(f"the service did not start: {self.data / 'serve.log'}")
            time.sleep(0.1)

    def stop(self) -> None:
        if self.proc is None:
            return
        self.proc.terminate()
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(5)
        self.proc = None


@contextlib.contextmanager
def running(data: Path) -> Iterator[Service]:
    data.mkdir(parents=True, exist_ok=True)
    port = free_port()
    svc = Service(f"http://127.0.0.1:{port}", data, port)
    svc.start()
    try:
        yield svc
    finally:
        svc.stop()


def _check_prerequisites() -> None:
    if not (DIST / "index.html").is_file():
        pytest.fail(f"the UI is not built ({DIST} has no index.html): run `make test`, or "
                    "`npm ci && npm run build` in frontend/", pytrace=False)
    built = (DIST / "index.html").stat().st_mtime
    newer = [p for p in (DIST.parent / "src").rglob("*")
             if p.is_file() and p.stat().st_mtime > built]
    if newer:
        pytest.fail(f"the UI build is older than {newer[0]}: run `make ui` (make test does)",
                    pytrace=False)
    if not CHROMIUM.exists():
        pytest.fail(f"{CHROMIUM} is missing: `make test` installs it (apt-get install -y "
                    "chromium)", pytrace=False)


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Service]:
    """A fresh service with no user at all: the first start creates the admin."""
    _check_prerequisites()
    with running(tmp_path_factory.mktemp("ui-service") / "data") as svc:
        yield svc


@pytest.fixture(scope="session")
def browser() -> Iterator[object]:
    _check_prerequisites()
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS)
        try:
            yield b
        finally:
            b.close()


@pytest.fixture(scope="session")
def shots() -> Path:
    """Where the screenshots go (emptied once per run)."""
    shutil.rmtree(SHOTS, ignore_errors=True)
    SHOTS.mkdir(parents=True, exist_ok=True)
    return SHOTS


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter) -> None:
    if SHOTS.is_dir() and any(SHOTS.iterdir()):
        n = len(list(SHOTS.glob("*.png")))
        terminalreporter.write_line(f"UI screenshots ({n}): {SHOTS}")
