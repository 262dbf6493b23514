"""The history of fitting sessions: list with filters, detail, samples (CSV/JSON), the report.

Everyone signed in reads (viewer). Samples are streamed a page of chunks at a time, so a long
session never sits in memory as text; ``max_points`` keeps every k-th sample (real samples,
evenly spaced) so that at most that many remain.
"""

from __future__ import annotations

import asyncio
import csv
import datetime as dt
import io
import json
from collections.abc import Iterator
from typing import Annotated, Any, Literal

import numpy as np
from fastapi import APIRouter, Path, Query, Request
from fastapi.responses import HTMLResponse, StreamingResponse

from backend.api.deps import Viewer
from backend.api.problems import Problem
from backend.control.params import Strategy
from backend.reports import session_report
from backend.storage import samples as codec
from backend.storage import sessions as repo
from backend.storage.db import Database
from backend.storage.models import OUTCOMES

router = APIRouter(tags=["history"])
SessionId = Annotated[int, Path(ge=1, le=2**31 - 1, description="the session's id")]
Outcome = Literal["fitted", "retracted", "aborted", "fault", "interrupted"]
assert set(Outcome.__args__) == set(OUTCOMES)  # type: ignore[attr-defined]


def _utc(value: dt.datetime | None) -> dt.datetime | None:
    if value is None:
        return None
    return value.replace(tzinfo=dt.UTC) if value.tzinfo is None else value.astimezone(dt.UTC)


@router.get("/sessions", summary="Fitting sessions, newest first, with filters")
async def list_sessions(
    request: Request,
    principal: Viewer,
    patient: Annotated[str | None, Query(min_length=1, max_length=64,
                                         description="the patient's identifier")] = None,
    since: Annotated[dt.datetime | None, Query(description="started at or after (ISO 8601; "
                                               "UTC if no offset)")] = None,
    until: Annotated[dt.datetime | None, Query(description="started at or before")] = None,
    outcome: Outcome | None = None,
    strategy: Strategy | None = None,
    training: Annotated[bool | None, Query(description="true: training, false: "
                                           "clinical")] = None,
    limit: Annotated[int, Query(ge=1, le=500)] = 50,
    offset: Annotated[int, Query(ge=0)] = 0,
) -> dict[str, Any]:
    since, until = _utc(since), _utc(until)
    if since is not None and until is not None and since > until:
        raise Problem(422, "since must not be after until",
                      errors=[{"field": "since", "message": "after until"}])
    rows, total = await asyncio.to_thread(
        repo.list_sessions, request.app.state.db, patient=patient, since=since, until=until,
        outcome=outcome, strategy=strategy.value if strategy else None, training=training,
        limit=limit, offset=offset)
    return {"sessions": rows, "total": total}


async def _session(request: Request, session_id: int) -> dict[str, Any]:
    found = await asyncio.to_thread(repo.get_session, request.app.state.db, session_id)
    if found is None:
        raise Problem(404, f"there is no session {session_id}")
    return found


@router.get("/sessions/{session_id}",
            summary="One session: parameters, limits, per-joint metrics, its events")
async def get_session(request: Request, session_id: SessionId, principal: Viewer) -> Any:
    return await _session(request, session_id)


def _selected(db: Database, session_id: int, stride: int) -> Iterator[codec.SampleBlock]:
    """The session's samples, every ``stride``-th of the whole session, page by page."""
    index = 0
    for block in repo.sample_blocks(db, session_id):
        k = len(block)
        if stride > 1:
            block = block.take(np.arange((-index) % stride, k, stride))
        index += k
        yield block


def csv_text(db: Database, session_id: int, t0: float, stride: int) -> Iterator[str]:
    """CSV lines: the header, then a row per (kept) sample."""
    yield ",".join(codec.HEADER) + "\n"
    for block in _selected(db, session_id, stride):
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerows(codec.rows(block, t0))
        yield buf.getvalue()


def json_text(db: Database, session_id: int, t0: float, stride: int) -> Iterator[str]:
    """``{"columns": [...], "rows": [[...], ...]}`` in pieces."""
    yield '{"columns":' + json.dumps(codec.HEADER) + ',"rows":['
    first = True
    for block in _selected(db, session_id, stride):
        rows = codec.rows(block, t0)
        if not rows:
            continue
        yield ("" if first else ",") + json.dumps(rows, separators=(",", ":"))[1:-1]
        first = False
    yield "]}"


@router.get("/sessions/{session_id}/samples",
            summary="The session's samples as CSV or JSON, downsampled on request",
            response_class=StreamingResponse,
            responses={200: {"content": {"text/csv": {}, "application/json": {}},
                             "description": "columns n,t_s,f1..f7,a1..a4,r1..r4,target_n,state,"
                             "joint; t_s in s since the session started"}})
async def get_samples(
    request: Request,
    session_id: SessionId,
    principal: Viewer,
    format: Literal["csv", "json"] = "csv",
    max_points: Annotated[int | None, Query(ge=2, le=10_000_000, description="at most this "
                                            "many rows (every k-th sample)")] = None,
) -> StreamingResponse:
    s = await _session(request, session_id)
    stride = codec.stride_for(int(s["sample_count"]), max_points)
    db = request.app.state.db
    t0 = float(s["loop_t0_s"])
    if format == "csv":
        return StreamingResponse(
            csv_text(db, session_id, t0, stride), media_type="text/csv; charset=utf-8",
            headers={"Content-Disposition": f'inline; filename="session-{session_id}.csv"'})
    return StreamingResponse(json_text(db, session_id, t0, stride),
                             media_type="application/json")


def _report(db: Database, session: dict[str, Any]) -> str:
    return session_report.render(session, repo.load_samples(db, int(session["id"])))


@router.get("/sessions/{session_id}/report", response_class=HTMLResponse,
            summary="The session's report: an HTML page that prints to PDF, needing no internet")
async def get_report(request: Request, session_id: SessionId, principal: Viewer) -> HTMLResponse:
    s = await _session(request, session_id)
    page = await asyncio.to_thread(_report, request.app.state.db, s)
    return HTMLResponse(page)
