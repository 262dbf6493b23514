"""The tables as SQLAlchemy 2 declarative models: users, API keys, login sessions, audit events,
patients, fitting sessions with their per-joint metrics and sample stream (docs/STORAGE.md).

Times are stored in UTC and read back timezone-aware (:class:`UTCDateTime`). Constraint names
follow :data:`NAMING_CONVENTION`, so Alembic (batch mode on SQLite) can find them again.
``audit_events.session_id`` points at the fitting session an event belongs to.
"""

from __future__ import annotations

import datetime as dt
from typing import Any

from sqlalchemy import (
    JSON,
    BigInteger,
    Boolean,
    CheckConstraint,
    DateTime,
    Dialect,
    Float,
    ForeignKey,
    Index,
    Integer,
    LargeBinary,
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
OUTCOMES = ("fitted", "retracted", "aborted", "fault", "interrupted")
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
    #: the fitting session the event belongs to, if any
    session_id: Mapped[int | None] = mapped_column(
        ForeignKey("fitting_sessions.id", ondelete="SET NULL"), index=True
    )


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


class FittingSession(Base):
    """One fit of the shield to a patient, from the fit command until the shield is stowed
    again (or the fault's release is recorded). ``outcome`` is NULL while it is in progress.
    ``loop_t0_s`` is the control loop's clock at the start: the stored samples' times minus it
    are the seconds since the session started."""

    __tablename__ = "fitting_sessions"
    __table_args__ = (
        CheckConstraint("outcome IS NULL OR " + _in("outcome", OUTCOMES), name="outcome"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    #: NULL for a training session on a virtual patient, or a patient not on record
    patient_id: Mapped[int | None] = mapped_column(
        ForeignKey("patients.id", ondelete="SET NULL"), index=True
    )
    #: the patient's identifier as the fit named it
    patient: Mapped[str | None] = mapped_column(String(NAME_MAX), index=True)
    operator: Mapped[str] = mapped_column(String(200))
    strategy: Mapped[str] = mapped_column(String(16))
    target_n: Mapped[float] = mapped_column(Float)
    #: every controller parameter (ControlParams) and safety limit as they were
    params: Mapped[dict[str, Any]]
    limits: Mapped[dict[str, Any]]
    board_kind: Mapped[str | None] = mapped_column(String(32))
    board_id: Mapped[str | None] = mapped_column(String(64))
    training: Mapped[bool] = mapped_column(Boolean, default=False)
    started_at: Mapped[dt.datetime] = mapped_column(index=True)
    ended_at: Mapped[dt.datetime | None]
    outcome: Mapped[str | None] = mapped_column(String(16), index=True)
    #: seconds from the start until all four joints were fitted; NULL if they never were
    fit_time_s: Mapped[float | None] = mapped_column(Float)
    sample_count: Mapped[int] = mapped_column(Integer, default=0)
    loop_t0_s: Mapped[float] = mapped_column(Float)


class JointMetric(Base):
    """How one joint's fit went (backend/control/metrics.py; times in s since the session
    started, forces in N). NULL where the figure was not reached (no contact, never settled)."""

    __tablename__ = "joint_metrics"
    __table_args__ = (
        CheckConstraint("joint >= 1 AND joint <= 4", name="joint"),
        Index("uq_joint_metrics_session_id_joint", "session_id", "joint", unique=True),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    session_id: Mapped[int] = mapped_column(
        ForeignKey("fitting_sessions.id", ondelete="CASCADE")
    )
    joint: Mapped[int] = mapped_column(Integer)
    move_start_s: Mapped[float | None] = mapped_column(Float)  #: the window the figures use
    end_s: Mapped[float | None] = mapped_column(Float)
    contacted: Mapped[bool] = mapped_column(Boolean, default=False)
    contact_s: Mapped[float | None] = mapped_column(Float)
    time_to_contact_s: Mapped[float | None] = mapped_column(Float)
    steady_start_s: Mapped[float | None] = mapped_column(Float)
    settling_time_s: Mapped[float | None] = mapped_column(Float)
    rmse_n: Mapped[float | None] = mapped_column(Float)
    rmse_contact_n: Mapped[float | None] = mapped_column(Float)
    f_ss_n: Mapped[float | None] = mapped_column(Float)
    f_max_n: Mapped[float | None] = mapped_column(Float)
    overshoot_pct: Mapped[float | None] = mapped_column(Float)
    peak_n: Mapped[float | None] = mapped_column(Float)
    fit_time_s: Mapped[float | None] = mapped_column(Float)
    steady_window_s: Mapped[float | None] = mapped_column(Float)


class SampleChunk(Base):
    """Consecutive 200 Hz samples of one session, packed (backend/storage/samples.py): one row
    per recorder write (~50 samples, 0.25 s), not one row per sample — docs/STORAGE.md."""

    __tablename__ = "sample_chunks"
    __table_args__ = (Index("ix_sample_chunks_session_id_first_n", "session_id", "first_n"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    session_id: Mapped[int] = mapped_column(
        ForeignKey("fitting_sessions.id", ondelete="CASCADE")
    )
    first_n: Mapped[int] = mapped_column(BigInteger)  #: the loop cycle of the first sample
    count: Mapped[int] = mapped_column(Integer)
    t_first_s: Mapped[float] = mapped_column(Float)  #: loop clock of the first and last sample
    t_last_s: Mapped[float] = mapped_column(Float)
    layout: Mapped[int] = mapped_column(Integer)  #: the packing's version (samples.LAYOUT)
    data: Mapped[bytes] = mapped_column(LargeBinary)
