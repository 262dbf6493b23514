"""Commands to the shield: raise, fit, retract, E-STOP, reset; the state; the bed's hatch.

Each command goes to the control loop and is answered with the new state once the loop has
taken it. No answer in time → 503 and nothing was done; refused by the state machine → 409 with
the reason. Every command, accepted or not, is audited with who sent it. ``Idempotency-Key``
makes a retry safe (backend/api/idempotency.py).
"""

from __future__ import annotations

import asyncio
import hashlib
import json
import math
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Header, Request
from fastapi.responses import JSONResponse
from pydantic import BaseModel, ConfigDict, Field

from backend.api.deps import Caregiver, Principal, Supervisor, Viewer
from backend.api.problems import Problem
from backend.control.params import Strategy
from backend.control.safety import validate_target_force
from backend.service.loop import ControlLoop, Snapshot
from backend.service.requests import LoopReply, LoopRequest

router = APIRouter(tags=["shield"])
#: a command the loop took is answered within a few cycles; reset waits for the board
TAKEN_GRACE_S = 1.0

IdemKey = Annotated[
    str | None,
    Header(alias="Idempotency-Key", description="retry-safe key, 1–200 printable characters"),
]


class StateOut(BaseModel):
    """Where the shield is, in words and in fields."""

    state: str = Field(description="stowed, raising, raised, fitting, fitted, retracting, "
                       "lowering, fault or estop")
    step: str = Field(description="the current step in a caregiver's words")
    available: list[str] = Field(description="the commands allowed now")
    joint: int = Field(description="the joint being driven (1–4), 0 for none")
    joint_phase: list[str]
    strategy: str
    target_n: float
    patient: str | None
    hatch_open: bool
    training: dict[str, Any] | None = Field(
        None, description="the training run (scenario, virtual patient, speed); null in "
        "clinical use")
    fault: dict[str, Any] | None = Field(description="the latched fault: code, message, joint")
    board_connected: bool
    board_needs_ack: bool
    supply_kpa: float | None


class CommandOut(StateOut):
    """A command's answer: it was taken; the state after it."""

    command: str
    accepted: bool = True


class FitIn(BaseModel):
    """What to fit: the patient, the strategy and the target contact force."""

    model_config = ConfigDict(extra="forbid")

    patient: str | None = Field(None, min_length=1, max_length=64,
                                description="the patient's identifier (required, except in "
                                "training mode: then the virtual patient)")
    strategy: Strategy | None = Field(None, description="cic, avic or favic; default: settings")
    target_n: float = Field(6.0, ge=3.0, le=8.0, allow_inf_nan=False,
                            description="target contact force, N (3–8; at most the ceiling "
                            "allows, 6.5 N with the default 8 N ceiling)")


class HatchIn(BaseModel):
    """The bed's report of its hip hatch."""

    model_config = ConfigDict(extra="forbid")

    open: bool


class HatchOut(BaseModel):
    hatch_open: bool
    source: Literal["api", "board"]


def state_out(snap: Snapshot) -> dict[str, Any]:
    """The snapshot as the API shows it."""
    supply = snap.supply_kpa if math.isfinite(snap.supply_kpa) else None
    return {
        "state": snap.state, "step": snap.step, "available": list(snap.available),
        "joint": snap.joint, "joint_phase": list(snap.joint_phase), "strategy": snap.strategy,
        "target_n": snap.target_n, "patient": snap.patient, "hatch_open": snap.hatch_open,
        "training": snap.training,
        "fault": snap.fault, "board_connected": snap.board_connected,
        "board_needs_ack": snap.board_needs_ack, "supply_kpa": supply,
    }


def control_loop(request: Request) -> ControlLoop:
    loop: ControlLoop | None = getattr(request.app.state, "loop", None)
    if loop is None or not loop.alive:
        raise Problem(503, "the control loop is not running: " +
                      (loop.error if loop is not None and loop.error else "the service is "
                       "starting or stopping"))
    return loop


async def run_command(
    request: Request,
    principal: Principal,
    kind: str,
    args: dict[str, Any] | None = None,
    idem_key: str | None = None,
) -> JSONResponse:
    """Submit ``kind`` to the loop, wait for it, audit it, answer (with idempotency)."""
    cache = request.app.state.idempotency
    fingerprint = ""
    if idem_key is not None:
        cache.check_key(idem_key)
        fingerprint = hashlib.sha256(
            json.dumps([kind, args or {}], sort_keys=True, default=str).encode()
        ).hexdigest()
        kept = cache.begin(principal.actor, idem_key, fingerprint)
        if kept is not None:
            status, body = kept
            return JSONResponse(body, status_code=status, headers={"Idempotent-Replayed": "true"},
                                media_type="application/problem+json" if status >= 400 else None)
    try:
        status, body = await _submit(request, principal, kind, args or {})
    except Problem as exc:
        if idem_key is not None:
            if exc.status == 503:
                cache.abandon(principal.actor, idem_key)
            else:
                cache.finish(principal.actor, idem_key, exc.status, _problem_body(exc))
        raise
    if idem_key is not None:
        cache.finish(principal.actor, idem_key, status, body)
    return JSONResponse(body, status_code=status)


def _problem_body(exc: Problem) -> dict[str, Any]:
    return {"type": "about:blank", "title": exc.title, "status": exc.status,
            "detail": exc.detail, **exc.extra}


async def _submit(
    request: Request, principal: Principal, kind: str, args: dict[str, Any]
) -> tuple[int, dict[str, Any]]:
    loop = control_loop(request)
    settings = request.app.state.settings
    req = LoopRequest(kind, args, source=principal.actor, aio_loop=asyncio.get_running_loop())
    loop.submit(req)
    reply: LoopReply | None = await req.wait_async(settings.command_timeout_s)
    if reply is None and not req.cancel():
        reply = await req.wait_async(TAKEN_GRACE_S)  # taken: its answer is on the way
    audit = request.app.state.audit
    if reply is None:
        await asyncio.to_thread(audit.record, principal.actor, f"command.{kind}",
                                {"args": args, "outcome": "timeout"}, kind=principal.kind)
        raise Problem(503, "the control loop did not take the command in time; nothing was "
                      "done. Try again.", title="Control loop busy")
    await asyncio.to_thread(
        audit.record, principal.actor, f"command.{kind}",
        {"args": args, "outcome": "accepted" if reply.ok else "refused",
         "reason": reply.reason, "state": reply.state},
        kind=principal.kind,
    )
    if not reply.ok:
        raise Problem(409, reply.reason, state=reply.state, command=kind)
    body = {**state_out(loop.snapshot), "state": reply.state, "command": kind,
            "accepted": True, **reply.data}
    return 200, body


@router.get("/state", response_model=StateOut, summary="Where the shield is now")
def get_state(request: Request, principal: Viewer) -> dict[str, Any]:
    return state_out(control_loop(request).snapshot)


@router.post("/commands/raise", response_model=CommandOut, summary="Raise the shield",
             responses={409: {"description": "not possible now (the reason says why)"}})
async def cmd_raise(request: Request, principal: Caregiver, idem: IdemKey = None) -> JSONResponse:
    return await run_command(request, principal, "raise", None, idem)


@router.post("/commands/fit", response_model=CommandOut, summary="Fit the four joints")
async def cmd_fit(
    request: Request, body: FitIn, principal: Caregiver, idem: IdemKey = None
) -> JSONResponse:
    loop = control_loop(request)
    try:
        target = validate_target_force(body.target_n, loop.config.limits)
    except ValueError as exc:
        raise Problem(422, f"{exc} (with the {loop.config.limits.ceiling_n:g} N force "
                      "ceiling)") from None
    training = loop.snapshot.training
    args: dict[str, Any] = {"target_n": target}
    if training is not None:  # a virtual patient on the simulator: no clinical record
        args["patient"] = training["patient"]
        if body.strategy is None and training.get("strategy"):
            args["strategy"] = training["strategy"]
    else:
        if body.patient is None:
            raise Problem(422, "patient: choose the patient to fit", errors=[
                {"field": "patient", "message": "required"}])
        patient = await asyncio.to_thread(_find_patient, request, body.patient)
        args["patient"] = patient["identifier"]
        if patient.get("bmi") is not None:
            args["bmi"] = patient["bmi"]
    if body.strategy is not None:
        args["strategy"] = body.strategy.value
    return await run_command(request, principal, "fit", args, idem)


def _find_patient(request: Request, identifier: str) -> dict[str, Any]:
    from backend.storage.patients import find_patient

    found = find_patient(request.app.state.db, identifier)
    if found is None:
        raise Problem(404, f"there is no patient {identifier!r}: add the patient first",
                      title="Unknown patient")
    return found


@router.post("/commands/retract", response_model=CommandOut, summary="Retract and lower")
async def cmd_retract(
    request: Request, principal: Caregiver, idem: IdemKey = None
) -> JSONResponse:
    return await run_command(request, principal, "retract", None, idem)


@router.post("/commands/estop", response_model=CommandOut,
             summary="Emergency stop (every signed-in role; no confirmation)")
async def cmd_estop(request: Request, principal: Viewer, idem: IdemKey = None) -> JSONResponse:
    return await run_command(request, principal, "estop", None, idem)


@router.post("/commands/reset", response_model=CommandOut,
             summary="Reset a latched fault or E-STOP (supervisor): releases and lowers")
async def cmd_reset(request: Request, principal: Supervisor, idem: IdemKey = None) -> JSONResponse:
    return await run_command(request, principal, "reset", None, idem)


@router.get("/bed/hatch", response_model=HatchOut, summary="The bed's hip hatch as last known")
def get_hatch(request: Request, principal: Viewer) -> dict[str, Any]:
    loop = control_loop(request)
    return {"hatch_open": loop.snapshot.hatch_open, "source": loop.config.hatch_source}


@router.put("/bed/hatch", response_model=HatchOut, summary="The bed reports its hip hatch")
async def put_hatch(request: Request, body: HatchIn, principal: Caregiver) -> dict[str, Any]:
    loop = control_loop(request)
    if loop.config.hatch_source != "api":
        raise Problem(409, "the hatch is read from the control box's input on this bed; it "
                      "cannot be set through the API")
    await _submit(request, principal, "hatch", {"open": body.open})
    return {"hatch_open": body.open, "source": "api"}


__all__ = ["FitIn", "router", "run_command", "state_out"]

