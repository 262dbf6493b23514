"""Benchmark FastFuzzy against the scikit-fuzzy reference (paper eq. 6–7): speed and accuracy.

Run: ``.venv/bin/python bench/fuzzy.py [--sk-calls N] [--fast-calls N] [--seed S]``. Prints
human-readable lines, then one JSON object as the last line. Targets: speedup ≥ 1000 and
max error ≤ 1 % of each output's full range.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path
from typing import Any

_REPO_ROOT = Path(__file__).resolve().parents[1]
if str(_REPO_ROOT) not in sys.path:  # run as a script: make `backend` importable
    sys.path.insert(0, str(_REPO_ROOT))

import numpy as np  # noqa: E402

from backend.control.fuzzy_fast import FastFuzzy, mamdani_exact  # noqa: E402
from backend.control.fuzzy_reference import build_simulation, reference_eval  # noqa: E402
from backend.control.params import ControlParams  # noqa: E402
from bench.machine import describe as describe_machine  # noqa: E402

TARGET_SPEEDUP = 1000.0
TARGET_ERR_FRAC = 0.01
_BATCH = 100  # fast calls per timed batch (perf_counter_ns resolution and overhead)


def run(
    sk_calls: int = 200, fast_calls: int = 100_000, seed: int = 12345, grid: int = 121
) -> dict[str, Any]:
    """Time both evaluators on the same seeded inputs; return the figures as a dict."""
    spec = ControlParams().impedance.fuzzy_spec()  # the spec the loop runs
    rng = np.random.default_rng(seed)
    xs = [float(v) for v in rng.uniform(-spec.df_max_n, spec.df_max_n, fast_calls)]
    ys = [float(v) for v in rng.uniform(-spec.dfc_max_n_s, spec.dfc_max_n_s, fast_calls)]

    t0 = time.perf_counter()
    fast = FastFuzzy(spec, grid=grid)
    build_fast_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    sim = build_simulation(spec)
    build_sk_s = time.perf_counter() - t0

    evaluate = fast.evaluate
    fast_batches_ns: list[float] = []
    for lo in range(0, fast_calls, _BATCH):
        bx, by = xs[lo : lo + _BATCH], ys[lo : lo + _BATCH]
        t = time.perf_counter_ns()
        for x, y in zip(bx, by, strict=True):
            evaluate(x, y)
        fast_batches_ns.append((time.perf_counter_ns() - t) / len(bx))

    sk_ns: list[float] = []
    sk_out: list[tuple[float, float]] = []
    for x, y in zip(xs[:sk_calls], ys[:sk_calls], strict=True):
        t = time.perf_counter_ns()
        sk_out.append(reference_eval(sim, x, y, spec))
        sk_ns.append(float(time.perf_counter_ns() - t))

    ref = np.array(sk_out)
    got = np.array([evaluate(x, y) for x, y in zip(xs[:sk_calls], ys[:sk_calls], strict=True)])
    ex_b, ex_k = mamdani_exact(np.array(xs[:sk_calls]), np.array(ys[:sk_calls]), spec)
    ranges = np.array([2.0 * spec.b_limit, 2.0 * spec.k_limit])
    err_frac = np.max(np.abs(got - ref), axis=0) / ranges
    exact_frac = np.max(np.abs(np.column_stack([ex_b, ex_k]) - ref), axis=0) / ranges

    fast_med_ns = statistics.median(fast_batches_ns)
    sk_med_ns = statistics.median(sk_ns)
    return {
        "grid": grid,
        "sk_calls": sk_calls,
        "fast_calls": fast_calls,
        "seed": seed,
        "fast_median_us": fast_med_ns / 1e3,
        "skfuzzy_median_ms": sk_med_ns / 1e6,
        "speedup_vs_skfuzzy": sk_med_ns / fast_med_ns,
        "max_err_frac": float(np.max(err_frac)),
        "max_err_frac_b": float(err_frac[0]),
        "max_err_frac_k": float(err_frac[1]),
        "exact_max_err_frac": float(np.max(exact_frac)),
        "build_fast_s": build_fast_s,
        "build_skfuzzy_s": build_sk_s,
    }


def main(argv: list[str] | None = None) -> int:
    """Parse arguments, run, print the report; exit status 1 if a target is missed."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    p.add_argument("--sk-calls", type=int, default=200)
    p.add_argument("--fast-calls", type=int, default=100_000)
    p.add_argument("--seed", type=int, default=12345)
    p.add_argument("--grid", type=int, default=121)
    a = p.parse_args(argv)
    r = run(a.sk_calls, a.fast_calls, a.seed, a.grid)
    ok = r["speedup_vs_skfuzzy"] >= TARGET_SPEEDUP and r["max_err_frac"] <= TARGET_ERR_FRAC
    r["targets_met"] = ok
    r["machine"] = describe_machine()
    print(f"FastFuzzy (grid {r['grid']}): built in {r['build_fast_s']:.2f} s")
    print(f"  median {r['fast_median_us']:.2f} µs/call over {r['fast_calls']} calls")
    print(f"scikit-fuzzy (cache=False): built in {r['build_skfuzzy_s']:.2f} s")
    print(f"  median {r['skfuzzy_median_ms']:.1f} ms/call over {r['sk_calls']} calls")
    print(f"speedup: {r['speedup_vs_skfuzzy']:.0f}x (target ≥ {TARGET_SPEEDUP:.0f}x)")
    print(
        f"max |fast − skfuzzy| / range: Δb_f {r['max_err_frac_b']:.4%}, "
        f"Δk_f {r['max_err_frac_k']:.4%} (target ≤ {TARGET_ERR_FRAC:.0%})"
    )
    print(f"max |numpy Mamdani − skfuzzy| / range: {r['exact_max_err_frac']:.5%}")
    print("targets met" if ok else "TARGETS MISSED")
    print(json.dumps(r))
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
