"""A real ``shieldcare serve`` in a subprocess on a free port, for the tests that need real
sockets (a WebSocket client that never reads; concurrent operators)."""

from __future__ import annotations

import contextlib
import os
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import httpx

BIN = Path(sys.executable).parent
PASSWORD = "server test password 1"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextlib.contextmanager
def running_service(data: Path) -> Iterator[str]:
    """Start the service (with an admin ``admin``/PASSWORD) and yield its base URL."""
    with service_process(data) as (base, _proc):
        yield base


@contextlib.contextmanager
def service_process(
    data: Path, *, add_admin: bool = True
) -> Iterator[tuple[str, subprocess.Popen[bytes]]]:
    """Start the service on ``data`` (adding the admin ``admin``/PASSWORD unless told not to:
    a restart on the same data directory) and yield its base URL and its process, which the
    test may kill; stopped at the end if it still runs."""
    env = {**os.environ, "SHIELDCARE_DATA_DIR": str(data), "SHIELDCARE_FRONTEND_DIR":
           str(data / "no-ui")}
    shieldcare = str(BIN / "shieldcare")
    if add_admin:
        subprocess.run([shieldcare, "user", "add", "admin", "--role", "admin"],
                       input=(PASSWORD + "\n").encode(), env=env, check=True,
                       stdout=subprocess.DEVNULL)
    port = free_port()
    proc = subprocess.Popen([shieldcare, "serve", "--port", str(port), "--log-level", "warning"],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    base = f"http://127.0.0.1:{port}"
    try:
        end = time.monotonic() + 30
        while True:
            with contextlib.suppress(httpx.HTTPError):
                if httpx.get(f"{base}/api/v1/health", timeout=1).json()["state"] == "stowed":
                    break
            if proc.poll() is not None or time.monotonic() > end:
                raise RuntimeError("the service did not start")
            time.sleep(0.1)
        yield base, proc
    finally:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(5)


def login(base: str) -> tuple[httpx.Client, dict[str, str]]:
    """A client signed in as the admin, and the CSRF header to send."""
    c = httpx.Client(base_url=base, timeout=10)
    r = c.post("/api/v1/auth/login", json={"name": "admin", "password": PASSWORD})
    r.raise_for_status()
    return c, {"X-CSRF-Token": r.json()["csrf_token"]}
