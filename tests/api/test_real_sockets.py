"""The service on real sockets: a WebSocket client that never reads is dropped and slows
nobody; two operators commanding at once — exactly one wins, the other gets 409."""

from __future__ import annotations

import base64
import json
import os
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from urllib.parse import urlsplit

import pytest
import websockets.sync.client as ws_client

from tests.api.server import login, running_service


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    with running_service(Path(tmp_path_factory.mktemp("svc"))) as base:
        yield base


def _key(base: str, scope: str = "read") -> str:
    c, h = login(base)
    r = c.post("/api/v1/api-keys", json={"name": f"k{time.monotonic_ns()}", "scope": scope},
               headers=h)
    r.raise_for_status()
    return str(r.json()["secret"])


def _stalled_socket(base: str, key: str) -> socket.socket:
    """A WebSocket handshake on a raw socket with a tiny receive buffer; then never read."""
    u = urlsplit(base)
    s = socket.socket()
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    s.connect((u.hostname, u.port))
    nonce = base64.b64encode(os.urandom(16)).decode()
    s.sendall((
        "GET /api/v1/live?rate_hz=200&batch_ms=10 HTTP/1.1\r\n"
        f"Host: {u.netloc}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
        f"Sec-WebSocket-Key: {nonce}\r\nSec-WebSocket-Version: 13\r\n"
        f"Authorization: Bearer {key}\r\n\r\n"
    ).encode())
    head = s.recv(1024)
    assert head.startswith(b"HTTP/1.1 101"), head
    return s


def test_a_client_that_never_reads_is_dropped_and_slows_nobody(service: str) -> None:
    key = _key(service)
    stalled = [_stalled_socket(service, key) for _ in range(3)]
    got: list[int] = []
    with ws_client.connect(service.replace("http", "ws") + "/api/v1/live?rate_hz=200&batch_ms=50",
                           additional_headers={"Authorization": f"Bearer {key}"}) as ws:
        end = time.monotonic() + 8.0
        while time.monotonic() < end:
            msg = json.loads(ws.recv(timeout=5))
            if msg["type"] == "samples":
                got += [s["n"] for s in msg["samples"]]
    assert got == sorted(got) and len(set(got)) == len(got)
    span = got[-1] - got[0] + 1
    assert len(got) >= 0.95 * span, "the reading client lost samples"  # not decimated
    assert span > 1000  # the loop went on: > 5 s of 200 Hz cycles numbered
    end = time.monotonic() + 30.0
    while True:  # the server drops the stalled ones once their socket stops draining
        health = json.loads(login(service)[0].get("/api/v1/health").text)
        if health["live"]["dropped_slow"] >= len(stalled) or time.monotonic() > end:
            break
        time.sleep(0.5)
    assert health["live"]["dropped_slow"] >= len(stalled), health["live"]
    assert health["status"] == "ok", health
    for s in stalled:
        s.close()


def test_two_operators_at_once_exactly_one_wins(service: str) -> None:
    a, ha = login(service)
    b, hb = login(service)
    a.put("/api/v1/bed/hatch", json={"open": True}, headers=ha).raise_for_status()
    results: list[int] = []
    barrier = threading.Barrier(2)

    def go(c: object, h: dict[str, str]) -> None:
        barrier.wait()
        results.append(c.post("/api/v1/commands/raise", headers=h).status_code)  # type: ignore[attr-defined]

    threads = [threading.Thread(target=go, args=(a, ha)), threading.Thread(target=go, args=(b, hb))]
    for t in threads:
        t.start()
    for t in threads:
        t.join(10)
    assert sorted(results) == [200, 409], results
    r = a.post("/api/v1/commands/retract", headers=ha)
    assert r.status_code == 200, r.text
