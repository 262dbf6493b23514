"""The audit trail: writes, filters, paging, thread safety, and never raising."""

from __future__ import annotations

import math
import threading
from pathlib import Path

from backend.storage.audit import AuditLog
from backend.storage.db import Database
from backend.storage.models import utcnow
from backend.storage.sessions import insert_session


def test_record_and_recent(db: Database) -> None:
    log = AuditLog(db)
    with db.session() as s:  # session_id must name a fitting session (a foreign key)
        sid = insert_session(s, {"patient": "P-1", "strategy": "cic", "target_n": 6.0},
                             utcnow(), 0.0)
    log.record("user:alice", "auth.login", {"client": "1.2.3.4"})
    log.record("key:bed-7", "command.raise", kind="api_key", session_id=sid)
    events = log.recent()
    assert [e["action"] for e in events] == ["command.raise", "auth.login"]
    newest = events[0]
    assert newest["actor"] == "key:bed-7"
    assert newest["actor_kind"] == "api_key"
    assert newest["session_id"] == sid
    assert newest["detail"] is None
    assert events[1]["detail"] == {"client": "1.2.3.4"}
    assert events[1]["t"].endswith("+00:00")
    assert log.failures == 0


def test_filters_and_paging(db: Database) -> None:
    log = AuditLog(db)
    for i in range(10):
        log.record("user:alice" if i % 2 else "user:bob", f"a{i % 3}", {"i": i})
    assert {e["actor"] for e in log.recent(actor="user:bob")} == {"user:bob"}
    assert {e["action"] for e in log.recent(action="a1")} == {"a1"}
    first = log.recent(limit=4)
    assert [e["detail"]["i"] for e in first] == [9, 8, 7, 6]
    more = log.recent(limit=4, before_id=first[-1]["id"])
    assert [e["detail"]["i"] for e in more] == [5, 4, 3, 2]
    assert len(log.recent(limit=10_000)) == 10  # clamped to 1000, still all


def test_detail_is_made_json_safe(db: Database) -> None:
    log = AuditLog(db)
    log.record("system", "x", {"nan": math.nan, "path": Path("/a"), "t": (1, 2)}, kind="system")
    assert log.recent()[0]["detail"] == {"nan": "nan", "path": "/a", "t": [1, 2]}


def test_unknown_kind_becomes_system(db: Database) -> None:
    log = AuditLog(db)
    log.record("x", "y", kind="martian")
    assert log.recent()[0]["actor_kind"] == "system"
    assert log.failures == 0


def test_a_database_error_is_counted_not_raised(tmp_path: Path) -> None:
    db = Database(f"sqlite:///{tmp_path / 'no-schema.db'}")  # never upgraded: no table
    try:
        log = AuditLog(db)
        log.record("user:alice", "command.estop")
        log.record("user:alice", "command.estop")
        assert log.failures == 2
    finally:
        db.dispose()


def test_concurrent_writers(db: Database) -> None:
    log = AuditLog(db)

    def write(n: int) -> None:
        for i in range(25):
            log.record(f"user:t{n}", "tick", {"i": i})

    threads = [threading.Thread(target=write, args=(n,)) for n in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert log.failures == 0
    assert len(log.recent(limit=1000)) == 200
