"""The debrief of a training run: what happened when, how long the trainee took to react, and
what the safety supervisor did — read from the loop's events since the run started.

Pure code over :class:`backend.service.loop.LoopEvent` records. Times are loop seconds
(``t_s``), relative to the fit command in the output. The *reaction time* is from the first
scripted fault firing (a ``scenario`` event) to the trainee's first stopping action after it:
E-STOP, retract or reset, by a person or an API key (not the loop itself); ``reaction_s`` is
in the trainee's real seconds (the loop time divided by the training speed).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from backend.service.loop import LoopEvent

STOPPING = frozenset({"estop", "retract", "reset"})


def _is_person(source: str) -> bool:
    return source.startswith(("user:", "key:"))


def debrief(events: Iterable[LoopEvent], training: dict[str, Any] | None) -> dict[str, Any]:
    """The debrief of the events of one training run (oldest first)."""
    evs = list(events)
    fit_t = next((e.t_s for e in evs if e.kind == "state" and e.data.get("trigger") == "fit"),
                 None)
    t0 = fit_t if fit_t is not None else (evs[0].t_s if evs else 0.0)

    def rel(t: float) -> float:
        return round(t - t0, 3)

    timeline: list[dict[str, Any]] = []
    fired: list[dict[str, Any]] = []
    supervisor: list[dict[str, Any]] = []
    actions: list[dict[str, Any]] = []
    outcome = None
    for e in evs:
        item = {"t_s": rel(e.t_s), "kind": e.kind, "who": e.source, "what": e.message}
        if e.kind == "scenario":
            fired.append(item)
        elif e.kind == "trip":
            supervisor.append({**item, "code": e.data.get("code"), "joint": e.data.get("joint")})
        elif e.kind == "sequencer" and e.data.get("event") in ("venting", "fit_aborted"):
            supervisor.append({**item, "code": e.data.get("event")})
        elif e.kind == "state" and _is_person(e.source):
            actions.append({**item, "command": e.data.get("trigger"), "to": e.data.get("to")})
        elif e.kind == "refused" and _is_person(e.source):
            actions.append({**item, "command": e.data.get("command"), "refused": True})
        elif e.kind == "session_end":
            outcome = e.data.get("outcome")
        else:
            if e.kind not in ("state", "fault", "board", "sequencer", "session_start"):
                continue
        timeline.append(item)
    reaction = None
    speed = float((training or {}).get("speed") or 1.0)
    # from the first scripted fault; a scenario with none (the patient out of position from
    # the start) from the supervisor's first trip
    first_fault = fired[0]["t_s"] if fired else (supervisor[0]["t_s"] if supervisor else None)
    if first_fault is not None:
        for a in actions:
            if a["command"] in STOPPING and not a.get("refused") and a["t_s"] >= first_fault:
                sim_s = a["t_s"] - first_fault
                reaction = {"command": a["command"], "who": a["who"],
                            # the trainee's own time: the simulation may run faster
                            "reaction_s": round(sim_s / speed, 3),
                            "reaction_sim_s": round(sim_s, 3),
                            "after_supervisor": bool(supervisor and
                                                     supervisor[0]["t_s"] <= a["t_s"])}
                break
    return {
        "training": training,
        "fit_started": fit_t is not None,
        "fired": fired,
        "supervisor": supervisor,
        "actions": actions,
        "reaction": reaction,
        "reaction_from": "scenario" if fired else ("supervisor" if supervisor else None),
        "outcome": outcome,
        "timeline": timeline,
    }
