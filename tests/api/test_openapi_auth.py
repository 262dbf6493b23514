"""Walk the OpenAPI document: every protected operation answers 401 without credentials and
403 for the role just below the one it needs (``x-required-role``); the public ones are only
health, login, first-start setup and the docs."""

from __future__ import annotations

import re
from typing import Any

import pytest
from fastapi.testclient import TestClient

from tests.api.conftest import Api

ROLES = ("viewer", "caregiver", "supervisor", "admin")
PUBLIC = {("get", "/api/v1/health"), ("get", "/api/v1/setup"), ("post", "/api/v1/setup"),
          ("post", "/api/v1/auth/login")}


def _operations(client: TestClient) -> list[tuple[str, str, dict[str, Any]]]:
    doc = client.get("/openapi.json").json()
    return [(m, p, op) for p, ops in doc["paths"].items() for m, op in ops.items()]


def _concrete(path: str) -> str:
    return re.sub(r"\{[^}]+\}", "1", path)


def test_every_operation_is_public_or_has_a_role(client: TestClient) -> None:
    for method, path, op in _operations(client):
        if (method, path) in PUBLIC:
            assert "x-required-role" not in op, (method, path)
        else:
            assert op.get("x-required-role") in ROLES, f"{method} {path} declares no role"


def test_protected_operations_answer_401_without_credentials(client: TestClient) -> None:
    checked = 0
    for method, path, op in _operations(client):
        if "x-required-role" not in op:
            continue
        r = client.request(method.upper(), _concrete(path), json={})
        assert r.status_code == 401, (method, path, r.status_code, r.text)
        assert r.headers["content-type"].startswith("application/problem+json")
        assert r.headers.get("www-authenticate") == "Bearer"
        checked += 1
    assert checked >= 20


@pytest.mark.parametrize("via", ["cookie", "api_key"])
def test_protected_operations_answer_403_below_their_role(api: Api, via: str) -> None:
    client = api.client
    headers_of: dict[str, dict[str, str]] = {}
    if via == "api_key":
        # keys: read → viewer, operate → caregiver
        for scope, role in (("read", "viewer"), ("operate", "caregiver")):
            key = api.post("/api-keys", {"name": f"k-{scope}", "scope": scope}).json()
            headers_of[role] = {"Authorization": f"Bearer {key['secret']}"}
    else:
        for role in ROLES[:-1]:
            name = f"u-{role}"
            pw = f"{role} password 123"
            r = api.post("/users", {"name": name, "password": pw, "role": role})
            assert r.status_code == 201, r.text
    checked = 0
    for method, path, op in _operations(client):
        need = op.get("x-required-role")
        if need is None or need == "viewer":
            continue
        below = ROLES[ROLES.index(need) - 1]
        if via == "api_key":
            if below not in headers_of:
                continue
            headers = headers_of[below]
            r = client.request(method.upper(), _concrete(path), json={}, headers=headers)
        else:
            other = TestClient(client.app)
            login = other.post("/api/v1/auth/login",
                               json={"name": f"u-{below}", "password": f"{below} password 123"})
            assert login.status_code == 200, login.text
            headers = {"X-CSRF-Token": login.json()["csrf_token"]}
            r = other.request(method.upper(), _concrete(path), json={}, headers=headers)
        assert r.status_code == 403, (via, below, method, path, r.status_code, r.text)
        assert need in r.json()["detail"]
        checked += 1
    assert checked >= 5
