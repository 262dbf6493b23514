"""Patients: everyone signed in reads and searches; a supervisor adds and edits (issue 4's roles).
Soft delete, export and trend: backend/api/history_routes.py."""

from __future__ import annotations

import asyncio
from typing import Annotated, Any

from fastapi import APIRouter, Path, Query, Request
from pydantic import BaseModel, ConfigDict, Field

from backend.api.deps import Supervisor, Viewer, audit
from backend.api.problems import Problem
from backend.storage import patients as repo

router = APIRouter(tags=["patients"])
IdPath = Annotated[str, Path(min_length=1, max_length=64)]


class PatientIn(BaseModel):
    """A new patient."""

    model_config = ConfigDict(extra="forbid", str_strip_whitespace=True)

    identifier: str = Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9._-]+$",
                            description="the ward's id: letters, digits, . _ -")
    name: str = Field(min_length=1, max_length=200)
    bed: str | None = Field(None, max_length=64)
    height_cm: float | None = Field(None, ge=50, le=250, allow_inf_nan=False)
    weight_kg: float | None = Field(None, ge=10, le=400, allow_inf_nan=False)
    notes: str | None = Field(None, max_length=4000)
    target_n: float | None = Field(None, ge=3, le=8, allow_inf_nan=False,
                                   description="preferred target contact force, N")


class PatientPatch(BaseModel):
    """Fields to change."""

    model_config = ConfigDict(extra="forbid", str_strip_whitespace=True)

    name: str | None = Field(None, min_length=1, max_length=200)
    bed: str | None = Field(None, max_length=64)
    height_cm: float | None = Field(None, ge=50, le=250, allow_inf_nan=False)
    weight_kg: float | None = Field(None, ge=10, le=400, allow_inf_nan=False)
    notes: str | None = Field(None, max_length=4000)
    target_n: float | None = Field(None, ge=3, le=8, allow_inf_nan=False)


@router.get("/patients", summary="Patients by identifier; search with q")
async def list_patients(
    request: Request,
    principal: Viewer,
    limit: Annotated[int, Query(ge=1, le=1000)] = 100,
    offset: Annotated[int, Query(ge=0)] = 0,
    q: Annotated[str | None, Query(max_length=200, description="text in the identifier, "
                                   "name or bed (case ignored)")] = None,
    include_deleted: Annotated[bool, Query(description="also soft-deleted patients")] = False,
) -> list[dict[str, Any]]:
    return await asyncio.to_thread(repo.list_patients, request.app.state.db, limit=limit,
                                   offset=offset, q=(q or "").strip() or None,
                                   include_deleted=include_deleted)


@router.post("/patients", status_code=201, summary="Add a patient (supervisor)")
async def create_patient(request: Request, body: PatientIn, principal: Supervisor) -> Any:
    try:
        p = await asyncio.to_thread(repo.create_patient, request.app.state.db, body.model_dump())
    except repo.DuplicatePatient as exc:
        raise Problem(409, str(exc)) from None
    await asyncio.to_thread(audit, request, principal, "patient.create",
                            {"identifier": p["identifier"]})
    return p


@router.get("/patients/{identifier}", summary="One patient")
async def get_patient(request: Request, identifier: IdPath, principal: Viewer) -> Any:
    p = await asyncio.to_thread(repo.find_patient, request.app.state.db, identifier)
    if p is None:
        raise Problem(404, f"there is no patient {identifier!r}")
    return p


@router.patch("/patients/{identifier}", summary="Change a patient (supervisor)")
async def patch_patient(
    request: Request, identifier: IdPath, body: PatientPatch, principal: Supervisor
) -> Any:
    changes = body.model_dump(exclude_unset=True)
    if not changes:
        raise Problem(422, "nothing to change")
    p = await asyncio.to_thread(repo.update_patient, request.app.state.db, identifier, changes)
    if p is None:
        raise Problem(404, f"there is no patient {identifier!r}")
    await asyncio.to_thread(audit, request, principal, "patient.update",
                            {"identifier": identifier, "fields": sorted(changes)})
    return p
