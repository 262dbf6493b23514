"""Training on the simulator (issue 7): mode, scenarios, debrief, strategy comparison.

``POST /training/start`` puts the simulator in training mode (a virtual patient — one of the
paper's ten or a custom body — a scenario, a strategy, a speed); from then on every fit is a
training session (flagged, never clinical) and the scenario's faults fire at their scripted
times. ``GET /training/debrief`` says what happened, when, how fast the trainee reacted and what
the safety supervisor did. ``POST /training/compare`` runs CIC, AVIC and FAVIC on one patient
offline — in a separate, low-priority process, so the control loop is never slowed — and
returns the curves and the metric table (the paper's Fig. 7 and 8).
"""

from __future__ import annotations

import asyncio
import ctypes
import multiprocessing
import os
import signal
import sys
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Literal

from fastapi import APIRouter, FastAPI, Request
from pydantic import BaseModel, ConfigDict, Field

from backend.api.command_routes import _submit, control_loop
from backend.api.deps import Caregiver, Viewer
from backend.api.problems import Problem
from backend.control.params import Strategy
from backend.service.debrief import debrief
from backend.service.training import SCENARIOS, SPEEDS, custom_patient
from device.sim.patients import TABLE2_PATIENTS, VirtualPatient, get_patient

router = APIRouter(tags=["training"])


class CustomBody(BaseModel):
    """A custom virtual body."""

    model_config = ConfigDict(extra="forbid")

    bmi: float = Field(ge=15, le=45, allow_inf_nan=False)
    stiffness_scale: float = Field(1.0, ge=0.3, le=3.0, allow_inf_nan=False,
                                   description="tissue stiffness × the default")
    breathing_mm: float = Field(0.015, ge=0, le=0.5, allow_inf_nan=False)
    asymmetry_deg: float = Field(0.03, ge=-1, le=1, allow_inf_nan=False,
                                 description="how much later the right sensor touches")


class TrainingIn(BaseModel):
    """What to train on."""

    model_config = ConfigDict(extra="forbid")

    patient: str | None = Field(None, description="person1 … person10 (Table 2)")
    custom: CustomBody | None = None
    scenario: str = Field("normal", max_length=40)
    strategy: Strategy | None = None
    speed: Literal[1, 2, 4] = Field(1, description="1 real time, 2 or 4 faster")


class CompareIn(BaseModel):
    """The strategies on one patient."""

    model_config = ConfigDict(extra="forbid")

    patient: str | None = "person1"
    custom: CustomBody | None = None
    target_n: float = Field(6.0, ge=3.0, le=6.5, allow_inf_nan=False)
    strategies: list[Strategy] = Field(
        default_factory=lambda: [Strategy.CIC, Strategy.AVIC, Strategy.FAVIC],
        min_length=1, max_length=4)
    hold_s: float = Field(3.0, ge=0, le=20, allow_inf_nan=False)


def _patient(name: str | None, custom: CustomBody | None) -> VirtualPatient:
    if custom is not None and name is not None and name != "person1":
        raise Problem(422, "give either a patient (person1 … person10) or a custom body")
    if custom is not None:
        return custom_patient(custom.bmi, custom.stiffness_scale, custom.breathing_mm,
                              custom.asymmetry_deg)
    try:
        return get_patient(name or "person1")
    except KeyError as exc:
        raise Problem(422, str(exc.args[0])) from None


@router.get("/training/scenarios", summary="The training scenarios and virtual patients")
def scenarios(principal: Viewer) -> dict[str, Any]:
    return {
        "scenarios": [{"id": s.id, "title": s.title, "description": s.description,
                       "faults": [{"after": st.anchor, "delay_s": st.delay_s, "what": st.text}
                                  for st in s.steps]} for s in SCENARIOS.values()],
        "patients": [{"id": p.id, "label": p.label, "bmi": p.bmi, "sex": p.sex, "age": p.age}
                     for p in TABLE2_PATIENTS],
        "speeds": list(SPEEDS),
    }


@router.get("/training", summary="The training run in progress (active false: clinical use)")
def current(request: Request, principal: Viewer) -> dict[str, Any]:
    info = control_loop(request).snapshot.training
    return {"active": info is not None, **(info or {})}


@router.post("/training/start", summary="Enter training mode (only while stowed, simulator)")
async def start(request: Request, body: TrainingIn, principal: Caregiver) -> dict[str, Any]:
    if body.scenario not in SCENARIOS:
        raise Problem(422, f"unknown scenario {body.scenario!r}; known: "
                      f"{', '.join(SCENARIOS)}")
    patient = _patient(body.patient, body.custom)
    args = {"action": "start", "scenario": SCENARIOS[body.scenario], "patient": patient,
            "speed": float(body.speed), "strategy": body.strategy.value if body.strategy
            else None}
    _, out = await _submit(request, principal, "training", args)
    return {"active": True, **out["training"]}


@router.post("/training/stop", summary="Leave training mode (only while stowed)")
async def stop(request: Request, principal: Caregiver) -> dict[str, Any]:
    await _submit(request, principal, "training", {"action": "stop"})
    return {"active": False}


@router.post("/training/repair", summary="Fix what the scenario broke (any state)")
async def repair(request: Request, principal: Caregiver) -> dict[str, Any]:
    _, out = await _submit(request, principal, "training", {"action": "repair"})
    return {"active": True, **out["training"]}


@router.get("/training/debrief", summary="What happened in the current or last training run")
def get_debrief(request: Request, principal: Viewer) -> dict[str, Any]:
    ring = control_loop(request).events
    events, _, _ = ring.read(max(ring.head - ring.capacity, 0))
    starts = [i for i, e in enumerate(events) if e.kind == "training" and e.data.get("active")]
    if not starts:
        raise Problem(404, "no training run yet: start one with POST /training/start")
    run = events[starts[-1]:]
    end = next((i for i, e in enumerate(run[1:], 1)
                if e.kind == "training" and not e.data.get("active")), None)
    if end is not None:
        run = run[:end]
    info = {k: v for k, v in run[0].data.items() if k != "active"}
    return debrief(run, info)


def _init_worker(service_pid: int) -> None:  # pragma: no cover - runs in the worker process
    os.nice(10)  # below the service: a comparison never takes the control loop's CPU
    _die_with(service_pid)


def _die_with(service_pid: int) -> None:  # pragma: no cover - runs in the worker process
    """Linux: have the kernel kill this worker when the service dies, however it dies (a
    SIGKILL leaves no time to stop the pool), so no orphan keeps running. The kernel acts when
    the thread that started the worker ends: the event loop's, which under ``shieldcare serve``
    is the main thread; if another thread started it, the next comparison starts a new one."""
    if sys.platform != "linux":
        return
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(1, int(signal.SIGKILL), 0, 0, 0) != 0:  # PR_SET_PDEATHSIG
            return
    except (OSError, AttributeError):
        return
    if os.getppid() != service_pid:  # the service died before the prctl took effect
        os._exit(0)


def _pool(app: FastAPI) -> ProcessPoolExecutor:
    """This app's comparison worker, started on first use (one per app: tests build several)."""
    pool: ProcessPoolExecutor | None = getattr(app.state, "compare_pool", None)
    if pool is None:
        # spawn, not fork: a forked child of the service would inherit its listening socket
        # (an orphan then holds the port, and a restarted service cannot bind it), uvicorn's
        # signal handlers (it would ignore SIGTERM) and any lock another thread held
        pool = app.state.compare_pool = ProcessPoolExecutor(
            max_workers=1,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_init_worker,
            initargs=(os.getpid(),),
        )
    return pool


def shutdown_pool(app: FastAPI) -> None:
    """Stop the app's comparison worker (the service is stopping, or the worker died): queued
    comparisons are dropped, a running one ends with the process."""
    pool: ProcessPoolExecutor | None = getattr(app.state, "compare_pool", None)
    app.state.compare_pool = None
    if pool is not None:
        pool.shutdown(wait=False, cancel_futures=True)


@router.post("/training/compare", summary="CIC, AVIC and FAVIC on one patient, overlaid")
async def compare(request: Request, body: CompareIn, principal: Caregiver) -> dict[str, Any]:
    from backend.service.compare_run import compare_curves

    patient = _patient(body.patient, body.custom)
    loop = asyncio.get_running_loop()
    args = (patient, [s.value for s in body.strategies], body.target_n, body.hold_s)
    for attempt in range(2):
        try:
            result: dict[str, Any] = await loop.run_in_executor(
                _pool(request.app), compare_curves, *args)
            return result
        except BrokenProcessPool:
            # the worker died (killed, out of memory, the thread that started it ended):
            # start a new one once; a second death is reported, not retried forever
            shutdown_pool(request.app)
            if attempt:
                raise Problem(503, "the comparison worker stopped unexpectedly; try again, "
                              "and if it keeps failing, restart the service") from None
    raise AssertionError("unreachable")

