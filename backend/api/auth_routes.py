"""Sign-in: first-admin setup, login, logout, and who am I (issue 4, docs/AUTH.md).

Login sets the HttpOnly, SameSite=Strict cookie ``shieldcare_session`` and answers the session's
CSRF token, which the browser sends back as ``X-CSRF-Token`` on every state change. A wrong name
and a wrong password get the same answer after the same argon2 work; failures per (name, client)
are rate-limited (429 with Retry-After). Every attempt, setup and logout is audited.
"""

from __future__ import annotations

import threading
from typing import Annotated, Any

from fastapi import APIRouter, Request, Response
from pydantic import BaseModel, ConfigDict, Field
from sqlalchemy import select

from backend.api.deps import SESSION_COOKIE, Principal, Viewer, audit, client_host
from backend.api.problems import Problem
from backend.auth import passwords, tokens, users
from backend.auth.ratelimit import LoginLimiter
from backend.auth.roles import Role
from backend.settings import Settings
from backend.storage.audit import AuditLog
from backend.storage.db import Database
from backend.storage.models import NAME_MAX, AuthSession, User

router = APIRouter(tags=["auth"])

_setup_lock = threading.Lock()
_limiter_lock = threading.Lock()
WRONG = "wrong name or password"


class LoginBody(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)

    name: str = Field(min_length=1, max_length=NAME_MAX)
    password: str = Field(min_length=1, max_length=passwords.MAX_LENGTH)


class SetupBody(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)

    name: Annotated[str, Field(min_length=1, max_length=NAME_MAX, pattern=users.NAME_PATTERN)]
    password: str = Field(min_length=1, max_length=passwords.MAX_LENGTH)


def login_limiter(request: Request) -> LoginLimiter:
    """The app's login limiter (``app.state.login_limiter``, made from the settings if unset)."""
    state = request.app.state
    with _limiter_lock:
        limiter: LoginLimiter | None = getattr(state, "login_limiter", None)
        if limiter is None:
            settings: Settings = state.settings
            limiter = LoginLimiter(settings.login_attempts, settings.login_window_s)
            state.login_limiter = limiter
        return limiter


def _set_cookie(response: Response, token: str, settings: Settings) -> None:
    response.set_cookie(
        SESSION_COOKIE,
        token,
        max_age=settings.session_ttl_s,
        path="/",
        secure=settings.cookie_secure,
        httponly=True,
        samesite="strict",
    )


def _signed_in(
    db: Database, settings: Settings, user_id: int, response: Response
) -> dict[str, Any]:
    with db.session() as s:
        tokens.prune_sessions(s)
        token, row = tokens.create_session(s, user_id, settings.session_ttl_s)
        user = s.get(User, user_id)
        assert user is not None
        body = {"user": users.public(user), "csrf_token": row.csrf_token}
    _set_cookie(response, token, settings)
    return body


@router.get("/setup")
def setup_needed(request: Request) -> dict[str, bool]:
    """Whether the service still needs its first admin (no auth)."""
    db: Database = request.app.state.db
    with db.session() as s:
        return {"needs_setup": users.count_users(s) == 0}


@router.post("/setup", status_code=201)
def setup(body: SetupBody, request: Request, response: Response) -> dict[str, Any]:
    """Create the first admin (only while there is no user at all) and sign them in."""
    db: Database = request.app.state.db
    log: AuditLog = request.app.state.audit
    with _setup_lock, db.session() as s:
        if users.count_users(s) > 0:
            raise Problem(409, "the service is already set up; sign in instead")
        try:
            user = users.create_user(s, body.name, body.password, Role.ADMIN)
        except (users.UserError, passwords.WeakPassword) as exc:
            raise Problem(422, str(exc)) from None
        user_id = user.id
    log.record(f"user:{body.name}", "auth.setup", {"client": client_host(request)})
    return _signed_in(db, request.app.state.settings, user_id, response)


@router.post("/auth/login")
def login(body: LoginBody, request: Request, response: Response) -> dict[str, Any]:
    """Sign in with name and password: sets the session cookie, answers the CSRF token."""
    db: Database = request.app.state.db
    log: AuditLog = request.app.state.audit
    host = client_host(request)
    actor = f"user:{body.name}"
    limiter = login_limiter(request)
    key = limiter.key(body.name, host)
    wait = limiter.retry_after(key)
    if wait is not None:
        log.record(actor, "auth.login.limited", {"client": host})
        raise Problem(
            429,
            f"too many failed sign-ins; try again in {wait} s",
            headers={"Retry-After": str(wait)},
        )
    with db.session() as s:
        user = users.find_by_name(s, body.name)
    if user is None:
        passwords.burn_verify(body.password)
        reason: str | None = "unknown user"
    elif not passwords.verify_password(user.password_hash, body.password):
        reason = "wrong password"
    elif user.disabled:
        reason = "user disabled"
    else:
        reason = None
    if reason is not None or user is None:
        limiter.failure(key)
        log.record(actor, "auth.login.failed", {"client": host, "reason": reason})
        raise Problem(401, WRONG, headers={"WWW-Authenticate": "Bearer"})
    limiter.reset(key)
    if passwords.needs_rehash(user.password_hash):
        new_hash = passwords.hash_password(body.password)
        with db.session() as s:
            fresh = s.get(User, user.id)
            if fresh is not None:
                fresh.password_hash = new_hash
    log.record(f"user:{user.name}", "auth.login", {"client": host})
    return _signed_in(db, request.app.state.settings, user.id, response)


@router.post("/auth/logout", status_code=204)
def logout(principal: Viewer, request: Request) -> Response:
    """End the login session and clear its cookie."""
    if principal.login_session_id is None:
        raise Problem(400, "an API key does not sign out; an admin revokes it instead")
    db: Database = request.app.state.db
    with db.session() as s:
        tokens.revoke_session(s, principal.login_session_id)
    audit(request, principal, "auth.logout", {"client": client_host(request)})
    settings: Settings = request.app.state.settings
    response = Response(status_code=204)
    response.delete_cookie(
        SESSION_COOKIE, path="/", secure=settings.cookie_secure, httponly=True, samesite="strict"
    )
    return response


@router.get("/auth/me")
def me(principal: Viewer, request: Request) -> dict[str, Any]:
    """Who is calling, with the CSRF token of a cookie session (None for an API key)."""
    csrf: str | None = None
    if principal.login_session_id is not None:
        db: Database = request.app.state.db
        with db.session() as s:
            csrf = s.scalar(
                select(AuthSession.csrf_token).where(AuthSession.id == principal.login_session_id)
            )
    return _me(principal, csrf)


def _me(principal: Principal, csrf: str | None) -> dict[str, Any]:
    return {
        "kind": principal.kind,
        "id": principal.id,
        "name": principal.name,
        "role": principal.role.api_name,
        "actor": principal.actor,
        "csrf_token": csrf,
    }
