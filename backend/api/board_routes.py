"""``GET /board``: who the control box is and how its link is doing."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from fastapi import APIRouter, Request

from backend.api.command_routes import control_loop
from backend.api.deps import Viewer

router = APIRouter(tags=["board"])


def _finite(d: dict[str, Any]) -> dict[str, Any]:
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()}


@router.get("/board", summary="Board identity and link statistics")
def board(request: Request, principal: Viewer) -> dict[str, Any]:
    loop = control_loop(request)
    info = loop.board_info
    link = loop.link
    identity = None
    if info is not None:
        identity = {**dataclasses.asdict(info), "firmware": info.firmware_version}
    return {
        "identity": identity,
        "link": _finite(dataclasses.asdict(link)) if link is not None else None,
        "status_bits": loop.snapshot.board_status,
        "fault_bits": loop.snapshot.board_faults,
    }
