"""The tables as SQLAlchemy 2 declarative models: users, API keys, login sessions, audit events.

Times are stored in UTC and read back timezone-aware (:class:`UTCDateTime`). Constraint names
follow :data:`NAMING_CONVENTION`, so Alembic (batch mode on SQLite) can find them again. Issue 5
adds patients, fitting sessions (``fitting_sessions``) and samples in later migrations;
``audit_events.session_id`` will then point at a fitting session.
"""

from __future__ import annotations

import datetime as dt
from typing import Any

from sqlalchemy import (
    JSON,
    Boolean,
    CheckConstraint,
    DateTime,
    Dialect,
    Float,
    ForeignKey,
    Integer,
    MetaData,
    String,
    TypeDecorator,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, validates

NAMING_CONVENTION = {
    "ix": "ix_%(table_name)s_%(column_0_name)s",
    "uq": "uq_%(table_name)s_%(column_0_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}
ROLES = ("viewer", "caregiver", "supervisor", "admin")
SCOPES = ("operate", "read")
ACTOR_KINDS = ("user", "api_key", "board", "system", "safety")
NAME_MAX = 64  #: user and API key names
HASH_LEN = 64  #: sha256 hex


def utcnow() -> dt.datetime:
    """Now, timezone-aware UTC."""
    return dt.datetime.now(dt.UTC)


class UTCDateTime(TypeDecorator[dt.datetime]):
    """A UTC instant: aware datetimes in, aware UTC datetimes out (naive UTC inside SQLite)."""

    impl = DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value: dt.datetime | None, dialect: Dialect) -> dt.datetime | None:
        if value is None:
            return None
        if value.tzinfo is None:
            raise ValueError("naive datetime given; use an aware UTC time (models.utcnow())")
        value = value.astimezone(dt.UTC)
        return value.replace(tzinfo=None) if dialect.name == "sqlite" else value

    def process_result_value(
        self, value: dt.datetime | None, dialect: Dialect
    ) -> dt.datetime | None:
        if value is None:
            return None
        return value.replace(tzinfo=dt.UTC) if value.tzinfo is None else value.astimezone(dt.UTC)


def _in(column: str, values: tuple[str, ...]) -> str:
    return f"{column} IN ({', '.join(repr(v) for v in values)})"


class Base(DeclarativeBase):
    metadata = MetaData(naming_convention=NAMING_CONVENTION)
    type_annotation_map = {dt.datetime: UTCDateTime(), dict[str, Any]: JSON()}  # noqa: RUF012


class User(Base):
    """A person who signs in. ``name_key`` (lower-case name) makes names unique ignoring case."""

    __tablename__ = "users"
    __table_args__ = (CheckConstraint(_in("role", ROLES), name="role"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(NAME_MAX))
    name_key: Mapped[str] = mapped_column(String(NAME_MAX), unique=True)
    role: Mapped[str] = mapped_column(String(16))
    password_hash: Mapped[str] = mapped_column(String(255))
    created_at: Mapped[dt.datetime] = mapped_column(default=utcnow)
    disabled: Mapped[bool] = mapped_column(Boolean, default=False)

    @validates("name")
    def _set_name_key(self, _key: str, name: str) -> str:
        self.name_key = name.lower()
        return name


class ApiKey(Base):
    """A secret for a machine (the bed controller). Only its sha256 is stored."""

    __tablename__ = "api_keys"
    __table_args__ = (CheckConstraint(_in("scope", SCOPES), name="scope"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(NAME_MAX))
    #: the first characters of the secret, shown to people to tell keys apart
    prefix: Mapped[str] = mapped_column(String(16))
    key_hash: Mapped[str] = mapped_column(String(HASH_LEN), unique=True)
    scope: Mapped[str] = mapped_column(String(16))
    created_by: Mapped[int | None] = mapped_column(ForeignKey("users.id", ondelete="SET NULL"))
    created_at: Mapped[dt.datetime] = mapped_column(default=utcnow)
    revoked_at: Mapped[dt.datetime | None]
    last_used_at: Mapped[dt.datetime | None]


class AuthSession(Base):
    """A server-side login session behind the ``shieldcare_session`` cookie."""

    __tablename__ = "auth_sessions"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    token_hash: Mapped[str] = mapped_column(String(HASH_LEN), unique=True)
    user_id: Mapped[int] = mapped_column(
        ForeignKey("users.id", ondelete="CASCADE"), index=True
    )
    csrf_token: Mapped[str] = mapped_column(String(64))
    created_at: Mapped[dt.datetime] = mapped_column(default=utcnow)
    expires_at: Mapped[dt.datetime]
    revoked_at: Mapped[dt.datetime | None]


class AuditEvent(Base):
    """One line of the audit trail: who (actor, actor_kind) did what (action, detail) when (t)."""

    __tablename__ = "audit_events"
    __table_args__ = (CheckConstraint(_in("actor_kind", ACTOR_KINDS), name="actor_kind"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    t: Mapped[dt.datetime] = mapped_column(default=utcnow)
    actor: Mapped[str] = mapped_column(String(200), index=True)
    actor_kind: Mapped[str] = mapped_column(String(16))
    action: Mapped[str] = mapped_column(String(100), index=True)
    detail: Mapped[dict[str, Any] | None]
    #: the fitting session (issue 5) the event belongs to, if any
    session_id: Mapped[int | None] = mapped_column(Integer, index=True)


class Patient(Base):
    """A patient the shield is fitted to. ``identifier`` is the ward's own id (unique, case
    ignored through ``identifier_key``); BMI is derived from height and weight. Soft-deleted
    (``deleted_at``) so the history stays."""

    __tablename__ = "patients"
    __table_args__ = (
        CheckConstraint("height_cm IS NULL OR (height_cm >= 50 AND height_cm <= 250)",
                        name="height"),
        CheckConstraint("weight_kg IS NULL OR (weight_kg >= 10 AND weight_kg <= 400)",
                        name="weight"),
        CheckConstraint("target_n IS NULL OR (target_n >= 3 AND target_n <= 8)", name="target"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    identifier: Mapped[str] = mapped_column(String(NAME_MAX))
    identifier_key: Mapped[str] = mapped_column(String(NAME_MAX), unique=True)
    name: Mapped[str] = mapped_column(String(200))
    bed: Mapped[str | None] = mapped_column(String(NAME_MAX))
    height_cm: Mapped[float | None] = mapped_column(Float)
    weight_kg: Mapped[float | None] = mapped_column(Float)
    notes: Mapped[str | None] = mapped_column(String(4000))
    #: the preferred target contact force, N
    target_n: Mapped[float | None] = mapped_column(Float)
    created_at: Mapped[dt.datetime] = mapped_column(default=utcnow)
    updated_at: Mapped[dt.datetime] = mapped_column(default=utcnow)
    deleted_at: Mapped[dt.datetime | None]

    @validates("identifier")
    def _set_identifier_key(self, _key: str, identifier: str) -> str:
        self.identifier_key = identifier.lower()
        return identifier

    @property
    def bmi(self) -> float | None:
        """Body-mass index, kg/m², when height and weight are known."""
        if self.height_cm is None or self.weight_kg is None:
            return None
        return round(self.weight_kg / (self.height_cm / 100.0) ** 2, 1)
