"""SIGKILL a real ``shieldcare serve`` in the middle of a fit, start it again on the same data
directory: the session is ``interrupted`` and its samples are kept up to within 1 s of the
kill (issue 5, "what it must show").

What is compared: ``kill_wall`` — this process's wall clock (time.time()) just before it sends
SIGKILL — against the wall time of the last stored sample, which is the session's
``started_at`` (the loop's wall clock at the session's start, the same machine's clock) plus
that sample's ``t_s`` (seconds since the session started, on the loop's clock of 5 ms cycles).
"""

from __future__ import annotations

import csv
import datetime as dt
import io
import signal
import time
from pathlib import Path

import httpx

from tests.api.server import login, service_process

LOSS_BOUND_S = 1.0


def _wait_state(c: httpx.Client, states: set[str], timeout_s: float) -> str:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        state = str(c.get("/api/v1/state").json()["state"])
        if state in states:
            return state
        time.sleep(0.05)
    raise AssertionError(f"not {states} after {timeout_s} s")


def test_sigkill_mid_fit_leaves_an_interrupted_session_with_its_samples(tmp_path: Path) -> None:
    data = tmp_path / "data"
    with service_process(data) as (_base, proc):
        c, csrf = login(_base)
        try:
            r = c.post("/api/v1/patients", json={"identifier": "K-1", "name": "Kill Test"},
                       headers=csrf)
            assert r.status_code == 201, r.text
            assert c.put("/api/v1/bed/hatch", json={"open": True}, headers=csrf).is_success
            assert c.post("/api/v1/commands/raise", headers=csrf).is_success
            _wait_state(c, {"raised"}, 8.0)
            r = c.post("/api/v1/commands/fit", json={"patient": "K-1", "target_n": 6.0},
                       headers=csrf)
            assert r.status_code == 200, r.text
            time.sleep(3.0)  # in the middle of the fit (which takes ~7 s)
            assert c.get("/api/v1/state").json()["state"] == "fitting"
            kill_wall = time.time()
            proc.send_signal(signal.SIGKILL)
            assert proc.wait(10) == -signal.SIGKILL
        finally:
            c.close()

    with service_process(data, add_admin=False) as (base, _proc):
        c, _csrf = login(base)
        try:
            body = c.get("/api/v1/sessions").json()
            assert body["total"] == 1, body
            s = body["sessions"][0]
            assert s["outcome"] == "interrupted" and s["patient"] == "K-1"
            r = c.get(f"/api/v1/sessions/{s['id']}/samples?format=csv")
            rows = list(csv.reader(io.StringIO(r.text)))[1:]
            assert len(rows) == s["sample_count"]
            assert len(rows) > 2.0 * 200  # at least 2 of the ~3 s before the kill
            ns = [int(row[0]) for row in rows]
            assert ns == list(range(ns[0], ns[0] + len(ns)))  # no gap: only the tail is lost
            started = dt.datetime.fromisoformat(s["started_at"]).timestamp()
            last_wall = started + float(rows[-1][1])
            lost_s = kill_wall - last_wall
            print(f"last stored sample {lost_s:.3f} s before the kill")
            assert -0.05 <= lost_s <= LOSS_BOUND_S, f"last sample {lost_s:.3f} s before the kill"
            ended = dt.datetime.fromisoformat(s["ended_at"]).timestamp()
            assert abs(ended - last_wall) < 0.05  # it ends at its last stored sample
            detail = c.get(f"/api/v1/sessions/{s['id']}").json()
            assert "session_interrupted" in {e["action"] for e in detail["events"]}
            assert [j["joint"] for j in detail["joints"]] == [1, 2, 3, 4]
            assert c.get(f"/api/v1/sessions/{s['id']}/report").status_code == 200
            health = c.get("/api/v1/health").json()
            assert health["recorder"]["running"] and health["state"] == "stowed"
        finally:
            c.close()
