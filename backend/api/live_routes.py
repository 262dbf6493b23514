"""``WS /live``: every sample and the state events, in batches, at the rate the client asks.

Connect to ``/api/v1/live?rate_hz=50&batch_ms=100`` signed in (the session cookie, from the
same origin) or with an API key (``Authorization: Bearer sk_…`` or ``X-API-Key``). The server
sends JSON text messages:

* ``{"type": "hello", "rate_hz", "batch_ms", "state": {…}}`` once;
* ``{"type": "samples", "samples": [{"n", "t", "f": [7 N], "a": [4 deg], "r": [4 deg],
  "target", "state", "joint", "faults", "status"}…], "lost": k}`` every ``batch_ms``; ``f``
  entries are null where a sensor gives no valid reading; ``lost`` counts samples this client
  missed because it fell behind (it is decimated, never waited for);
* ``{"type": "event", …}`` for every loop event (state, fault, trip, sequencer, bed events).

The client may send ``{"rate_hz": x}`` and/or ``{"batch_ms": y}`` at any time. A client whose
socket does not drain for ``SEND_TIMEOUT_S`` is dropped (close code 1013); it never slows the
loop or the other clients: each reads the loop's ring buffers on its own cursor.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
from collections import OrderedDict
from typing import Any
from urllib.parse import urlsplit

from fastapi import APIRouter, WebSocket, WebSocketDisconnect

from backend.api.command_routes import state_out
from backend.api.deps import SESSION_COOKIE, Principal
from backend.api.event_routes import event_dict
from backend.auth import tokens
from backend.auth.roles import SCOPE_ROLES, Role
from backend.service.loop import ControlLoop, Sample

router = APIRouter(tags=["live"])
FULL_RATE_HZ = 200.0
SEND_TIMEOUT_S = 2.0
MAX_CLIENT_MSG = 4096
MAX_BAD_MSGS = 10
_CACHE_MAX = 4096
_encoded: OrderedDict[int, str] = OrderedDict()  # sample number → JSON, shared by all clients
#: live clients now, and since start: dropped for not reading, samples lost to slow readers
STATS = {"clients": 0, "dropped_slow": 0, "samples_lost": 0}


def _num(x: float) -> float | None:
    return x if x == x and not math.isinf(x) else None


def encode_sample(s: Sample) -> str:
    """A sample as JSON text (cached: every client at any rate shares the encoding)."""
    hit = _encoded.get(s.n)
    if hit is not None:
        return hit
    text = json.dumps({
        "n": s.n, "t": s.t_s, "f": [_num(x) for x in s.force_n],
        "a": [_num(x) for x in s.angle_deg], "r": [_num(x) for x in s.cmd_deg],
        "target": s.target_n, "state": s.state, "joint": s.joint, "faults": s.faults,
        "status": s.status,
    }, separators=(",", ":"))
    _encoded[s.n] = text
    while len(_encoded) > _CACHE_MAX:
        _encoded.popitem(last=False)
    return text


def _same_origin(ws: WebSocket) -> bool:
    origin = ws.headers.get("origin")
    if origin is None:
        return True  # not a browser
    return urlsplit(origin).netloc == ws.headers.get("host", "")


def ws_principal(ws: WebSocket) -> Principal | None:
    """The caller of a WebSocket, or None (the socket is then closed with 1008)."""
    db = ws.app.state.db
    auth = ws.headers.get("authorization", "")
    secret = auth[7:].strip() if auth.lower().startswith("bearer ") else ws.headers.get(
        "x-api-key")
    with db.session() as s:
        if secret:
            key = tokens.lookup_api_key(s, secret)
            if key is None:
                return None
            return Principal("api_key", key.id, key.name, SCOPE_ROLES[key.scope])
        cookie = ws.cookies.get(SESSION_COOKIE)
        if not cookie or not _same_origin(ws):
            return None
        found = tokens.lookup_session(s, cookie)
        if found is None:
            return None
        session, user = found
        return Principal("user", user.id, user.name, Role.parse(user.role), session.id)


def _rate(value: Any, default: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        return default
    return min(max(v, 1.0), FULL_RATE_HZ) if math.isfinite(v) else default


def _batch(value: Any, default: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        return default
    return min(max(v, 10.0), 1000.0) if math.isfinite(v) else default


class _Client:
    def __init__(self, rate_hz: float, batch_ms: float) -> None:
        self.rate_hz = rate_hz
        self.batch_ms = batch_ms
        self.lost = 0
        self.bad = 0


@router.websocket("/live")
async def live(ws: WebSocket) -> None:
    loop: ControlLoop | None = getattr(ws.app.state, "loop", None)
    principal = await asyncio.to_thread(ws_principal, ws)
    if principal is None or loop is None:
        await ws.close(code=1008, reason="sign in or send an API key")
        return
    q = ws.query_params
    client = _Client(_rate(q.get("rate_hz"), 50.0), _batch(q.get("batch_ms"), 100.0))
    await ws.accept()
    STATS["clients"] += 1
    await ws.send_text(json.dumps({
        "type": "hello", "rate_hz": client.rate_hz, "batch_ms": client.batch_ms,
        "state": state_out(loop.snapshot), "user": principal.actor,
    }))
    sender = asyncio.create_task(_send_forever(ws, loop, client))
    receiver = asyncio.create_task(_receive_forever(ws, client))
    try:
        # whichever ends first (the client left, or it was dropped) ends the other
        await asyncio.wait({sender, receiver}, return_when=asyncio.FIRST_COMPLETED)
    finally:
        STATS["clients"] -= 1
        for task in (sender, receiver):
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError, WebSocketDisconnect, Exception):
                await task


async def _receive_forever(ws: WebSocket, client: _Client) -> None:
    while True:
        try:
            msg = await ws.receive()
        except (WebSocketDisconnect, RuntimeError):
            return
        if msg["type"] == "websocket.disconnect":
            return
        text = msg.get("text")
        if text is None or len(text) > MAX_CLIENT_MSG:
            reason = "send JSON text messages of at most 4096 characters"
            client.bad += 1
        else:
            reason = _apply(client, text)
        if reason:
            if client.bad >= MAX_BAD_MSGS:
                await ws.close(code=1003, reason="too many unreadable messages")
                return
            await ws.send_text(json.dumps({"type": "error", "detail": reason}))


def _apply(client: _Client, text: str) -> str:
    try:
        data = json.loads(text)
    except ValueError:
        client.bad += 1
        return "not JSON: send {\"rate_hz\": 1–200} or {\"batch_ms\": 10–1000}"
    if not isinstance(data, dict) or not set(data) <= {"rate_hz", "batch_ms"} or not data:
        client.bad += 1
        return "unknown message: send {\"rate_hz\": 1–200} and/or {\"batch_ms\": 10–1000}"
    if "rate_hz" in data:
        client.rate_hz = _rate(data["rate_hz"], client.rate_hz)
    if "batch_ms" in data:
        client.batch_ms = _batch(data["batch_ms"], client.batch_ms)
    return ""


async def _send_forever(ws: WebSocket, loop: ControlLoop, client: _Client) -> None:
    s_cursor = loop.samples.head
    e_cursor = loop.events.head
    acc = 0.0  # decimation phase: keep a sample each time it passes 1
    try:
        while True:
            await asyncio.sleep(client.batch_ms / 1000.0)
            events, e_cursor, _ = loop.events.read(e_cursor)
            for ev in events:
                await _send(ws, json.dumps({"type": "event", **event_dict(ev)}))
            samples, s_cursor, lost = loop.samples.read(s_cursor)
            client.lost += lost
            STATS["samples_lost"] += lost
            step = client.rate_hz / FULL_RATE_HZ
            chosen = []
            for s in samples:
                acc += step
                if acc >= 1.0 - 1e-9:
                    acc -= 1.0
                    chosen.append(encode_sample(s))
            if chosen or lost:
                body = ",".join(chosen)
                await _send(ws, f'{{"type":"samples","lost":{lost},"samples":[{body}]}}')
    except TimeoutError:
        STATS["dropped_slow"] += 1
        with contextlib.suppress(Exception):  # its socket is full: the close may not drain
            await asyncio.wait_for(
                ws.close(code=1013, reason="the client does not read fast enough"), 1.0)
    except (WebSocketDisconnect, RuntimeError):
        return


async def _send(ws: WebSocket, text: str) -> None:
    await asyncio.wait_for(ws.send_text(text), SEND_TIMEOUT_S)


__all__ = ["encode_sample", "router", "ws_principal"]
