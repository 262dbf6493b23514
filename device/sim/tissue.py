"""Nonlinear, viscoelastic contact tissue under one pressure sensor (DESIGN.md §3).

Elastic law (indentation d in mm, force in N): f_el(d) = s · (K1 · d + K2 · d²) for d > 0 — about
1.5 N/mm at light touch rising to ~10 N/mm near the 6 N target for the default body (s = 1), i.e.
k_e ≈ 1000 N/rad at a 0.1 m lever, the stiff contact where CIC, AVIC and FAVIC differ.
Viscoelasticity is quasi-linear (Fung): the elastic force passes through a relaxation function
G(t) = g∞ + Σ gᵢ·exp(−t/τᵢ), G(0) = 1, with τ = 0.05, 1 and 9 s, each term one state updated
exactly for a force that changes linearly over the step.
"""

from __future__ import annotations

import math

K1_N_PER_MM = 1.5
K2_N_PER_MM2 = 4.0
RELAX_TAU_S = (0.05, 1.0, 9.0)
RELAX_G = (0.10, 0.06, 0.06)  #: g∞ = 0.78: a held indentation loses 22 % of its force over ~30 s


class Tissue:
    """The tissue under one sensor; ``step`` advances it and returns the contact force (N)."""

    __slots__ = ("_a", "_b", "_dt", "_g", "_ginf", "_h1", "_h2", "_h3", "f_el", "force_n", "scale")

    def __init__(self, scale: float, dt_s: float) -> None:
        self.scale = scale
        self._dt = dt_s
        self._g = RELAX_G
        self._ginf = 1.0 - sum(RELAX_G)
        self._a = tuple(math.exp(-dt_s / tau) for tau in RELAX_TAU_S)
        # weight of the step's elastic-force change in each term (exact for a linear ramp)
        self._b = tuple(
            g * (1.0 - a) * tau / dt_s for g, a, tau in zip(RELAX_G, self._a, RELAX_TAU_S, strict=True)
        )
        self._h1 = self._h2 = self._h3 = 0.0
        self.f_el = 0.0
        self.force_n = 0.0

    def elastic_n(self, d_mm: float) -> float:
        """Instantaneous elastic force (N) at indentation d (mm)."""
        if d_mm <= 0.0:
            return 0.0
        return self.scale * (K1_N_PER_MM * d_mm + K2_N_PER_MM2 * d_mm * d_mm)

    def tangent_n_per_mm(self, d_mm: float) -> float:
        """Instantaneous stiffness dF/dd (N/mm) at indentation d (mm), 0 out of contact."""
        if d_mm <= 0.0:
            return 0.0
        return self.scale * (K1_N_PER_MM + 2.0 * K2_N_PER_MM2 * d_mm)

    def step(self, d_mm: float) -> float:
        """Advance one step to indentation ``d_mm``; returns the contact force (N, ≥ 0)."""
        f_new = self.elastic_n(d_mm)
        df = f_new - self.f_el
        a1, a2, a3 = self._a
        b1, b2, b3 = self._b
        self._h1 = self._h1 * a1 + b1 * df
        self._h2 = self._h2 * a2 + b2 * df
        self._h3 = self._h3 * a3 + b3 * df
        self.f_el = f_new
        # the body cannot pull the keel: a sensor reads no less than zero
        f = self._ginf * f_new + self._h1 + self._h2 + self._h3
        if f_new <= 0.0 or f < 0.0:
            f = 0.0
        self.force_n = f
        return f

    def force_at(self, d_mm: float) -> float:
        """Force (N) this step would give at indentation ``d_mm``, without advancing."""
        df = self.elastic_n(d_mm) - self.f_el
        f = (
            self._ginf * (self.f_el + df)
            + self._h1 * self._a[0] + self._b[0] * df
            + self._h2 * self._a[1] + self._b[1] * df
            + self._h3 * self._a[2] + self._b[2] * df
        )
        return max(f, 0.0) if d_mm > 0.0 else 0.0
