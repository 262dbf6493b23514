"""``GET /health``: is the service well — for an operator and for a monitor (no auth)."""

from __future__ import annotations

import time
from typing import Any

from fastapi import APIRouter, Request

from backend.api.live_routes import STATS as LIVE_STATS
from backend.service.loop import ControlLoop
from backend.service.timing import GC_WATCH

router = APIRouter(tags=["health"])
_STARTED = time.monotonic()


@router.get("/health", summary="Service, board and control loop health (no sign-in)")
def health(request: Request) -> dict[str, Any]:
    """``status`` is ``ok``, or ``degraded`` with the reasons in ``problems``."""
    loop: ControlLoop | None = getattr(request.app.state, "loop", None)
    problems: list[str] = []
    board: dict[str, Any] = {"connected": False}
    loop_info: dict[str, Any] = {"running": False}
    state = None
    if loop is None:
        problems.append("the control loop has not started")
    else:
        snap = loop.snapshot
        state = snap.state
        info = loop.board_info
        link = loop.link
        board = {
            "connected": bool(link and link.connected),
            "kind": info.kind if info else None,
            "id": info.board_id if info else None,
            "firmware": info.firmware_version if info else None,
            "control_on": not snap.board_needs_ack,
            "link_losses": link.link_losses if link else 0,
        }
        runtime = getattr(request.app.state, "runtime", None)
        loop_info = {"running": loop.alive, "scheduling": loop.scheduling,
                     "threads_priority": getattr(runtime, "threads_priority", None),
                     **loop.timing.snapshot().as_dict(), **GC_WATCH.as_dict(),
                     "recent_misses": list(loop.timing.recent_misses)}
        if not loop.alive:
            problems.append(loop.error or "the control loop is not running")
        if not board["connected"]:
            problems.append("the control box is not connected")
        if snap.fault:
            problems.append(f"fault latched: {snap.fault['message']}")
    runtime = getattr(request.app.state, "runtime", None)
    recorder = runtime.recorder.stats() if runtime is not None else {"running": False}
    if runtime is not None and not recorder["running"]:
        problems.append("the session recorder is not running")
    if recorder.get("failing"):
        problems.append(f"the session recorder cannot write to the database "
                        f"({recorder['last_error']}); {recorder['samples_buffered']} samples "
                        "kept in memory")
    audit = getattr(request.app.state, "audit", None)
    audit_failures = getattr(audit, "failures", 0)
    if audit_failures:
        problems.append(f"{audit_failures} audit records could not be written")
    return {
        "status": "ok" if not problems else "degraded",
        "problems": problems,
        "version": request.app.version,
        "uptime_s": round(time.monotonic() - _STARTED, 1),
        "state": state,
        "board": board,
        "loop": loop_info,
        "board_kind_setting": request.app.state.settings.board,
        "live": dict(LIVE_STATS),
        "recorder": recorder,
    }
