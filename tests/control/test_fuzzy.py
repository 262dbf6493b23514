"""Tests of the FAVIC fuzzy system (eq. 6–7): rule table, skfuzzy reference, fast evaluator."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from backend.control.fuzzy_fast import FastFuzzy, mamdani_exact
from backend.control.fuzzy_reference import build_simulation, reference_eval
from backend.control.fuzzy_rules import (
    DELTA_B_TABLE,
    DELTA_K_TABLE,
    GRADE_INDEX,
    GRADES,
    FuzzySpec,
    rules,
    rules_markdown,
)

SPEC = FuzzySpec()
B_RANGE = 2.0 * SPEC.b_limit  # full range of Δb_f
K_RANGE = 2.0 * SPEC.k_limit  # full range of Δk_f

FAST_TOL_FRAC = 0.01
"""FastFuzzy vs scikit-fuzzy: max |error| ≤ 1 % of each output's full range (0.6 / 1.0)."""
EXACT_TOL_FRAC = 1e-3
"""numpy Mamdani vs scikit-fuzzy: ≤ 0.1 % of range (the only difference is that scikit-fuzzy
inserts the clip points into the output universe; measured ≈ 3e-5)."""

IDX = range(-3, 4)


def _b(i: int, j: int) -> int:
    return GRADE_INDEX[DELTA_B_TABLE[i + 3][j + 3]]


def _k(i: int, j: int) -> int:
    return GRADE_INDEX[DELTA_K_TABLE[i + 3][j + 3]]


# ---------------------------------------------------------------- rule table


def test_grades_and_indices() -> None:
    assert GRADES == ("NB", "NM", "NS", "Z", "PS", "PM", "PB")
    assert [GRADE_INDEX[g] for g in GRADES] == list(IDX)


def test_tables_are_complete() -> None:
    assert len(DELTA_B_TABLE) == len(DELTA_K_TABLE) == 7
    for row_b, row_k in zip(DELTA_B_TABLE, DELTA_K_TABLE, strict=True):
        assert len(row_b) == len(row_k) == 7
        assert set(row_b) <= set(GRADES) and set(row_k) <= set(GRADES)
    assert len(rules()) == 49
    assert len({(r[0], r[1]) for r in rules()}) == 49


def test_principles_hold_in_every_same_sign_cell() -> None:
    """Both positive → larger b, smaller k; both negative → smaller b, larger k (paper §3)."""
    for i in IDX:
        for j in IDX:
            if i * j <= 0:
                continue
            sign = 1 if i > 0 else -1
            assert sign * _b(i, j) > 0, (i, j)
            assert sign * _k(i, j) < 0, (i, j)


def test_rising_toward_the_target_brakes() -> None:
    """Force below target and rising (the open quadrant): larger damping and stiffness."""
    for i in (-3, -2, -1):
        for j in (1, 2, 3):
            assert _b(i, j) > 0 and _k(i, j) > 0, (i, j)


def test_near_the_target_the_impedance_is_left_alone() -> None:
    assert _b(0, 0) == 0 and _k(0, 0) == 0


def test_rules_markdown() -> None:
    md = rules_markdown()
    assert md.count("| **") == 14
    assert "| **PB** | " + " | ".join(DELTA_B_TABLE[6]) + " |" in md  # ΔB row δ_f = PB
    assert "[−4, +4]" in md and "[−120, +120]" in md and "[−30, +30]" in md and "[−50, +50]" in md


def test_spec_validation() -> None:
    with pytest.raises(ValueError):
        FuzzySpec(width_frac=0.0)
    with pytest.raises(ValueError):
        FuzzySpec(output_points=2)
    assert SPEC.centres(6.0) == (-6.0, -4.0, -2.0, 0.0, 2.0, 4.0, 6.0)
    assert SPEC.sigma(60.0) == pytest.approx(60.0 / 3 * SPEC.width_frac)


# ------------------------------------------------------ vs scikit-fuzzy (≤ 400 compute() calls)


@pytest.fixture(scope="module")
def fast() -> FastFuzzy:
    return FastFuzzy()


@pytest.fixture(scope="module")
def reference_points() -> dict[str, np.ndarray]:
    """skfuzzy outputs on a 15×15 grid (edges and corners included) and 150 seeded points."""
    sim = build_simulation()
    gx, gy = np.meshgrid(
        np.linspace(-SPEC.df_max_n, SPEC.df_max_n, 15),
        np.linspace(-SPEC.dfc_max_n_s, SPEC.dfc_max_n_s, 15),
        indexing="ij",
    )
    rng = np.random.default_rng(20240607)
    rx = rng.uniform(-SPEC.df_max_n, SPEC.df_max_n, 150)
    ry = rng.uniform(-SPEC.dfc_max_n_s, SPEC.dfc_max_n_s, 150)
    out: dict[str, np.ndarray] = {}
    for name, xs, ys in (("grid", gx.ravel(), gy.ravel()), ("random", rx, ry)):
        ref = np.array(
            [reference_eval(sim, float(x), float(y)) for x, y in zip(xs, ys, strict=True)]
        )
        out[name] = np.column_stack([xs, ys, ref])
    return out


@pytest.mark.parametrize("which", ["grid", "random"])
def test_fast_matches_skfuzzy(
    fast: FastFuzzy, reference_points: dict[str, np.ndarray], which: str
) -> None:
    pts = reference_points[which]
    got = np.array([fast.evaluate(float(x), float(y)) for x, y in pts[:, :2]])
    assert np.max(np.abs(got[:, 0] - pts[:, 2])) <= FAST_TOL_FRAC * B_RANGE
    assert np.max(np.abs(got[:, 1] - pts[:, 3])) <= FAST_TOL_FRAC * K_RANGE


@pytest.mark.parametrize("which", ["grid", "random"])
def test_exact_mamdani_matches_skfuzzy(reference_points: dict[str, np.ndarray], which: str) -> None:
    pts = reference_points[which]
    db, dk = mamdani_exact(pts[:, 0], pts[:, 1])
    assert np.max(np.abs(db - pts[:, 2])) <= EXACT_TOL_FRAC * B_RANGE
    assert np.max(np.abs(dk - pts[:, 3])) <= EXACT_TOL_FRAC * K_RANGE


def test_reference_is_not_stale() -> None:
    """cache=False: a, b, a gives a, b, a (the default cache returns stale values)."""
    sim = build_simulation()
    a, b = (1.5, -20.0), (-4.0, 35.0)
    ra1, rb, ra2 = (reference_eval(sim, *p) for p in (a, b, a))
    assert ra1 == ra2
    assert abs(rb[0] - ra1[0]) > 1.0 and abs(rb[1] - ra1[1]) > 1.0
    assert reference_eval(sim, math.nan, 0.0) == (0.0, 0.0)


# ------------------------------------------------------------- fast evaluator on its own


def test_fast_matches_exact_densely(fast: FastFuzzy) -> None:
    rng = np.random.default_rng(7)
    xs = rng.uniform(-SPEC.df_max_n, SPEC.df_max_n, 4000)
    ys = rng.uniform(-SPEC.dfc_max_n_s, SPEC.dfc_max_n_s, 4000)
    db, dk = mamdani_exact(xs, ys)
    got = np.array([fast.evaluate(float(x), float(y)) for x, y in zip(xs, ys, strict=True)])
    assert np.max(np.abs(got[:, 0] - db)) <= FAST_TOL_FRAC * B_RANGE / 2
    assert np.max(np.abs(got[:, 1] - dk)) <= FAST_TOL_FRAC * K_RANGE / 2


@pytest.mark.parametrize("big", [1e6, math.inf])
def test_outside_universe_is_edge(fast: FastFuzzy, big: float) -> None:
    dmax, cmax = SPEC.df_max_n, SPEC.dfc_max_n_s
    for sx in (-1.0, 1.0):
        for sy in (-1.0, 1.0):
            edge = fast.evaluate(sx * dmax, sy * cmax)
            assert fast.evaluate(sx * big, sy * big) == edge
            assert all(math.isfinite(v) for v in edge)
        assert fast.evaluate(sx * big, 12.5) == fast.evaluate(sx * dmax, 12.5)
        assert fast.evaluate(-0.7, sx * big) == fast.evaluate(-0.7, sx * cmax)
    e = mamdani_exact([big, -big], [big, 0.0])
    assert np.all(np.isfinite(e[0])) and np.all(np.isfinite(e[1]))


@pytest.mark.parametrize(
    "pair", [(math.nan, 0.0), (0.0, math.nan), (math.nan, math.nan), (math.nan, math.inf)]
)
def test_nan_is_neutral(fast: FastFuzzy, pair: tuple[float, float]) -> None:
    out = fast.evaluate(*pair)
    assert out == (0.0, 0.0)
    assert type(out[0]) is float and type(out[1]) is float


def test_far_corners_where_few_rules_fire(fast: FastFuzzy) -> None:
    for x in (-SPEC.df_max_n, SPEC.df_max_n):
        for y in (-SPEC.dfc_max_n_s, SPEC.dfc_max_n_s):
            out = fast.evaluate(x, y)
            assert len(out) == 2 and all(math.isfinite(v) for v in out)
            ex = mamdani_exact(x, y)
            assert math.isfinite(float(ex[0])) and math.isfinite(float(ex[1]))
    # both inputs at their positive edge: the PB/PB rule → ΔB = PB, ΔK = NB
    b, k = fast.evaluate(SPEC.df_max_n, SPEC.dfc_max_n_s)
    assert b > 0.5 * SPEC.b_limit and k < -0.5 * SPEC.k_limit


def test_repeatable_and_never_stale(fast: FastFuzzy) -> None:
    a, b = (1.5, -20.0), (-4.0, 35.0)
    ra1, rb, ra2 = fast.evaluate(*a), fast.evaluate(*b), fast.evaluate(*a)
    assert ra1 == ra2 == fast.evaluate(*a)
    assert abs(rb[0] - ra1[0]) > 1.0 and abs(rb[1] - ra1[1]) > 1.0
    assert FastFuzzy(grid=31).evaluate(*b) == pytest.approx(rb, abs=0.5)


def test_origin_stays_near_the_base_impedance(fast: FastFuzzy) -> None:
    # cell (Z, Z) is (Z, Z); the Gaussian neighbours pull the centroid a little
    db, dk = fast.evaluate(0.0, 0.0)
    assert abs(db) < SPEC.b_limit / 3 and abs(dk) < SPEC.k_limit / 3


_FAST_SINGLETON: list[FastFuzzy] = []


def _shared_fast() -> FastFuzzy:
    if not _FAST_SINGLETON:
        _FAST_SINGLETON.append(FastFuzzy())
    return _FAST_SINGLETON[0]


@settings(max_examples=300, deadline=None)
@given(st.floats(allow_nan=True, allow_infinity=True), st.floats(allow_nan=True))
def test_output_always_finite_and_bounded(df: float, dfc: float) -> None:
    ff = _shared_fast()
    b, k = ff.evaluate(df, dfc)
    assert type(b) is float and type(k) is float
    assert -SPEC.b_limit <= b <= SPEC.b_limit
    assert -SPEC.k_limit <= k <= SPEC.k_limit
    assert (b, k) == ff.evaluate(df, dfc)


def test_mamdani_exact_broadcasts() -> None:
    db, dk = mamdani_exact(np.zeros((2, 3)), 10.0)
    assert db.shape == dk.shape == (2, 3)
    assert np.all(db > 0)  # δ_fc > 0 at δ_f = 0 → ΔB positive (row Z: PS, PM, PB)


def test_custom_spec_and_small_grid() -> None:
    spec = FuzzySpec(b_limit=10.0, k_limit=20.0, width_frac=0.6, output_points=101)
    ff = FastFuzzy(spec, grid=41)
    b, k = ff.evaluate(5.0, 50.0)
    assert 0.0 < b <= 10.0 and -20.0 <= k < 0.0
    with pytest.raises(ValueError):
        FastFuzzy(grid=1)
