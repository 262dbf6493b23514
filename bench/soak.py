"""Soak the service: raise / fit / hold / retract cycles for a long time under client load.

Run: ``.venv/bin/python bench/soak.py [--minutes 30] [--clients 10] [--rps 10] [--hold-s 10]``.

Starts ``shieldcare serve`` (simulator board, SQLite in a temporary data directory) as its own
process, connects ``--clients`` WebSocket clients at the full 200 Hz and polls the REST API at
``--rps``, and runs fit cycles back to back for ``--minutes``: hatch open → raise → (wait for
``raised``) → fit → (``fitted``) → hold ``--hold-s`` → retract → (``retracted``). At the end it
checks, and prints:

- missed loop cycles over the whole run (``/health`` → ``loop.missed``; target 0);
- lost samples: each WebSocket client's sample numbers must be gap-free (``lost`` and gaps
  counted), and every session's stored ``sample_count`` must equal its span of loop cycles
  (the recorder's counters in ``/health``: ``samples_dropped`` must stay 0);
- memory: the service's RSS (VmRSS) after warm-up and at the end (target: bounded), and once a
  minute in between (``rss_mb_by_minute``): where it grows and whether it levels off;
- every session complete: outcome ``fitted``, 4 joint metric rows;
- the machine's own stalls over the run, from ``bench/stallprobe.c`` (compiled with ``cc`` and
  run alongside, one real-time thread per CPU waking every 1 ms, no Python, no GIL): for each
  missed deadline, whether the machine itself stalled at the same moment (``machine_stall``) —
  a miss the probe also saw is the machine's (the hypervisor or the kernel), not the service's.
  ``missed_unexplained`` (misses without such a stall) is the service's share; target 0.

The last line is one JSON object of the figures.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import datetime
import json
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx
import websockets

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from bench.loop import PASSWORD, _free_port, _start_service
from bench.machine import describe as describe_machine


def _rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def _start_probe(tmp: Path) -> subprocess.Popen[str] | None:
    """Compile and start the stall probe; None (and why, printed) when there is no compiler."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        print("stall probe: no C compiler, the machine's stalls are not measured", flush=True)
        return None
    exe = tmp / "stallprobe"
    src = Path(__file__).with_name("stallprobe.c")
    subprocess.run([cc, "-O2", "-pthread", "-o", str(exe), str(src)], check=True)
    # 1 ms period, stalls over 2 ms recorded; runs until SIGTERM
    return subprocess.Popen([str(exe), "1e9", "1000", "2000"], stdout=subprocess.PIPE, text=True)


def _stop_probe(proc: subprocess.Popen[str] | None) -> dict[str, Any] | None:
    """The probe's stalls [(cpu, at_s, late_ms)] and per-CPU summary."""
    if proc is None:
        return None
    proc.send_signal(signal.SIGTERM)
    out, _ = proc.communicate(timeout=15)
    stalls: list[tuple[int, float, float]] = []
    cpus: list[dict[str, float]] = []
    for line in out.splitlines():
        f = line.split()
        if f[0] == "stall":
            stalls.append((int(f[1]), float(f[2]), float(f[3])))
        elif f[0] == "cpu":
            cpus.append({"cpu": int(f[1]), "wakeups": int(f[3]), "max_ms": float(f[5]),
                         "over_1ms": int(f[7]), "over_5ms": int(f[9])})
    return {"stalls": stalls, "cpus": cpus}


#: a machine stall explains a miss when the machine resumed no earlier than this before the
#: loop woke (the probe wakes on a 1 ms grid); one that ended sooner leaves a delay unexplained
RESUME_TOLERANCE_S = 0.001


def _machine_stall(miss: dict[str, Any], stalls: list[tuple[int, float, float]]) -> str | None:
    """The probe's stalls that explain this missed deadline: begun before the loop woke, and
    lasting until (within ``RESUME_TOLERANCE_S``) it woke — the loop resumed with the machine."""
    deadline = float(miss["deadline_s"])
    woke = deadline + float(miss["late_ms"]) / 1e3
    hits = [f"cpu {cpu}: {late:.1f} ms from {(at - deadline) * 1e3:+.1f} ms"
            for cpu, at, late in stalls
            if at <= woke and at + late / 1e3 >= woke - RESUME_TOLERANCE_S]
    return "; ".join(hits) or None


def _unexplained(misses: list[dict[str, Any]], missed: int) -> int:
    """Missed deadlines no machine stall explains: a record covers ``skipped`` deadlines, and
    deadlines missed beyond the records kept (the last 20) count as unexplained (not judged)."""
    judged = sum(int(m["skipped"]) for m in misses)
    return sum(int(m["skipped"]) for m in misses if m.get("machine_stall") is None) + max(
        0, missed - judged)


async def _client(url: str, key: str, stop: asyncio.Event, stats: dict[str, int]) -> None:
    async with websockets.connect(url, additional_headers={"Authorization": f"Bearer {key}"},
                                  max_size=2**22) as ws:
        last = None
        while not stop.is_set():
            try:
                data = json.loads(await asyncio.wait_for(ws.recv(), 0.5))
            except TimeoutError:
                continue
            if data.get("type") != "samples":
                continue
            stats["lost"] += data.get("lost", 0)
            for s in data["samples"]:
                if last is not None and s["n"] != last + 1:
                    stats["gaps"] += s["n"] - last - 1
                last = s["n"]
                stats["samples"] += 1


async def _poll(base: str, key: str, rps: float, stop: asyncio.Event,
                stats: dict[str, int]) -> None:
    async with httpx.AsyncClient(base_url=base, headers={"Authorization": f"Bearer {key}"},
                                 timeout=10) as c:
        paths = ["/api/v1/state", "/api/v1/health"]
        n = 0
        while not stop.is_set():
            r = await c.get(paths[n % 2])
            stats["rest_ok" if r.status_code == 200 else "rest_errors"] += 1
            n += 1
            await asyncio.sleep(1.0 / rps)


async def _wait_event(c: httpx.AsyncClient, kinds: str, since: int, timeout_s: float) -> Any:
    r = await c.get("/api/v1/events/next", params={"kinds": kinds, "since": since,
                                                    "timeout_s": timeout_s})
    if r.status_code != 200:
        raise RuntimeError(f"no {kinds} event within {timeout_s} s")
    return r.json()


async def _cycles(base: str, minutes: float, hold_s: float) -> dict[str, Any]:
    async with httpx.AsyncClient(base_url=base, timeout=30) as c:
        r = await c.post("/api/v1/auth/login", json={"name": "bench", "password": PASSWORD})
        r.raise_for_status()
        h = {"X-CSRF-Token": r.json()["csrf_token"]}
        await c.post("/api/v1/patients", json={"identifier": "SOAK-1", "name": "Soak"},
                     headers=h)
        await c.put("/api/v1/bed/hatch", json={"open": True}, headers=h)
        end = time.monotonic() + minutes * 60
        done = failed = 0
        while time.monotonic() < end:
            since = (await c.get("/api/v1/events/recent?limit=1")).json()[-1]["id"]
            try:
                (await c.post("/api/v1/commands/raise", headers=h)).raise_for_status()
                ev = await _wait_event(c, "raised,fault", since, 10)
                (await c.post("/api/v1/commands/fit", json={"patient": "SOAK-1"},
                              headers=h)).raise_for_status()
                ev = await _wait_event(c, "fitted,fault", ev["id"], 30)
                if ev["kind"] != "fitted":
                    raise RuntimeError(ev["message"])
                await asyncio.sleep(hold_s)
                (await c.post("/api/v1/commands/retract", headers=h)).raise_for_status()
                ev = await _wait_event(c, "retracted,fault", ev["id"], 30)
                if ev["kind"] != "retracted":
                    raise RuntimeError(ev["message"])
                done += 1
            except (RuntimeError, httpx.HTTPError) as exc:
                failed += 1
                print(f"cycle failed: {exc}", flush=True)
                await c.post("/api/v1/commands/reset", headers=h)
                await asyncio.sleep(5)
        await asyncio.sleep(2.0)  # the recorder closes the last session a moment later
        sessions: list[dict[str, Any]] = []
        while True:
            r = await c.get("/api/v1/sessions", params={"limit": 100, "offset": len(sessions)})
            r.raise_for_status()
            page = r.json()["sessions"]
            sessions += page
            if len(page) < 100:
                break
        return {"cycles": done, "failed_cycles": failed, "sessions": sessions}


async def _rss_series(pid: int, stop: asyncio.Event, out: list[float]) -> None:
    """The service's RSS once a minute until ``stop``."""
    while not stop.is_set():
        out.append(round(_rss_mb(pid), 1))
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(stop.wait(), 60.0)


async def _main(base: str, pid: int, args: argparse.Namespace) -> dict[str, Any]:
    async with httpx.AsyncClient(base_url=base, timeout=10) as admin:
        r = await admin.post("/api/v1/auth/login", json={"name": "bench", "password": PASSWORD})
        h = {"X-CSRF-Token": r.json()["csrf_token"]}
        key = (await admin.post("/api/v1/api-keys", json={"name": "soak", "scope": "read"},
                                headers=h)).json()["secret"]
    stop = asyncio.Event()
    stats = {"samples": 0, "lost": 0, "gaps": 0, "rest_ok": 0, "rest_errors": 0}
    url = base.replace("http://", "ws://") + "/api/v1/live?rate_hz=200&batch_ms=50"
    tasks = [asyncio.create_task(_client(url, key, stop, stats)) for _ in range(args.clients)]
    tasks.append(asyncio.create_task(_poll(base, key, args.rps, stop, stats)))
    await asyncio.sleep(5)
    rss_start = _rss_mb(pid)
    series: list[float] = []
    tasks.append(asyncio.create_task(_rss_series(pid, stop, series)))
    t0 = time.monotonic()  # CLOCK_MONOTONIC, the loop's clock: misses before it are not counted
    h0 = httpx.get(f"{base}/api/v1/health").json()
    res = await _cycles(base, args.minutes, args.hold_s)
    h1 = httpx.get(f"{base}/api/v1/health").json()
    rss_end = _rss_mb(pid)
    stop.set()
    await asyncio.gather(*tasks, return_exceptions=True)
    return {"stats": stats, "rss_start_mb": rss_start, "rss_end_mb": rss_end, "rss": series,
            "t0": t0, "h0": h0, "h1": h1, **res}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", type=float, default=30.0)
    ap.add_argument("--clients", type=int, default=10)
    ap.add_argument("--rps", type=float, default=10.0)
    ap.add_argument("--hold-s", type=float, default=10.0)
    args = ap.parse_args()
    port = _free_port()
    base = f"http://127.0.0.1:{port}"
    with tempfile.TemporaryDirectory(prefix="shieldcare-soak-") as tmp:
        probe = _start_probe(Path(tmp))
        proc = _start_service(Path(tmp) / "data", port)
        try:
            res = asyncio.run(_main(base, proc.pid, args))
        finally:
            proc.terminate()
            proc.wait(15)
            machine = _stop_probe(probe)
    sessions = res["sessions"]
    incomplete = [s for s in sessions if s.get("outcome") != "fitted"]
    rec = res["h1"].get("recorder", {})
    missed = res["h1"]["loop"]["missed"] - res["h0"]["loop"]["missed"]
    late = res["h1"]["loop"].get("late_cycles", 0) - res["h0"]["loop"].get("late_cycles", 0)
    st = res["stats"]
    print(f"cycles: {res['cycles']} done, {res['failed_cycles']} failed; sessions stored "
          f"{len(sessions)}, not fitted {len(incomplete)}")
    print(f"loop: missed {missed} cycles, {late} started over 1 ms late; p99 lateness "
          f"{res['h1']['loop']['late_p99_ms']} ms (last 60 s)")
    print(f"samples: WebSocket {st['samples']} received, lost {st['lost']}, gaps {st['gaps']}; "
          f"recorder {rec}")
    lp = res["h1"]["loop"]
    print(f"gc: max pause per generation {lp.get('gc_max_ms')} ms, {lp.get('gc_count')} runs; "
          f"longest cycle {lp.get('cycle_max_ms')} ms, scheduling {lp.get('scheduling')}, "
          f"other threads {lp.get('threads_priority')}")
    # the misses of the measured run (not those of the warm-up before h0)
    misses = [m for m in lp.get("recent_misses", []) if float(m["deadline_s"]) >= res["t0"]]
    for miss in misses:
        if machine is not None:
            miss["machine_stall"] = _machine_stall(miss, machine["stalls"])
        print(f"  missed deadline: {miss}")
    unexplained = None
    if machine is not None:
        unexplained = _unexplained(misses, missed)
        for c in machine["cpus"]:
            print(f"machine (stall probe): cpu {c['cpu']}: {c['wakeups']} wake-ups, max "
                  f"{c['max_ms']} ms late, {c['over_1ms']} over 1 ms, {c['over_5ms']} over 5 ms")
        print(f"missed cycles the machine did not also stall for: {unexplained}")
    print(f"memory: RSS {res['rss_start_mb']:.1f} MB after warm-up → {res['rss_end_mb']:.1f} MB; "
          f"by minute {res['rss']}")
    print(f"REST: {st['rest_ok']} ok, {st['rest_errors']} errors")
    figures = {
        "bench": "soak", "date": datetime.date.today().isoformat(),
        "machine": describe_machine(),
        "minutes": args.minutes, "clients": args.clients, "rps": args.rps,
        "cycles": res["cycles"], "failed_cycles": res["failed_cycles"],
        "sessions": len(sessions), "sessions_not_fitted": len(incomplete),
        "missed_cycles": missed, "late_cycles_over_1ms": late,
        "ws_samples": st["samples"], "ws_lost": st["lost"],
        "ws_gaps": st["gaps"], "recorder": rec,
        "rss_start_mb": round(res["rss_start_mb"], 1), "rss_end_mb": round(res["rss_end_mb"], 1),
        "rss_mb_by_minute": res["rss"],
        "rest_ok": st["rest_ok"], "rest_errors": st["rest_errors"],
        "gc_max_ms": lp.get("gc_max_ms"), "gc_count": lp.get("gc_count"),
        "cycle_max_ms": lp.get("cycle_max_ms"), "scheduling": lp.get("scheduling"),
        "threads_priority": lp.get("threads_priority"), "recent_misses": misses,
        "machine_stalls": machine["cpus"] if machine else None,
        "missed_unexplained": unexplained,
    }
    print(json.dumps(figures))
    return 0


if __name__ == "__main__":
    sys.exit(main())
