"""The event stream the bed controller waits on — raised, fitted, retracted, fault — without
polling: Server-Sent Events (``GET /events``) or one long-poll (``GET /events/next``).

Events are numbered; ``since`` (or the SSE ``Last-Event-ID`` header) resumes after a number, so
a controller that reconnects misses nothing still in the ring (the last 2048 events).
"""

from __future__ import annotations

import asyncio
import json
import math
from collections.abc import AsyncIterator
from typing import Annotated, Any

from fastapi import APIRouter, Header, Query, Request, Response
from fastapi.responses import StreamingResponse

from backend.api.command_routes import control_loop
from backend.api.deps import Viewer
from backend.api.problems import Problem
from backend.service.loop import LoopEvent

router = APIRouter(tags=["events"])
POLL_S = 0.02  #: how often the server looks for new events (the client does not poll)
KEEPALIVE_S = 15.0
BED_KINDS = ("raised", "fitted", "retracted", "fault")
KINDS = (*BED_KINDS, "state", "trip", "sequencer", "board", "command", "refused", "hatch", "loop",
         "session_start", "session_end", "training", "scenario")


def event_dict(ev: LoopEvent) -> dict[str, Any]:
    """An event as JSON."""
    data = {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
            for k, v in ev.data.items()}
    return {"id": ev.n, "t_s": ev.t_s, "time": ev.wall, "kind": ev.kind, "state": ev.state,
            "source": ev.source, "message": ev.message, "data": data}


def _kinds(kinds: str | None) -> frozenset[str] | None:
    if not kinds:
        return None
    wanted = frozenset(k.strip() for k in kinds.split(",") if k.strip())
    unknown = sorted(wanted - set(KINDS))
    if unknown:
        raise Problem(422, f"unknown event kinds: {', '.join(unknown)} (known: {', '.join(KINDS)})")
    return wanted


KindsQ = Annotated[str | None, Query(max_length=200, description="comma-separated kinds; "
                                     "default all. The bed's: raised,fitted,retracted,fault")]
SinceQ = Annotated[int | None, Query(ge=-1, description="resume after this event id")]


def _start(request: Request, since: int | None) -> int:
    head = control_loop(request).events.head
    return head if since is None else min(since + 1, head)


@router.get("/events", summary="Server-Sent Events: the shield's events as they happen",
            response_class=StreamingResponse,
            responses={200: {"content": {"text/event-stream": {}}}})
async def events(
    request: Request,
    principal: Viewer,
    kinds: KindsQ = None,
    since: SinceQ = None,
    last_event_id: Annotated[str | None, Header(alias="Last-Event-ID", max_length=20)] = None,
) -> StreamingResponse:
    wanted = _kinds(kinds)
    if since is None and last_event_id is not None and last_event_id.strip().isdigit():
        since = int(last_event_id)
    cursor = _start(request, since)
    ring = control_loop(request).events

    async def stream() -> AsyncIterator[bytes]:
        nonlocal cursor
        yield b"retry: 1000\n\n"
        quiet = 0.0
        while not await request.is_disconnected():
            items, cursor, lost = ring.read(cursor)
            if lost:
                yield f"event: lost\ndata: {json.dumps({'lost': lost})}\n\n".encode()
            for ev in items:
                if wanted is None or ev.kind in wanted:
                    body = json.dumps(event_dict(ev))
                    yield f"id: {ev.n}\nevent: {ev.kind}\ndata: {body}\n\n".encode()
                    quiet = 0.0
            await asyncio.sleep(POLL_S)
            quiet += POLL_S
            if quiet >= KEEPALIVE_S:
                quiet = 0.0
                yield b": keepalive\n\n"

    return StreamingResponse(stream(), media_type="text/event-stream",
                             headers={"Cache-Control": "no-store", "X-Accel-Buffering": "no"})


@router.get("/events/next", summary="Wait for the next event (long poll); 204 on timeout",
            responses={204: {"description": "no such event within timeout_s"}})
async def next_event(
    request: Request,
    principal: Viewer,
    kinds: KindsQ = None,
    since: SinceQ = None,
    timeout_s: Annotated[float, Query(gt=0, le=300, allow_inf_nan=False)] = 30.0,
) -> Any:
    wanted = _kinds(kinds)
    cursor = _start(request, since)
    ring = control_loop(request).events
    deadline = asyncio.get_running_loop().time() + timeout_s
    while True:
        items, cursor, _ = ring.read(cursor)
        for ev in items:
            if wanted is None or ev.kind in wanted:
                return event_dict(ev)
        if asyncio.get_running_loop().time() >= deadline or await request.is_disconnected():
            return Response(status_code=204)
        await asyncio.sleep(POLL_S)


@router.get("/events/recent", summary="The most recent events, oldest first")
def recent(
    request: Request,
    principal: Viewer,
    kinds: KindsQ = None,
    limit: Annotated[int, Query(ge=1, le=2000)] = 100,
) -> list[dict[str, Any]]:
    wanted = _kinds(kinds)
    ring = control_loop(request).events
    items, _, _ = ring.read(max(ring.head - ring.capacity, 0))
    chosen = [event_dict(e) for e in items if wanted is None or e.kind in wanted]
    return chosen[-limit:]
