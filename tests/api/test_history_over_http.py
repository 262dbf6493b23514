"""The history through HTTP: a fit on the simulator is recorded (session, 4 joints' metrics,
~200 samples a second), listed with filters, given as CSV/JSON and as a printable report;
a patient's soft delete keeps the history; the trend and the export (issue 5)."""

from __future__ import annotations

import csv
import io
import time
from typing import Any

from tests.api.conftest import Api
from tests.api.test_fit_over_http import wait_state

HEADER = ["n", "t_s", *(f"f{i}" for i in range(1, 8)), *(f"a{i}" for i in range(1, 5)),
          *(f"r{i}" for i in range(1, 5)), "target_n", "state", "joint"]


def wait_closed(api: Api, timeout_s: float = 5.0) -> dict[str, Any]:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        body = api.get("/sessions").json()
        if body["sessions"] and body["sessions"][0]["outcome"] is not None:
            return body["sessions"][0]
        time.sleep(0.1)
    raise AssertionError(f"the session was not closed: {api.get('/sessions').json()}")


def fit_and_retract(api: Api, patient: str) -> dict[str, Any]:
    assert api.put("/bed/hatch", {"open": True}).status_code == 200
    assert api.post("/commands/raise").status_code == 200
    wait_state(api, "raised", 6.0)
    r = api.post("/commands/fit", {"patient": patient, "strategy": "favic", "target_n": 6.0})
    assert r.status_code == 200, r.text
    wait_state(api, "fitted", 20.0)
    time.sleep(1.0)  # hold a little
    assert api.post("/commands/retract").status_code == 200
    wait_state(api, "stowed", 12.0)
    return wait_closed(api)


def test_a_fit_is_recorded_listed_exported_and_reported(api: Api) -> None:
    r = api.post("/patients", {"identifier": "P-042", "name": "Ada Lovelace", "bed": "W3-12",
                               "height_cm": 170, "weight_kg": 65})
    assert r.status_code == 201, r.text
    assert api.post("/patients", {"identifier": "Q-7", "name": "Other One"}).status_code == 201
    listed = fit_and_retract(api, "P-042")
    assert listed["outcome"] == "fitted" and listed["patient"] == "P-042"
    assert listed["operator"] == "user:admin" and listed["strategy"] == "favic"
    assert listed["training"] is False and listed["board_kind"] == "sim"
    assert listed["fit_time_s"] is not None and 1.0 < listed["fit_time_s"] < 20.0
    sid = listed["id"]

    # detail: parameters, limits, 4 joints' metrics, the session's events
    d = api.get(f"/sessions/{sid}").json()
    assert d["params"]["strategy"] == "favic" and "ceiling_n" in d["limits"]
    assert [j["joint"] for j in d["joints"]] == [1, 2, 3, 4]
    for j in d["joints"]:
        assert j["contacted"] is True, j
        assert j["overshoot_pct"] is not None and 0 <= j["overshoot_pct"] < 30, j
        assert j["rmse_n"] is not None and j["rmse_n"] < 1.0, j
        assert 0 < j["move_start_s"] < j["end_s"] < listed["fit_time_s"] + 0.1
    actions = {e["action"] for e in d["events"]}
    assert {"session_start", "session_end", "state", "sequencer", "command.fit",
            "command.retract"} <= actions, actions
    assert all(e["session_id"] == sid for e in d["events"])

    # samples: CSV with every sample, ~200 a second, t_s from the session start
    r = api.get(f"/sessions/{sid}/samples?format=csv")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
    rows = list(csv.reader(io.StringIO(r.text)))
    assert rows[0] == HEADER
    data = rows[1:]
    assert len(data) == listed["sample_count"]
    duration = float(data[-1][1]) - float(data[0][1])
    assert abs(float(data[0][1])) < 0.02
    assert 190 <= len(data) / duration <= 202, (len(data), duration)
    ns = [int(row[0]) for row in data]
    assert ns == list(range(ns[0], ns[0] + len(ns)))  # none missing
    assert {row[-2] for row in data} >= {"fitting", "fitted", "retracting", "lowering"}
    assert all(float(row[-3]) == 6.0 for row in data)

    # JSON, downsampled
    j = api.get(f"/sessions/{sid}/samples?format=json&max_points=100").json()
    assert j["columns"] == HEADER and 50 <= len(j["rows"]) <= 100
    assert len(j["rows"][0]) == len(HEADER)

    # the report: a self-contained HTML page with inline SVG charts
    r = api.get(f"/sessions/{sid}/report")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
    page = r.text
    assert page.count("<svg") >= 5 and "Metrics per joint" in page and "P-042" in page
    assert "http://" not in page.replace('xmlns="http://www.w3.org/2000/svg"', "")
    assert "<script" not in page and "<link" not in page

    # filters
    assert api.get("/sessions?patient=p-042").json()["total"] == 1
    assert api.get("/sessions?patient=Q-7").json() == {"sessions": [], "total": 0}
    assert api.get("/sessions?outcome=fitted&strategy=favic&training=false").json()["total"] == 1
    assert api.get("/sessions?outcome=fault").json()["total"] == 0
    assert api.get("/sessions?training=true").json()["total"] == 0
    assert api.get("/sessions?since=2000-01-01T00:00:00Z&until=2999-01-01").json()["total"] == 1
    assert api.get("/sessions?since=2999-01-01T00:00:00Z").json()["total"] == 0
    for bad in ("outcome=nope", "since=yesterday", "limit=0", "strategy=pid", "training=maybe",
                "since=2025-02-01&until=2025-01-01"):
        r = api.get(f"/sessions?{bad}")
        assert r.status_code == 422, (bad, r.text)
        assert r.headers["content-type"].startswith("application/problem+json")
    for path in ("/sessions/999999", "/sessions/999999/samples", "/sessions/999999/report",
                 "/patients/NOPE/trend", "/patients/NOPE/export"):
        r = api.get(path)
        assert r.status_code == 404 and r.json()["status"] == 404, path

    # search
    assert [p["identifier"] for p in api.get("/patients?q=lovelace").json()] == ["P-042"]
    assert [p["identifier"] for p in api.get("/patients?q=w3-").json()] == ["P-042"]
    assert len(api.get("/patients").json()) == 2

    # trend and export
    trend = api.get("/patients/P-042/trend").json()
    assert trend["patient"]["identifier"] == "P-042"
    assert [s["id"] for s in trend["sessions"]] == [sid]
    t = trend["sessions"][0]
    assert t["outcome"] == "fitted" and t["overshoot_pct_max"] >= t["overshoot_pct_mean"]
    assert t["rmse_n_mean"] is not None and t["fit_time_s"] == listed["fit_time_s"]
    ex = api.get("/patients/P-042/export").json()
    assert ex["patient"]["name"] == "Ada Lovelace" and len(ex["sessions"]) == 1
    assert len(ex["sessions"][0]["joints"]) == 4 and "samples" not in ex["sessions"][0]
    ex = api.get("/patients/P-042/export?samples=true").json()
    assert len(ex["sessions"][0]["samples"]["rows"]) == listed["sample_count"]

    # soft delete: gone from the lists, the history stays
    r = api.delete("/patients/P-042")
    assert r.status_code == 204 and r.content == b""
    assert api.delete("/patients/P-042").status_code == 404
    assert api.get("/patients/P-042").status_code == 404
    assert [p["identifier"] for p in api.get("/patients").json()] == ["Q-7"]
    deleted = api.get("/patients?include_deleted=true&q=P-042").json()
    assert deleted[0]["deleted"] is True
    assert api.get("/sessions?patient=P-042").json()["total"] == 1
    assert api.get(f"/sessions/{sid}").status_code == 200
    assert api.get("/patients/P-042/trend").json()["sessions"][0]["id"] == sid
    audit = api.get("/audit?limit=1000").json()
    done = [a["action"] for a in (audit["events"] if isinstance(audit, dict) else audit)]
    assert "patient.delete" in done and "patient.export" in done

    health = api.client.get("/api/v1/health").json()
    rec = health["recorder"]
    assert rec["running"] and rec["samples_written"] >= listed["sample_count"]
    assert rec["samples_dropped"] == 0 and rec["write_errors"] == 0 and not rec["failing"]
