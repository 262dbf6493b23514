"""Fixtures: a real SQLite database in tmp_path, upgraded to head."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from backend.storage.db import Database


def sqlite_url(path: Path) -> str:
    return f"sqlite:///{path}"


@pytest.fixture
def db(tmp_path: Path) -> Iterator[Database]:
    database = Database(sqlite_url(tmp_path / "data" / "shieldcare.db"))
    database.upgrade()
    yield database
    database.dispose()
