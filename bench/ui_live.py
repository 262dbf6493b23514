"""Benchmark the caregiver UI's Live page fed at 200 Hz: frames drawn per second and the JS heap.

Run: ``.venv/bin/python bench/ui_live.py [--minutes 10] [--every-s 30]`` (the UI built into
frontend/dist: ``make ui``; Debian's /usr/bin/chromium).

Starts ``shieldcare serve`` (simulator board, a temporary data directory, an admin), opens the
Live page in headless Chromium (1280×800, a tablet held sideways) signed in, and keeps the
shield busy from this process over the REST API — raise, fit, hold 5 s, retract, again — so the
charts, the drawing and the words change all the time while the page takes every sample at the
full 200 Hz (``rate_hz=200``, batches of 20 ms). Every ``--every-s`` it reads the page's own
counters (``window.__shieldcareLive``: animation frames, frames that drew new samples, samples
received and lost) and the JS heap (CDP ``Runtime.getHeapUsage``); at the start (after the
first minute's warm-up, or a quarter of the run if shorter) and at the end it also collects
garbage first (CDP ``HeapProfiler.collectGarbage``), so that the two heap figures compare what
is retained.

Targets: ≥ 30 frames drawn per second (the page draws on animation frames, never per
message), every sample received (≥ 99 % of 200 Hz, none lost), and a bounded heap — the
retained heap at the end at most 8 MB above the one after the warm-up. Prints readable lines,
then one JSON object as the last line.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import httpx

_REPO = Path(__file__).resolve().parents[1]
if str(_REPO) not in sys.path:  # run as a script: make `bench` importable
    sys.path.insert(0, str(_REPO))

from bench.machine import describe as describe_machine  # noqa: E402

_BIN = Path(sys.executable).parent
DIST = _REPO / "frontend" / "dist"
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run",
                 "--disable-quic"]
PASSWORD = "bench password 1234"
TARGET_FPS_DRAWN = 30.0
TARGET_SAMPLE_FRAC = 0.99
TARGET_HEAP_GROWTH_MB = 8.0
RATE_HZ = 200.0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _start_service(data: Path, port: int) -> subprocess.Popen[bytes]:
    env = {**os.environ, "SHIELDCARE_DATA_DIR": str(data), "SHIELDCARE_FRONTEND_DIR": str(DIST)}
    shieldcare = str(_BIN / "shieldcare")
    subprocess.run([shieldcare, "user", "add", "bench", "--role", "admin"],
                   input=(PASSWORD + "\n").encode(), env=env, check=True,
                   stdout=subprocess.DEVNULL)
    proc = subprocess.Popen([shieldcare, "serve", "--port", str(port), "--log-level", "warning"],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        with contextlib.suppress(httpx.HTTPError):
            r = httpx.get(f"http://127.0.0.1:{port}/api/v1/health", timeout=1)
            if r.status_code == 200 and r.json()["state"] in ("stowed", "fault"):
                return proc
        if proc.poll() is not None:
            raise RuntimeError("the service exited")
        time.sleep(0.2)
    proc.kill()
    raise RuntimeError("the service did not come up in 30 s")


class Operator(threading.Thread):
    """Keeps the shield busy over the API: raise → fit → hold → retract, until stopped."""

    def __init__(self, base: str) -> None:
        super().__init__(daemon=True, name="operator")
        self.base = base
        self.stop = threading.Event()
        self.fits = 0
        self.resets = 0
        self.errors: list[str] = []

    def _wait(self, c: httpx.Client, states: tuple[str, ...], timeout_s: float) -> str:
        end = time.monotonic() + timeout_s
        state = ""
        while time.monotonic() < end and not self.stop.is_set():
            state = c.get("/api/v1/state").json()["state"]
            if state in states:
                return str(state)
            time.sleep(0.1)
        return state

    def run(self) -> None:
        with httpx.Client(base_url=self.base, timeout=10) as c:
            r = c.post("/api/v1/auth/login", json={"name": "bench", "password": PASSWORD})
            r.raise_for_status()
            c.headers["X-CSRF-Token"] = r.json()["csrf_token"]
            c.post("/api/v1/patients", json={"identifier": "BENCH-1", "name": "Bench Patient",
                                             "height_cm": 170, "weight_kg": 65})
            c.put("/api/v1/bed/hatch", json={"open": True})
            while not self.stop.is_set():
                try:
                    self._cycle(c)
                except (httpx.HTTPError, KeyError, ValueError) as exc:
                    self.errors.append(repr(exc))
                    self.stop.wait(1.0)

    def _cycle(self, c: httpx.Client) -> None:
        state = c.get("/api/v1/state").json()["state"]
        if state in ("fault", "estop"):
            self.resets += 1
            c.post("/api/v1/commands/reset")
            self._wait(c, ("stowed",), 30)
            return
        if state != "stowed":
            self._wait(c, ("stowed", "fault", "estop"), 30)
            return
        c.post("/api/v1/commands/raise")
        if self._wait(c, ("raised", "fault", "estop"), 15) != "raised":
            return
        c.post("/api/v1/commands/fit", json={"patient": "BENCH-1", "strategy": "favic",
                                             "target_n": 6.0})
        if self._wait(c, ("fitted", "fault", "estop", "stowed"), 30) == "fitted":
            self.fits += 1
            self.stop.wait(5.0)  # hold: the charts keep drawing the held force
        c.post("/api/v1/commands/retract")
        self._wait(c, ("stowed", "fault", "estop"), 30)


def _mb(x: float) -> float:
    return round(x / 1e6, 2)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    ap.add_argument("--minutes", type=float, default=10.0, help="how long the page is fed")
    ap.add_argument("--every-s", type=float, default=30.0, help="report interval, s")
    args = ap.parse_args()
    sys.stdout.reconfigure(line_buffering=True)  # type: ignore[union-attr]  # progress as it goes
    if not (DIST / "index.html").is_file():
        print(f"error: the UI is not built ({DIST}): run `make ui`", file=sys.stderr)
        return 2
    if not Path(CHROMIUM).exists():
        print(f"error: {CHROMIUM} is missing (apt-get install -y chromium)", file=sys.stderr)
        return 2
    from playwright.sync_api import sync_playwright

    total_s = args.minutes * 60.0
    warmup_s = min(60.0, total_s / 4)
    port = _free_port()
    base = f"http://127.0.0.1:{port}"
    with tempfile.TemporaryDirectory(prefix="shieldcare-ui-bench-") as tmp:
        proc = _start_service(Path(tmp) / "data", port)
        operator = Operator(base)
        try:
            with sync_playwright() as pw:
                browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True,
                                             args=CHROMIUM_ARGS)
                page = browser.new_page(viewport={"width": 1280, "height": 800}, base_url=base)
                cdp = page.context.new_cdp_session(page)
                page.goto("/")
                page.fill("#login-name", "bench")
                page.fill("#login-password", PASSWORD)
                page.click("button[type=submit]")
                page.wait_for_selector("#live-state", timeout=15_000)
                page.wait_for_function("window.__shieldcareLive && "
                                       "window.__shieldcareLive.samples > 0", timeout=15_000)
                operator.start()
                res = _measure(page, cdp, total_s, warmup_s, args.every_s)
                browser.close()
        finally:
            operator.stop.set()
            operator.join(40)
            proc.terminate()
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
    res["fits"] = operator.fits
    res["resets"] = operator.resets
    res["operator_errors"] = len(operator.errors)
    fps_ok = res["fps_drawn_median"] >= TARGET_FPS_DRAWN
    samples_ok = res["samples_frac"] >= TARGET_SAMPLE_FRAC and res["samples_lost"] == 0
    heap_ok = res["heap_growth_mb"] <= TARGET_HEAP_GROWTH_MB
    print(f"frames : animation {res['fps_raf_median']:.1f}/s, drawn "
          f"{res['fps_drawn_median']:.1f}/s median (min {res['fps_drawn_min']:.1f}) — "
          f"target ≥ {TARGET_FPS_DRAWN:g} drawn/s")
    print(f"samples: {res['samples']} received of {res['samples_expected']} expected at "
          f"{RATE_HZ:g} Hz ({100 * res['samples_frac']:.2f} %), {res['samples_lost']} lost")
    print(f"heap   : retained {res['heap_start_mb']} MB after the warm-up, {res['heap_end_mb']} MB "
          f"at the end (growth {res['heap_growth_mb']:+.2f} MB, target ≤ "
          f"{TARGET_HEAP_GROWTH_MB:g}); used max {res['heap_used_max_mb']} MB between collections")
    print(f"shield : {res['fits']} fits (raise → fit → hold 5 s → retract), "
          f"{res['resets']} resets, {res['operator_errors']} operator errors")
    figures = {
        "bench": "ui_live",
        "date": datetime.date.today().isoformat(),
        "machine": describe_machine(),
        "minutes": args.minutes,
        **res,
        "fps_target_met": fps_ok,
        "samples_target_met": samples_ok,
        "heap_target_met": heap_ok,
    }
    print(json.dumps(figures))
    return 0


def _measure(page: Any, cdp: Any, total_s: float, warmup_s: float,
             every_s: float) -> dict[str, Any]:
    def counters() -> dict[str, float]:
        c: dict[str, float] = page.evaluate("({...window.__shieldcareLive})")
        return c

    def heap(collect: bool) -> float:
        if collect:
            cdp.send("HeapProfiler.collectGarbage")
        used: float = cdp.send("Runtime.getHeapUsage")["usedSize"]
        return used

    t0 = time.monotonic()
    page.wait_for_timeout(warmup_s * 1000)
    heap_start = heap(collect=True)
    start = counters()
    t_start = time.monotonic()
    print(f"warm-up {warmup_s:.0f} s: retained heap {_mb(heap_start)} MB; measuring "
          f"{(total_s - warmup_s) / 60:.1f} min")
    prev, t_prev = start, t_start
    drawn: list[float] = []
    raf: list[float] = []
    used: list[float] = []
    while True:
        left = total_s - (time.monotonic() - t0)
        if left <= 0.5:
            break
        page.wait_for_timeout(min(every_s, left) * 1000)
        now_c, t_now = counters(), time.monotonic()
        dt = t_now - t_prev
        d_fps = (now_c["draws"] - prev["draws"]) / dt
        r_fps = (now_c["frames"] - prev["frames"]) / dt
        u = heap(collect=False)
        drawn.append(d_fps)
        raf.append(r_fps)
        used.append(u)
        state = page.inner_text("#live-state")
        print(f"t={t_now - t0:6.0f} s  frames {r_fps:5.1f}/s  drawn {d_fps:5.1f}/s  "
              f"samples {(now_c['samples'] - prev['samples']) / dt:6.1f}/s  lost "
              f"{now_c['lost']:.0f}  heap used {_mb(u)} MB  state {state}")
        prev, t_prev = now_c, t_now
    end = counters()
    heap_end = heap(collect=True)
    span = t_prev - t_start
    samples = end["samples"] - start["samples"]
    expected = RATE_HZ * span
    return {
        "measured_s": round(span, 1),
        "fps_raf_median": round(statistics.median(raf), 2),
        "fps_drawn_median": round(statistics.median(drawn), 2),
        "fps_drawn_min": round(min(drawn), 2),
        "samples": int(samples),
        "samples_expected": int(expected),
        "samples_frac": round(samples / expected, 4),
        "samples_lost": int(end["lost"] - start["lost"]),
        "heap_start_mb": _mb(heap_start),
        "heap_end_mb": _mb(heap_end),
        "heap_growth_mb": round(_mb(heap_end) - _mb(heap_start), 2),
        "heap_used_max_mb": _mb(max(used)),
    }


if __name__ == "__main__":
    sys.exit(main())
