"""Controller settings: everyone signed in reads them; a supervisor changes them, within the
bounds the parameter models declare (``backend/control/params.py``) and the safety limits'
own checks (ceiling never above 10 N). A change applies from the next fit, is refused while a
fit is in progress (409), and is audited with the old and new values.
"""

from __future__ import annotations

import asyncio
import dataclasses
from typing import Any

from fastapi import APIRouter, Request
from pydantic import BaseModel, ConfigDict, Field, FiniteFloat, ValidationError

from backend.api.command_routes import _submit, control_loop
from backend.api.deps import Supervisor, Viewer
from backend.api.problems import Problem
from backend.control.params import ControlParams
from backend.control.safety import SafetyLimits
from backend.experiments.run import shared_fuzzy

router = APIRouter(tags=["settings"])

#: the safety limits a supervisor may change (the rest are engineering constants)
EDITABLE_LIMITS = ("ceiling_n", "target_max_n", "supply_min_kpa", "supply_max_kpa",
                   "force_rate_limit_n_s", "approach_speed_limit_deg_s")


class SettingsIn(BaseModel):
    """A partial change: only the keys given change."""

    model_config = ConfigDict(extra="forbid")

    params: dict[str, Any] | None = Field(
        None, description="ControlParams keys: strategy, impedance{…}, pid{…}, sequencer{…}")
    limits: dict[str, FiniteFloat] | None = Field(None, description=", ".join(EDITABLE_LIMITS))


def _merge(base: dict[str, Any], change: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in change.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = v
    return out


def _diff(before: Any, after: Any, path: str = "") -> dict[str, list[Any]]:
    if isinstance(before, dict) and isinstance(after, dict):
        out: dict[str, list[Any]] = {}
        for k in after:
            out.update(_diff(before.get(k), after[k], f"{path}{k}."))
        return out
    return {} if before == after else {path.rstrip("."): [before, after]}


def _view(request: Request) -> dict[str, Any]:
    loop = control_loop(request)
    return {
        "params": loop.config.params.model_dump(mode="json"),
        "limits": dataclasses.asdict(loop.config.limits),
        "editable_limits": list(EDITABLE_LIMITS),
    }


@router.get("/control/settings", summary="The controller's parameters and safety limits")
def get_settings(request: Request, principal: Viewer) -> dict[str, Any]:
    return _view(request)


@router.get("/control/settings/schema", summary="The parameters' JSON schema with their bounds")
def settings_schema(principal: Viewer) -> dict[str, Any]:
    return ControlParams.model_json_schema()


@router.put("/control/settings", summary="Change parameters or limits (supervisor)")
async def put_settings(request: Request, body: SettingsIn, principal: Supervisor) -> dict[str, Any]:
    loop = control_loop(request)
    before = _view(request)
    args: dict[str, Any] = {}
    if body.params:
        try:
            params = ControlParams.model_validate(_merge(before["params"], body.params))
        except ValidationError as exc:
            errors = [{"field": ".".join(str(p) for p in e["loc"]), "message": e["msg"]}
                      for e in exc.errors()]
            detail = "; ".join(f"{e['field']}: {e['message']}" for e in errors[:5])
            raise Problem(422, detail, errors=errors) from None
        # building the fuzzy table takes ~0.4 s: here, never in the loop
        await asyncio.to_thread(shared_fuzzy, params.impedance.fuzzy_spec())
        args["params"] = params
    if body.limits:
        unknown = sorted(set(body.limits) - set(EDITABLE_LIMITS))
        if unknown:
            raise Problem(422, f"these limits cannot be changed: {', '.join(unknown)} (allowed: "
                          f"{', '.join(EDITABLE_LIMITS)})")
        try:
            limits = dataclasses.replace(loop.config.limits, **body.limits)  # type: ignore[arg-type]
        except (ValueError, TypeError) as exc:
            raise Problem(422, f"unsafe limits: {exc}") from None
        args["limits"] = limits
    if not args:
        raise Problem(422, "nothing to change: give params or limits")
    await _submit(request, principal, "config", args)
    after = _view(request)
    changes = _diff({"params": before["params"], "limits": before["limits"]},
                    {"params": after["params"], "limits": after["limits"]})
    await asyncio.to_thread(request.app.state.audit.record, principal.actor, "settings.change",
                            {"changes": changes}, kind=principal.kind)
    return {**after, "changed": changes}


__all__ = ["SafetyLimits", "router"]
