"""A patient's history: soft delete (supervisor), export of all their data (supervisor), and the
trend of overshoot, RMSE and fit time across their sessions (viewer). The history stays after a
delete: export and trend still find a deleted patient."""

from __future__ import annotations

import asyncio
import datetime as dt
import json
from collections.abc import Iterator
from typing import Annotated, Any

from fastapi import APIRouter, Path, Query, Request, Response
from fastapi.responses import StreamingResponse

from backend.api.deps import Supervisor, Viewer, audit
from backend.api.problems import Problem
from backend.api.session_routes import json_text
from backend.storage import patients as patients_repo
from backend.storage import sessions as repo
from backend.storage.db import Database

router = APIRouter(tags=["patients"])
IdPath = Annotated[str, Path(min_length=1, max_length=64)]


async def _patient(request: Request, identifier: str) -> dict[str, Any]:
    found = await asyncio.to_thread(patients_repo.find_patient, request.app.state.db, identifier,
                                    include_deleted=True)
    if found is None:
        raise Problem(404, f"there is no patient {identifier!r}")
    return found


@router.delete("/patients/{identifier}", status_code=204,
               summary="Soft-delete a patient (supervisor): gone from the lists, history kept")
async def delete_patient(request: Request, identifier: IdPath, principal: Supervisor) -> Response:
    done = await asyncio.to_thread(patients_repo.delete_patient, request.app.state.db,
                                   identifier)
    if not done:
        raise Problem(404, f"there is no patient {identifier!r}")
    await asyncio.to_thread(audit, request, principal, "patient.delete",
                            {"identifier": identifier})
    return Response(status_code=204)


def export_text(db: Database, patient: dict[str, Any], samples: bool) -> Iterator[str]:
    """The export as JSON in pieces: the patient, then each session (oldest first) with its
    parameters, metrics, events and, with ``samples``, its samples."""
    yield ('{"exported_at":' + json.dumps(dt.datetime.now(dt.UTC).isoformat())
           + ',"patient":' + json.dumps(patient) + ',"sessions":[')
    for i, brief in enumerate(repo.sessions_of_patient(db, patient["identifier"])):
        full = repo.get_session(db, brief["id"])
        if full is None:
            continue
        text = json.dumps(full)
        if samples:
            yield ("," if i else "") + text[:-1] + ',"samples":'
            yield from json_text(db, full["id"], float(full["loop_t0_s"]), 1)
            yield "}"
        else:
            yield ("," if i else "") + text
    yield "]}"


@router.get("/patients/{identifier}/export",
            summary="All of one patient's data as JSON (supervisor); samples with ?samples=true",
            response_class=StreamingResponse,
            responses={200: {"content": {"application/json": {}}}})
async def export_patient(
    request: Request,
    identifier: IdPath,
    principal: Supervisor,
    samples: Annotated[bool, Query(description="include every session's samples")] = False,
) -> StreamingResponse:
    patient = await _patient(request, identifier)
    await asyncio.to_thread(audit, request, principal, "patient.export",
                            {"identifier": patient["identifier"], "samples": samples})
    name = f"patient-{patient['identifier']}.json"
    return StreamingResponse(export_text(request.app.state.db, patient, samples),
                             media_type="application/json",
                             headers={"Content-Disposition": f'attachment; filename="{name}"'})


@router.get("/patients/{identifier}/trend",
            summary="Overshoot, RMSE and fit time across the patient's sessions, oldest first")
async def patient_trend(request: Request, identifier: IdPath, principal: Viewer) -> Any:
    patient = await _patient(request, identifier)
    rows = await asyncio.to_thread(repo.trend, request.app.state.db, patient["identifier"])
    return {"patient": patient, "sessions": rows}
