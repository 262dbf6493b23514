"""Training on the simulator through the API (issue 7): scenarios, the scripted fault, the
trainee's E-STOP, the debrief with the reaction time; training sessions flagged; comparison."""

from __future__ import annotations

import time
from typing import Any

from tests.api.conftest import Api


def wait(api: Api, pred: Any, timeout_s: float, what: str) -> dict[str, Any]:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        st: dict[str, Any] = api.get("/state").json()
        if pred(st):
            return st
        time.sleep(0.02)
    raise AssertionError(f"{what} not within {timeout_s} s: {api.get('/state').json()}")


def test_scenarios_are_listed(api: Api) -> None:
    body = api.get("/training/scenarios").json()
    ids = {s["id"] for s in body["scenarios"]}
    assert ids == {"normal", "no_contact", "sensor_dropout", "leak", "supply_falling",
                   "patient_shift", "link_lost"}
    assert len(body["patients"]) == 10 and body["speeds"] == [1.0, 2.0, 4.0]


def test_sensor_dropout_estop_and_debrief(api: Api) -> None:
    r = api.post("/training/start", {"patient": "person4", "scenario": "sensor_dropout",
                                     "strategy": "favic", "speed": 2})
    assert r.status_code == 200, r.text
    assert r.json()["scenario"] == "sensor_dropout" and r.json()["patient"] == "person4"
    assert api.get("/state").json()["training"]["speed"] == 2.0
    api.put("/bed/hatch", {"open": True})
    assert api.post("/commands/raise").status_code == 200
    wait(api, lambda s: s["state"] == "raised", 5.0, "raised")
    r = api.post("/commands/fit", {"target_n": 6.0})  # no clinical patient in training
    assert r.status_code == 200, r.text
    st = wait(api, lambda s: s["training"]["fired"] >= 1, 6.0, "the scripted fault")
    time.sleep(0.4)  # the trainee takes a moment
    assert api.post("/commands/estop").status_code == 200
    d = api.get("/training/debrief").json()
    assert d["fired"] and "P2,1" in d["fired"][0]["what"]
    assert any(x["code"] in ("SENSOR_INVALID", "BOARD_FAULT") for x in d["supervisor"])
    reaction = d["reaction"]
    assert reaction is not None and reaction["command"] == "estop"
    assert reaction["who"] == "user:admin"
    assert 0.2 <= reaction["reaction_s"] <= 5.0  # real seconds (the run was ×2)
    assert abs(reaction["reaction_sim_s"] - 2 * reaction["reaction_s"]) < 0.05
    assert st["patient"] == "person4"
    # training is left only from stowed
    assert api.post("/training/stop").status_code == 409
    r = api.post("/commands/reset")
    assert r.status_code == 409 and "still reports" in r.json()["detail"]  # the sensor is out
    assert api.post("/training/repair").status_code == 200  # the trainer fixes it
    r = api.post("/commands/reset")
    assert r.status_code == 200, r.text
    wait(api, lambda s: s["state"] == "stowed", 8.0, "stowed")
    assert api.post("/training/stop").status_code == 200
    assert api.get("/state").json()["training"] is None


def test_bad_training_requests(api: Api) -> None:
    for body, status in (
        ({"scenario": "earthquake"}, 422),
        ({"patient": "person99"}, 422),
        ({"patient": "person1", "speed": 3}, 422),
        ({"custom": {"bmi": 80}}, 422),
        ({"custom": {"bmi": 25, "x": 1}}, 422),
    ):
        r = api.post("/training/start", body)
        assert r.status_code == status, (body, r.text)
    assert api.get("/training").json()["active"] is False
    api.put("/bed/hatch", {"open": True})
    api.post("/commands/raise")
    r = api.post("/training/start", {"patient": "person2"})
    assert r.status_code == 409 and "stowed" in r.json()["detail"]


def test_custom_body_and_comparison(api: Api) -> None:
    r = api.post("/training/start", {"custom": {"bmi": 27.5, "stiffness_scale": 1.3},
                                     "scenario": "normal"})
    assert r.status_code == 200 and r.json()["patient"] == "custom", r.text
    assert api.post("/training/stop").status_code == 200
    r = api.post("/training/compare", {"patient": "person2", "hold_s": 1.0})
    assert r.status_code == 200, r.text
    runs = r.json()["runs"]
    assert [x["strategy"] for x in runs] == ["cic", "avic", "favic"]
    for run in runs:
        assert run["outcome"] == "fitted"
        assert len(run["force_n"]) == 4 and len(run["force_n"][0]) == len(run["t_s"])
        assert len(run["joints"]) == 4 and run["max_sensor_n"] < 8.0
    favic = runs[2]["joints"]
    cic = runs[0]["joints"]
    assert sum(j["overshoot_pct"] for j in favic) < sum(j["overshoot_pct"] for j in cic)
