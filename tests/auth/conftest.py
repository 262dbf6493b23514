"""Fixtures: a cheap argon2id cost, a real SQLite database, and a small app with the routers.

The app is built here (create_app needs the control loop): the problem handlers, the auth and
users routers under /api/v1, and a probe router with one route per role to test ``require``.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi import APIRouter, Depends, FastAPI
from fastapi.testclient import TestClient

from backend.api import auth_routes, problems, users_routes
from backend.api.deps import Admin, Caregiver, Principal, Supervisor, Viewer, require_any
from backend.auth import passwords, users
from backend.auth.roles import Role
from backend.settings import Settings
from backend.storage.audit import AuditLog
from backend.storage.db import Database

PREFIX = "/api/v1"
PASSWORD = "correct horse battery"


@pytest.fixture(autouse=True)
def cheap_argon2() -> Iterator[None]:
    passwords.set_parameters(time_cost=1, memory_cost_kib=8, parallelism=1)
    yield
    passwords.reset_parameters()


@pytest.fixture
def db(database_url: str) -> Iterator[Database]:
    database = Database(database_url)  # SQLite and PostgreSQL (tests/conftest.py)
    database.upgrade()
    yield database
    database.dispose()


@pytest.fixture
def settings(tmp_path: Path) -> Settings:
    return Settings(data_dir=tmp_path / "data", login_attempts=3, login_window_s=60.0)


def _probe_router() -> APIRouter:
    probe = APIRouter(prefix="/probe")

    def who(p: Principal) -> dict[str, Any]:
        return {"actor": p.actor, "role": p.role.api_name}

    @probe.get("/read")
    def read(p: Viewer) -> dict[str, Any]:
        return who(p)

    @probe.post("/operate")
    def operate(p: Caregiver) -> dict[str, Any]:
        return who(p)

    @probe.put("/settings")
    def change(p: Supervisor) -> dict[str, Any]:
        return who(p)

    @probe.delete("/admin")
    def admin(p: Admin) -> dict[str, Any]:
        return who(p)

    @probe.post("/estop")
    def estop(p: Principal = Depends(require_any)) -> dict[str, Any]:  # noqa: B008
        return who(p)

    return probe


@pytest.fixture
def app(db: Database, settings: Settings) -> FastAPI:
    application = FastAPI()
    problems.install(application)
    application.include_router(auth_routes.router, prefix=PREFIX)
    application.include_router(users_routes.router, prefix=PREFIX)
    application.include_router(_probe_router(), prefix=PREFIX)
    application.state.settings = settings
    application.state.db = db
    application.state.audit = AuditLog(db)
    return application


@pytest.fixture
def client(app: FastAPI) -> Iterator[TestClient]:
    with TestClient(app) as c:
        yield c


def add_user(db: Database, name: str, role: Role, password: str = PASSWORD) -> int:
    with db.session() as s:
        return users.create_user(s, name, password, role).id


def login(client: TestClient, name: str, password: str = PASSWORD) -> str:
    """Sign ``client`` in (its cookie jar keeps the session); returns the CSRF token."""
    r = client.post(f"{PREFIX}/auth/login", json={"name": name, "password": password})
    assert r.status_code == 200, r.text
    token: str = r.json()["csrf_token"]
    return token


def signed_in(app: FastAPI, db: Database, name: str, role: Role) -> tuple[TestClient, str]:
    """A new client signed in as a new user ``name``; returns it and its CSRF token."""
    add_user(db, name, role)
    c = TestClient(app)
    return c, login(c, name)


def actions(db: Database) -> list[str]:
    return [e["action"] for e in reversed(AuditLog(db).recent(limit=1000))]
