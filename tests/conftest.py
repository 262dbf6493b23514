"""Fixtures shared by every test package: the database backends.

``database_url`` is a fresh, empty database, once on SQLite (a file in tmp_path) and once on
PostgreSQL: a new database on the server that ``scripts/with-postgres`` starts for
``make test`` (``SHIELDCARE_TEST_PG_URL``), dropped afterwards. Run without it (plain
``pytest``), the PostgreSQL cases are skipped — unless ``SHIELDCARE_REQUIRE_PG`` is set, as
``make test`` sets it, where a missing server is a failure.
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest
from sqlalchemy import create_engine, text
from sqlalchemy.engine import make_url

BACKENDS = ("sqlite", "postgresql")


def _pg_base() -> str:
    url = os.environ.get("SHIELDCARE_TEST_PG_URL", "")
    if not url:
        if os.environ.get("SHIELDCARE_REQUIRE_PG"):
            pytest.fail("SHIELDCARE_REQUIRE_PG is set but SHIELDCARE_TEST_PG_URL is not")
        pytest.skip("no PostgreSQL server: `make test` starts one (scripts/with-postgres)")
    return url


@pytest.fixture(params=BACKENDS)
def database_url(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[str]:
    """An empty database's SQLAlchemy URL, on each backend in turn."""
    if request.param == "sqlite":
        yield f"sqlite:///{tmp_path / 'data' / 'shieldcare.db'}"
        return
    base = make_url(_pg_base())
    name = f"t_{uuid.uuid4().hex[:12]}"
    admin = create_engine(base, isolation_level="AUTOCOMMIT")
    try:
        with admin.connect() as c:
            c.execute(text(f'CREATE DATABASE "{name}"'))
        yield base.set(database=name).render_as_string(hide_password=False)
        with admin.connect() as c:
            c.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
    finally:
        admin.dispose()
