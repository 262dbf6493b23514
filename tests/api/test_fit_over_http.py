"""A whole fit on the simulator through HTTP only: raise → fit → the fitted event → retract →
stowed, the forces arriving on the WebSocket (issue 4, "what it must show")."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from typing import Any

from tests.api.conftest import Api


def _may_raise_priority() -> bool:
    """Whether a process here may take nice −5 (CAP_SYS_NICE or a nice rlimit), tried in a
    throwaway child so this one keeps its own."""
    probe = "import os; os.setpriority(os.PRIO_PROCESS, 0, -5)"
    return subprocess.run([sys.executable, "-c", probe], capture_output=True).returncode == 0


def wait_state(api: Api, state: str, timeout_s: float) -> dict[str, Any]:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        body: dict[str, Any] = api.get("/state").json()
        if body["state"] == state:
            return body
        time.sleep(0.05)
    raise AssertionError(f"not {state} after {timeout_s} s: {api.get('/state').json()}")


def test_whole_fit_over_http_with_live_forces(api: Api) -> None:
    r = api.post("/patients", {"identifier": "P-001", "name": "Test Patient",
                               "height_cm": 170, "weight_kg": 65})
    assert r.status_code == 201, r.text
    assert api.get("/state").json()["state"] == "stowed"
    r = api.post("/commands/raise")
    assert r.status_code == 409 and "hatch" in r.json()["detail"]
    assert r.headers["content-type"].startswith("application/problem+json")
    assert api.put("/bed/hatch", {"open": True}).json() == {"hatch_open": True, "source": "api"}
    r = api.post("/commands/raise", headers={"Idempotency-Key": "raise-1"})
    assert r.status_code == 200 and r.json()["state"] == "raising", r.text
    again = api.post("/commands/raise", headers={"Idempotency-Key": "raise-1"})
    assert again.status_code == 200 and again.headers.get("Idempotent-Replayed") == "true"
    wait_state(api, "raised", 6.0)
    since = api.get("/events/recent?limit=1").json()[-1]["id"]
    with api.client.websocket_connect("/api/v1/live?rate_hz=200&batch_ms=50") as ws:
        hello = json.loads(ws.receive_text())
        assert hello["type"] == "hello" and hello["state"]["state"] == "raised"
        r = api.post("/commands/fit", {"patient": "P-001", "strategy": "favic", "target_n": 6.0})
        assert r.status_code == 200 and r.json()["state"] == "fitting", r.text
        samples: list[dict[str, Any]] = []
        states: list[str] = []
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline:
            msg = json.loads(ws.receive_text())
            if msg["type"] == "samples":
                samples += msg["samples"]
            elif msg["type"] == "event" and msg["kind"] == "fitted":
                states.append("fitted")
                break
        assert states == ["fitted"], f"no fitted event: {api.get('/events/recent').json()}"
    # the bed's own wait: the fitted event from the long poll, resumed from before the fit
    ev = api.get(f"/events/next?kinds=fitted&since={since}&timeout_s=1")
    assert ev.status_code == 200 and ev.json()["kind"] == "fitted"
    assert len(samples) > 400  # ≥ 2 s of 200 Hz samples
    ns = [s["n"] for s in samples]
    assert ns == sorted(ns) and len(set(ns)) == len(ns)
    last = samples[-1]
    assert len(last["f"]) == 7 and len(last["a"]) == 4 and len(last["r"]) == 4
    assert last["target"] == 6.0
    for pair in ((0, 1), (2, 3), (4, 5), (6,)):
        assert abs(min(last["f"][i] for i in pair) - 6.0) < 0.5, last["f"]
    assert max(max(s["f"]) for s in samples) < 8.0
    assert wait_state(api, "fitted", 1.0)["patient"] == "P-001"
    r = api.post("/commands/retract")
    assert r.status_code == 200 and r.json()["state"] == "retracting"
    wait_state(api, "stowed", 12.0)
    kinds = [e["kind"] for e in api.get("/events/recent?limit=2000").json()]
    for k in ("raised", "fitted", "retracted"):
        assert k in kinds
    audit = api.get("/audit?limit=1000").json()
    actions = [a["action"] for a in (audit["events"] if isinstance(audit, dict) else audit)]
    assert "command.fit" in actions and "state" in actions
    health = api.client.get("/api/v1/health").json()
    assert health["status"] == "ok" and health["board"]["connected"]
    assert health["loop"]["rate_hz"] > 190
    # the web and recorder threads below ordinary programs (or, unprivileged, why not)
    prio = health["loop"]["threads_priority"]
    assert (prio == "nice -5") if _may_raise_priority() else prio.startswith("refused")


def test_estop_from_every_role_and_reset_by_supervisor(api: Api) -> None:
    r = api.post("/users", {"name": "viv", "password": "viewer password 1", "role": "viewer"})
    assert r.status_code == 201, r.text
    key = api.post("/api-keys", {"name": "bed-7", "scope": "read"}).json()
    secret = key.get("secret") or key.get("key")
    assert secret
    bearer = {"Authorization": f"Bearer {secret}"}
    client = api.client
    assert client.post("/api/v1/commands/raise", headers=bearer).status_code == 403
    r = client.post("/api/v1/commands/estop", headers=bearer)
    assert r.status_code == 200 and r.json()["state"] == "estop"
    assert client.post("/api/v1/commands/reset", headers=bearer).status_code == 403
    r = api.post("/commands/reset")
    assert r.status_code == 200, r.text
    wait_state(api, "stowed", 5.0)
