"""Position-based impedance force control: CIC (eq. 2), AVIC (eq. 4–5), FAVIC (eq. 6–7).

The law turns the force error Δf = f_e − f_d (N) into a correction e (rad) of the joint's
reference angle: the commanded angle is θ_c = θ_r − e, so e < 0 presses further into the body
(the paper's e = x_c − x_e with f_e = k_e·(x_e − x_c)).

    m·ë + b_v·ė + k_v·e + b0·φ_b + k0·φ_k = Δf                        (eq. 4 with eq. 5, 7)

* CIC: b_v = b0, k_v = k0, φ = 0 (eq. 2).
* AVIC: eq. 5 divides by ė and e; since Δb·ė = b0·φ_b and Δk·e = k0·φ_k it is written here
  without division, and φ is integrated per unit time, φ_b += σ·(f_d − f_e)·λ/b0 every λ seconds
  (likewise φ_k with η, k0). Read literally (adding σ·(f_d − f_e)/b0 every λ) the integral gain
  is 1/λ = 100× larger (~70 /s) and the loop diverges; see docs/CONTROL.md. So AVIC is CIC plus
  integral action on the force error with gain σ + η (s⁻¹). It runs only after contact.
* FAVIC: AVIC plus the fuzzy corrections of eq. 7: b_v = b0 + Δb_f, k_v = k0 + Δk_f from
  (δ_f, δ_fc) = (Δf, dΔf/dt low-passed) — eq. 6's δ_fc is the error's rate, not error/Δt.

The second-order filter is stiff at 5 ms (m/b ≈ 6 ms), so it is integrated by backward Euler.
"""

from __future__ import annotations

import math

from backend.control.fuzzy_fast import FastFuzzy
from backend.control.params import ImpedanceParams, Strategy, plain_copy


class ImpedanceLaw:
    """One joint's impedance filter; ``update`` returns the correction e (rad)."""

    __slots__ = (
        "_force_f",
        "_fuzzy",
        "_lam_acc",
        "_prev_df",
        "adaptive",
        "b_v",
        "de_rad_s",
        "dfc_n_s",
        "e_rad",
        "fuzzy_on",
        "integrate",
        "k_v",
        "p",
        "phi_b",
        "phi_k",
        "strategy",
    )

    def __init__(
        self, strategy: Strategy, params: ImpedanceParams, fuzzy: FastFuzzy | None = None
    ) -> None:
        self.strategy = strategy
        self.p = plain_copy(params)
        self.adaptive = strategy in (Strategy.AVIC, Strategy.FAVIC, Strategy.AVIC_HIGH_B)
        self.fuzzy_on = strategy is Strategy.FAVIC
        if self.fuzzy_on and fuzzy is None:
            fuzzy = FastFuzzy(params.fuzzy_spec())
        self._fuzzy = fuzzy
        self.integrate = False
        self.reset(0.0, 0.0)

    def reset(self, e_rad: float, de_rad_s: float) -> None:
        """Start from a correction and its rate (continuity at a hand-over); clears φ."""
        self.e_rad = e_rad
        self.de_rad_s = de_rad_s
        self.phi_b = 0.0
        self.phi_k = 0.0
        self._lam_acc = 0.0
        self._prev_df: float | None = None
        self._force_f: float | None = None
        self.dfc_n_s = 0.0
        p = self.p
        self.b_v = p.b0 + (p.b_l if self.strategy is Strategy.AVIC_HIGH_B else 0.0)
        self.k_v = p.k0

    def update(self, force_n: float, target_n: float, dt_s: float) -> float:
        """Advance one sample with the measured force (N); returns e (rad)."""
        p = self.p
        if not math.isfinite(force_n):
            # no information this sample: hold the correction; the safety supervisor acts
            return self.e_rad
        # an optional low-pass on the measured force (force_filter_s, off by default: its lag
        # costs more overshoot than the noise it removes)
        if self._force_f is None or p.force_filter_s <= 0.0:
            self._force_f = force_n
        else:
            self._force_f += dt_s / (p.force_filter_s + dt_s) * (force_n - self._force_f)
        df = self._force_f - target_n  # Δf = f_e − f_d
        # δ_fc: the error's rate of change, first-order low-passed (eq. 6)
        if self._prev_df is None:
            self._prev_df = df
        raw_rate = (df - self._prev_df) / dt_s
        self._prev_df = df
        a = dt_s / (p.rate_filter_s + dt_s)
        self.dfc_n_s += a * (raw_rate - self.dfc_n_s)
        b_v = p.b0
        k_v = p.k0
        if self.strategy is Strategy.AVIC_HIGH_B:
            b_v += p.b_l
        elif self.fuzzy_on and self._fuzzy is not None:
            db_f, dk_f = self._fuzzy.evaluate(df, self.dfc_n_s)
            b_v = max(p.b0 + db_f, p.b_min)
            k_v = max(p.k0 + dk_f, p.k_min)
        self.b_v = b_v
        self.k_v = k_v
        if self.adaptive and self.integrate and abs(df) <= p.adapt_band_n:
            # eq. 5 per unit time: every λ seconds add σ·(f_d − f_e)·λ/b0 (and η, k0)
            self._lam_acc += dt_s
            if self._lam_acc >= p.lam_s - 1e-12:
                self._lam_acc -= p.lam_s
                self.phi_b += p.sigma * (-df) * p.lam_s / p.b0
                self.phi_k += p.eta * (-df) * p.lam_s / p.k0
        bias = p.b0 * self.phi_b + p.k0 * self.phi_k
        # backward Euler of m·ë + b_v·ė + k_v·e = Δf − bias
        m = p.m0
        num = m * self.de_rad_s / dt_s + df - bias - k_v * self.e_rad
        de = num / (m / dt_s + b_v + k_v * dt_s)
        if not math.isfinite(de):
            de = 0.0
        self.de_rad_s = de
        self.e_rad += de * dt_s
        return self.e_rad
