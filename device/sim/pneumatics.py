"""Proportional valve and one double-acting cylinder behind its solenoid (DESIGN.md §3).

Valve: 0–10 V, closed centre at 5 V, ±5 mV deadband, spool as a first-order lag of 1.6 ms
(~100 Hz). Its opening u ∈ [−1, 1] sets a free-piston flow velocity v_flow = u · V_FLOW_MAX ·
√(p_supply / 120 kPa), shared among the cylinders whose solenoids are open.

Cylinder (stroke s in mm, pressure force F_p in N = Δp · A): the trapped air is a spring of
stiffness K_AIR = γ·p·A²/V, so Ḟ_p = K_AIR · (v_flow − ṡ); the piston is light next to the air
spring and the tissue, so its motion is the force balance c·ṡ = F_p − F_load(s) − F_coulomb.
That pair is stiff against the tissue: it is integrated by backward Euler with the load
linearised at the step's start (stable for any step). |F_p| ≤ p_supply · A. A closed solenoid
traps the air (v_flow = 0) and it leaks away with time constant ``leak_tau_s``.
"""

from __future__ import annotations

import math

VALVE_DEADBAND_V = 0.005
VALVE_TAU_S = 0.0016
V_FLOW_MAX_MM_S = 80.0  #: free-piston speed at full valve opening and 120 kPa supply
SUPPLY_NOMINAL_KPA = 120.0
PISTON_AREA_MM2 = 113.0  #: 12 mm bore
K_AIR_N_PER_MM = 6.0  #: trapped-air stiffness γ·p·A²/V at mid stroke, both chambers
VISCOUS_N_S_PER_MM = 0.3  #: seal friction: free-space lag c / K_AIR = 50 ms
COULOMB_N = 0.03
STATIC_N = 0.05
STICK_SPEED_MM_S = 0.005  #: below this speed stiction can catch the piston
#: a held piston whose net force stays within this (0.8 of the stiction: breathing moves the
#: load by ~0.001 N a sample) needs no full step
STUCK_MARGIN_N = 0.8 * STATIC_N
LEAK_TAU_S = 600.0  #: a locked cylinder's pressure force decays this slowly (seal leak)


def valve_opening(valve_v: float) -> float:
    """Commanded spool opening in [−1, 1] for a valve voltage, with the centre deadband."""
    # comparisons rather than min/max/abs/copysign: called every sample, and builtins cost
    dv = (0.0 if valve_v < 0.0 else (10.0 if valve_v > 10.0 else valve_v)) - 5.0
    deadband = VALVE_DEADBAND_V
    if dv > deadband:
        return (dv - deadband) / (5.0 - deadband)
    if dv < -deadband:
        return (dv + deadband) / (5.0 - deadband)
    return 0.0 if dv == dv else dv  # inside the deadband; NaN stays NaN


class Cylinder:
    """State of one cylinder: stroke (mm), velocity (mm/s), pressure force (N)."""

    __slots__ = (
        "_leak_a", "_leak_dt", "_leak_tau", "force_p_n", "leak_tau_s", "stroke_mm", "velocity_mm_s",
    )

    def __init__(self, stroke_mm: float = 0.0) -> None:
        self.stroke_mm = stroke_mm
        self.velocity_mm_s = 0.0
        self.force_p_n = 0.0
        self.leak_tau_s = LEAK_TAU_S
        # exp(−dt/τ_leak) for the (dt, τ) it was computed for: a locked cylinder steps every
        # sample, and set_leak may change τ at any time
        self._leak_dt = self._leak_tau = math.nan
        self._leak_a = 1.0

    def hold_stuck(self, dt_s: float, load_n: float) -> bool:
        """Fast path for a locked piston held by stiction: only the leak acts.

        Returns False (and changes nothing) unless the solenoid-closed piston is at rest and
        the net force stays well inside the stiction band, so that ``step`` would leave it
        where it is; the caller then runs the full ``step``.
        """
        if self.velocity_mm_s != 0.0:
            return False
        if dt_s != self._leak_dt or self.leak_tau_s != self._leak_tau:
            self._leak_dt, self._leak_tau = dt_s, self.leak_tau_s
            self._leak_a = math.exp(-dt_s / self.leak_tau_s)
        fp = self.force_p_n * self._leak_a
        net = fp - load_n
        if -STUCK_MARGIN_N <= net <= STUCK_MARGIN_N:
            self.force_p_n = fp
            return True
        return False

    def step(
        self,
        dt_s: float,
        v_flow_mm_s: float,
        load_n: float,
        load_stiffness_n_per_mm: float,
        supply_kpa: float,
        open_: bool,
    ) -> None:
        """Advance by ``dt_s`` under a flow velocity and a load (N) with its stiffness (N/mm)."""
        k_air = K_AIR_N_PER_MM
        k_dt = k_air * dt_s  # the air spring's charge per mm/s of flow over the step
        fmax = (supply_kpa if supply_kpa > 0.0 else 0.0) * PISTON_AREA_MM2 * 1e-3
        fp = self.force_p_n
        if open_:
            # the flow charges the chamber, but never beyond what the supply can give
            fp += k_dt * v_flow_mm_s
            fp = fmax if fp > fmax else (-fmax if fp < -fmax else fp)
        else:  # trapped air: no flow, and it leaks
            if dt_s != self._leak_dt or self.leak_tau_s != self._leak_tau:
                self._leak_dt, self._leak_tau = dt_s, self.leak_tau_s
                self._leak_a = math.exp(-dt_s / self.leak_tau_s)
            fp *= self._leak_a
        net = fp - load_n
        # Coulomb friction opposes the net force; stiction holds a piston at rest
        v0 = self.velocity_mm_s
        # a piston slower than STICK_SPEED is caught by stiction (the backward-Euler velocity
        # only decays toward zero, it would otherwise creep for ever)
        if -STICK_SPEED_MM_S <= v0 <= STICK_SPEED_MM_S and -STATIC_N <= net <= STATIC_N:
            v = 0.0
        elif net > COULOMB_N:
            v = (net - COULOMB_N) / (VISCOUS_N_S_PER_MM + (k_air + load_stiffness_n_per_mm) * dt_s)
        elif net < -COULOMB_N:
            v = (net + COULOMB_N) / (VISCOUS_N_S_PER_MM + (k_air + load_stiffness_n_per_mm) * dt_s)
        else:
            v = 0.0
        s0 = self.stroke_mm
        s = s0 + v * dt_s
        if s < 0.0 or s > 45.0:  # end stops
            s = 0.0 if s < 0.0 else 45.0
            v = (s - s0) / dt_s
        self.stroke_mm = s
        self.velocity_mm_s = v
        fp -= k_dt * v  # the piston's motion expands (or compresses) the trapped air
        self.force_p_n = fmax if fp > fmax else (-fmax if fp < -fmax else fp)
