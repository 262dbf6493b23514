"""Fitting sessions: what the recorder writes (in its own transactions) and the history reads.

The write side takes an open SQLAlchemy :class:`Session` (the recorder puts a batch of samples,
events and session changes into one transaction); the read side takes the :class:`Database`
and returns JSON-ready dicts. Portable SQL only (SQLite and PostgreSQL).
"""

from __future__ import annotations

import datetime as dt
import logging
from collections.abc import Iterator, Sequence
from typing import Any

from sqlalchemy import delete, func, select, update
from sqlalchemy.orm import Session

from backend.storage import samples as codec
from backend.storage import session_metrics
from backend.storage.db import Database
from backend.storage.models import (
    AuditEvent,
    FittingSession,
    JointMetric,
    Patient,
    SampleChunk,
    utcnow,
)

log = logging.getLogger("shieldcare.sessions")
CHUNK_PAGE = 200  #: chunks read per query when streaming a session's samples
LIST_FIELDS = ("id", "patient", "operator", "strategy", "target_n", "training", "board_kind",
               "started_at", "ended_at", "outcome", "fit_time_s", "sample_count")


def _iso(value: dt.datetime | None) -> str | None:
    return value.isoformat() if value is not None else None


def session_dict(r: FittingSession) -> dict[str, Any]:
    """A session as the list shows it."""
    out = {k: getattr(r, k) for k in LIST_FIELDS}
    out["started_at"] = _iso(r.started_at)
    out["ended_at"] = _iso(r.ended_at)
    return out


# -- the write side (the recorder) -------------------------------------------------------------
def insert_session(s: Session, start: dict[str, Any], started_at: dt.datetime,
                   loop_t0_s: float) -> int:
    """A new open session from a loop ``session_start`` event's data; its id."""
    patient = start.get("patient")
    patient_id = None
    if isinstance(patient, str):
        patient_id = s.scalar(select(Patient.id).where(
            Patient.identifier_key == patient.lower(), Patient.deleted_at.is_(None)))
    row = FittingSession(
        patient_id=patient_id, patient=patient if isinstance(patient, str) else None,
        operator=str(start.get("operator") or "unknown")[:200],
        strategy=str(start.get("strategy") or "?")[:16],
        target_n=float(start.get("target_n") or 0.0),
        params=start.get("params") or {}, limits=start.get("limits") or {},
        board_kind=start.get("board_kind"),
        board_id=str(start["board_id"])[:64] if start.get("board_id") is not None else None,
        training=bool(start.get("training", False)), started_at=started_at,
        sample_count=0, loop_t0_s=loop_t0_s,
    )
    s.add(row)
    s.flush()
    return row.id


def insert_chunk(s: Session, session_id: int, samples: Sequence[codec.SampleLike]) -> None:
    """Store ``samples`` (consecutive, of one session) as one chunk; count them."""
    s.add(SampleChunk(session_id=session_id, first_n=samples[0].n, count=len(samples),
                      t_first_s=samples[0].t_s, t_last_s=samples[-1].t_s,
                      layout=codec.LAYOUT, data=codec.encode(samples)))
    s.execute(update(FittingSession).where(FittingSession.id == session_id)
              .values(sample_count=FittingSession.sample_count + len(samples)))


def _load(s: Session, session_id: int) -> codec.SampleBlock:
    rows = s.execute(select(SampleChunk.data, SampleChunk.count, SampleChunk.layout)
                     .where(SampleChunk.session_id == session_id)
                     .order_by(SampleChunk.first_n)).all()
    return codec.concat(codec.decode(d, c, lay) for d, c, lay in rows)


def _sequencer_details(s: Session, session_id: int) -> list[dict[str, Any]]:
    rows = s.scalars(select(AuditEvent.detail).where(
        AuditEvent.session_id == session_id, AuditEvent.action == "sequencer")
        .order_by(AuditEvent.id))
    return [d for d in rows if isinstance(d, dict)]


def close_session(s: Session, session_id: int, outcome: str, ended_at: dt.datetime) -> None:
    """End the session with ``outcome``: its fit time and per-joint metrics from what is stored,
    and the API's commands during it (audit ``command.*``) linked to it."""
    row = s.get(FittingSession, session_id)
    if row is None:
        return
    row.outcome = outcome
    row.ended_at = ended_at
    details = _sequencer_details(s, session_id)
    row.fit_time_s = session_metrics.fit_time_s(details, row.loop_t0_s)
    row.sample_count = int(s.scalar(select(func.coalesce(func.sum(SampleChunk.count), 0))
                                    .where(SampleChunk.session_id == session_id)) or 0)
    s.execute(update(AuditEvent).where(
        AuditEvent.session_id.is_(None), AuditEvent.action.like("command.%"),
        AuditEvent.t >= row.started_at, AuditEvent.t <= ended_at,
    ).values(session_id=session_id))
    s.execute(delete(JointMetric).where(JointMetric.session_id == session_id))
    try:
        rows = session_metrics.joint_rows(_load(s, session_id), details, row.target_n,
                                          row.loop_t0_s)
    except Exception:  # the session still closes; the figures are missing
        log.exception("could not compute the metrics of session %d", session_id)
        return
    for r in rows:
        s.add(JointMetric(session_id=session_id, **r))


def interrupt_open_sessions(db: Database) -> list[int]:
    """Sessions left open by a process that died become ``interrupted``, their samples kept; they
    end at their last stored sample. Returns their ids. Run before the loop starts."""
    with db.session() as s:
        ids = list(s.scalars(select(FittingSession.id).where(FittingSession.ended_at.is_(None))))
        for sid in ids:
            row = s.get(FittingSession, sid)
            assert row is not None
            last = s.scalar(select(func.max(SampleChunk.t_last_s))
                            .where(SampleChunk.session_id == sid))
            ended = row.started_at + dt.timedelta(seconds=max(0.0, (last or row.loop_t0_s)
                                                              - row.loop_t0_s))
            close_session(s, sid, "interrupted", ended)
            s.add(AuditEvent(actor="system", actor_kind="system", action="session_interrupted",
                             detail={"message": "the service stopped during this session; its "
                                     "samples up to the last write are kept",
                                     "sample_count": row.sample_count},
                             session_id=sid, t=utcnow()))
    return ids


# -- the read side (the history API) -----------------------------------------------------------
def list_sessions(
    db: Database,
    *,
    patient: str | None = None,
    since: dt.datetime | None = None,
    until: dt.datetime | None = None,
    outcome: str | None = None,
    strategy: str | None = None,
    training: bool | None = None,
    limit: int = 50,
    offset: int = 0,
) -> tuple[list[dict[str, Any]], int]:
    """Sessions matching every filter given, newest first, and how many match in all."""
    where = []
    if patient is not None:
        where.append(func.lower(FittingSession.patient) == patient.lower())
    if since is not None:
        where.append(FittingSession.started_at >= since)
    if until is not None:
        where.append(FittingSession.started_at <= until)
    if outcome is not None:
        where.append(FittingSession.outcome == outcome)
    if strategy is not None:
        where.append(FittingSession.strategy == strategy)
    if training is not None:
        where.append(FittingSession.training.is_(training))
    with db.session() as s:
        total = int(s.scalar(select(func.count(FittingSession.id)).where(*where)) or 0)
        rows = s.scalars(select(FittingSession).where(*where)
                         .order_by(FittingSession.started_at.desc(), FittingSession.id.desc())
                         .limit(limit).offset(offset))
        return [session_dict(r) for r in rows], total


def _joints(s: Session, session_id: int) -> list[dict[str, Any]]:
    rows = s.scalars(select(JointMetric).where(JointMetric.session_id == session_id)
                     .order_by(JointMetric.joint))
    cols = ("joint", "move_start_s", "end_s", *session_metrics.METRIC_FIELDS)
    return [{c: getattr(m, c) for c in cols} for m in rows]


def _events(s: Session, session_id: int) -> list[dict[str, Any]]:
    from backend.storage.audit import event_dict

    rows = s.scalars(select(AuditEvent).where(AuditEvent.session_id == session_id)
                     .order_by(AuditEvent.t, AuditEvent.id))
    return [event_dict(e) for e in rows]


def get_session(db: Database, session_id: int) -> dict[str, Any] | None:
    """One session with its parameters, limits, per-joint metrics and audit events."""
    with db.session() as s:
        r = s.get(FittingSession, session_id)
        if r is None:
            return None
        out = session_dict(r)
        out.update(board_id=r.board_id, patient_id=r.patient_id, params=r.params,
                   limits=r.limits, loop_t0_s=r.loop_t0_s, joints=_joints(s, session_id),
                   events=_events(s, session_id))
        return out


def sample_blocks(db: Database, session_id: int) -> Iterator[codec.SampleBlock]:
    """The session's samples in order, a page of chunks at a time (one short query each)."""
    after = -1
    while True:
        with db.session() as s:
            rows = s.execute(select(SampleChunk.first_n, SampleChunk.data, SampleChunk.count,
                                    SampleChunk.layout)
                             .where(SampleChunk.session_id == session_id,
                                    SampleChunk.first_n > after)
                             .order_by(SampleChunk.first_n).limit(CHUNK_PAGE)).all()
        if not rows:
            return
        yield codec.concat(codec.decode(d, c, lay) for _, d, c, lay in rows)
        after = rows[-1][0]


def load_samples(db: Database, session_id: int) -> codec.SampleBlock:
    """All of the session's samples."""
    return codec.concat(sample_blocks(db, session_id))


def sessions_of_patient(db: Database, identifier: str) -> list[dict[str, Any]]:
    """Every session of the patient (by identifier, case ignored), oldest first, with its
    per-joint metrics."""
    with db.session() as s:
        rows = list(s.scalars(select(FittingSession)
                              .where(func.lower(FittingSession.patient) == identifier.lower())
                              .order_by(FittingSession.started_at, FittingSession.id)))
        out = []
        for r in rows:
            d = session_dict(r)
            d["joints"] = _joints(s, r.id)
            out.append(d)
        return out


def _mean(values: list[float]) -> float | None:
    return round(sum(values) / len(values), 4) if values else None


def trend(db: Database, identifier: str) -> list[dict[str, Any]]:
    """Overshoot, RMSE and fit time of each of the patient's sessions, oldest first (the
    mean and max over the joints that have the figure)."""
    out = []
    for sess in sessions_of_patient(db, identifier):
        over = [j["overshoot_pct"] for j in sess["joints"] if j["overshoot_pct"] is not None]
        rmse = [j["rmse_n"] for j in sess["joints"] if j["rmse_n"] is not None]
        out.append({
            "id": sess["id"], "started_at": sess["started_at"], "strategy": sess["strategy"],
            "outcome": sess["outcome"], "overshoot_pct_mean": _mean(over),
            "overshoot_pct_max": max(over) if over else None, "rmse_n_mean": _mean(rmse),
            "fit_time_s": sess["fit_time_s"],
        })
    return out
