"""Security of the whole service (issue 8): headers, CORS off, WebSocket sign-in and origin,
role escalation, forged credentials — on the full app (tests/auth/ covers the auth pieces)."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

from tests.api.conftest import Api


def test_security_headers_on_every_answer(api: Api) -> None:
    for r in (api.get("/state"), api.client.get("/api/v1/health"), api.get("/nowhere"),
              api.client.get("/docs")):
        h = r.headers
        assert h["x-content-type-options"] == "nosniff"
        assert h["x-frame-options"] == "DENY"
        assert h["referrer-policy"] == "no-referrer"
        assert "frame-ancestors 'none'" in h["content-security-policy"]
    assert api.get("/state").headers["cache-control"] == "no-store"


def test_cors_is_off_by_default(client: TestClient) -> None:
    r = client.options("/api/v1/state", headers={
        "Origin": "https://evil.example", "Access-Control-Request-Method": "GET"})
    assert "access-control-allow-origin" not in r.headers
    r = client.get("/api/v1/health", headers={"Origin": "https://evil.example"})
    assert "access-control-allow-origin" not in r.headers


def test_websocket_needs_credentials_and_the_same_origin(api: Api) -> None:
    anon = TestClient(api.client.app)
    with pytest.raises(WebSocketDisconnect) as e, anon.websocket_connect("/api/v1/live"):
        pass
    assert e.value.code == 1008
    # the signed-in browser's cookie, but the page is on another site: refused (CSWSH)
    with pytest.raises(WebSocketDisconnect) as e, api.client.websocket_connect(
        "/api/v1/live", headers={"Origin": "https://evil.example"}
    ):
        pass
    assert e.value.code == 1008
    with api.client.websocket_connect("/api/v1/live",
                                      headers={"Origin": "http://testserver"}) as ws:
        assert ws.receive_json()["type"] == "hello"


def test_forged_and_revoked_credentials(api: Api) -> None:
    c = TestClient(api.client.app)
    for headers in ({"Authorization": "Bearer sk_" + "A" * 43},
                    {"Authorization": "Bearer not-a-key"},
                    {"Authorization": "Basic YWRtaW46YWRtaW4="},
                    {"X-API-Key": "sk_forged"},
                    {"Cookie": "shieldcare_session=forged-token"}):
        r = c.get("/api/v1/state", headers=headers)
        assert r.status_code == 401, (headers, r.text)
    key = api.post("/api-keys", {"name": "bed-1", "scope": "operate"}).json()
    bearer = {"Authorization": f"Bearer {key['secret']}"}
    assert c.get("/api/v1/state", headers=bearer).status_code == 200
    assert api.delete(f"/api-keys/{key['id']}").status_code in (200, 204)
    assert c.get("/api/v1/state", headers=bearer).status_code == 401  # at once
    with pytest.raises(WebSocketDisconnect), c.websocket_connect("/api/v1/live",
                                                                 headers=bearer):
        pass


def test_no_role_escalation(api: Api) -> None:
    r = api.post("/users", {"name": "carl", "password": "caregiver pass 1", "role": "caregiver"})
    assert r.status_code == 201, r.text
    carl_id = r.json()["id"]
    c = TestClient(api.client.app)
    login = c.post("/api/v1/auth/login", json={"name": "carl", "password": "caregiver pass 1"})
    h = {"X-CSRF-Token": login.json()["csrf_token"]}
    assert c.patch(f"/api/v1/users/{carl_id}", json={"role": "admin"}, headers=h).status_code \
        == 403
    assert c.post("/api/v1/api-keys", json={"name": "mine", "scope": "operate"},
                  headers=h).status_code == 403
    assert c.put("/api/v1/control/settings", json={"limits": {"ceiling_n": 10}},
                 headers=h).status_code == 403
    assert c.post("/api/v1/commands/reset", headers=h).status_code == 403
    assert c.post("/api/v1/commands/estop", headers=h).status_code == 200  # every role
    me = c.get("/api/v1/auth/me").json()
    assert me["role"] == "caregiver"


def test_garbage_on_the_websocket(api: Api) -> None:
    """Unreadable messages get an error reply and change nothing; ten of them close (1003)."""
    with api.client.websocket_connect("/api/v1/live?rate_hz=1") as ws:
        assert ws.receive_json()["type"] == "hello"
        bad: list[str | bytes] = ["{not json", '{"rate_hz": "fast", "x": 1}', "[1,2]",
                                  "x" * 5000, b"\x00\xff\x10binary"]
        for msg in bad:
            if isinstance(msg, bytes):
                ws.send_bytes(msg)
            else:
                ws.send_text(msg)
            reply = ws.receive_json()
            while reply["type"] != "error":  # samples and events may come in between
                reply = ws.receive_json()
            assert reply["detail"]
        ws.send_text('{"rate_hz": 5}')  # a good one still works
        for _ in range(5):
            ws.send_text("garbage")
        with pytest.raises(WebSocketDisconnect) as e:
            while True:
                ws.receive_json()
        assert e.value.code == 1003
    assert api.get("/state").json()["state"] == "stowed"
