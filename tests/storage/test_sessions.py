"""Sessions and patients in the store: the sample codec, list filters, the trend, search and
soft delete (backend/storage/{samples,sessions,patients}.py)."""

from __future__ import annotations

import datetime as dt
import math
import zlib

import numpy as np
import pytest

from backend.reports.svg import envelope, nice_ticks
from backend.service.loop import Sample
from backend.storage import patients
from backend.storage import samples as codec
from backend.storage import sessions as repo
from backend.storage.db import Database
from backend.storage.models import JointMetric

T0 = dt.datetime(2026, 3, 1, 9, 0, tzinfo=dt.UTC)


def sample(n: int, session: int = 1, state: str = "fitting") -> Sample:
    f = (1.0 + n, math.nan, 3.25, 4.0, 5.0, 6.0, 7.0)
    return Sample(n, n * 0.005, f, (1.0, 2.0, 3.0, 4.5), (0.5, 0.25, 0.125, 9.0), 6.0, state,
                  n % 5, 0x80, 0x12, session)


def test_codec_round_trip_and_layout() -> None:
    items = [sample(n, state=s) for n, s in zip(range(10, 60), ["fitted", "weird"] * 25,
                                                 strict=True)]
    data = codec.encode(items)
    assert len(zlib.decompress(data)) == 50 * codec.BYTES_PER_SAMPLE == 50 * 90
    block = codec.decode(data, 50)
    assert block.n.tolist() == list(range(10, 60))
    assert block.t_s[3] == 13 * 0.005
    assert block.force_n[0, 0] == 11.0 and math.isnan(block.force_n[0, 1])
    assert block.angle_deg[0].tolist() == [1.0, 2.0, 3.0, 4.5]
    assert block.cmd_deg[0].tolist() == [0.5, 0.25, 0.125, 9.0]
    assert block.state_names()[:2] == ["fitted", "?"]
    assert block.joint[:6].tolist() == [0, 1, 2, 3, 4, 0]
    assert block.faults[0] == 0x80 and block.status[0] == 0x12
    both = codec.concat([block, block.take(slice(0, 5))])
    assert len(both) == 55 and len(codec.concat([])) == 0
    with pytest.raises(ValueError):
        codec.decode(data, 49)
    with pytest.raises(ValueError):
        codec.decode(data, 50, layout=2)
    rows = codec.rows(block.take(slice(0, 1)), loop_t0_s=0.05)
    assert len(rows[0]) == len(codec.HEADER) == 20
    assert rows[0][:4] == [10, 0.0, 11.0, None] and rows[0][-3:] == [6.0, "fitted", 0]
    assert codec.stride_for(1000, None) == 1 and codec.stride_for(1000, 100) == 10
    assert codec.stride_for(1001, 100) == 11 and codec.stride_for(50, 100) == 1


def test_svg_helpers() -> None:
    x = np.arange(10_000, dtype=float)
    y = np.sin(x / 100)
    y[5000] = 9.0  # a peak survives the reduction
    xr, yr = envelope(x, y, 100)
    assert xr.shape == yr.shape == (200,) and yr.max() == 9.0
    assert nice_ticks(0, 10) == [0, 2, 4, 6, 8, 10]
    assert nice_ticks(0.0, 1.0, 4) == [0, 0.25, 0.5, 0.75, 1.0]


def _session(db: Database, patient: str | None, *, started: dt.datetime, strategy: str = "favic",
             outcome: str = "fitted", training: bool = False) -> int:
    with db.session() as s:
        sid = repo.insert_session(s, {"patient": patient, "strategy": strategy, "target_n": 6.0,
                                      "operator": "user:bob", "training": training,
                                      "board_kind": "sim", "board_id": 7}, started, 1.0)
        repo.insert_chunk(s, sid, [sample(n, sid) for n in range(200, 260)])
        repo.close_session(s, sid, outcome, started + dt.timedelta(seconds=30))
    return sid


def test_list_filters_and_trend(db: Database) -> None:
    patients.create_patient(db, {"identifier": "P-1", "name": "One"})
    a = _session(db, "P-1", started=T0)
    b = _session(db, "p-1", started=T0 + dt.timedelta(days=1), strategy="cic", outcome="aborted")
    c = _session(db, None, started=T0 + dt.timedelta(days=2), training=True,
                 outcome="interrupted")
    rows, total = repo.list_sessions(db)
    assert total == 3 and [r["id"] for r in rows] == [c, b, a]  # newest first
    assert set(rows[0]) == set(repo.LIST_FIELDS)
    assert rows[2]["sample_count"] == 60 and rows[2]["board_kind"] == "sim"
    assert [r["id"] for r in repo.list_sessions(db, patient="P-1")[0]] == [b, a]
    assert [r["id"] for r in repo.list_sessions(db, outcome="aborted")[0]] == [b]
    assert [r["id"] for r in repo.list_sessions(db, strategy="favic")[0]] == [c, a]
    assert [r["id"] for r in repo.list_sessions(db, training=True)[0]] == [c]
    assert [r["id"] for r in repo.list_sessions(db, training=False)[0]] == [b, a]
    since = T0 + dt.timedelta(hours=12)
    assert [r["id"] for r in repo.list_sessions(db, since=since)[0]] == [c, b]
    assert [r["id"] for r in repo.list_sessions(db, until=since)[0]] == [a]
    page, total = repo.list_sessions(db, limit=1, offset=1)
    assert total == 3 and [r["id"] for r in page] == [b]
    full = repo.get_session(db, a)
    assert full is not None and full["board_id"] == "7" and full["patient_id"] is not None
    assert repo.get_session(db, c)["patient_id"] is None  # type: ignore[index]
    assert repo.get_session(db, 999) is None
    # the trend: per session, mean and max over the joints that have the figure
    with db.session() as s:
        for j, (over, rmse) in enumerate([(2.0, 0.1), (4.0, 0.3), (None, None), (6.0, 0.2)], 1):
            s.query(JointMetric).filter_by(session_id=a, joint=j).update(
                {"overshoot_pct": over, "rmse_n": rmse})
    trend = repo.trend(db, "P-1")
    assert [t["id"] for t in trend] == [a, b]  # oldest first
    assert trend[0]["overshoot_pct_mean"] == 4.0 and trend[0]["overshoot_pct_max"] == 6.0
    assert trend[0]["rmse_n_mean"] == pytest.approx(0.2)
    assert trend[1]["strategy"] == "cic" and trend[1]["outcome"] == "aborted"
    assert repo.trend(db, "nobody") == []
    blocks = list(repo.sample_blocks(db, a))
    assert sum(len(b) for b in blocks) == 60


def test_sample_pages(db: Database, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(repo, "CHUNK_PAGE", 2)
    with db.session() as s:
        sid = repo.insert_session(s, {"patient": "X", "strategy": "cic", "target_n": 5.0},
                                  T0, 0.0)
        for first in range(0, 500, 50):
            repo.insert_chunk(s, sid, [sample(n, sid) for n in range(first, first + 50)])
    blocks = list(repo.sample_blocks(db, sid))
    assert [len(b) for b in blocks] == [100] * 5
    assert repo.load_samples(db, sid).n.tolist() == list(range(500))


def test_search_and_soft_delete(db: Database) -> None:
    patients.create_patient(db, {"identifier": "A-1", "name": "Ann Smith", "bed": "W1-03"})
    patients.create_patient(db, {"identifier": "B-2", "name": "Bob 100%_x", "bed": "W2-01"})
    ids = [p["identifier"] for p in patients.list_patients(db)]
    assert ids == ["A-1", "B-2"]
    assert [p["identifier"] for p in patients.list_patients(db, q="smith")] == ["A-1"]
    assert [p["identifier"] for p in patients.list_patients(db, q="w2")] == ["B-2"]
    assert [p["identifier"] for p in patients.list_patients(db, q="b-")] == ["B-2"]
    assert [p["identifier"] for p in patients.list_patients(db, q="0%_")] == ["B-2"]
    assert patients.list_patients(db, q="a%") == []  # LIKE wildcards are escaped
    assert patients.delete_patient(db, "a-1") is True
    assert patients.delete_patient(db, "A-1") is False
    assert [p["identifier"] for p in patients.list_patients(db)] == ["B-2"]
    gone = patients.list_patients(db, include_deleted=True, q="ann")
    assert [p["identifier"] for p in gone] == ["A-1"] and gone[0]["deleted"] is True
    assert patients.find_patient(db, "A-1") is None
    assert patients.find_patient(db, "A-1", include_deleted=True) is not None
