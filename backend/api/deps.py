"""Who is calling: credentials → :class:`Principal`, and the role each route requires (issue 4).

Credentials, in this order: ``Authorization: Bearer sk_…`` or ``X-API-Key: sk_…`` (an API key;
scope ``operate`` acts as a caregiver, ``read`` as a viewer), else the HttpOnly cookie
``shieldcare_session`` (a login session). A cookie-authenticated POST/PUT/PATCH/DELETE must carry
the session's CSRF token in ``X-CSRF-Token``. Use in routes::

    def fit(principal: Caregiver) -> ...
    def fit(principal: Principal = Depends(require(Role.CAREGIVER))) -> ...

The dependency is async: a credential seen in the last 2 s comes from an in-memory cache that
any change to users, keys or sessions clears (auth_cache.py); else its database lookup runs in
FastAPI's threadpool.
"""

from __future__ import annotations

import hmac
import threading
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from typing import Annotated, Any, Literal

from fastapi import Depends, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.security import APIKeyCookie, APIKeyHeader, HTTPAuthorizationCredentials, HTTPBearer

from backend.api.auth_cache import CACHE
from backend.api.problems import Problem
from backend.auth import tokens
from backend.auth.roles import ROLE_NAMES, SCOPE_ROLES, Role
from backend.storage.audit import AuditLog
from backend.storage.db import Database

__all__ = [
    "ROLE_NAMES",
    "SESSION_COOKIE",
    "Admin",
    "Caregiver",
    "Principal",
    "Role",
    "Supervisor",
    "Viewer",
    "audit",
    "client_host",
    "require",
    "require_any",
]

SESSION_COOKIE = "shieldcare_session"
CSRF_HEADER = "X-CSRF-Token"
SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
_CHALLENGE = {"WWW-Authenticate": "Bearer"}

_cookie = APIKeyCookie(
    name=SESSION_COOKIE, auto_error=False, description="login session (POST /auth/login)"
)
_bearer = HTTPBearer(auto_error=False, description="an API key: Authorization: Bearer sk_…")
_key_header = APIKeyHeader(name="X-API-Key", auto_error=False, description="an API key: sk_…")


@dataclass(frozen=True)
class Principal:
    """An authenticated caller: a signed-in user or an API key."""

    kind: Literal["user", "api_key"]
    id: int
    name: str
    role: Role
    #: the login session (cookie callers), for logout and the CSRF token
    login_session_id: int | None = None

    @property
    def actor(self) -> str:
        """The audit trail's name for the caller: ``user:alice``, ``key:bed-7``."""
        return f"user:{self.name}" if self.kind == "user" else f"key:{self.name}"


def _unauthorized(detail: str) -> Problem:
    return Problem(401, detail, headers=dict(_CHALLENGE))


def client_host(request: Request) -> str:
    """The caller's address, as the rate limit and the audit trail name it."""
    return request.client.host if request.client else "unknown"


def audit(
    request: Request, principal: Principal, action: str, detail: dict[str, Any] | None = None
) -> None:
    """Record ``action`` by ``principal`` in the audit trail (never raises)."""
    log: AuditLog = request.app.state.audit
    log.record(principal.actor, action, detail, kind=principal.kind)


def _lookup(db: Database, kind: str, secret: str) -> tuple[Principal, str | None, Any]:
    """The caller for an API key or a cookie token, its CSRF token and expiry; 401 if none."""
    with db.session() as s:
        if kind == "api_key":
            key = tokens.lookup_api_key(s, secret)
            if key is None:
                raise _unauthorized("the API key is not valid or has been revoked")
            return Principal("api_key", key.id, key.name, SCOPE_ROLES[key.scope]), None, None
        found = tokens.lookup_session(s, secret)
        if found is None:
            raise _unauthorized("your session has expired or ended; sign in again")
        session, user = found
        principal = Principal("user", user.id, user.name, Role.parse(user.role), session.id)
        return principal, session.csrf_token, session.expires_at


def _credential(
    request: Request,
    cookie: str | None,
    bearer: HTTPAuthorizationCredentials | None,
    api_key: str | None,
) -> tuple[str, str]:
    """(kind, secret) of the credentials the caller sent; 401 if none."""
    if request.headers.get("authorization") is not None:
        if bearer is None:
            raise _unauthorized("use Authorization: Bearer sk_… with an API key")
        return "api_key", bearer.credentials
    if api_key is not None:
        return "api_key", api_key
    if cookie:
        return "cookie", cookie
    raise _unauthorized("sign in, or send an API key (Authorization: Bearer sk_…)")


def _check_csrf(request: Request, kind: str, csrf: str | None) -> None:
    if kind == "cookie" and request.method not in SAFE_METHODS:
        sent = request.headers.get(CSRF_HEADER, "")
        if not hmac.compare_digest(sent.encode(), (csrf or "").encode()):
            raise Problem(403, "missing or wrong CSRF token")


async def authenticate(
    request: Request,
    cookie: str | None,
    bearer: HTTPAuthorizationCredentials | None,
    api_key: str | None,
) -> Principal:
    """The caller, from whichever credentials it sent; 401/403 problems otherwise.

    From the in-memory cache (backend/api/auth_cache.py) when it can: no database query, no
    worker thread — E-STOP's path; else looked up in a worker thread and cached.
    """
    kind, secret = _credential(request, cookie, bearer, api_key)
    digest = tokens.hash_token(secret)
    entry = CACHE.get(digest)
    if entry is not None:
        principal: Principal = entry.principal
        csrf = entry.csrf
    else:
        generation = CACHE.generation  # before the lookup: see auth_cache.py
        db: Database = request.app.state.db
        principal, csrf, expires = await run_in_threadpool(_lookup, db, kind, secret)
        CACHE.put(digest, principal, csrf, expires, generation)
    _check_csrf(request, kind, csrf)
    return principal


_lock = threading.Lock()
_cache: dict[Role, Callable[..., Awaitable[Principal]]] = {}


def require(role: Role) -> Callable[..., Awaitable[Principal]]:
    """A dependency giving the caller's :class:`Principal` if its role is ``role`` or higher."""
    with _lock:
        if role in _cache:
            return _cache[role]

        async def dependency(
            request: Request,
            cookie: Annotated[str | None, Depends(_cookie)],
            bearer: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
            api_key: Annotated[str | None, Depends(_key_header)],
        ) -> Principal:
            principal = await authenticate(request, cookie, bearer, api_key)
            if principal.role < role:
                raise Problem(
                    403,
                    f"this needs the {role.api_name} role or higher "
                    f"({principal.actor} is {principal.role.api_name})",
                    required_role=role.api_name,
                )
            return principal

        dependency.__name__ = f"require_{role.api_name}"
        _cache[role] = dependency
        return dependency


#: any authenticated caller, whatever its role (E-STOP)
require_any = require(Role.VIEWER)

Viewer = Annotated[Principal, Depends(require(Role.VIEWER))]
Caregiver = Annotated[Principal, Depends(require(Role.CAREGIVER))]
Supervisor = Annotated[Principal, Depends(require(Role.SUPERVISOR))]
Admin = Annotated[Principal, Depends(require(Role.ADMIN))]
