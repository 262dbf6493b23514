"""Impedance laws: CIC statics, AVIC's adaptation form and sign, FAVIC bounds (eq. 2, 4–7)."""

import math

import pytest

from backend.control.impedance import ImpedanceLaw
from backend.control.params import ImpedanceParams, Strategy

DT = 0.005
P = ImpedanceParams()


def _run_static(law: ImpedanceLaw, force_n: float, target_n: float, seconds: float) -> float:
    e = 0.0
    for _ in range(int(seconds / DT)):
        e = law.update(force_n, target_n, DT)
    return e


def test_cic_static_gain_is_one_over_k():
    law = ImpedanceLaw(Strategy.CIC, P)
    e = _run_static(law, 0.0, 6.0, 20.0)  # b/k = 1.6 s: 12 time constants
    assert e == pytest.approx(-6.0 / P.k0, rel=1e-3)
    assert law.phi_b == 0.0 and law.phi_k == 0.0


def test_avic_adaptation_is_per_unit_time_and_gated_by_contact():
    law = ImpedanceLaw(Strategy.AVIC, P)
    _run_static(law, 5.0, 6.0, 1.0)
    assert law.phi_b == 0.0  # not integrating before contact
    law.integrate = True
    _run_static(law, 5.0, 6.0, 1.0)
    # φ_b += σ (f_d − f_e) λ / b0 every λ: after 1 s, σ · 1 N · 1 s / b0
    assert law.phi_b == pytest.approx(P.sigma * 1.0 / P.b0, rel=1e-6)
    assert law.phi_k == pytest.approx(P.eta * 1.0 / P.k0, rel=1e-6)


def _closed_loop(form: str, seconds: float = 8.0) -> list[float]:
    """AVIC against a spring environment behind a first-order servo lag (τ = 40 ms).

    ``form``: "per_second" (as implemented), "literal" (eq. 5 read literally: σ·Δ/b added
    every λ, no period), "flipped" (the adaptive terms with the opposite sign).
    """
    k_env = 1000.0  # N/rad
    tau = 0.04
    law = ImpedanceLaw(Strategy.AVIC, P)
    law.integrate = True
    theta = 0.0  # joint angle past the surface (rad); the reference sits at the surface
    forces = []
    acc = 0.0
    for _ in range(int(seconds / DT)):
        f = max(k_env * theta, 0.0)
        forces.append(f)
        if form == "per_second":
            e = law.update(f, 6.0, DT)
        else:
            acc += DT
            if acc >= P.lam_s - 1e-12:
                acc -= P.lam_s
                sign = -1.0 if form == "flipped" else 1.0
                scale = 1.0 if form == "literal" else P.lam_s
                law.phi_b += sign * P.sigma * (6.0 - f) * scale / P.b0
                law.phi_k += sign * P.eta * (6.0 - f) * scale / P.k0
            law.integrate = False  # the adaptation above replaces the law's own
            e = law.update(f, 6.0, DT)
            if not math.isfinite(e) or abs(f) > 1e6:
                break
        theta += DT / tau * (-e - theta)
    return forces


def test_per_second_adaptation_converges_to_the_target():
    forces = _closed_loop("per_second")
    tail = forces[-200:]
    assert max(abs(f - 6.0) for f in tail) < 0.05


def test_literal_reading_of_eq5_does_not_converge():
    forces = _closed_loop("literal")
    tail = forces[-400:]
    # an integral gain 1/λ = 100× larger: the force swings far from the target
    assert max(abs(f - 6.0) for f in tail) > 2.0


def test_flipped_adaptation_sign_runs_away():
    forces = _closed_loop("flipped", seconds=20.0)
    assert max(abs(f - 6.0) for f in forces[-200:]) > 2.0


def test_favic_varies_b_and_k_within_the_fuzzy_limits():
    law = ImpedanceLaw(Strategy.FAVIC, P)
    law.integrate = True
    seen_b, seen_k = [], []
    force = 0.0
    for n in range(400):
        force = 6.0 * (1 - math.exp(-n * DT / 0.2)) + (0.5 if n > 300 else 0.0)
        law.update(force, 6.0, DT)
        seen_b.append(law.b_v)
        seen_k.append(law.k_v)
    assert min(seen_b) >= P.b0 - P.b_l - 1e-9 and max(seen_b) <= P.b0 + P.b_l + 1e-9
    assert min(seen_k) >= P.k_min - 1e-9 and max(seen_k) <= P.k0 + P.k_l + 1e-9
    assert max(seen_b) > P.b0 + 5  # the fuzzy loop does act while the force rises


def test_avic_high_b_uses_the_fuzzy_damping_ceiling():
    law = ImpedanceLaw(Strategy.AVIC_HIGH_B, P)
    law.update(0.0, 6.0, DT)
    assert law.b_v == P.b0 + P.b_l


def test_nan_force_holds_the_correction():
    law = ImpedanceLaw(Strategy.FAVIC, P)
    law.integrate = True
    e0 = _run_static(law, 3.0, 6.0, 0.2)
    phi = law.phi_b
    assert law.update(math.nan, 6.0, DT) == e0
    assert law.phi_b == phi and math.isfinite(law.e_rad)
