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
RELAX_G = (0.08, 0.02, 0.03)  #: g∞ = 0.87: a held indentation loses 13 % of its force over ~30 s


class Tissue:
    """The tissue under one sensor; ``step`` advances it and returns the contact force (N).

    The relaxation weights and decays are kept as separate attributes (not tuples) and the
    elastic law is written out in each method: the plant calls these a few times per sensor and
    5 ms sample, where the look-ups and calls cost more than the arithmetic.
    """

    __slots__ = (
        "_a1", "_a2", "_a3", "_b1", "_b2", "_b3", "_dt", "_ginf", "_h1", "_h2", "_h3",
        "f_el", "force_n", "scale",
    )

    def __init__(self, scale: float, dt_s: float) -> None:
        self.scale = scale
        self._dt = dt_s
        self._ginf = 1.0 - sum(RELAX_G)
        a = [math.exp(-dt_s / tau) for tau in RELAX_TAU_S]
        # weight of the step's elastic-force change in each term (exact for a linear ramp)
        b = [g * (1.0 - ai) * tau / dt_s
             for g, ai, tau in zip(RELAX_G, a, RELAX_TAU_S, strict=True)]
        self._a1, self._a2, self._a3 = a
        self._b1, self._b2, self._b3 = b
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
        f_new = (
            self.scale * (K1_N_PER_MM * d_mm + K2_N_PER_MM2 * d_mm * d_mm) if d_mm > 0.0 else 0.0
        )
        if f_new == 0.0 and self.f_el == 0.0:
            # released tissue recovers (taken as instant: the plant stops stepping a sensor
            # out of contact, and a frozen memory would under-read the next touch)
            self._h1 = self._h2 = self._h3 = 0.0
        df = f_new - self.f_el
        h1 = self._h1 = self._h1 * self._a1 + self._b1 * df
        h2 = self._h2 = self._h2 * self._a2 + self._b2 * df
        h3 = self._h3 = self._h3 * self._a3 + self._b3 * df
        self.f_el = f_new
        # the body cannot pull the keel: a sensor reads no less than zero
        f = self._ginf * f_new + h1 + h2 + h3
        if f_new <= 0.0 or f < 0.0:
            f = 0.0
        self.force_n = f
        return f

    def force_at(self, d_mm: float) -> float:
        """Force (N) this step would give at indentation ``d_mm``, without advancing."""
        if d_mm <= 0.0:
            return 0.0
        df = self.scale * (K1_N_PER_MM * d_mm + K2_N_PER_MM2 * d_mm * d_mm) - self.f_el
        f = (
            self._ginf * (self.f_el + df)
            + self._h1 * self._a1 + self._b1 * df
            + self._h2 * self._a2 + self._b2 * df
            + self._h3 * self._a3 + self._b3 * df
        )
        return f if f > 0.0 else 0.0

    def preview(self, d_mm: float) -> tuple[float, float]:
        """``(force_at(d), tangent_n_per_mm(d))`` in one call, for d > 0 (the plant's load)."""
        scale = self.scale
        df = scale * (K1_N_PER_MM * d_mm + K2_N_PER_MM2 * d_mm * d_mm) - self.f_el
        f = (
            self._ginf * (self.f_el + df)
            + self._h1 * self._a1 + self._b1 * df
            + self._h2 * self._a2 + self._b2 * df
            + self._h3 * self._a3 + self._b3 * df
        )
        return (f if f > 0.0 else 0.0), scale * (K1_N_PER_MM + 2.0 * K2_N_PER_MM2 * d_mm)
