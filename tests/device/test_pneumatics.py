"""Proportional valve and cylinder (device/sim/pneumatics.py).

The constants are read from the module (they are tuned): the tests check the behaviour the
docstring promises, whatever their values.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from device.sim.pneumatics import (
    COULOMB_N,
    K_AIR_N_PER_MM,
    PISTON_AREA_MM2,
    STATIC_N,
    SUPPLY_NOMINAL_KPA,
    V_FLOW_MAX_MM_S,
    VALVE_DEADBAND_V,
    VISCOUS_N_S_PER_MM,
    Cylinder,
    valve_opening,
)

DT = 0.005


def f_max(supply_kpa: float = SUPPLY_NOMINAL_KPA) -> float:
    return supply_kpa * PISTON_AREA_MM2 * 1e-3


# -- valve --------------------------------------------------------------------------------------
def test_closed_centre_and_deadband() -> None:
    assert valve_opening(5.0) == 0.0
    for dv in np.linspace(-VALVE_DEADBAND_V, VALVE_DEADBAND_V, 21):
        assert valve_opening(5.0 + float(dv)) == 0.0
    eps = 1e-3
    assert valve_opening(5.0 + VALVE_DEADBAND_V + eps) > 0.0
    assert valve_opening(5.0 - VALVE_DEADBAND_V - eps) < 0.0
    # continuous at the edge of the deadband: no jump in flow
    assert abs(valve_opening(5.0 + VALVE_DEADBAND_V + 1e-9)) < 1e-6


def test_full_scale_clipped_and_odd() -> None:
    assert valve_opening(10.0) == pytest.approx(1.0)
    assert valve_opening(0.0) == pytest.approx(-1.0)
    assert valve_opening(12.0) == pytest.approx(1.0)
    assert valve_opening(-3.0) == pytest.approx(-1.0)
    vs = np.linspace(0.0, 10.0, 1001)
    u = [valve_opening(float(v)) for v in vs]
    assert all(b >= a for a, b in itertools.pairwise(u))
    for v in np.linspace(0.0, 5.0, 51):
        assert valve_opening(5.0 + float(v)) == pytest.approx(-valve_opening(5.0 - float(v)))


# -- cylinder -------------------------------------------------------------------------------
def run(cyl: Cylinder, seconds: float, v_flow: float, open_: bool = True,
        supply: float = SUPPLY_NOMINAL_KPA) -> None:
    for _ in range(round(seconds / DT)):
        cyl.step(DT, v_flow, 0.0, 0.0, supply, open_)


@pytest.mark.parametrize("opening", [0.25, -0.25, 0.1, 0.4])
def test_free_space_speed_is_the_valve_flow(opening: float) -> None:
    cyl = Cylinder(22.5)
    v_flow = V_FLOW_MAX_MM_S * opening
    lag = VISCOUS_N_S_PER_MM / K_AIR_N_PER_MM  # the free piston's time constant
    run(cyl, 12 * lag, v_flow)
    assert 0.0 < cyl.stroke_mm < 45.0
    assert cyl.velocity_mm_s == pytest.approx(v_flow, rel=0.01)
    # in steady motion the air pushes exactly the seal friction
    assert abs(cyl.force_p_n) == pytest.approx(
        VISCOUS_N_S_PER_MM * abs(v_flow) + COULOMB_N, rel=0.02
    )


def test_stiction_holds_a_small_push() -> None:
    cyl = Cylinder(10.0)
    cyl.force_p_n = 0.9 * STATIC_N
    for _ in range(100):
        cyl.step(DT, 0.0, 0.0, 0.0, SUPPLY_NOMINAL_KPA, False)
    assert cyl.stroke_mm == 10.0
    assert cyl.velocity_mm_s == 0.0


def test_end_stops_and_pressure_bounded_by_supply() -> None:
    cyl = Cylinder(20.0)
    run(cyl, 2.0, V_FLOW_MAX_MM_S)
    assert cyl.stroke_mm == 45.0
    assert cyl.velocity_mm_s == 0.0
    assert cyl.force_p_n == pytest.approx(f_max())  # stalled: full supply pressure
    run(cyl, 3.0, -V_FLOW_MAX_MM_S)
    assert cyl.stroke_mm == 0.0
    assert cyl.force_p_n == pytest.approx(-f_max())


@pytest.mark.parametrize("supply", [0.0, 30.0, 60.0, SUPPLY_NOMINAL_KPA])
def test_pressure_force_never_exceeds_the_supply(supply: float) -> None:
    cyl = Cylinder(40.0)
    peak = 0.0
    for _ in range(400):
        cyl.step(DT, V_FLOW_MAX_MM_S, 0.0, 0.0, supply, True)
        peak = max(peak, abs(cyl.force_p_n))
    assert peak <= f_max(supply) + 1e-12


def test_locked_cylinder_ignores_the_flow() -> None:
    cyl = Cylinder(15.0)
    for _ in range(200):
        cyl.step(DT, V_FLOW_MAX_MM_S, 0.0, 0.0, SUPPLY_NOMINAL_KPA, False)
    assert cyl.stroke_mm == 15.0
    assert cyl.force_p_n == 0.0


def test_locked_cylinder_leaks_with_its_time_constant() -> None:
    # pressed against the end stop, only the leak changes the trapped force
    cyl = Cylinder(0.0)
    cyl.leak_tau_s = 2.0
    cyl.force_p_n = -5.0
    forces = []
    for _ in range(round(4.0 / DT)):
        cyl.step(DT, 0.0, 0.0, 0.0, SUPPLY_NOMINAL_KPA, False)
        forces.append(cyl.force_p_n)
    assert cyl.stroke_mm == 0.0
    assert forces[round(2.0 / DT) - 1] == pytest.approx(-5.0 * math.exp(-1.0), rel=1e-9)
    assert forces[-1] == pytest.approx(-5.0 * math.exp(-2.0), rel=1e-9)


def spring_hold(leak_tau_s: float, seconds: float, k_load: float = 20.0) -> tuple[float, float]:
    """A locked cylinder against a linear spring from 10 mm, in equilibrium at 4 N."""
    s_contact = 10.0
    cyl = Cylinder(s_contact + 4.0 / k_load)
    cyl.force_p_n = 4.0
    cyl.leak_tau_s = leak_tau_s
    for _ in range(round(seconds / DT)):
        load = max(k_load * (cyl.stroke_mm - s_contact), 0.0)
        cyl.step(DT, 0.0, load, k_load, SUPPLY_NOMINAL_KPA, False)
    return cyl.stroke_mm - (s_contact + 4.0 / k_load), k_load * (cyl.stroke_mm - s_contact)


def test_locked_cylinder_holds_a_load() -> None:
    moved, load = spring_hold(leak_tau_s=1e9, seconds=2.0)
    assert abs(moved) < 1e-9
    assert load == pytest.approx(4.0)


def test_locked_cylinder_against_a_load_loses_force_to_the_leak() -> None:
    k_load, tau = 20.0, 2.0
    _, load = spring_hold(leak_tau_s=tau, seconds=2.0, k_load=k_load)
    # the air spring and the load in series: the load follows the leak with τ·(1 + K_air/k)
    expected = 4.0 * math.exp(-2.0 / (tau * (1.0 + K_AIR_N_PER_MM / k_load)))
    assert load < 4.0
    assert load == pytest.approx(expected, abs=STATIC_N + COULOMB_N)
