"""Setup, login, logout, me: success and failure paths, cookie flags, rate limit, audit."""

from __future__ import annotations

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from sqlalchemy import select

from backend.auth import passwords
from backend.auth.roles import Role
from backend.storage.audit import AuditLog
from backend.storage.db import Database
from backend.storage.models import AuthSession, User

from .conftest import PASSWORD, PREFIX, actions, add_user, login


def _problem(r, status: int) -> dict:
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    body: dict = r.json()
    return body


# -- first-admin setup ----------------------------------------------------------------------
def test_setup_once(client: TestClient, app: FastAPI, db: Database) -> None:
    assert client.get(f"{PREFIX}/setup").json() == {"needs_setup": True}
    r = client.post(f"{PREFIX}/setup", json={"name": "ada", "password": PASSWORD})
    assert r.status_code == 201, r.text
    body = r.json()
    assert body["user"]["name"] == "ada" and body["user"]["role"] == "admin"
    assert "password_hash" not in body["user"]
    me = client.get(f"{PREFIX}/auth/me").json()  # signed in by the setup
    assert me["actor"] == "user:ada" and me["csrf_token"] == body["csrf_token"]
    assert client.get(f"{PREFIX}/setup").json() == {"needs_setup": False}
    other = TestClient(app)
    r = other.post(f"{PREFIX}/setup", json={"name": "eve", "password": PASSWORD})
    assert "already set up" in _problem(r, 409)["detail"]
    with db.session() as s:
        assert [u.name for u in s.scalars(select(User))] == ["ada"]
    assert actions(db) == ["auth.setup"]


def test_setup_refused_once_any_user_exists(client: TestClient, db: Database) -> None:
    add_user(db, "vic", Role.VIEWER)
    r = client.post(f"{PREFIX}/setup", json={"name": "eve", "password": PASSWORD})
    _problem(r, 409)


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ({"name": "ada", "password": PASSWORD, "role": "admin"}, "role"),
        ({"name": "ada"}, "password"),
        ({"name": 7, "password": PASSWORD}, "name"),
        ({"name": "a" * 65, "password": PASSWORD}, "name"),
        ({"name": "ada smith", "password": PASSWORD}, "name"),
        ({"name": "ada", "password": "x" * 257}, "password"),
    ],
)
def test_setup_bad_bodies_are_422(client: TestClient, body: dict, field: str) -> None:
    r = client.post(f"{PREFIX}/setup", json=body)
    problem = _problem(r, 422)
    assert field in [e["field"] for e in problem["errors"]]


def test_setup_weak_password_is_422(client: TestClient) -> None:
    r = client.post(f"{PREFIX}/setup", json={"name": "ada", "password": "short"})
    assert "at least 10 characters" in _problem(r, 422)["detail"]
    assert client.get(f"{PREFIX}/setup").json() == {"needs_setup": True}


# -- login ----------------------------------------------------------------------------------
def test_login_sets_a_safe_cookie(client: TestClient, db: Database, app: FastAPI) -> None:
    add_user(db, "cara", Role.CAREGIVER)
    r = client.post(f"{PREFIX}/auth/login", json={"name": "CARA", "password": PASSWORD})
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["user"]["name"] == "cara" and body["user"]["role"] == "caregiver"
    assert len(body["csrf_token"]) >= 32
    cookie = r.headers["set-cookie"]
    assert cookie.startswith("shieldcare_session=")
    low = cookie.lower()
    for flag in ("httponly", "samesite=strict", "path=/", f"max-age={12 * 3600}"):
        assert flag in low
    assert "secure" not in low.replace("samesite", "")
    token = cookie.split(";")[0].split("=", 1)[1]
    with db.session() as s:
        stored = s.scalars(select(AuthSession)).one()
        assert stored.token_hash != token  # only the hash is kept
    assert actions(db) == ["auth.login"]
    event = AuditLog(db).recent()[0]
    assert event["actor"] == "user:cara" and event["detail"] == {"client": "testclient"}


def test_secure_cookie_when_configured(client: TestClient, db: Database, app: FastAPI) -> None:
    app.state.settings = app.state.settings.model_copy(update={"cookie_secure": True})
    add_user(db, "cara", Role.CAREGIVER)
    r = client.post(f"{PREFIX}/auth/login", json={"name": "cara", "password": PASSWORD})
    assert "; secure" in r.headers["set-cookie"].lower()


@pytest.mark.parametrize("name", ["cara", "nobody"])
def test_wrong_password_and_unknown_name_look_the_same(
    client: TestClient, db: Database, name: str
) -> None:
    add_user(db, "cara", Role.CAREGIVER)
    r = client.post(f"{PREFIX}/auth/login", json={"name": name, "password": "wrong password"})
    body = _problem(r, 401)
    assert body["detail"] == "wrong name or password"
    assert "set-cookie" not in r.headers
    event = AuditLog(db).recent()[0]
    assert event["action"] == "auth.login.failed" and event["actor"] == f"user:{name}"
    assert event["detail"]["reason"] in ("wrong password", "unknown user")


def test_disabled_user_cannot_log_in(client: TestClient, db: Database) -> None:
    uid = add_user(db, "cara", Role.CAREGIVER)
    with db.session() as s:
        user = s.get(User, uid)
        assert user is not None
        user.disabled = True
    r = client.post(f"{PREFIX}/auth/login", json={"name": "cara", "password": PASSWORD})
    assert _problem(r, 401)["detail"] == "wrong name or password"


def test_login_is_rate_limited(client: TestClient, db: Database) -> None:
    add_user(db, "cara", Role.CAREGIVER)
    bad = {"name": "cara", "password": "wrong password"}
    for _ in range(3):  # settings.login_attempts = 3
        _problem(client.post(f"{PREFIX}/auth/login", json=bad), 401)
    r = client.post(f"{PREFIX}/auth/login", json={"name": "cara", "password": PASSWORD})
    body = _problem(r, 429)
    assert 1 <= int(r.headers["retry-after"]) <= 60
    assert "try again" in body["detail"]
    assert actions(db)[-1] == "auth.login.limited"
    # another name from the same client is not affected
    add_user(db, "carl", Role.CAREGIVER)
    login(client, "carl")


def test_success_clears_the_failures(client: TestClient, db: Database) -> None:
    add_user(db, "cara", Role.CAREGIVER)
    bad = {"name": "cara", "password": "wrong password"}
    for _ in range(2):
        client.post(f"{PREFIX}/auth/login", json=bad)
    login(client, "cara")
    for _ in range(2):
        _problem(client.post(f"{PREFIX}/auth/login", json=bad), 401)
    login(client, "cara")


@pytest.mark.parametrize(
    "body",
    [
        {"name": "cara", "password": PASSWORD, "remember": True},
        {"name": "cara"},
        {"name": ["cara"], "password": PASSWORD},
        {"name": "cara", "password": 1234567890},
        {"name": "c" * 65, "password": PASSWORD},
        {"name": "", "password": PASSWORD},
    ],
)
def test_login_bad_bodies_are_422(client: TestClient, body: dict) -> None:
    _problem(client.post(f"{PREFIX}/auth/login", json=body), 422)


def test_login_not_json_is_422(client: TestClient) -> None:
    r = client.post(f"{PREFIX}/auth/login", content=b"name=cara",
                    headers={"Content-Type": "application/x-www-form-urlencoded"})
    _problem(r, 422)


def test_login_rehashes_an_old_hash(client: TestClient, db: Database) -> None:
    uid = add_user(db, "cara", Role.CAREGIVER)
    with db.session() as s:
        old = s.get(User, uid).password_hash  # type: ignore[union-attr]
    passwords.set_parameters(time_cost=2, memory_cost_kib=16)
    login(client, "cara")
    with db.session() as s:
        new = s.get(User, uid).password_hash  # type: ignore[union-attr]
    assert new != old and not passwords.needs_rehash(new)


# -- me and logout --------------------------------------------------------------------------
def test_me(client: TestClient, db: Database) -> None:
    add_user(db, "cara", Role.CAREGIVER)
    csrf = login(client, "cara")
    me = client.get(f"{PREFIX}/auth/me").json()
    assert me == {"kind": "user", "id": me["id"], "name": "cara", "role": "caregiver",
                  "actor": "user:cara", "csrf_token": csrf}
    _problem(TestClient(client.app).get(f"{PREFIX}/auth/me"), 401)


def test_me_with_an_api_key(client: TestClient, db: Database) -> None:
    from backend.auth import tokens

    with db.session() as s:
        secret, _ = tokens.create_api_key(s, "bed-7", "operate", None)
    me = client.get(f"{PREFIX}/auth/me", headers={"Authorization": f"Bearer {secret}"}).json()
    assert me["kind"] == "api_key" and me["role"] == "caregiver" and me["csrf_token"] is None
    r = client.post(f"{PREFIX}/auth/logout", headers={"Authorization": f"Bearer {secret}"})
    _problem(r, 400)


def test_logout(client: TestClient, db: Database) -> None:
    add_user(db, "cara", Role.CAREGIVER)
    csrf = login(client, "cara")
    token = client.cookies.get("shieldcare_session")
    _problem(client.post(f"{PREFIX}/auth/logout"), 403)  # CSRF token needed
    r = client.post(f"{PREFIX}/auth/logout", headers={"X-CSRF-Token": csrf})
    assert r.status_code == 204
    assert 'shieldcare_session=""' in r.headers["set-cookie"] or "max-age=0" in r.headers[
        "set-cookie"].lower()
    _problem(client.get(f"{PREFIX}/auth/me"), 401)
    again = TestClient(client.app)
    again.cookies.set("shieldcare_session", token or "")
    _problem(again.get(f"{PREFIX}/auth/me"), 401)  # the server-side session is revoked
    assert actions(db) == ["auth.login", "auth.logout"]
