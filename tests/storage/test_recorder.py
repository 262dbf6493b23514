"""The recorder (backend/service/recorder.py) over a real database: a session's samples and
events stored and linked, its metrics at the end; the database failing (a missing table, a
lock) — samples kept in memory, counted, written once it works again, the buffer bounded;
sessions left open become interrupted; the thread writes what is left when stopped."""

from __future__ import annotations

import math
import threading
import time
from typing import Any

import pytest
from sqlalchemy import event, select, text

from backend.service.loop import LoopEvent, Sample
from backend.service.recorder import Recorder
from backend.service.ring import Ring
from backend.storage import sessions as repo
from backend.storage.db import Database
from backend.storage.models import AuditEvent, FittingSession, SampleChunk

DT = 0.005
TARGET = 6.0
AUDITED = ("state", "sequencer", "fault")


class Feed:
    """A fake loop's two rings: a session of 4 joints, each ramping to the target in 0.3 s
    after it starts (one per second) and locking 0.8 s after it started."""

    def __init__(self) -> None:
        self.samples: Ring[Sample] = Ring(4096)
        self.events: Ring[LoopEvent] = Ring(2048)
        self.n = 100
        self.key = 0

    def t(self) -> float:
        return round(self.n * DT, 4)

    def event(self, kind: str, data: dict[str, Any], source: str = "loop") -> None:
        self.events.push(LoopEvent(self.events.head, self.t(),
                                   "2026-03-01T10:00:00.000+00:00", kind, "fitting", source,
                                   kind, data))

    def start(self, patient: str | None = "P-1") -> None:
        self.key += 1
        self.event("session_start", {
            "session": self.key, "patient": patient, "strategy": "favic", "target_n": TARGET,
            "params": {"strategy": "favic"}, "limits": {"ceiling_n": 8.0},
            "board_kind": "sim", "board_id": "SIM-1", "training": False,
            "operator": "user:alice", "first_sample": self.n}, "user:alice")
        self.t0 = self.t()

    def end(self, outcome: str = "fitted") -> None:
        self.event("session_end", {"session": self.key, "outcome": outcome,
                                   "last_sample": self.n})

    def force(self, joint: int, rel: float) -> float:
        start = joint - 1.0
        if rel < start:
            return 0.0
        return TARGET * min(1.0, (rel - start) / 0.3)

    def run(self, seconds: float, *, session: bool = True, state: str = "fitting") -> None:
        for _ in range(round(seconds / DT)):
            rel = self.t() - self.t0 if session else 0.0
            for j in range(1, 5):
                if session and abs(rel - (j - 1.0)) < DT / 2:
                    self.event("sequencer", {"event": "joint_started", "joint": j})
                if session and abs(rel - (j - 0.2)) < DT / 2:
                    self.event("sequencer", {"event": "joint_fitted", "joint": j})
            if session and abs(rel - 3.8) < DT / 2:
                self.event("sequencer", {"event": "fitted", "joint": None})
            f = [self.force(j, rel) for j in (1, 1, 2, 2, 3, 3, 4)]
            f[1] += 0.5  # the pair's tighter sensor: the feedback is the min
            if self.n % 50 == 0:
                f[2] = math.nan  # one sensor of joint 2 reads nothing now and then
            joint = min(4, int(rel) + 1) if session else 0
            self.samples.push(Sample(self.n, self.t(), tuple(f), (1.0, 2.0, 3.0, 4.0),
                                     (1.5, 2.5, 3.5, 4.5), TARGET, state, joint, 0, 2,
                                     self.key if session else 0))
            self.n += 1


def chunks(db: Database) -> int:
    with db.session() as s:
        return len(list(s.scalars(select(SampleChunk.id))))


def test_a_session_is_stored_linked_and_measured(db: Database) -> None:
    feed = Feed()
    rec = Recorder(db, feed.samples, feed.events, audited=AUDITED)
    feed.run(0.5, session=False)  # before the fit: not stored
    feed.event("state", {"from": "raised", "to": "raised"})
    feed.start()
    for _ in range(20):  # 5 s in passes of 0.25 s
        feed.run(0.25, state="fitted" if feed.t() - feed.t0 > 3.8 else "fitting")
        rec.step(force=True)
    feed.run(0.5, state="retracting")
    feed.end("fitted")
    rec.step(force=True)
    with db.session() as s:
        row = s.scalars(select(FittingSession)).one()
        assert row.outcome is None  # the end waits one pass for the last samples
    feed.run(0.1, session=False)
    rec.step(force=True)

    listed, total = repo.list_sessions(db)
    assert total == 1
    sess = repo.get_session(db, listed[0]["id"])
    assert sess is not None
    assert sess["outcome"] == "fitted" and sess["patient"] == "P-1"
    assert sess["operator"] == "user:alice" and sess["board_id"] == "SIM-1"
    assert sess["sample_count"] == 1100 == rec.samples_written
    assert sess["fit_time_s"] == pytest.approx(3.8, abs=0.01)
    assert sess["params"] == {"strategy": "favic"} and sess["limits"] == {"ceiling_n": 8.0}
    block = repo.load_samples(db, sess["id"])
    assert len(block) == 1100
    assert list(block.n[:3]) == [200, 201, 202]  # from the session's first sample
    assert block.force_n[100, 1] == pytest.approx(feed.force(1, 0.5) + 0.5, abs=1e-5)
    assert math.isnan(block.force_n[0, 2])  # n = 200: a NaN stays NaN
    assert block.state_names()[-1] == "retracting"
    assert block.t_s[0] - sess["loop_t0_s"] == 0.0
    # the metrics: 4 joints, reached the target without overshoot, small RMSE
    assert [j["joint"] for j in sess["joints"]] == [1, 2, 3, 4]
    for j, m in enumerate(sess["joints"], start=1):
        assert m["contacted"] and m["move_start_s"] == pytest.approx(j - 1.0, abs=0.01)
        assert m["end_s"] == pytest.approx(j - 0.2, abs=0.01)
        assert m["overshoot_pct"] == pytest.approx(0.0, abs=0.5)
        assert m["rmse_n"] is not None and m["rmse_n"] < 0.05
        assert m["f_ss_n"] == pytest.approx(TARGET, abs=0.05)
    # events: those of the session linked, the one before not
    actions = [e["action"] for e in sess["events"]]
    assert actions[0] == "session_start" and actions[-1] == "session_end"
    assert actions.count("sequencer") == 9
    with db.session() as s:
        before = s.scalars(select(AuditEvent).where(AuditEvent.action == "state")).one()
        assert before.session_id is None
    assert rec.stats()["samples_dropped"] == 0 and rec.stats()["sessions_open"] == 0


def test_the_database_failing_keeps_samples_and_writes_them_later(db: Database) -> None:
    feed = Feed()
    rec = Recorder(db, feed.samples, feed.events, audited=AUDITED)
    feed.start()
    feed.run(0.5)
    rec.step(force=True)
    assert rec.samples_written == 100
    with db.engine.begin() as c:  # the table disappears: every write fails
        c.execute(text("ALTER TABLE sample_chunks RENAME TO sample_chunks_away"))
    for _ in range(4):
        feed.run(0.25)
        rec.step(force=True)
    stats = rec.stats()
    assert stats["failing"] and stats["write_errors"] == 4 and stats["last_error"]
    assert stats["samples_buffered"] == 200 and stats["samples_written"] == 100
    assert stats["samples_dropped"] == 0
    with db.engine.begin() as c:
        c.execute(text("ALTER TABLE sample_chunks_away RENAME TO sample_chunks"))
    rec.step(force=True)
    stats = rec.stats()
    assert not stats["failing"] and stats["samples_buffered"] == 0
    assert stats["samples_written"] == 300 and stats["samples_dropped"] == 0
    block = repo.load_samples(db, 1)
    assert list(block.n) == list(range(100, 400))


def test_the_buffer_is_bounded_and_drops_the_oldest(db: Database) -> None:
    feed = Feed()
    rec = Recorder(db, feed.samples, feed.events, audited=AUDITED, max_buffered=120)
    feed.start()
    feed.run(0.25)
    rec.step(force=True)
    with db.engine.begin() as c:
        c.execute(text("ALTER TABLE sample_chunks RENAME TO sample_chunks_away"))
    for _ in range(4):  # 200 samples while failing: 50 a pass, at most 120 kept
        feed.run(0.25)
        rec.step(force=True)
    assert rec.stats()["samples_buffered"] <= 120
    assert rec.stats()["samples_dropped"] == 200 - rec.stats()["samples_buffered"]
    with db.engine.begin() as c:
        c.execute(text("ALTER TABLE sample_chunks_away RENAME TO sample_chunks"))
    rec.step(force=True)
    block = repo.load_samples(db, 1)
    assert len(block) == 50 + 100 and block.n[-1] == 349  # the newest kept


def test_a_locked_sqlite_database_is_retried(db: Database) -> None:
    if not db.is_sqlite:
        pytest.skip("SQLite's file lock")
    writer = Database(db.url)  # the recorder's own engine, waiting 50 ms for a lock
    event.listen(writer.engine, "connect",
                 lambda conn, _r: conn.execute("PRAGMA busy_timeout=50"))
    feed = Feed()
    rec = Recorder(writer, feed.samples, feed.events, audited=AUDITED)
    feed.start()
    feed.run(0.25)
    holder = db.engine.connect()
    try:
        holder.exec_driver_sql("BEGIN IMMEDIATE")
        rec.step(force=True)
        assert rec.failing and "locked" in (rec.last_error or "")
        assert rec.stats()["samples_buffered"] == 50
    finally:
        holder.rollback()
        holder.close()
    rec.step(force=True)
    assert rec.samples_written == 50 and not rec.failing
    writer.dispose()


def test_sessions_left_open_become_interrupted_with_their_samples(db: Database) -> None:
    feed = Feed()
    rec = Recorder(db, feed.samples, feed.events, audited=AUDITED)
    feed.start()
    feed.run(1.5)
    rec.step(force=True)
    del rec  # the process dies: no end
    again = Recorder(db, Ring(16), Ring(16))
    assert again.recover() == [1]
    sess = repo.get_session(db, 1)
    assert sess is not None and sess["outcome"] == "interrupted"
    assert sess["sample_count"] == 300
    started = sess["started_at"]
    import datetime as dt

    ended = dt.datetime.fromisoformat(sess["ended_at"]) - dt.datetime.fromisoformat(started)
    assert ended.total_seconds() == pytest.approx(299 * DT, abs=1e-3)  # its last sample
    assert "session_interrupted" in [e["action"] for e in sess["events"]]
    assert [j["joint"] for j in sess["joints"]] == [1, 2, 3, 4]
    assert sess["joints"][0]["contacted"] and not sess["joints"][3]["contacted"]
    assert again.recover() == []


def test_the_thread_records_while_fed_and_writes_the_rest_when_stopped(db: Database) -> None:
    feed = Feed()
    rec = Recorder(db, feed.samples, feed.events, audited=AUDITED, period_s=0.05)
    rec.start()
    try:
        assert rec.alive
        done = threading.Event()

        def loop() -> None:  # a 200 Hz-ish writer, like the control loop, for 1 s
            feed.start()
            for _ in range(40):
                feed.run(0.025)
                time.sleep(0.025)
            done.set()

        writer = threading.Thread(target=loop)
        writer.start()
        writer.join(10)
        assert done.is_set()
        time.sleep(0.2)
        assert rec.samples_written > 0
    finally:
        rec.stop()
    assert not rec.alive
    sess = repo.get_session(db, 1)
    assert sess is not None
    assert sess["sample_count"] == 200 and sess["outcome"] == "interrupted"  # still open
    assert chunks(db) >= 5  # written as it went, not at the end


def test_a_full_disk_is_reported_buffered_and_recovered(db: Database) -> None:
    """Disk full: SQLite's own size cap (``max_page_count``) makes every write fail with
    SQLITE_FULL, the error a full disk gives. The recorder counts it, keeps the samples and
    writes them all once there is room; nothing raises."""
    if not db.is_sqlite:
        pytest.skip("SQLite's page cap stands in for a full disk")
    feed = Feed()
    rec = Recorder(db, feed.samples, feed.events, audited=AUDITED)
    feed.start()
    feed.run(0.5)
    rec.step(force=True)
    assert rec.samples_written == 100

    def cap(pages: int) -> None:
        @event.listens_for(db.engine, "connect")
        def _cap(dbapi_conn: Any, _rec: Any) -> None:
            dbapi_conn.execute(f"PRAGMA max_page_count = {pages}")

        db.engine.dispose()  # new connections get the cap
        with db.engine.begin() as c:
            used = c.execute(text("PRAGMA page_count")).scalar()
            c.execute(text(f"PRAGMA max_page_count = {pages if pages else used}"))

    with db.engine.connect() as c:
        used = int(c.execute(text("PRAGMA page_count")).scalar() or 0)
    cap(used)  # not one page more: the disk is full (what is free inside fills first)
    for _ in range(10):
        feed.run(0.5)
        rec.step(force=True)
    stats = rec.stats()
    assert stats["failing"] and stats["write_errors"] >= 1, stats
    assert "full" in (stats["last_error"] or "").lower(), stats["last_error"]
    assert stats["samples_buffered"] > 0 and stats["samples_dropped"] == 0
    assert stats["samples_written"] + stats["samples_buffered"] == 1100
    cap(1_000_000)  # room again
    rec.step(force=True)
    stats = rec.stats()
    assert not stats["failing"] and stats["samples_buffered"] == 0
    assert stats["samples_written"] == 1100 and stats["samples_dropped"] == 0
