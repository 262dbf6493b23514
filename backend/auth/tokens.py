"""Login sessions and API keys: random secrets, of which only the sha256 is stored.

A session token (the cookie) and an API key (``sk_`` + 32 random bytes, urlsafe) are looked up by
their hash; expired or revoked ones, and sessions of disabled users, are invalid. Functions take
an open SQLAlchemy session and leave committing to its owner (``Database.session()``).
"""

from __future__ import annotations

import datetime as dt
import hashlib
import hmac
import secrets

from sqlalchemy import delete, or_, select, update
from sqlalchemy.orm import Session

from backend.storage.models import ApiKey, AuthSession, User, utcnow

API_KEY_PREFIX = "sk_"
#: how many characters of a key people see (``sk_`` and 8 more)
SHOWN_PREFIX_LEN = len(API_KEY_PREFIX) + 8
#: how often a key's last_used_at is written at most (s): not a write per request
LAST_USED_RESOLUTION_S = 60.0


def hash_token(secret: str) -> str:
    """sha256 hex of a session token or API key."""
    return hashlib.sha256(secret.encode("utf-8")).hexdigest()


def _same(a: str, b: str) -> bool:
    return hmac.compare_digest(a.encode("ascii"), b.encode("ascii"))


# -- login sessions -------------------------------------------------------------------------
def create_session(
    s: Session, user_id: int, ttl_s: float, *, now: dt.datetime | None = None
) -> tuple[str, AuthSession]:
    """A new login session for ``user_id``; returns the raw token (for the cookie) and the row."""
    now = now or utcnow()
    token = secrets.token_urlsafe(32)
    row = AuthSession(
        token_hash=hash_token(token),
        user_id=user_id,
        csrf_token=secrets.token_urlsafe(32),
        created_at=now,
        expires_at=now + dt.timedelta(seconds=ttl_s),
    )
    s.add(row)
    s.flush()
    return token, row


def lookup_session(
    s: Session, token: str, *, now: dt.datetime | None = None
) -> tuple[AuthSession, User] | None:
    """The live session for ``token`` and its (enabled) user, or None."""
    if not token or len(token) > 256:
        return None
    now = now or utcnow()
    digest = hash_token(token)
    found = s.execute(
        select(AuthSession, User)
        .join(User, User.id == AuthSession.user_id)
        .where(AuthSession.token_hash == digest)
    ).first()
    if found is None:
        return None
    session, user = found[0], found[1]
    if not _same(session.token_hash, digest):
        return None
    if session.revoked_at is not None or session.expires_at <= now or user.disabled:
        return None
    return session, user


def revoke_session(s: Session, session_id: int, *, now: dt.datetime | None = None) -> None:
    """End one login session."""
    s.execute(
        update(AuthSession)
        .where(AuthSession.id == session_id, AuthSession.revoked_at.is_(None))
        .values(revoked_at=now or utcnow())
    )


def revoke_user_sessions(
    s: Session, user_id: int, *, keep: int | None = None, now: dt.datetime | None = None
) -> None:
    """End every login session of ``user_id`` (but ``keep``, the caller's own)."""
    query = update(AuthSession).where(
        AuthSession.user_id == user_id, AuthSession.revoked_at.is_(None)
    )
    if keep is not None:
        query = query.where(AuthSession.id != keep)
    s.execute(query.values(revoked_at=now or utcnow()))


def prune_sessions(s: Session, *, now: dt.datetime | None = None) -> None:
    """Delete sessions that expired or were revoked (they can never be used again)."""
    now = now or utcnow()
    s.execute(
        delete(AuthSession).where(
            or_(AuthSession.expires_at <= now, AuthSession.revoked_at.is_not(None))
        )
    )


# -- API keys -------------------------------------------------------------------------------
def create_api_key(
    s: Session, name: str, scope: str, created_by: int | None
) -> tuple[str, ApiKey]:
    """A new API key; returns the secret (shown once, never stored) and the row."""
    secret = API_KEY_PREFIX + secrets.token_urlsafe(32)
    row = ApiKey(
        name=name,
        prefix=secret[:SHOWN_PREFIX_LEN],
        key_hash=hash_token(secret),
        scope=scope,
        created_by=created_by,
    )
    s.add(row)
    s.flush()
    return secret, row


def lookup_api_key(s: Session, secret: str, *, now: dt.datetime | None = None) -> ApiKey | None:
    """The unrevoked key for ``secret``, or None; notes when it was last used."""
    if not secret.startswith(API_KEY_PREFIX) or len(secret) > 256:
        return None
    digest = hash_token(secret)
    key = s.scalars(select(ApiKey).where(ApiKey.key_hash == digest)).first()
    if key is None or not _same(key.key_hash, digest) or key.revoked_at is not None:
        return None
    now = now or utcnow()
    last = key.last_used_at
    if last is None or (now - last).total_seconds() >= LAST_USED_RESOLUTION_S:
        key.last_used_at = now
    return key


def revoke_api_key(s: Session, key_id: int, *, now: dt.datetime | None = None) -> ApiKey | None:
    """Revoke a key at once (idempotent); None if there is no such key."""
    key = s.get(ApiKey, key_id)
    if key is not None and key.revoked_at is None:
        key.revoked_at = now or utcnow()
    return key
