"""Login sessions and API keys: only hashes stored; expired, revoked, disabled are invalid."""

from __future__ import annotations

import datetime as dt

from sqlalchemy import select

from backend.auth import tokens
from backend.auth.roles import Role
from backend.storage.db import Database
from backend.storage.models import ApiKey, AuthSession, User, utcnow

from .conftest import add_user


def test_session_roundtrip_and_only_the_hash_is_stored(db: Database) -> None:
    uid = add_user(db, "alice", Role.VIEWER)
    with db.session() as s:
        token, row = tokens.create_session(s, uid, 3600)
        sid = row.id
    with db.session() as s:
        stored = s.get(AuthSession, sid)
        assert stored is not None
        assert stored.token_hash == tokens.hash_token(token) != token
        found = tokens.lookup_session(s, token)
        assert found is not None
        assert found[0].id == sid and found[1].name == "alice"
        assert tokens.lookup_session(s, token + "x") is None
        assert tokens.lookup_session(s, "") is None


def test_session_expires(db: Database) -> None:
    uid = add_user(db, "alice", Role.VIEWER)
    now = utcnow()
    with db.session() as s:
        token, _ = tokens.create_session(s, uid, 60, now=now)
    with db.session() as s:
        assert tokens.lookup_session(s, token, now=now + dt.timedelta(seconds=59)) is not None
        assert tokens.lookup_session(s, token, now=now + dt.timedelta(seconds=60)) is None


def test_session_revoked_and_user_disabled(db: Database) -> None:
    uid = add_user(db, "alice", Role.VIEWER)
    with db.session() as s:
        t1, r1 = tokens.create_session(s, uid, 3600)
        t2, _ = tokens.create_session(s, uid, 3600)
        t3, r3 = tokens.create_session(s, uid, 3600)
    with db.session() as s:
        tokens.revoke_session(s, r1.id)
    with db.session() as s:
        assert tokens.lookup_session(s, t1) is None
        assert tokens.lookup_session(s, t2) is not None
        tokens.revoke_user_sessions(s, uid, keep=r3.id)
    with db.session() as s:
        assert tokens.lookup_session(s, t2) is None
        assert tokens.lookup_session(s, t3) is not None
        user = s.get(User, uid)
        assert user is not None
        user.disabled = True
    with db.session() as s:
        assert tokens.lookup_session(s, t3) is None


def test_prune_deletes_dead_sessions(db: Database) -> None:
    uid = add_user(db, "alice", Role.VIEWER)
    now = utcnow()
    with db.session() as s:
        tokens.create_session(s, uid, 60, now=now - dt.timedelta(hours=1))
        _, dead = tokens.create_session(s, uid, 3600)
        live, _ = tokens.create_session(s, uid, 3600)
        tokens.revoke_session(s, dead.id)
    with db.session() as s:
        tokens.prune_sessions(s)
    with db.session() as s:
        assert len(s.scalars(select(AuthSession)).all()) == 1
        assert tokens.lookup_session(s, live) is not None


def test_api_key_roundtrip_revoke(db: Database) -> None:
    uid = add_user(db, "admin", Role.ADMIN)
    with db.session() as s:
        secret, key = tokens.create_api_key(s, "bed-7", "operate", uid)
        kid = key.id
    assert secret.startswith("sk_") and len(secret) == 3 + 43
    with db.session() as s:
        stored = s.get(ApiKey, kid)
        assert stored is not None
        assert stored.prefix == secret[:11]
        assert stored.key_hash == tokens.hash_token(secret)
        assert secret not in (stored.key_hash, stored.prefix)
        found = tokens.lookup_api_key(s, secret)
        assert found is not None and found.last_used_at is not None
        assert tokens.lookup_api_key(s, secret[:-1]) is None
        assert tokens.lookup_api_key(s, "not-a-key") is None
    with db.session() as s:
        assert tokens.revoke_api_key(s, kid) is not None
        assert tokens.revoke_api_key(s, 999) is None
    with db.session() as s:
        assert tokens.lookup_api_key(s, secret) is None
        first = s.get(ApiKey, kid)
        assert first is not None and first.revoked_at is not None
        when = first.revoked_at
        tokens.revoke_api_key(s, kid)  # idempotent: the first time stays
        assert first.revoked_at == when


def test_last_used_is_written_at_most_once_a_minute(db: Database) -> None:
    with db.session() as s:
        secret, _ = tokens.create_api_key(s, "bed-7", "read", None)
    now = utcnow()
    with db.session() as s:
        key = tokens.lookup_api_key(s, secret, now=now)
        assert key is not None and key.last_used_at == now
        key = tokens.lookup_api_key(s, secret, now=now + dt.timedelta(seconds=30))
        assert key is not None and key.last_used_at == now
        key = tokens.lookup_api_key(s, secret, now=now + dt.timedelta(seconds=61))
        assert key is not None and key.last_used_at == now + dt.timedelta(seconds=61)
