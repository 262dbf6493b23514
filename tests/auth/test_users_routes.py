"""Users, API keys and audit routes: admin only (audit: supervisor), audited, never a hash."""

from __future__ import annotations

import json

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient

from backend.auth.roles import Role
from backend.storage.audit import AuditLog
from backend.storage.db import Database

from .conftest import PASSWORD, PREFIX, actions, add_user, login, signed_in

U = f"{PREFIX}/users"
K = f"{PREFIX}/api-keys"


def _problem(r, status: int) -> dict:
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    body: dict = r.json()
    return body


@pytest.fixture
def admin(app: FastAPI, db: Database) -> tuple[TestClient, dict[str, str]]:
    c, csrf = signed_in(app, db, "ada", Role.ADMIN)
    return c, {"X-CSRF-Token": csrf}


def _no_hash(payload: object) -> None:
    text = json.dumps(payload)
    assert "argon2" not in text and "hash" not in text


# -- who may ----------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("method", "path", "body"),
    [
        ("get", U, None),
        ("post", U, {"name": "x1", "password": PASSWORD, "role": "viewer"}),
        ("patch", f"{U}/1", {"role": "viewer"}),
        ("get", K, None),
        ("post", K, {"name": "bed-7", "scope": "read"}),
        ("delete", f"{K}/1", None),
    ],
)
def test_admin_only(
    app: FastAPI, db: Database, client: TestClient, method: str, path: str, body: dict | None
) -> None:
    _problem(client.request(method, path, json=body), 401)
    sup, csrf = signed_in(app, db, "sue", Role.SUPERVISOR)
    r = sup.request(method, path, json=body, headers={"X-CSRF-Token": csrf})
    assert "admin role" in _problem(r, 403)["detail"]


def test_audit_needs_supervisor(app: FastAPI, db: Database, client: TestClient) -> None:
    _problem(client.get(f"{PREFIX}/audit"), 401)
    cara, _ = signed_in(app, db, "cara", Role.CAREGIVER)
    assert "supervisor role" in _problem(cara.get(f"{PREFIX}/audit"), 403)["detail"]
    sue, _ = signed_in(app, db, "sue", Role.SUPERVISOR)
    assert sue.get(f"{PREFIX}/audit").status_code == 200


# -- users ------------------------------------------------------------------------------------
def test_create_and_list_users(admin: tuple[TestClient, dict], db: Database) -> None:
    c, h = admin
    r = c.post(U, json={"name": "cara", "password": PASSWORD, "role": "caregiver"}, headers=h)
    assert r.status_code == 201, r.text
    created = r.json()
    assert created["name"] == "cara" and created["role"] == "caregiver"
    assert created["disabled"] is False
    listed = c.get(U).json()["users"]
    assert [u["name"] for u in listed] == ["ada", "cara"]
    _no_hash(listed)
    _no_hash(created)
    event = AuditLog(db).recent(action="user.create")[0]
    assert event["actor"] == "user:ada"
    assert event["detail"] == {"user_id": created["id"], "name": "cara", "role": "caregiver"}
    other = TestClient(c.app)
    login(other, "cara")


def test_create_user_failures(admin: tuple[TestClient, dict]) -> None:
    c, h = admin
    ok = {"name": "cara", "password": PASSWORD, "role": "caregiver"}
    assert c.post(U, json=ok, headers=h).status_code == 201
    assert "already exists" in _problem(c.post(U, json={**ok, "name": "CARA"}, headers=h),
                                        409)["detail"]
    r = c.post(U, json={**ok, "name": "bob", "password": "bob"}, headers=h)
    assert "at least 10" in _problem(r, 422)["detail"]
    r = c.post(U, json={**ok, "name": "bobby.tables", "password": "bobby.tables"}, headers=h)
    assert "user name" in _problem(r, 422)["detail"]
    for bad in (
        {**ok, "role": "nurse"},
        {**ok, "extra": 1},
        {**ok, "name": "x" * 65},
        {**ok, "name": "bad name"},
        {**ok, "password": 12345678901},
        {"name": "dan", "password": PASSWORD},
    ):
        _problem(c.post(U, json=bad, headers=h), 422)


def test_patch_user(admin: tuple[TestClient, dict], app: FastAPI, db: Database) -> None:
    c, h = admin
    uid = add_user(db, "cara", Role.CAREGIVER)
    cara = TestClient(app)
    login(cara, "cara")
    r = c.patch(f"{U}/{uid}", json={"role": "supervisor"}, headers=h)
    assert r.json()["role"] == "supervisor"
    assert cara.get(f"{PREFIX}/auth/me").json()["role"] == "supervisor"
    new_pw = "another long passphrase"
    r = c.patch(f"{U}/{uid}", json={"password": new_pw}, headers=h)
    assert r.status_code == 200
    _no_hash(r.json())
    _problem(cara.get(f"{PREFIX}/auth/me"), 401)  # a new password ends their sessions
    login(cara, "cara", new_pw)
    r = c.patch(f"{U}/{uid}", json={"disabled": True}, headers=h)
    assert r.json()["disabled"] is True
    _problem(cara.get(f"{PREFIX}/auth/me"), 401)
    r = cara.post(f"{PREFIX}/auth/login", json={"name": "cara", "password": new_pw})
    _problem(r, 401)
    assert c.patch(f"{U}/{uid}", json={"disabled": False}, headers=h).json()["disabled"] is False
    login(cara, "cara", new_pw)
    details = [e["detail"] for e in AuditLog(db).recent(action="user.update")][::-1]
    assert details[0]["role"] == {"from": "caregiver", "to": "supervisor"}
    assert details[1]["password"] == "changed"
    assert new_pw not in json.dumps(details)
    assert details[2]["disabled"] is True and details[3]["disabled"] is False


def test_patch_user_failures(admin: tuple[TestClient, dict], db: Database) -> None:
    c, h = admin
    uid = add_user(db, "cara", Role.CAREGIVER)
    _problem(c.patch(f"{U}/999", json={"role": "viewer"}, headers=h), 404)
    _problem(c.patch(f"{U}/abc", json={"role": "viewer"}, headers=h), 422)
    _problem(c.patch(f"{U}/0", json={"role": "viewer"}, headers=h), 422)
    for bad in ({"role": "boss"}, {"disabled": "yes"}, {"name": "x"}, {"password": "p" * 300}):
        _problem(c.patch(f"{U}/{uid}", json=bad, headers=h), 422)
    assert "at least 10" in _problem(
        c.patch(f"{U}/{uid}", json={"password": "short"}, headers=h), 422)["detail"]
    _problem(c.patch(f"{U}/{uid}", json={"role": "viewer"}), 403)  # no CSRF token


def test_last_enabled_admin_stays(admin: tuple[TestClient, dict], db: Database) -> None:
    c, h = admin
    me = c.get(f"{PREFIX}/auth/me").json()["id"]
    for change in ({"role": "supervisor"}, {"disabled": True}):
        r = c.patch(f"{U}/{me}", json=change, headers=h)
        assert "last enabled admin" in _problem(r, 409)["detail"]
    other = add_user(db, "ann", Role.ADMIN)
    assert c.patch(f"{U}/{other}", json={"disabled": True}, headers=h).status_code == 200
    _problem(c.patch(f"{U}/{me}", json={"role": "viewer"}, headers=h), 409)  # ann is disabled
    assert c.patch(f"{U}/{other}", json={"disabled": False}, headers=h).status_code == 200
    r = c.patch(f"{U}/{me}", json={"password": "my own new passphrase"}, headers=h)
    assert r.status_code == 200
    assert c.get(f"{PREFIX}/auth/me").status_code == 200  # own session kept
    assert c.patch(f"{U}/{me}", json={"role": "supervisor"}, headers=h).status_code == 200
    _problem(c.get(U), 403)  # no longer an admin


# -- API keys ---------------------------------------------------------------------------------
def test_api_key_lifecycle(admin: tuple[TestClient, dict], client: TestClient,
                           db: Database) -> None:
    c, h = admin
    r = c.post(K, json={"name": "bed-7", "scope": "operate"}, headers=h)
    assert r.status_code == 201, r.text
    created = r.json()
    secret = created["secret"]
    assert secret.startswith("sk_") and created["prefix"] == secret[:11]
    assert created["scope"] == "operate" and created["revoked_at"] is None
    bearer = {"Authorization": f"Bearer {secret}"}
    assert client.post(f"{PREFIX}/probe/operate", headers=bearer).status_code == 200
    listed = c.get(K).json()["api_keys"]
    assert len(listed) == 1 and "secret" not in listed[0]
    assert secret not in json.dumps(listed)
    _no_hash(listed)
    assert listed[0]["last_used_at"] is not None
    r = c.post(K, json={"name": "bed-7", "scope": "read"}, headers=h)
    assert "in use" in _problem(r, 409)["detail"]
    assert c.delete(f"{K}/{created['id']}", headers=h).status_code == 204
    _problem(client.post(f"{PREFIX}/probe/operate", headers=bearer), 401)  # at once
    assert c.get(K).json()["api_keys"][0]["revoked_at"] is not None
    assert c.delete(f"{K}/{created['id']}", headers=h).status_code == 204  # idempotent
    assert c.post(K, json={"name": "bed-7", "scope": "read"}, headers=h).status_code == 201
    keys = [e for e in AuditLog(db).recent() if e["action"].startswith("api_key.")]
    assert [e["action"] for e in keys][::-1] == [
        "api_key.create", "api_key.revoke", "api_key.revoke", "api_key.create"]
    assert secret not in json.dumps(keys)
    assert keys[-1]["actor"] == "user:ada"


def test_api_key_failures(admin: tuple[TestClient, dict]) -> None:
    c, h = admin
    _problem(c.delete(f"{K}/999", headers=h), 404)
    for bad in ({"name": "bed-7", "scope": "write"}, {"name": "bed-7"},
                {"name": "bed 7", "scope": "read"}, {"name": "b" * 65, "scope": "read"},
                {"name": "bed-7", "scope": "read", "admin": True}):
        _problem(c.post(K, json=bad, headers=h), 422)


def test_an_api_key_cannot_manage_keys(admin: tuple[TestClient, dict],
                                       client: TestClient) -> None:
    c, h = admin
    secret = c.post(K, json={"name": "bed-7", "scope": "operate"}, headers=h).json()["secret"]
    r = client.post(K, json={"name": "bed-8", "scope": "operate"},
                    headers={"Authorization": f"Bearer {secret}"})
    _problem(r, 403)


# -- audit ------------------------------------------------------------------------------------
def test_audit_filters_and_paging(admin: tuple[TestClient, dict], db: Database) -> None:
    c, _ = admin
    log = AuditLog(db)
    for i in range(5):
        log.record("key:bed-7", "command.raise", {"i": i}, kind="api_key")
    page = c.get(f"{PREFIX}/audit", params={"action": "command.raise", "limit": 2}).json()
    assert [e["detail"]["i"] for e in page["events"]] == [4, 3]
    nxt = c.get(f"{PREFIX}/audit", params={"action": "command.raise", "limit": 2,
                                           "before_id": page["next_before_id"]}).json()
    assert [e["detail"]["i"] for e in nxt["events"]] == [2, 1]
    mine = c.get(f"{PREFIX}/audit", params={"actor": "user:ada"}).json()
    assert [e["action"] for e in mine["events"]] == ["auth.login"]
    assert mine["next_before_id"] is None
    for bad in ({"limit": 0}, {"limit": 1001}, {"before_id": 0}, {"limit": "many"},
                {"action": "a" * 101}):
        _problem(c.get(f"{PREFIX}/audit", params=bad), 422)
    assert len(c.get(f"{PREFIX}/audit", params={"limit": 1000}).json()["events"]) == 6
    assert "auth.login" in actions(db)
