"""The whole service in-process: create_app with the simulator board, a real SQLite file and
the real migrations, driven through FastAPI's TestClient (HTTP and WebSocket)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from backend.app import create_app
from backend.settings import Settings

ADMIN = ("admin", "correct horse battery")


class Api:
    """A signed-in TestClient: adds the CSRF token to unsafe requests."""

    def __init__(self, client: TestClient, csrf: str) -> None:
        self.client = client
        self.csrf = csrf

    def _h(self, headers: dict[str, str] | None) -> dict[str, str]:
        return {"X-CSRF-Token": self.csrf, **(headers or {})}

    def get(self, path: str, **kw: Any) -> Any:
        return self.client.get(f"/api/v1{path}", **kw)

    def post(self, path: str, json: Any = None, headers: dict[str, str] | None = None,
             **kw: Any) -> Any:
        return self.client.post(f"/api/v1{path}", json=json, headers=self._h(headers), **kw)

    def put(self, path: str, json: Any = None, headers: dict[str, str] | None = None) -> Any:
        return self.client.put(f"/api/v1{path}", json=json, headers=self._h(headers))

    def patch(self, path: str, json: Any = None) -> Any:
        return self.client.patch(f"/api/v1{path}", json=json, headers=self._h(None))

    def delete(self, path: str) -> Any:
        return self.client.delete(f"/api/v1{path}", headers=self._h(None))


def make_settings(tmp_path: Path, **kw: Any) -> Settings:
    return Settings(data_dir=tmp_path / "data", frontend_dir=tmp_path / "no-ui", **kw)


@pytest.fixture
def client(tmp_path: Path) -> Iterator[TestClient]:
    app = create_app(make_settings(tmp_path))
    with TestClient(app) as c:
        yield c


@pytest.fixture
def api(client: TestClient) -> Api:
    """Signed in as the first admin (created through the first-start setup)."""
    r = client.post("/api/v1/setup", json={"name": ADMIN[0], "password": ADMIN[1]})
    assert r.status_code == 201, r.text
    return Api(client, r.json()["csrf_token"])
