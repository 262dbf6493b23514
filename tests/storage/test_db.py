"""The database handle: folder creation, commit / rollback, UTC times, constraints."""

from __future__ import annotations

import datetime as dt
from pathlib import Path

import pytest
from sqlalchemy import func, select
from sqlalchemy.exc import IntegrityError

from backend.storage.db import Database
from backend.storage.models import AuthSession, User, utcnow


def _user(name: str, role: str = "viewer") -> User:
    return User(name=name, role=role, password_hash="x")


def test_creates_the_parent_folder(tmp_path: Path) -> None:
    db = Database(f"sqlite:///{tmp_path / 'a' / 'b' / 'x.db'}")
    try:
        assert (tmp_path / "a" / "b").is_dir()
    finally:
        db.dispose()


def test_session_commits_on_success(db: Database) -> None:
    with db.session() as s:
        s.add(_user("alice"))
    with db.session() as s:
        assert s.scalar(select(func.count()).select_from(User)) == 1


def test_session_rolls_back_on_error(db: Database) -> None:
    with pytest.raises(RuntimeError), db.session() as s:
        s.add(_user("alice"))
        s.flush()
        raise RuntimeError("boom")
    with db.session() as s:
        assert s.scalar(select(func.count()).select_from(User)) == 0


def test_names_are_unique_ignoring_case(db: Database) -> None:
    with db.session() as s:
        s.add(_user("Alice"))
    with pytest.raises(IntegrityError), db.session() as s:
        s.add(_user("aLICE"))


def test_times_come_back_aware_utc(db: Database) -> None:
    local = dt.datetime(2025, 1, 2, 13, 0, tzinfo=dt.timezone(dt.timedelta(hours=2)))
    with db.session() as s:
        user = _user("alice")
        user.created_at = local
        s.add(user)
    with db.session() as s:
        got = s.scalars(select(User)).one().created_at
    assert got.tzinfo is dt.UTC
    assert got == local
    assert got.hour == 11


def test_naive_times_are_refused(db: Database) -> None:
    with pytest.raises(Exception, match="naive"), db.session() as s:
        user = _user("alice")
        user.created_at = dt.datetime(2025, 1, 1)
        s.add(user)


def test_role_check_constraint(db: Database) -> None:
    with pytest.raises(IntegrityError), db.session() as s:
        s.add(_user("alice", role="nurse"))


def test_foreign_keys_are_enforced(db: Database) -> None:
    with pytest.raises(IntegrityError), db.session() as s:
        s.add(AuthSession(token_hash="a" * 64, user_id=999, csrf_token="c",
                          expires_at=utcnow()))


def test_memory_database_is_one_database_for_every_thread() -> None:
    import threading

    db = Database("sqlite://")  # one shared connection: for short single-writer uses only
    try:
        db.upgrade()

        def work() -> None:
            with db.session() as s:
                s.add(_user("from-a-thread"))

        t = threading.Thread(target=work)
        t.start()
        t.join()
        with db.session() as s:
            assert s.scalars(select(User.name)).all() == ["from-a-thread"]
    finally:
        db.dispose()
