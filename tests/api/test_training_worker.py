"""The comparison worker of ``POST /training/compare`` never outlives the service.

It once did: forked from the service, it kept the service's listening socket and ignored
SIGTERM (uvicorn's handler), so after the service stopped, however it stopped, an orphan held
the port and a restarted service could not bind it. Real ``shieldcare serve`` processes here.
"""

from __future__ import annotations

import os
import signal
import socket
import sys
import time
from pathlib import Path

import httpx
import pytest

from tests.api.server import login, service_process

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="reads /proc; PR_SET_PDEATHSIG")
COMPARE = {"patient": "person2", "hold_s": 0.5}
#: a comparison starts a fresh worker process (~2 s here); as the UI, wait longer than login's 10 s
COMPARE_TIMEOUT_S = 60.0


def compare(c: httpx.Client, csrf: dict[str, str]) -> httpx.Response:
    return c.post("/api/v1/training/compare", json=COMPARE, headers=csrf,
                  timeout=COMPARE_TIMEOUT_S)


def _children(pid: int) -> list[int]:
    """Processes whose parent is ``pid`` (from /proc)."""
    out = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as f:
                # the command may hold spaces: the parent pid is the 2nd field after ")"
                fields = f.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(entry))
    return out


def _gone(pids: list[int], timeout_s: float) -> list[int]:
    """The pids still running after ``timeout_s`` (zombies count as gone)."""
    end = time.monotonic() + timeout_s
    alive = pids
    while time.monotonic() < end:
        alive = []
        for pid in pids:
            try:
                with open(f"/proc/{pid}/stat") as f:
                    state = f.read().rsplit(")", 1)[1].split()[0]
            except OSError:
                continue
            if state != "Z":
                alive.append(pid)
        if not alive:
            return []
        time.sleep(0.1)
    return alive


@pytest.mark.parametrize("stop", [signal.SIGTERM, signal.SIGKILL], ids=["sigterm", "sigkill"])
def test_the_comparison_worker_dies_with_the_service(tmp_path: Path, stop: signal.Signals) -> None:
    with service_process(tmp_path / "data") as (base, proc):
        c, csrf = login(base)
        try:
            r = compare(c, csrf)
        finally:
            c.close()
        assert r.status_code == 200, r.text
        workers = _children(proc.pid)
        assert workers, "the comparison ran in no worker process"
        port = int(base.rsplit(":", 1)[1])
        proc.send_signal(stop)
        proc.wait(15)
    left = _gone(workers, 10.0)
    for pid in left:  # do not leave them to the next test either
        os.kill(pid, signal.SIGKILL)
    assert not left, f"worker processes outlived the service: {left}"
    # what a person restarting the service needs: its port is free again
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind(("127.0.0.1", port))
        s.listen(1)


def test_a_dead_worker_is_replaced_on_the_next_comparison(tmp_path: Path) -> None:
    with service_process(tmp_path / "data") as (base, proc):
        c, csrf = login(base)
        try:
            assert compare(c, csrf).status_code == 200
            workers = [pid for pid in _children(proc.pid)
                       if b"spawn_main" in Path(f"/proc/{pid}/cmdline").read_bytes()]
            assert len(workers) == 1, workers
            os.kill(workers[0], signal.SIGKILL)  # out of memory, say
            assert not _gone(workers, 5.0)
            r = compare(c, csrf)
            assert r.status_code == 200, r.text
            assert [x["strategy"] for x in r.json()["runs"]] == ["cic", "avic", "favic"]
            assert proc.poll() is None  # the service itself never noticed
        finally:
            c.close()
