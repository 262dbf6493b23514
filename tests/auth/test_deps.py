"""``require``: credentials (cookie, Bearer, X-API-Key), CSRF, roles, scopes, revocation."""

from __future__ import annotations

import datetime as dt

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from sqlalchemy import update

from backend.api.deps import Principal, Role, require, require_any
from backend.auth import tokens
from backend.storage.db import Database
from backend.storage.models import AuthSession, utcnow

from .conftest import PREFIX, add_user, signed_in

P = f"{PREFIX}/probe"


def _problem(r, status: int) -> dict:
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    body: dict = r.json()
    assert body["status"] == status
    return body


def _key(db: Database, scope: str, name: str = "bed-7") -> tuple[str, int]:
    with db.session() as s:
        secret, key = tokens.create_api_key(s, name, scope, None)
        return secret, key.id


def test_principal_actor() -> None:
    assert Principal("user", 1, "alice", Role.ADMIN).actor == "user:alice"
    assert Principal("api_key", 2, "bed-7", Role.CAREGIVER).actor == "key:bed-7"
    assert Role.SUPERVISOR.api_name == "supervisor"
    assert Role.parse("Caregiver") is Role.CAREGIVER
    with pytest.raises(ValueError, match="choose one of viewer, caregiver"):
        Role.parse("nurse")
    assert require(Role.ADMIN) is require(Role.ADMIN)
    assert require_any is require(Role.VIEWER)


@pytest.mark.parametrize(
    ("method", "path"),
    [("get", "/read"), ("post", "/operate"), ("put", "/settings"), ("delete", "/admin"),
     ("post", "/estop")],
)
def test_no_credentials_is_401(client: TestClient, method: str, path: str) -> None:
    r = client.request(method, P + path)
    body = _problem(r, 401)
    assert r.headers["www-authenticate"] == "Bearer"
    assert "sign in" in body["detail"]


def test_roles_by_cookie(app: FastAPI, db: Database) -> None:
    c, csrf = signed_in(app, db, "cara", Role.CAREGIVER)
    h = {"X-CSRF-Token": csrf}
    assert c.get(f"{P}/read").json() == {"actor": "user:cara", "role": "caregiver"}
    assert c.post(f"{P}/operate", headers=h).status_code == 200
    assert c.post(f"{P}/estop", headers=h).status_code == 200
    body = _problem(c.put(f"{P}/settings", headers=h), 403)
    assert "supervisor role" in body["detail"]
    assert body["required_role"] == "supervisor"
    body = _problem(c.delete(f"{P}/admin", headers=h), 403)
    assert "admin role" in body["detail"]


def test_viewer_may_estop_but_not_operate(app: FastAPI, db: Database) -> None:
    c, csrf = signed_in(app, db, "vic", Role.VIEWER)
    h = {"X-CSRF-Token": csrf}
    assert c.post(f"{P}/estop", headers=h).status_code == 200
    _problem(c.post(f"{P}/operate", headers=h), 403)


def test_admin_may_do_everything(app: FastAPI, db: Database) -> None:
    c, csrf = signed_in(app, db, "ada", Role.ADMIN)
    h = {"X-CSRF-Token": csrf}
    for method, path in [("get", "/read"), ("post", "/operate"), ("put", "/settings"),
                         ("delete", "/admin"), ("post", "/estop")]:
        assert c.request(method, P + path, headers=h).status_code == 200, path


@pytest.mark.parametrize("headers", [{}, {"X-CSRF-Token": ""}, {"X-CSRF-Token": "wrong"}])
def test_cookie_post_needs_the_csrf_token(app: FastAPI, db: Database, headers: dict) -> None:
    c, _ = signed_in(app, db, "cara", Role.CAREGIVER)
    for method, path in [("post", "/operate"), ("post", "/estop")]:
        body = _problem(c.request(method, P + path, headers=headers), 403)
        assert body["detail"] == "missing or wrong CSRF token"
    assert c.get(f"{P}/read").status_code == 200  # safe methods need none


def test_another_sessions_csrf_token_does_not_count(app: FastAPI, db: Database) -> None:
    c1, _ = signed_in(app, db, "cara", Role.CAREGIVER)
    _, csrf2 = signed_in(app, db, "carl", Role.CAREGIVER)
    _problem(c1.post(f"{P}/operate", headers={"X-CSRF-Token": csrf2}), 403)


def test_api_key_scopes(client: TestClient, db: Database) -> None:
    operate, _ = _key(db, "operate", "bed-7")
    read, _ = _key(db, "read", "monitor")
    bearer = {"Authorization": f"Bearer {operate}"}
    assert client.post(f"{P}/operate", headers=bearer).json() == {
        "actor": "key:bed-7", "role": "caregiver"}
    assert client.post(f"{P}/operate", headers={"X-API-Key": operate}).status_code == 200
    _problem(client.put(f"{P}/settings", headers=bearer), 403)
    rh = {"Authorization": f"Bearer {read}"}
    assert client.get(f"{P}/read", headers=rh).json()["role"] == "viewer"
    assert client.post(f"{P}/estop", headers=rh).status_code == 200
    body = _problem(client.post(f"{P}/operate", headers=rh), 403)
    assert "caregiver role" in body["detail"]
    _problem(client.post(f"{P}/operate", headers={"X-API-Key": read}), 403)


def test_api_keys_need_no_csrf_token(client: TestClient, db: Database) -> None:
    operate, _ = _key(db, "operate")
    r = client.post(f"{P}/operate", headers={"Authorization": f"Bearer {operate}"})
    assert r.status_code == 200


def test_bad_and_revoked_keys_are_401(client: TestClient, db: Database) -> None:
    secret, kid = _key(db, "operate")
    for headers in (
        {"Authorization": "Bearer sk_nope"},
        {"Authorization": "Bearer not-even-prefixed"},
        {"Authorization": f"Basic {secret}"},
        {"Authorization": "Bearer"},
        {"X-API-Key": "sk_nope"},
    ):
        r = client.get(f"{P}/read", headers=headers)
        _problem(r, 401)
        assert r.headers["www-authenticate"] == "Bearer"
    assert client.get(f"{P}/read", headers={"X-API-Key": secret}).status_code == 200
    with db.session() as s:
        tokens.revoke_api_key(s, kid)
    body = _problem(client.get(f"{P}/read", headers={"X-API-Key": secret}), 401)
    assert "revoked" in body["detail"]


def test_a_bad_header_key_does_not_fall_back_to_the_cookie(app: FastAPI, db: Database) -> None:
    c, _ = signed_in(app, db, "cara", Role.CAREGIVER)
    _problem(c.get(f"{P}/read", headers={"Authorization": "Bearer sk_nope"}), 401)


def test_expired_session_is_401(app: FastAPI, db: Database) -> None:
    c, _ = signed_in(app, db, "cara", Role.CAREGIVER)
    assert c.get(f"{P}/read").status_code == 200
    with db.session() as s:
        s.execute(update(AuthSession).values(expires_at=utcnow() - dt.timedelta(seconds=1)))
    body = _problem(c.get(f"{P}/read"), 401)
    assert "expired" in body["detail"]


def test_garbage_cookie_is_401(client: TestClient, db: Database) -> None:
    add_user(db, "cara", Role.CAREGIVER)
    client.cookies.set("shieldcare_session", "garbage")
    _problem(client.get(f"{P}/read"), 401)


def test_role_changes_apply_at_once(app: FastAPI, db: Database) -> None:
    c, csrf = signed_in(app, db, "cara", Role.CAREGIVER)
    admin, admin_csrf = signed_in(app, db, "ada", Role.ADMIN)
    assert c.post(f"{P}/operate", headers={"X-CSRF-Token": csrf}).status_code == 200
    uid = c.get(f"{PREFIX}/auth/me").json()["id"]
    r = admin.patch(f"{PREFIX}/users/{uid}", json={"role": "viewer"},
                    headers={"X-CSRF-Token": admin_csrf})
    assert r.status_code == 200
    _problem(c.post(f"{P}/operate", headers={"X-CSRF-Token": csrf}), 403)


def test_openapi_declares_the_schemes(client: TestClient) -> None:
    doc = client.get("/openapi.json").json()
    schemes = doc["components"]["securitySchemes"]
    assert {"APIKeyCookie", "HTTPBearer", "APIKeyHeader"} <= set(schemes)
    assert doc["paths"][f"{P}/operate"]["post"]["security"]
    assert "security" not in doc["paths"][f"{PREFIX}/auth/login"]["post"]
