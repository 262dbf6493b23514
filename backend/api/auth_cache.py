"""A short-lived in-memory cache of who a credential is, so that most requests — E-STOP above
all — are authenticated without a database query or a worker-thread hop.

An entry maps the sha256 of a cookie token or API key to the caller (and the session's CSRF
token and expiry). It is trusted for ``TTL_S`` at most, and never after any change to users,
API keys or login sessions made through this process: every flush or bulk update touching those
tables bumps ``generation``, and an entry from an older generation is a miss. The generation is
read *before* the database lookup that fills an entry, so a lookup racing a change is never
cached as current. A change made by another process (a second service on a shared database,
``shieldcare user add``) is seen within ``TTL_S``.
"""

from __future__ import annotations

import datetime as dt
import threading
import time
from dataclasses import dataclass
from typing import Any

from sqlalchemy import event
from sqlalchemy.orm import Session

from backend.storage.models import ApiKey, AuthSession, User

TTL_S = 2.0
MAX_ENTRIES = 4096
_AUTH_TABLES = frozenset({"users", "api_keys", "auth_sessions"})
_AUTH_MODELS = (User, ApiKey, AuthSession)


@dataclass(frozen=True, slots=True)
class Entry:
    principal: Any  #: backend.api.deps.Principal
    csrf: str | None  #: the login session's CSRF token (None for an API key)
    expires_at: dt.datetime | None  #: the login session's expiry
    generation: int
    cached_at: float


class AuthCache:
    """token digest → Entry; thread-safe."""

    def __init__(self) -> None:
        self.generation = 0
        self._entries: dict[str, Entry] = {}
        self._lock = threading.Lock()

    def bump(self) -> None:
        """Something about users, keys or sessions changed: forget everything."""
        with self._lock:
            self.generation += 1
            self._entries.clear()

    def get(self, digest: str) -> Entry | None:
        e = self._entries.get(digest)
        if e is None:
            return None
        if e.generation != self.generation or time.monotonic() - e.cached_at > TTL_S:
            return None
        if e.expires_at is not None and e.expires_at <= dt.datetime.now(dt.UTC):
            return None
        return e

    def put(self, digest: str, principal: Any, csrf: str | None,
            expires_at: dt.datetime | None, generation: int) -> None:
        with self._lock:
            if generation != self.generation:
                return  # something changed during the lookup
            if len(self._entries) >= MAX_ENTRIES:
                self._entries.clear()
            self._entries[digest] = Entry(principal, csrf, expires_at, generation,
                                          time.monotonic())


CACHE = AuthCache()


@event.listens_for(Session, "after_flush")
def _after_flush(session: Session, _ctx: Any) -> None:
    if any(isinstance(o, _AUTH_MODELS) for o in (*session.dirty, *session.deleted, *session.new)):
        session.info["auth_changed"] = True
        CACHE.bump()


@event.listens_for(Session, "do_orm_execute")
def _bulk(state: Any) -> None:
    if state.is_update or state.is_delete:
        tables = {t.name for t in getattr(state.statement, "_from_objects", ()) if
                  hasattr(t, "name")}
        table = getattr(state.statement, "table", None)
        if table is not None and hasattr(table, "name"):
            tables.add(table.name)
        if tables & _AUTH_TABLES:
            state.session.info["auth_changed"] = True
            CACHE.bump()


@event.listens_for(Session, "after_commit")
def _after_commit(session: Session) -> None:
    if session.info.pop("auth_changed", False):
        CACHE.bump()  # again: a lookup that read before the commit is not cached as current
