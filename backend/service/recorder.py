"""The recorder thread: the loop's samples and events into the database; the loop never waits.

Every ``FLUSH_PERIOD_S`` (0.25 s) it reads ``loop.samples`` and ``loop.events`` on its own
cursors (:class:`Ring` never blocks its writer) and writes, in ONE transaction: a new session
row on ``session_start``, the session's samples as chunks (backend/storage/samples.py), the
audited events (with ``session_id`` when they happen during a session) and, on
``session_end``, the outcome and the per-joint metrics computed from the stored samples.

Ordering: samples are read before events, so every sample read belongs to a session whose
start has been read; a ``session_end`` is applied one pass later, when every sample of the
session (all pushed before the end) has been read.

A crash (SIGKILL, power kept) loses what was not yet committed: at most one period plus one
write, well under 1 s. When the database fails — locked, disk full, server gone — the batch
stays in memory (at most ``MAX_BUFFERED_SAMPLES``, 10 min; beyond it the oldest samples are
dropped and counted) and is written again, backing off to ``RETRY_MAX_S``. Data the database
refuses as such (an integrity error, a bug) is dropped, counted and logged rather than blocking
everything after it. :meth:`stats` is ``GET /health`` → ``recorder``.
"""

from __future__ import annotations

import collections
import datetime as dt
import logging
import threading
import time
from collections.abc import Collection
from dataclasses import dataclass
from typing import Any

from sqlalchemy import update
from sqlalchemy.exc import DataError, DBAPIError, IntegrityError

from backend.service.loop import LoopEvent, Sample
from backend.service.ring import RingReader
from backend.storage import sessions as repo
from backend.storage.audit import _jsonable
from backend.storage.db import Database
from backend.storage.models import ACTOR_KINDS, AuditEvent, FittingSession, utcnow

log = logging.getLogger("shieldcare.recorder")

FLUSH_PERIOD_S = 0.25  #: the longest a sample waits in memory while the database works
MAX_BUFFERED_SAMPLES = 200 * 600  #: 10 min of samples kept while the database fails
MAX_BUFFERED_EVENTS = 20_000
CHUNK_MAX = 1000  #: samples per stored chunk at most (~0.25 s worth in the service: ~50)
RETRY_MAX_S = 2.0  #: the longest wait between two attempts while the database fails
SESSION_KINDS = ("session_start", "session_end")


def actor_kind(source: str) -> str:
    """The audit's actor kind for a loop event's source."""
    if source.startswith("user:"):
        return "user"
    if source.startswith("key:"):
        return "api_key"
    if source in ("safety", "board"):
        return source
    return "system"


def _wall(iso: str) -> dt.datetime:
    try:
        t = dt.datetime.fromisoformat(iso)
    except ValueError:
        return utcnow()
    return t if t.tzinfo is not None else t.replace(tzinfo=dt.UTC)


def _key(ev: LoopEvent) -> int:
    key = ev.data.get("session")
    return key if isinstance(key, int) else 0


@dataclass(slots=True)
class _Op:
    """One thing to write: a session start, samples, an audit event or a session end."""

    kind: str  #: start, samples, event, end
    key: int  #: the loop's session key, 0 for none
    event: LoopEvent | None = None
    samples: list[Sample] | None = None


class Recorder:
    """Stores what the loop publishes into ``samples`` and ``events``."""

    def __init__(
        self,
        db: Database,
        samples: RingReader[Sample],
        events: RingReader[LoopEvent],
        *,
        audited: Collection[str] = (),
        period_s: float = FLUSH_PERIOD_S,
        max_buffered: int = MAX_BUFFERED_SAMPLES,
        chunk_max: int = CHUNK_MAX,
    ) -> None:
        self._db = db
        self._samples = samples
        self._events = events
        self._audited = frozenset(audited) | frozenset(SESSION_KINDS)
        self.period_s = period_s
        self._max_buffered = max_buffered
        self._chunk_max = chunk_max
        self._scur = 0
        self._ecur = 0
        self._pending: collections.deque[_Op] = collections.deque()
        self._deferred: list[_Op] = []  #: session ends, applied one pass later
        self._ids: dict[int, int] = {}  #: loop key → fitting_sessions.id (committed)
        self._t0: dict[int, float] = {}  #: loop key → its loop_t0_s, until its first chunk
        self._open: set[int] = set()  #: loop keys started and not ended
        self._current = 0  #: the session open at this point of the event stream
        self._next_try = 0.0
        self._backoff = period_s
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.samples_written = 0
        self.samples_dropped = 0
        self.events_written = 0
        self.events_dropped = 0
        self.write_errors = 0
        self.last_error: str | None = None
        self.failing = False
        self.sessions_recovered: list[int] = []
        self._buffered = 0
        self._buffered_events = 0

    # -- life cycle --------------------------------------------------------------------------
    def recover(self) -> list[int]:
        """Sessions a dead process left open become ``interrupted`` (before the loop runs)."""
        ids = repo.interrupt_open_sessions(self._db)
        if ids:
            log.warning("sessions %s were interrupted by the last stop; marked so", ids)
        self.sessions_recovered = ids
        return ids

    def start(self) -> None:
        """Start the thread."""
        self._thread = threading.Thread(target=self._run, name="recorder", daemon=True)
        self._thread.start()

    def stop(self, timeout_s: float = 10.0) -> None:
        """Write what is left (after the loop stopped) and join. A session still open is
        ended ``interrupted``: the service stopped during it."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)

    @property
    def alive(self) -> bool:
        """The thread is running."""
        return self._thread is not None and self._thread.is_alive()

    @property
    def samples_read(self) -> int:
        """The sample ring's cursor: how many samples the recorder has taken from it."""
        return self._scur

    def stats(self) -> dict[str, Any]:
        """The counters for ``GET /health``."""
        return {
            "running": self.alive, "samples_written": self.samples_written,
            "samples_buffered": self._buffered, "samples_dropped": self.samples_dropped,
            "events_written": self.events_written, "events_dropped": self.events_dropped,
            "write_errors": self.write_errors, "last_error": self.last_error,
            "failing": self.failing, "sessions_open": len(self._open),
        }

    def _run(self) -> None:
        while not self._stop.wait(self.period_s):
            try:
                self.step()
            except Exception:  # never die: the next pass tries again
                log.exception("recorder pass failed")
        try:
            self.finish()
        except Exception:
            log.exception("recorder could not finish")

    def finish(self) -> None:
        """The last passes (the loop has stopped): everything read and written; open sessions
        ended ``interrupted``."""
        self.step(force=True)
        for key in sorted(self._open - {op.key for op in self._deferred}):
            ev = LoopEvent(0, 0.0, utcnow().isoformat(), "session_end", "", "system",
                           "the service stopped during the session",
                           {"session": key, "outcome": "interrupted"})
            self._deferred.append(_Op("end", key, ev))
            self._pending.append(_Op("event", key, ev))
        self.step(force=True)
        if self._pending:
            log.error("recorder stopped with %d samples not written: %s", self._buffered,
                      self.last_error)

    # -- one pass ----------------------------------------------------------------------------
    def step(self, *, force: bool = False) -> None:
        """Read what is new, queue it, write the queue when due (the thread's period)."""
        samples, self._scur, lost = self._samples.read(self._scur)
        events, self._ecur, events_lost = self._events.read(self._ecur)
        if lost and (self._open or any(s.session for s in samples)):
            self.samples_dropped += lost
        pending = self._pending
        for ev in events:
            if ev.kind == "session_start" and _key(ev):
                pending.append(_Op("start", _key(ev), ev))
                self._open.add(_key(ev))
        self._queue_samples(samples)
        pending.extend(self._deferred)
        self._deferred = []
        if events_lost:
            self.events_dropped += events_lost
        for ev in events:
            if ev.kind == "session_start":
                self._current = _key(ev)
            key = _key(ev) if ev.kind in SESSION_KINDS else self._current
            if ev.kind in self._audited:
                pending.append(_Op("event", key, ev))
                self._buffered_events += 1
            if ev.kind == "session_end":
                self._current = 0
                self._deferred.append(_Op("end", key, ev))
        self._bound()
        if pending and (force or time.monotonic() >= self._next_try):
            self._flush()

    def _queue_samples(self, samples: list[Sample]) -> None:
        run: list[Sample] = []
        for s in samples:
            if run and (s.session != run[0].session or len(run) >= self._chunk_max):
                self._queue_run(run)
                run = []
            if s.session:
                run.append(s)
        if run:
            self._queue_run(run)

    def _queue_run(self, run: list[Sample]) -> None:
        self._pending.append(_Op("samples", run[0].session, samples=run))
        self._buffered += len(run)

    def _bound(self) -> None:
        """Keep the queue within its bounds: drop the oldest samples (and events) beyond."""
        if self._buffered <= self._max_buffered and self._buffered_events <= MAX_BUFFERED_EVENTS:
            return
        kept: collections.deque[_Op] = collections.deque()
        for op in self._pending:
            if op.kind == "samples" and self._buffered > self._max_buffered and op.samples:
                self._buffered -= len(op.samples)
                self.samples_dropped += len(op.samples)
                continue
            if op.kind == "event" and self._buffered_events > MAX_BUFFERED_EVENTS:
                self._buffered_events -= 1
                self.events_dropped += 1
                continue
            kept.append(op)
        self._pending = kept

    # -- the write ---------------------------------------------------------------------------
    def _flush(self) -> None:
        batch = list(self._pending)
        ids = dict(self._ids)
        t0 = dict(self._t0)
        ended: list[int] = []
        n_samples = n_events = 0
        try:
            with self._db.session() as s:
                for op in batch:
                    if op.kind == "start" and op.event is not None:
                        ev = op.event
                        ids[op.key] = repo.insert_session(s, ev.data, _wall(ev.wall), ev.t_s)
                        t0[op.key] = ev.t_s
                    elif op.kind == "samples" and op.samples:
                        sid = ids.get(op.key)
                        if sid is None:  # its session could not be created
                            self.samples_dropped += len(op.samples)
                            continue
                        first_t = op.samples[0].t_s
                        # the session's first chunk: its time 0 is the earlier of the start
                        # event and the first sample (they are one cycle apart)
                        if op.key in t0 and first_t < t0.pop(op.key):
                            s.execute(update(FittingSession).where(FittingSession.id == sid)
                                      .values(loop_t0_s=first_t))
                        repo.insert_chunk(s, sid, op.samples)
                        n_samples += len(op.samples)
                    elif op.kind == "event" and op.event is not None:
                        s.add(self._audit_row(op.event, ids.get(op.key) if op.key else None))
                        n_events += 1
                    elif op.kind == "end" and op.event is not None:
                        sid = ids.get(op.key)
                        if sid is not None:
                            outcome = str(op.event.data.get("outcome") or "interrupted")
                            repo.close_session(s, sid, outcome, _wall(op.event.wall))
                        ended.append(op.key)
        except DBAPIError as exc:
            self._failed(exc, transient=not isinstance(exc, IntegrityError | DataError))
            return
        except Exception as exc:
            self._failed(exc, transient=False)
            return
        for key in ended:
            ids.pop(key, None)
            t0.pop(key, None)
            self._open.discard(key)
        self._ids, self._t0 = ids, t0
        self._pending.clear()
        self._buffered = self._buffered_events = 0
        self.samples_written += n_samples
        self.events_written += n_events
        self.failing = False
        self._backoff = self.period_s
        self._next_try = 0.0

    def _failed(self, exc: Exception, *, transient: bool) -> None:
        self.write_errors += 1
        cause = getattr(exc, "orig", None) or exc  # the driver's own words
        words = (str(cause).splitlines() or [""])[0][:300]
        self.last_error = f"{type(cause).__name__}: {words}"
        if transient:
            self.failing = True
            self._next_try = time.monotonic() + self._backoff
            self._backoff = min(self._backoff * 2, RETRY_MAX_S)
            log.warning("recorder: the database failed (%s); %d samples kept, retrying",
                        self.last_error, self._buffered)
            return
        log.exception("recorder: the database refused a batch; %d samples dropped",
                      self._buffered)
        self.samples_dropped += self._buffered
        self.events_dropped += self._buffered_events
        for op in self._pending:  # sessions created in the lost batch are gone with it
            if op.kind == "start":
                self._open.discard(op.key)
        self._pending.clear()
        self._buffered = self._buffered_events = 0

    @staticmethod
    def _audit_row(ev: LoopEvent, session_id: int | None) -> AuditEvent:
        kind = actor_kind(ev.source)
        detail = {"message": ev.message, "state": ev.state, "t_s": ev.t_s, "time": ev.wall,
                  **ev.data}
        return AuditEvent(
            t=_wall(ev.wall), actor=ev.source[:200],
            actor_kind=kind if kind in ACTOR_KINDS else "system", action=ev.kind[:100],
            detail=_jsonable(detail), session_id=session_id,
        )
