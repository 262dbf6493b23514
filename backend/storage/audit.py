"""The audit trail: who did what, when (DESIGN.md §5, issue 4).

``AuditLog.record`` is synchronous and thread-safe (a session per call) and never raises into its
caller: an E-STOP must not fail because the disk is full. A failed write is logged and counted in
``failures``. ``recent`` reads the newest events first, for the ``GET /audit`` page.
"""

from __future__ import annotations

import logging
import math
import threading
from typing import Any

from sqlalchemy import select

from backend.storage.db import Database
from backend.storage.models import ACTOR_KINDS, AuditEvent

log = logging.getLogger("shieldcare.audit")
MAX_LIMIT = 1000
_ACTOR_MAX = 200
_ACTION_MAX = 100


def _jsonable(value: Any, depth: int = 0) -> Any:
    """``value`` as plain JSON: non-finite floats and unknown objects become text."""
    if depth > 20:
        return str(value)
    if isinstance(value, bool | int | str) or value is None:
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else str(value)
    if isinstance(value, dict):
        return {str(k): _jsonable(v, depth + 1) for k, v in value.items()}
    if isinstance(value, list | tuple | set | frozenset):
        return [_jsonable(v, depth + 1) for v in value]
    return str(value)


def event_dict(event: AuditEvent) -> dict[str, Any]:
    """An event as the API shows it."""
    return {
        "id": event.id,
        "t": event.t.isoformat(),
        "actor": event.actor,
        "actor_kind": event.actor_kind,
        "action": event.action,
        "detail": event.detail,
        "session_id": event.session_id,
    }


class AuditLog:
    """Writes and reads the ``audit_events`` table of ``db``."""

    def __init__(self, db: Database) -> None:
        self._db = db
        self._lock = threading.Lock()
        self._failures = 0

    @property
    def db(self) -> Database:
        """The database it writes to."""
        return self._db

    @property
    def failures(self) -> int:
        """How many events could not be written."""
        with self._lock:
            return self._failures

    def record(
        self,
        actor: str,
        action: str,
        detail: dict[str, Any] | None = None,
        *,
        kind: str = "user",
        session_id: int | None = None,
    ) -> None:
        """Write one event; a database error is logged and counted, never raised."""
        if kind not in ACTOR_KINDS:
            log.error("audit: unknown actor kind %r for %s; recorded as system", kind, action)
            kind = "system"
        try:
            with self._db.session() as s:
                s.add(
                    AuditEvent(
                        actor=actor[:_ACTOR_MAX],
                        actor_kind=kind,
                        action=action[:_ACTION_MAX],
                        detail=_jsonable(detail) if detail is not None else None,
                        session_id=session_id,
                    )
                )
        except Exception:
            with self._lock:
                self._failures += 1
            log.exception("audit: could not write %s by %s", action, actor)

    def recent(
        self,
        limit: int = 100,
        *,
        action: str | None = None,
        actor: str | None = None,
        before_id: int | None = None,
    ) -> list[dict[str, Any]]:
        """Up to ``limit`` (≤ 1000) events, newest first, optionally filtered."""
        query = select(AuditEvent).order_by(AuditEvent.id.desc())
        if action is not None:
            query = query.where(AuditEvent.action == action)
        if actor is not None:
            query = query.where(AuditEvent.actor == actor)
        if before_id is not None:
            query = query.where(AuditEvent.id < before_id)
        query = query.limit(max(1, min(limit, MAX_LIMIT)))
        with self._db.session() as s:
            return [event_dict(e) for e in s.scalars(query)]
