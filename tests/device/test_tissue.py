"""Nonlinear viscoelastic tissue (device/sim/tissue.py): contact, stiffness, relaxation."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from device.sim.tissue import K1_N_PER_MM, RELAX_G, RELAX_TAU_S, Tissue

DT = 0.005
G_INF = 1.0 - sum(RELAX_G)


def relaxation(t_s: float) -> float:
    """The documented relaxation function G(t) = g∞ + Σ gᵢ·exp(−t/τᵢ)."""
    terms = zip(RELAX_G, RELAX_TAU_S, strict=True)
    return G_INF + sum(g * math.exp(-t_s / tau) for g, tau in terms)


def test_documented_constants() -> None:
    assert RELAX_TAU_S == (0.05, 1.0, 9.0)  # DESIGN.md §3: 0.05–9 s
    assert relaxation(0.0) == pytest.approx(1.0)
    assert 0.0 < G_INF < 1.0


@pytest.mark.parametrize("d", [0.0, -0.1, -5.0])
def test_no_force_out_of_contact(d: float) -> None:
    tis = Tissue(1.0, DT)
    assert tis.elastic_n(d) == 0.0
    assert tis.tangent_n_per_mm(d) == 0.0
    assert tis.force_at(d) == 0.0
    for _ in range(100):
        assert tis.step(d) == 0.0


def test_stiffness_rises_with_indentation() -> None:
    tis = Tissue(1.0, DT)
    ds = np.linspace(0.01, 2.0, 200)
    k = [tis.tangent_n_per_mm(float(d)) for d in ds]
    assert all(b > a for a, b in itertools.pairwise(k))
    # light touch ~1 N/mm, tens of N/mm deep in (DESIGN.md §3)
    assert tis.tangent_n_per_mm(1e-6) == pytest.approx(K1_N_PER_MM, rel=1e-4)
    assert 0.5 <= K1_N_PER_MM <= 3.0
    # the tangent is the derivative of the elastic law
    for d in (0.1, 0.5, 1.0, 1.5):
        fd = (tis.elastic_n(d + 1e-6) - tis.elastic_n(d - 1e-6)) / 2e-6
        assert tis.tangent_n_per_mm(d) == pytest.approx(fd, rel=1e-6)


def test_scale_multiplies_the_law() -> None:
    soft, stiff = Tissue(0.5, DT), Tissue(2.0, DT)
    assert stiff.elastic_n(0.7) == pytest.approx(4.0 * soft.elastic_n(0.7))
    assert stiff.tangent_n_per_mm(0.7) == pytest.approx(4.0 * soft.tangent_n_per_mm(0.7))


def hold(tis: Tissue, d: float, seconds: float) -> list[float]:
    return [tis.step(d) for _ in range(round(seconds / DT))]


def test_relaxation_under_held_indentation_follows_g() -> None:
    tis = Tissue(1.0, DT)
    d = 0.9
    f_el = tis.elastic_n(d)
    forces = hold(tis, d, 60.0)  # indented within one step, then held
    assert min(forces) > 0.0
    assert all(b <= a for a, b in itertools.pairwise(forces))  # only relaxes
    for t in (0.05, 0.2, 1.0, 3.0, 9.0, 30.0, 59.0):
        n = round(t / DT)  # forces[n - 1] is at time n·dt; the ramp took the first step
        assert forces[n - 1] / f_el == pytest.approx(relaxation(t - DT / 2), abs=0.003), t
    # towards g∞ · f_el, never below it
    assert forces[-1] == pytest.approx(G_INF * f_el, rel=0.01)
    assert min(forces) >= G_INF * f_el


def test_time_constants_show_in_the_decay() -> None:
    tis = Tissue(1.0, DT)
    forces = np.array(hold(tis, 0.8, 60.0))
    f_inf = G_INF * tis.elastic_n(0.8)
    excess = forces - f_inf
    # late in the hold only the slowest term is left: its log-slope is −1/9 s
    i1, i2 = round(30.0 / DT), round(50.0 / DT)
    tau_slow = (i2 - i1) * DT / math.log(excess[i1] / excess[i2])
    assert tau_slow == pytest.approx(RELAX_TAU_S[2], rel=0.02)
    # subtract the slow term's exact ramp-and-hold response: what is left between 1 s and 3 s
    # is the 1 s term (the 0.05 s term is gone by then)
    t = (np.arange(len(forces)) + 1) * DT
    g3, tau3 = RELAX_G[2], RELAX_TAU_S[2]
    amp = g3 * tis.elastic_n(0.8) * tau3 / DT * (1 - math.exp(-DT / tau3))
    slow = amp * np.exp(-(t - DT) / tau3)
    mid = excess - slow
    j1, j2 = round(1.0 / DT), round(3.0 / DT)
    tau_mid = (j2 - j1) * DT / math.log(mid[j1] / mid[j2])
    assert tau_mid == pytest.approx(RELAX_TAU_S[1], rel=0.02)


def test_never_negative_on_unloading() -> None:
    tis = Tissue(1.0, DT)
    hold(tis, 1.2, 2.0)
    # a fast partial retract: the relaxed history would pull below zero, the sensor reads ≥ 0
    assert min(hold(tis, 0.2, 5.0)) >= 0.0
    assert all(f == 0.0 for f in hold(tis, -0.5, 1.0))


def test_force_at_previews_step() -> None:
    tis = Tissue(1.3, DT)
    for d in (0.1, 0.4, 0.8, 0.8, 0.6, 0.9):
        preview = tis.force_at(d)
        assert tis.preview(d) == (preview, tis.tangent_n_per_mm(d))
        assert tis.step(d) == pytest.approx(preview, rel=1e-12, abs=1e-12)
