"""Benchmark the session recorder and the report of a 30-minute session at 200 Hz.

Run: ``.venv/bin/python bench/recorder.py [--minutes 30] [--reports 5]``.

1. **record** — a fake control loop pushes a session of ``--minutes`` at 200 Hz (360 000
   samples for 30 min: session_start, the four joints' sequencer events, the samples, then
   session_end) into a :class:`Ring`, and the service's :class:`Recorder` thread stores it in a
   real SQLite file (WAL) — the same code path as in the service. The samples are fed AS FAST
   AS THE RECORDER TAKES THEM (the feeder waits only so as not to overrun the ring), not at
   200 Hz, so the run measures the recorder's throughput; the chunks are the service's (50
   samples, what 0.25 s at 200 Hz gives), so the file is the one a real session leaves.
2. **count** — every stored sample is read back and counted (and checked gap-free); the
   database file's size in MB (after a WAL checkpoint).
3. **report** — the real service (create_app, simulator board) on that database:
   ``GET /api/v1/sessions/{id}/report`` ``--reports`` times (median; target ≤ 1 s), and the
   samples CSV downsampled to 2 000 points and in full, once each.

Prints readable lines, then one JSON object of the figures as the last line.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

_REPO_ROOT = Path(__file__).resolve().parents[1]
if str(_REPO_ROOT) not in sys.path:  # run as a script: make `backend` importable
    sys.path.insert(0, str(_REPO_ROOT))

from backend.service.loop import LoopEvent, Sample  # noqa: E402
from backend.service.recorder import Recorder  # noqa: E402
from backend.service.ring import Ring  # noqa: E402
from backend.service.runtime import AUDITED  # noqa: E402
from backend.storage import sessions as repo  # noqa: E402
from backend.storage.db import Database  # noqa: E402
from bench.machine import describe as describe_machine  # noqa: E402

RATE_HZ = 200
DT = 1.0 / RATE_HZ
RING = 4096
SERVICE_CHUNK = 50  #: samples per chunk in the service: 0.25 s at 200 Hz
TARGET_N = 6.0


def _event(ring: Ring[LoopEvent], t: float, kind: str, data: dict[str, Any]) -> None:
    wall = (dt.datetime(2026, 3, 1, 9, 0, tzinfo=dt.UTC) + dt.timedelta(seconds=t)).isoformat()
    ring.push(LoopEvent(ring.head, round(t, 4), wall, kind, "fitting", "user:bench", kind, data))


def record(db: Database, minutes: float) -> dict[str, Any]:
    """Feed one session through a Recorder thread; its figures."""
    total = int(minutes * 60 * RATE_HZ)
    samples: Ring[Sample] = Ring(RING)
    events: Ring[LoopEvent] = Ring(2048)
    rec = Recorder(db, samples, events, audited=AUDITED, period_s=0.01, chunk_max=SERVICE_CHUNK)
    rng = np.random.default_rng(5)
    _event(events, 0.0, "session_start", {
        "session": 1, "patient": "BENCH-1", "strategy": "favic", "target_n": TARGET_N,
        "params": {"strategy": "favic"}, "limits": {"ceiling_n": 8.0}, "board_kind": "sim",
        "board_id": "bench", "training": False, "operator": "user:bench", "first_sample": 1})
    rec.start()
    t_start = time.perf_counter()
    block = 2000
    n = 0
    while n < total:
        k = min(block, total - n)
        t = (np.arange(n, n + k) * DT).round(4)
        # each joint ramps to the target within its second, then holds; 0.1 N noise
        ramp = np.clip((t[:, None] - np.array([0, 1, 1, 2, 2, 3, 3])[None, :]) / 0.6, 0, 1)
        force = (ramp * TARGET_N + rng.normal(0, 0.1, (k, 7))).round(3)
        angle = (ramp[:, [0, 2, 4, 6]] * 20.0).round(3)
        ft, at = force.tolist(), angle.tolist()
        tl = t.tolist()
        while samples.head - rec.samples_read > RING - block - 64:  # never overrun the ring
            time.sleep(0.001)
        for i in range(k):
            ti = tl[i]
            if ti in (0.0, 1.0, 2.0, 3.0):
                _event(events, ti, "sequencer", {"event": "joint_started", "joint": int(ti) + 1})
            if ti in (0.8, 1.8, 2.8, 3.8):
                _event(events, ti, "sequencer", {"event": "joint_fitted", "joint": int(ti) + 1})
            if ti == 3.8:
                _event(events, ti, "sequencer", {"event": "fitted", "joint": None})
            state = "fitting" if ti < 3.8 else "fitted"
            a = tuple(at[i])
            samples.push(Sample(n + i + 1, ti, tuple(ft[i]), a, a, TARGET_N, state,
                                min(4, int(ti) + 1) if ti < 3.8 else 0, 0, 0x12, 1))
        n += k
    _event(events, total * DT, "session_end",
           {"session": 1, "outcome": "fitted", "last_sample": total})
    fed = time.perf_counter() - t_start
    while rec.stats()["sessions_open"] or rec.stats()["samples_buffered"]:
        time.sleep(0.005)
    stored = time.perf_counter() - t_start
    rec.stop()
    stats = rec.stats()
    return {"samples_fed": total, "feed_s": round(fed, 2), "record_s": round(stored, 2),
            "throughput_samples_per_s": round(total / stored),
            "realtime_factor": round(total / RATE_HZ / stored, 1),
            "samples_written": stats["samples_written"],
            "samples_dropped": stats["samples_dropped"], "write_errors": stats["write_errors"]}


def count(db: Database, path: Path) -> dict[str, Any]:
    t0 = time.perf_counter()
    block = repo.load_samples(db, 1)
    read_s = time.perf_counter() - t0
    n = block.n
    gap_free = bool(len(n) and np.array_equal(n, np.arange(n[0], n[0] + len(n))))
    with db.engine.connect() as c:
        c.exec_driver_sql("PRAGMA wal_checkpoint(TRUNCATE)")
        chunks = c.exec_driver_sql("SELECT count(*) FROM sample_chunks").scalar()
    size = path.stat().st_size + sum(p.stat().st_size for p in path.parent.glob(path.name + "-*"))
    sess = repo.get_session(db, 1) or {}
    return {"samples_stored": len(block), "gap_free": gap_free, "chunks": chunks,
            "db_mb": round(size / 1e6, 1), "bytes_per_sample": round(size / max(len(block), 1), 1),
            "read_all_s": round(read_s, 3), "outcome": sess.get("outcome"),
            "joint_metric_rows": len(sess.get("joints", []))}


def report(data_dir: Path, reports: int) -> dict[str, Any]:
    from fastapi.testclient import TestClient

    from backend.app import create_app
    from backend.settings import Settings

    app = create_app(Settings(data_dir=data_dir, frontend_dir=data_dir / "no-ui",
                              loop_realtime=False))
    with TestClient(app) as client:
        r = client.post("/api/v1/setup", json={"name": "bench", "password": "bench password 1"})
        r.raise_for_status()
        times = []
        size = 0
        for _ in range(reports):
            t0 = time.perf_counter()
            r = client.get("/api/v1/sessions/1/report")
            times.append(time.perf_counter() - t0)
            r.raise_for_status()
            assert "<svg" in r.text
            size = len(r.content)
        t0 = time.perf_counter()
        r = client.get("/api/v1/sessions/1/samples?format=csv&max_points=2000")
        csv_2000 = time.perf_counter() - t0
        rows_2000 = r.text.count("\n") - 1
        t0 = time.perf_counter()
        r = client.get("/api/v1/sessions/1/samples?format=csv")
        csv_full = time.perf_counter() - t0
        csv_mb = len(r.content) / 1e6
    return {"report_median_s": round(statistics.median(times), 3),
            "report_max_s": round(max(times), 3), "report_kb": round(size / 1e3),
            "csv_2000_points_s": round(csv_2000, 3), "csv_2000_rows": rows_2000,
            "csv_full_s": round(csv_full, 2), "csv_full_mb": round(csv_mb, 1)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=30.0)
    ap.add_argument("--reports", type=int, default=5)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="shieldcare-bench-") as tmp:
        data_dir = Path(tmp)
        path = data_dir / "shieldcare.db"
        db = Database(f"sqlite:///{path}")
        db.upgrade()
        print(f"recording a {args.minutes:g}-minute session at {RATE_HZ} Hz "
              f"({int(args.minutes * 60 * RATE_HZ)} samples), fed as fast as the recorder "
              "takes them …", flush=True)
        out: dict[str, Any] = {"minutes": args.minutes}
        out.update(record(db, args.minutes))
        print(f"  stored in {out['record_s']} s: {out['throughput_samples_per_s']} samples/s "
              f"(×{out['realtime_factor']} real time), dropped {out['samples_dropped']}, "
              f"write errors {out['write_errors']}")
        out.update(count(db, path))
        db.dispose()
        print(f"  read back {out['samples_stored']} samples (gap-free: {out['gap_free']}) in "
              f"{out['read_all_s']} s; {out['chunks']} chunks; database {out['db_mb']} MB "
              f"({out['bytes_per_sample']} bytes/sample); outcome {out['outcome']}, "
              f"{out['joint_metric_rows']} joint metric rows")
        out.update(report(data_dir, args.reports))
        print(f"  report: median {out['report_median_s']} s, max {out['report_max_s']} s of "
              f"{args.reports} ({out['report_kb']} kB; target ≤ 1 s); CSV of 2 000 points "
              f"{out['csv_2000_points_s']} s; full CSV {out['csv_full_s']} s "
              f"({out['csv_full_mb']} MB)")
    out.update(python=platform.python_version(), cpus=os.cpu_count(), machine=describe_machine(),
               date=dt.date.today().isoformat())
    print(json.dumps(out))
    return 0 if out["samples_stored"] == out["samples_fed"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
