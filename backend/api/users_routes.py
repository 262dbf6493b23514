"""Users, API keys (admin) and the audit trail (supervisor and up) — issue 4, docs/AUTH.md.

Every change is audited with who did it. No answer ever carries a password or key hash; a new
API key's secret is in its creation answer only.
"""

from __future__ import annotations

import threading
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Path, Query, Request, Response
from pydantic import BaseModel, ConfigDict, Field
from sqlalchemy import select

from backend.api.deps import Admin, Supervisor, audit
from backend.api.problems import Problem
from backend.auth import passwords, tokens, users
from backend.auth.roles import Role
from backend.storage.audit import MAX_LIMIT, AuditLog
from backend.storage.db import Database
from backend.storage.models import NAME_MAX, ApiKey, User

router = APIRouter()

RoleName = Literal["viewer", "caregiver", "supervisor", "admin"]
Name = Annotated[str, Field(min_length=1, max_length=NAME_MAX, pattern=users.NAME_PATTERN)]
Password = Annotated[str, Field(min_length=passwords.MIN_LENGTH, max_length=passwords.MAX_LENGTH)]
ItemId = Annotated[int, Path(ge=1, le=2**63 - 1)]
_admins_lock = threading.Lock()  # "the last enabled admin" is checked and changed under it


class NewUser(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)

    name: Name
    password: Password
    role: RoleName


class UserChange(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)

    role: RoleName | None = None
    disabled: bool | None = None
    password: Password | None = None


class NewApiKey(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)

    name: Name
    scope: Literal["operate", "read"]


def _db(request: Request) -> Database:
    db: Database = request.app.state.db
    return db


def _key_public(key: ApiKey) -> dict[str, Any]:
    return {
        "id": key.id,
        "name": key.name,
        "prefix": key.prefix,
        "scope": key.scope,
        "created_by": key.created_by,
        "created_at": key.created_at.isoformat(),
        "revoked_at": key.revoked_at.isoformat() if key.revoked_at else None,
        "last_used_at": key.last_used_at.isoformat() if key.last_used_at else None,
    }


# -- users ----------------------------------------------------------------------------------
@router.get("/users", tags=["users"])
def list_users(principal: Admin, request: Request) -> dict[str, list[dict[str, Any]]]:
    """Every user, oldest first."""
    with _db(request).session() as s:
        return {"users": [users.public(u) for u in s.scalars(select(User).order_by(User.id))]}


@router.post("/users", tags=["users"], status_code=201)
def create_user(body: NewUser, principal: Admin, request: Request) -> dict[str, Any]:
    """Add a user with a role and an initial password."""
    try:
        with _db(request).session() as s:
            user = users.create_user(s, body.name, body.password, Role.parse(body.role))
            out = users.public(user)
    except users.DuplicateName as exc:
        raise Problem(409, str(exc)) from None
    except (users.UserError, passwords.WeakPassword) as exc:
        raise Problem(422, str(exc)) from None
    detail = {"user_id": out["id"], "name": body.name, "role": body.role}
    audit(request, principal, "user.create", detail)
    return out


@router.patch("/users/{user_id}", tags=["users"])
def change_user(
    user_id: ItemId, body: UserChange, principal: Admin, request: Request
) -> dict[str, Any]:
    """Change a user's role, enable/disable them, or set a new password."""
    changes: dict[str, Any] = {}
    with _admins_lock, _db(request).session() as s:
        user = s.get(User, user_id)
        if user is None:
            raise Problem(404, f"there is no user {user_id}")
        stays_admin = (body.role or user.role) == "admin"
        stays_enabled = not (body.disabled if body.disabled is not None else user.disabled)
        was_admin = user.role == "admin" and not user.disabled
        if was_admin and not (stays_admin and stays_enabled) and users.count_enabled_admins(s) <= 1:
            raise Problem(409, f"{user.name} is the last enabled admin; make another admin first")
        if body.password is not None:
            try:
                passwords.check_policy(body.password, user.name)
            except passwords.WeakPassword as exc:
                raise Problem(422, str(exc)) from None
            user.password_hash = passwords.hash_password(body.password)
            changes["password"] = "changed"
        if body.role is not None and body.role != user.role:
            changes["role"] = {"from": user.role, "to": body.role}
            user.role = body.role
        if body.disabled is not None and body.disabled != user.disabled:
            changes["disabled"] = body.disabled
            user.disabled = body.disabled
        if "password" in changes or changes.get("disabled") is True:
            keep = principal.login_session_id if principal.id == user.id else None
            tokens.revoke_user_sessions(s, user.id, keep=keep)
        out = users.public(user)
    if changes:
        detail = {"user_id": user_id, "name": out["name"], **changes}
        audit(request, principal, "user.update", detail)
    return out


# -- API keys -------------------------------------------------------------------------------
@router.get("/api-keys", tags=["api-keys"])
def list_api_keys(principal: Admin, request: Request) -> dict[str, list[dict[str, Any]]]:
    """Every API key, revoked ones included (never the secret or its hash)."""
    with _db(request).session() as s:
        keys = s.scalars(select(ApiKey).order_by(ApiKey.id))
        return {"api_keys": [_key_public(k) for k in keys]}


@router.post("/api-keys", tags=["api-keys"], status_code=201)
def create_api_key(body: NewApiKey, principal: Admin, request: Request) -> dict[str, Any]:
    """A new API key. The answer holds its secret: the only time anyone sees it."""
    with _db(request).session() as s:
        clash = s.scalars(
            select(ApiKey).where(ApiKey.name == body.name, ApiKey.revoked_at.is_(None))
        ).first()
        if clash is not None:
            raise Problem(409, f"an API key named {body.name!r} is in use; revoke it first")
        creator = principal.id if principal.kind == "user" else None
        secret, key = tokens.create_api_key(s, body.name, body.scope, creator)
        out = {**_key_public(key), "secret": secret}
    detail = {"key_id": out["id"], "name": body.name, "scope": body.scope, "prefix": out["prefix"]}
    audit(request, principal, "api_key.create", detail)
    return out


@router.delete("/api-keys/{key_id}", tags=["api-keys"], status_code=204)
def revoke_api_key(key_id: ItemId, principal: Admin, request: Request) -> Response:
    """Revoke a key: it stops working at once."""
    with _db(request).session() as s:
        key = tokens.revoke_api_key(s, key_id)
        if key is None:
            raise Problem(404, f"there is no API key {key_id}")
        name = key.name
    audit(request, principal, "api_key.revoke", {"key_id": key_id, "name": name})
    return Response(status_code=204)


# -- audit ----------------------------------------------------------------------------------
@router.get("/audit", tags=["audit"])
def audit_trail(
    principal: Supervisor,
    request: Request,
    action: Annotated[str | None, Query(max_length=100)] = None,
    actor: Annotated[str | None, Query(max_length=200)] = None,
    before_id: Annotated[int | None, Query(ge=1, le=2**63 - 1)] = None,
    limit: Annotated[int, Query(ge=1, le=MAX_LIMIT)] = 100,
) -> dict[str, Any]:
    """The newest events first; page back with ``before_id`` = the answer's ``next_before_id``."""
    log: AuditLog = request.app.state.audit
    events = log.recent(limit, action=action, actor=actor, before_id=before_id)
    following = events[-1]["id"] if len(events) == limit else None
    return {"events": events, "next_before_id": following}
