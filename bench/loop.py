"""Benchmark the control loop's timing inside the running service, idle and under web load.

Run: ``.venv/bin/python bench/loop.py [--seconds 60] [--clients 10] [--rps 50] [--estops 100]``.

Starts ``shieldcare serve`` (simulator board, a temporary data directory) as a separate
process, then:

1. **idle** — ``--seconds`` with nothing connected; reads the loop's lateness p50 / p99 / max
   and missed cycles from ``GET /api/v1/health`` (the loop keeps the last 60 s of lateness);
2. **load** — the same with ``--clients`` WebSocket clients on ``/api/v1/live`` at the full
   200 Hz and ``--rps`` REST requests per second (``/state``, ``/health``, ``/board``,
   ``/events/recent`` in turn) from this process;
3. **E-STOP** — under the same load, ``--estops`` times: POST ``/commands/estop`` and take
   the time from just before the request to the loop's own monotonic stamp of the cycle that
   put the stop on the wire (``written_monotonic_s`` in the answer; CLOCK_MONOTONIC is shared
   by the processes of one machine), then reset.

Targets: p99 lateness ≤ 1 ms and no missed cycle under load; E-STOP to valve command p99 ≤
10 ms. Prints readable lines, then one JSON object as the last line.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import datetime
import json
import math
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx
import websockets

_REPO = Path(__file__).resolve().parents[1]
if str(_REPO) not in sys.path:  # run as a script: make `bench` importable
    sys.path.insert(0, str(_REPO))

from bench.machine import describe as describe_machine  # noqa: E402

_BIN = Path(sys.executable).parent
TARGET_P99_MS = 1.0
TARGET_ESTOP_P99_MS = 10.0
PASSWORD = "bench password 1234"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _start_service(data: Path, port: int) -> subprocess.Popen[bytes]:
    env = {**os.environ, "SHIELDCARE_DATA_DIR": str(data)}
    shieldcare = str(_BIN / "shieldcare")
    subprocess.run([shieldcare, "user", "add", "bench", "--role", "admin"],
                   input=(PASSWORD + "\n").encode(), env=env, check=True,
                   stdout=subprocess.DEVNULL)
    proc = subprocess.Popen(
        [shieldcare, "serve", "--port", str(port), "--log-level", "warning"],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
    )
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        with contextlib.suppress(httpx.HTTPError):
            r = httpx.get(f"http://127.0.0.1:{port}/api/v1/health", timeout=1)
            if r.status_code == 200 and r.json()["state"] == "stowed":
                return proc
        if proc.poll() is not None:
            raise RuntimeError(f"the service exited: {proc.stderr.read().decode()[-2000:]}"
                               if proc.stderr else "the service exited")
        time.sleep(0.2)
    proc.kill()
    raise RuntimeError("the service did not come up in 30 s")


def _loop_stats(base: str) -> dict[str, Any]:
    loop: dict[str, Any] = httpx.get(f"{base}/api/v1/health", timeout=5).json()["loop"]
    return loop


async def _ws_client(url: str, key: str, stop: asyncio.Event, counts: list[int], i: int) -> None:
    async with websockets.connect(url, additional_headers={"Authorization": f"Bearer {key}"},
                                  max_size=2**22) as ws:
        while not stop.is_set():
            try:
                msg = await asyncio.wait_for(ws.recv(), 0.5)
            except TimeoutError:
                continue
            data = json.loads(msg)
            if data.get("type") == "samples":
                counts[i] += len(data["samples"])


async def _rest_load(base: str, key: str, rps: float, stop: asyncio.Event,
                     stats: dict[str, int]) -> None:
    paths = ["/api/v1/state", "/api/v1/health", "/api/v1/board", "/api/v1/events/recent"]
    headers = {"Authorization": f"Bearer {key}"}
    async with httpx.AsyncClient(base_url=base, headers=headers, timeout=5) as client:
        period = 1.0 / rps
        t_next = time.monotonic()
        n = 0
        pending: set[asyncio.Task[Any]] = set()
        while not stop.is_set():
            t_next += period
            task = asyncio.create_task(client.get(paths[n % len(paths)]))
            pending.add(task)
            task.add_done_callback(lambda t: _count(t, pending, stats))
            n += 1
            await asyncio.sleep(max(0.0, t_next - time.monotonic()))
        await asyncio.gather(*pending, return_exceptions=True)
        stats["sent"] = n


def _count(task: asyncio.Task[Any], pending: set[asyncio.Task[Any]],
           stats: dict[str, int]) -> None:
    pending.discard(task)
    if task.cancelled() or task.exception() is not None:
        stats["errors"] += 1
    else:
        stats["errors" if task.result().status_code >= 400 else "ok"] += 1


async def _under_load(base: str, key: str, args: argparse.Namespace, seconds: float,
                      admin: httpx.AsyncClient | None, csrf: str) -> dict[str, Any]:
    stop = asyncio.Event()
    counts = [0] * args.clients
    url = base.replace("http://", "ws://") + "/api/v1/live?rate_hz=200&batch_ms=50"
    rest: dict[str, int] = {"ok": 0, "errors": 0, "sent": 0}
    tasks = [asyncio.create_task(_ws_client(url, key, stop, counts, i))
             for i in range(args.clients)]
    tasks.append(asyncio.create_task(_rest_load(base, key, args.rps, stop, rest)))
    await asyncio.sleep(2.0)  # let the clients connect before the measured window
    t0 = time.monotonic()
    before = await asyncio.to_thread(_loop_stats, base)
    estop: list[float] = []
    roundtrip: list[float] = []
    if admin is not None:
        h = {"X-CSRF-Token": csrf}
        for _ in range(args.estops):
            t_send = time.monotonic()
            r = await admin.post("/api/v1/commands/estop", headers=h)
            t_back = time.monotonic()
            body = r.json()
            estop.append((body["written_monotonic_s"] - t_send) * 1e3)
            roundtrip.append((t_back - t_send) * 1e3)
            r = await admin.post("/api/v1/commands/reset", headers=h)
            assert r.status_code == 200, r.text
            for _ in range(100):  # back to stowed before the next stop
                if (await admin.get("/api/v1/state")).json()["state"] == "stowed":
                    break
                await asyncio.sleep(0.02)
            await asyncio.sleep(0.05)
    else:
        await asyncio.sleep(max(0.0, seconds - (time.monotonic() - t0)))
    after = await asyncio.to_thread(_loop_stats, base)
    elapsed = time.monotonic() - t0
    stop.set()
    await asyncio.gather(*tasks, return_exceptions=True)
    out: dict[str, Any] = {
        "loop": after, "missed": after["missed"] - before["missed"],
        "ws_samples_per_s": sum(counts) / max(elapsed + 2.0, 1e-9) / max(args.clients, 1),
        "rest": rest, "elapsed_s": elapsed,
    }
    if estop:
        estop.sort()
        out["estop_ms"] = {
            # nearest-rank p99: of 100 stops, the 99th smallest
            "p50": statistics.median(estop), "p99": estop[math.ceil(0.99 * len(estop)) - 1],
            "max": estop[-1], "roundtrip_p50": statistics.median(roundtrip), "n": len(estop),
        }
    return out


async def _main_async(args: argparse.Namespace, base: str) -> dict[str, Any]:
    async with httpx.AsyncClient(base_url=base, timeout=10) as admin:
        r = await admin.post("/api/v1/auth/login", json={"name": "bench", "password": PASSWORD})
        r.raise_for_status()
        csrf = r.json()["csrf_token"]
        h = {"X-CSRF-Token": csrf}
        key = (await admin.post("/api/v1/api-keys", json={"name": "bench", "scope": "read"},
                                headers=h)).json()["secret"]
        print(f"idle: {args.seconds:g} s …", flush=True)
        before = await asyncio.to_thread(_loop_stats, base)
        await asyncio.sleep(args.seconds)
        idle = await asyncio.to_thread(_loop_stats, base)
        idle_missed = idle["missed"] - before["missed"]
        print(f"load: {args.seconds:g} s, {args.clients} WebSocket clients at 200 Hz, "
              f"{args.rps:g} REST/s …", flush=True)
        load = await _under_load(base, key, args, args.seconds, None, csrf)
        print(f"E-STOP: {args.estops} under the same load …", flush=True)
        est = await _under_load(base, key, args, 0, admin, csrf)
    return {"idle": idle, "idle_missed": idle_missed, "load": load, "estop": est}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--clients", type=int, default=10)
    ap.add_argument("--rps", type=float, default=50.0)
    ap.add_argument("--estops", type=int, default=100)
    args = ap.parse_args()
    port = _free_port()
    base = f"http://127.0.0.1:{port}"
    with tempfile.TemporaryDirectory(prefix="shieldcare-bench-") as tmp:
        proc = _start_service(Path(tmp) / "data", port)
        try:
            res = asyncio.run(_main_async(args, base))
        finally:
            proc.terminate()
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
    idle, load, est = res["idle"], res["load"], res["estop"]
    ll = load["loop"]
    e = est["estop_ms"]
    print(f"idle : late p50 {idle['late_p50_ms']:.3f} ms  p99 {idle['late_p99_ms']:.3f} ms  "
          f"max {idle['late_max_ms']:.3f} ms  missed {res['idle_missed']}  "
          f"rate {idle['rate_hz']:.2f} Hz")
    print(f"load : late p50 {ll['late_p50_ms']:.3f} ms  p99 {ll['late_p99_ms']:.3f} ms  "
          f"max {ll['late_max_ms']:.3f} ms  missed {load['missed']}  rate {ll['rate_hz']:.2f} Hz"
          f"  (target p99 ≤ {TARGET_P99_MS} ms, 0 missed)")
    print(f"       WebSocket {load['ws_samples_per_s']:.1f} samples/s per client; REST "
          f"{load['rest']['ok']} ok, {load['rest']['errors']} errors of {load['rest']['sent']}")
    print(f"gc   : max pause per generation {ll['gc_max_ms']} ms, collections {ll['gc_count']}")
    print(f"estop: request → on the wire p50 {e['p50']:.2f} ms  p99 {e['p99']:.2f} ms  "
          f"max {e['max']:.2f} ms over {e['n']} (target p99 ≤ {TARGET_ESTOP_P99_MS} ms); "
          f"HTTP round trip p50 {e['roundtrip_p50']:.2f} ms; missed during: {est['missed']}")
    figures = {
        "bench": "loop",
        "date": datetime.date.today().isoformat(),
        "machine": describe_machine(),
        "seconds": args.seconds, "clients": args.clients, "rps": args.rps,
        "idle_late_p50_ms": round(idle["late_p50_ms"], 4),
        "idle_late_p99_ms": round(idle["late_p99_ms"], 4),
        "idle_late_max_ms": round(idle["late_max_ms"], 4),
        "idle_missed": res["idle_missed"],
        "load_late_p50_ms": round(ll["late_p50_ms"], 4),
        "load_late_p99_ms": round(ll["late_p99_ms"], 4),
        "load_late_max_ms": round(ll["late_max_ms"], 4),
        "load_missed": load["missed"],
        "load_ws_samples_per_s_per_client": round(load["ws_samples_per_s"], 1),
        "load_rest_ok": load["rest"]["ok"], "load_rest_errors": load["rest"]["errors"],
        "estop_p50_ms": round(e["p50"], 3), "estop_p99_ms": round(e["p99"], 3),
        "estop_max_ms": round(e["max"], 3), "estop_n": e["n"],
        "estop_missed": est["missed"],
        "p99_target_met": ll["late_p99_ms"] <= TARGET_P99_MS and load["missed"] == 0,
        "estop_target_met": e["p99"] <= TARGET_ESTOP_P99_MS,
    }
    print(json.dumps(figures))
    return 0


if __name__ == "__main__":
    sys.exit(main())
