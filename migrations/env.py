"""Alembic environment: the ShieldCare models, SQLite in batch mode (DESIGN.md §7).

The database: a connection handed over in ``config.attributes["connection"]`` (the service's
``Database.upgrade``), else ``SHIELDCARE_DATABASE_URL``, else the ``sqlalchemy.url`` option, else
the service's default (``Settings().db_url``).
"""

from __future__ import annotations

import logging.config
import os

from alembic import context
from sqlalchemy.engine import Connection

from backend.storage.models import Base

config = context.config
target_metadata = Base.metadata

if config.config_file_name is not None and config.attributes.get("connection") is None:
    logging.config.fileConfig(config.config_file_name, disable_existing_loggers=False)


def _url() -> str:
    url = os.environ.get("SHIELDCARE_DATABASE_URL") or config.get_main_option("sqlalchemy.url")
    if url:
        return url
    from backend.settings import Settings

    return Settings().db_url


def _configure(connection: Connection) -> None:
    context.configure(
        connection=connection,
        target_metadata=target_metadata,
        render_as_batch=connection.dialect.name == "sqlite",
        compare_type=True,
    )


def run_offline() -> None:
    url = _url()
    context.configure(
        url=url,
        target_metadata=target_metadata,
        literal_binds=True,
        render_as_batch=url.startswith("sqlite"),
        dialect_opts={"paramstyle": "named"},
    )
    with context.begin_transaction():
        context.run_migrations()


def run_online() -> None:
    given: Connection | None = config.attributes.get("connection")
    if given is not None:
        _configure(given)
        with context.begin_transaction():
            context.run_migrations()
        return
    from backend.storage.db import Database  # the service's SQLite pragmas, foreign keys off

    db = Database(_url())
    try:
        with db.migration_connection() as connection:
            _configure(connection)
            with context.begin_transaction():
                context.run_migrations()
    finally:
        db.dispose()


if context.is_offline_mode():
    run_offline()
else:
    run_online()
