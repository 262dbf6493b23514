"""The database handle: one SQLAlchemy engine, sessions, and the Alembic upgrade (DESIGN.md §7).

``Database(url)`` takes any SQLAlchemy URL. For SQLite it creates the file's folder and sets, on
every new connection, WAL journal mode, ``foreign_keys=ON``, a busy timeout and
``synchronous=NORMAL`` (safe with WAL). ``upgrade()`` runs the Alembic scripts in
``<repo>/migrations`` to head over this engine, from any working directory.
"""

from __future__ import annotations

import contextlib
import logging
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from sqlalchemy import Connection, Engine, create_engine, event
from sqlalchemy.engine import make_url
from sqlalchemy.orm import Session, sessionmaker
from sqlalchemy.pool import StaticPool

log = logging.getLogger("shieldcare.storage")

#: the repository root: alembic.ini and migrations/ live there
REPO_ROOT = Path(__file__).resolve().parents[2]
MIGRATIONS_DIR = REPO_ROOT / "migrations"
ALEMBIC_INI = REPO_ROOT / "alembic.ini"
#: how long a SQLite writer waits for another one's lock before failing (ms)
SQLITE_BUSY_TIMEOUT_MS = 5000


def _sqlite_pragmas(dbapi_connection: Any, _record: Any) -> None:
    cursor = dbapi_connection.cursor()
    try:
        cursor.execute("PRAGMA journal_mode=WAL")
        cursor.execute("PRAGMA foreign_keys=ON")
        cursor.execute(f"PRAGMA busy_timeout={SQLITE_BUSY_TIMEOUT_MS}")
        cursor.execute("PRAGMA synchronous=NORMAL")
    finally:
        cursor.close()


def migrations_dir() -> Path:
    """The Alembic scripts: next to the package (a checkout, an editable install), else in the
    working directory (an image that copies ``migrations/`` beside a plain install)."""
    for candidate in (MIGRATIONS_DIR, Path.cwd() / "migrations"):
        if (candidate / "env.py").is_file():
            return candidate.resolve()
    raise FileNotFoundError(
        f"no Alembic scripts: neither {MIGRATIONS_DIR} nor ./migrations has an env.py"
    )


def alembic_config(url: str) -> Any:
    """An Alembic ``Config`` for ``url`` with the absolute script location (any cwd)."""
    from alembic.config import Config

    # stdout now, not the one of import time (Config's default): pytest swaps it per test
    ini = str(ALEMBIC_INI) if ALEMBIC_INI.is_file() else None
    config = Config(ini, stdout=sys.stdout)
    config.set_main_option("script_location", str(migrations_dir()))
    config.set_main_option("sqlalchemy.url", url.replace("%", "%%"))
    return config


class Database:
    """One engine and its session factory for ``url``."""

    def __init__(self, url: str, *, echo: bool = False) -> None:
        self.url = url
        parsed = make_url(url)
        kwargs: dict[str, Any] = {"echo": echo}
        self.is_sqlite = parsed.get_backend_name() == "sqlite"
        if self.is_sqlite:
            name = parsed.database or ""
            memory = name in ("", ":memory:") or parsed.query.get("mode") == "memory"
            if memory:  # one shared connection (not for concurrent writers): one database
                kwargs["poolclass"] = StaticPool
                kwargs["connect_args"] = {"check_same_thread": False}
            elif not name.startswith("file:"):
                Path(name).expanduser().parent.mkdir(parents=True, exist_ok=True)
        self.engine: Engine = create_engine(url, **kwargs)
        if self.is_sqlite:
            event.listen(self.engine, "connect", _sqlite_pragmas)
        self._sessions = sessionmaker(self.engine, expire_on_commit=False)

    @contextlib.contextmanager
    def session(self) -> Iterator[Session]:
        """A session that commits when the block ends normally and rolls back on an error."""
        s = self._sessions()
        try:
            yield s
            s.commit()
        except BaseException:
            s.rollback()
            raise
        finally:
            s.close()

    @contextlib.contextmanager
    def migration_connection(self) -> Iterator[Connection]:
        """A connection in a transaction for Alembic. On SQLite, foreign keys are off meanwhile
        (batch mode recreates tables: with them on, dropping ``users`` would cascade-delete the
        sessions) and checked before it commits."""
        with self.engine.connect() as connection:
            if not self.is_sqlite:
                with connection.begin():
                    yield connection
                return
            connection.exec_driver_sql("PRAGMA foreign_keys=OFF")
            connection.commit()
            try:
                with connection.begin():
                    yield connection
                    broken = connection.exec_driver_sql("PRAGMA foreign_key_check").fetchall()
                    if broken:
                        raise RuntimeError(f"the migration broke foreign keys: {broken[:5]}")
            finally:
                connection.exec_driver_sql("PRAGMA foreign_keys=ON")
                connection.commit()

    def upgrade(self, revision: str = "head") -> None:
        """Bring the schema to ``revision`` (Alembic ``upgrade``) over this engine."""
        from alembic import command

        config = alembic_config(self.url)
        with self.migration_connection() as connection:
            config.attributes["connection"] = connection
            command.upgrade(config, revision)
        log.info("database schema at %s", revision)

    def downgrade(self, revision: str = "base") -> None:
        """Take the schema back to ``revision`` (tests, and undoing a bad release)."""
        from alembic import command

        config = alembic_config(self.url)
        with self.migration_connection() as connection:
            config.attributes["connection"] = connection
            command.downgrade(config, revision)

    def dispose(self) -> None:
        """Close every pooled connection."""
        self.engine.dispose()
