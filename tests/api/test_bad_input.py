"""Bad input gets a 4xx problem document and changes nothing (issue 4; DESIGN.md §5)."""

from __future__ import annotations

import time
from typing import Any

import pytest

from tests.api.conftest import Api


@pytest.fixture
def raised(api: Api) -> Api:
    assert api.post("/patients", {"identifier": "P-1", "name": "Pat"}).status_code == 201
    api.put("/bed/hatch", {"open": True})
    assert api.post("/commands/raise").status_code == 200
    end = time.monotonic() + 6
    while api.get("/state").json()["state"] != "raised":
        assert time.monotonic() < end
        time.sleep(0.05)
    return api


def _problem(r: Any, status: int) -> dict[str, Any]:
    assert r.status_code == status, (r.status_code, r.text)
    assert r.headers["content-type"].startswith("application/problem+json")
    body: dict[str, Any] = r.json()
    assert body["status"] == status and body["detail"]
    return body


BAD_FITS: list[tuple[Any, int, str]] = [
    ({"patient": "P-1", "target_n": 9.0}, 422, "target_n"),
    ({"patient": "P-1", "target_n": 2.9}, 422, "target_n"),
    ({"patient": "P-1", "target_n": 7.0}, 422, "6.5"),  # above what the 8 N ceiling allows
    ({"patient": "P-1", "target_n": "six"}, 422, "target_n"),
    ({"patient": "P-1", "target_n": None}, 422, "target_n"),
    ({"patient": "P-1", "strategy": "pid"}, 422, "strategy"),
    ({"patient": "P-1", "target_n": 6.0, "speed": 2}, 422, "unknown field"),
    ({"patient": "", "target_n": 6.0}, 422, "patient"),
    ({"patient": ["P-1"]}, 422, "patient"),
    ({"target_n": 6.0}, 422, "patient"),
    ({"patient": "nobody", "target_n": 6.0}, 404, "nobody"),
    ([1, 2, 3], 422, ""),
]


@pytest.mark.parametrize(("body", "status", "word"), BAD_FITS)
def test_bad_fit_changes_nothing(raised: Api, body: Any, status: int, word: str) -> None:
    before = raised.get("/state").json()
    p = _problem(raised.post("/commands/fit", body), status)
    assert word in p["detail"]
    after = raised.get("/state").json()
    assert after["state"] == before["state"] == "raised"


def test_nan_and_infinity_are_refused(raised: Api) -> None:
    for text in ('{"patient": "P-1", "target_n": NaN}', '{"patient": "P-1", "target_n": Infinity}'):
        r = raised.client.post("/api/v1/commands/fit", content=text,
                               headers={"Content-Type": "application/json",
                                        "X-CSRF-Token": raised.csrf})
        _problem(r, 422)
    assert raised.get("/state").json()["state"] == "raised"


def test_not_json_wrong_type_nested_and_oversized(raised: Api) -> None:
    h = {"X-CSRF-Token": raised.csrf}
    c = raised.client
    _problem(c.post("/api/v1/commands/fit", content="{not json",
                    headers={**h, "Content-Type": "application/json"}), 422)
    _problem(c.post("/api/v1/commands/fit", content="patient=P-1",
                    headers={**h, "Content-Type": "application/x-www-form-urlencoded"}), 422)
    deep = "[" * 5000 + "]" * 5000
    r = c.post("/api/v1/commands/fit", content=deep, headers={**h, "Content-Type":
                                                               "application/json"})
    assert 400 <= r.status_code < 500
    big = '{"patient": "' + "x" * 100_000 + '"}'
    _problem(c.post("/api/v1/commands/fit", content=big,
                    headers={**h, "Content-Type": "application/json"}), 413)
    assert raised.get("/state").json()["state"] == "raised"


def test_bad_idempotency_keys(raised: Api) -> None:
    _problem(raised.post("/commands/retract", headers={"Idempotency-Key": "k" * 201}), 400)
    assert raised.get("/state").json()["state"] == "raised"
    ok = raised.post("/commands/fit", {"patient": "P-1"}, headers={"Idempotency-Key": "a"})
    assert ok.status_code == 200
    other = raised.post("/commands/fit", {"patient": "P-1", "target_n": 5.0},
                        headers={"Idempotency-Key": "a"})
    _problem(other, 422)


def test_bad_settings_change_nothing(api: Api) -> None:
    before = api.get("/control/settings").json()
    for body, word in (
        ({"limits": {"ceiling_n": 12.0}}, "ceiling"),
        ({"limits": {"stale_cycles": 100}}, "cannot be changed"),
        ({"limits": {"target_max_n": 8.0}}, "below the force ceiling"),  # no headroom left
        ({"limits": {"force_rate_limit_n_s": 1e300}}, "at most 500"),  # the rule switched off
        ({"limits": {"approach_speed_limit_deg_s": 1e300}}, "at most 40"),
        ({"limits": {"supply_min_kpa": 0.0}}, "at least 50"),
        ({"limits": {"supply_max_kpa": 1e300}}, "at most 300"),
        ({"params": {"pid": {"kp": -1}}}, "kp"),
        ({"params": {"strategy": "magic"}}, "strategy"),
        ({"params": {"impedance": {"b0": 1e9}}}, "b0"),
        ({"params": {"nonsense": 1}}, "nonsense"),
        ({}, "nothing to change"),
    ):
        p = _problem(api.put("/control/settings", body), 422)
        assert word in p["detail"], (body, p)
    nan = api.client.put("/api/v1/control/settings", content='{"limits": {"ceiling_n": NaN}}',
                         headers={"X-CSRF-Token": api.csrf, "Content-Type": "application/json"})
    _problem(nan, 422)
    assert api.get("/control/settings").json() == before


def test_a_good_settings_change_is_applied_and_audited(api: Api) -> None:
    r = api.put("/control/settings", {"params": {"strategy": "avic"},
                                      "limits": {"ceiling_n": 9.0, "target_max_n": 7.5}})
    assert r.status_code == 200, r.text
    assert r.json()["params"]["strategy"] == "avic"
    assert r.json()["changed"]["limits.ceiling_n"] == [8.0, 9.0]
    events = api.get("/audit?action=settings.change").json()["events"]
    assert events and events[0]["detail"]["changes"]["params.strategy"] == ["favic", "avic"]
