"""The whole software plant (device/sim/plant.py) against a virtual patient."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import pytest

from device.frames import JOINT_SENSORS, VALVE_CENTRE_V, CommandFrame, SensorFrame, Status
from device.geometry import (
    JOINT_RANGE_DEG,
    LEVER_MM,
    dangle_dstroke_rad_per_mm,
    stroke_to_angle_deg,
)
from device.sim.patients import TABLE2_PATIENTS, VirtualPatient
from device.sim.plant import DT_S, LIFT_TIME_S, PlantConfig, ShieldPlant
from device.sim.pneumatics import K_AIR_N_PER_MM, PISTON_AREA_MM2, V_FLOW_MAX_MM_S
from device.sim.sensors import SensorModel

PATIENT = TABLE2_PATIENTS[1]
QUIET = SensorModel(noise_rms_n=0.0)


def cmd(valve_v: float = VALVE_CENTRE_V, mask: int = 0, lift: int = 0, estop: bool = False,
        seq: int = 0) -> CommandFrame:
    return CommandFrame(valve_v, mask, lift, estop, seq & 0xFFFF)


def plant(patient: VirtualPatient = PATIENT, **kw: object) -> ShieldPlant:
    kw.setdefault("start_raised", True)
    return ShieldPlant(patient, PlantConfig(**kw))  # type: ignore[arg-type]


def press(p: ShieldPlant, joint: int, target_n: float, valve_v: float = 5.8,
          max_s: float = 10.0) -> None:
    """Drive a joint until its (min-of-pair) true force reaches target_n, then lock it."""
    for _ in range(round(max_s / DT_S)):
        p.step(cmd(valve_v, 1 << (joint - 1)))
        if p.joint_true_force_n(joint) >= target_n:
            p.step(cmd())
            return
    raise AssertionError(f"joint {joint} never reached {target_n} N")


def hold(p: ShieldPlant, seconds: float) -> list[SensorFrame]:
    return [p.step(cmd()) for _ in range(round(seconds / DT_S))]


def scripted(n: int) -> CommandFrame:
    """A command sequence that moves every joint, presses joint 1 and locks."""
    if n < 220:
        return cmd(7.0, 0b0001, seq=n)
    if n < 250:
        return cmd(5.6, 0b0001, seq=n)
    if n < 350:
        return cmd(7.0, 0b0110, seq=n)
    if n < 420:
        return cmd(3.5, 0b1010, seq=n)
    return cmd(seq=n)


def run(
    p: ShieldPlant, n: int, source: Callable[[int], CommandFrame] = scripted
) -> list[SensorFrame]:
    return [p.step(source(k)) for k in range(n)]


# -- determinism ----------------------------------------------------------------------------
def test_same_seed_same_frames() -> None:
    a = run(plant(seed=7), 500)
    b = run(plant(seed=7), 500)
    assert a == b
    assert max(max(f.force_n) for f in a) > 1.0  # the script did reach contact


def test_different_seed_different_noise() -> None:
    a = run(plant(seed=7), 100)
    b = run(plant(seed=8), 100)
    assert [f.force_n for f in a] != [f.force_n for f in b]
    assert [f.raw for f in a] != [f.raw for f in b]


def test_frame_fields() -> None:
    p = plant()
    for k in range(300):
        f = p.step(scripted(k))
        assert f.cmd_seq == k
        assert f.board_time_us == round((k + 1) * DT_S * 1e6)
        assert f.supply_kpa == p.supply_kpa
        assert f.position_mm == tuple(c.stroke_mm for c in p.cylinders)
        # the plant's inlined kinematics are geometry's
        for j, (s, a) in enumerate(zip(f.position_mm, f.angle_deg, strict=True), start=1):
            assert a == stroke_to_angle_deg(j, s)


def test_frames_are_ordinary_frozen_sensor_frames() -> None:
    # the plant builds its frames through the slots (see plant._fast_frame_constructor)
    f = plant().step(scripted(0))
    same = SensorFrame(*(getattr(f, fl.name) for fl in dataclasses.fields(SensorFrame)))
    assert type(f) is SensorFrame
    assert f == same and hash(f) == hash(same) and repr(f) == repr(same)
    with pytest.raises(dataclasses.FrozenInstanceError):
        f.status = 0  # type: ignore[misc]


def test_noise_free_sensors_read_the_true_force_one_sample_late() -> None:
    p = plant(sensors=QUIET)
    prev = list(p.true_force_n)
    for k in range(450):
        f = p.step(scripted(k))
        for i in range(7):
            # bias ≤ 0.02 N, gain error ≤ 0.5 %, half a count
            assert f.force_n[i] == pytest.approx(prev[i], abs=0.02 + 0.005 * prev[i] + 0.003)
        prev = list(p.true_force_n)


# -- E-STOP ---------------------------------------------------------------------------------
def test_estop_latches_and_releases_force() -> None:
    p = plant()
    for _ in range(40):
        p.step(cmd(7.5, 0b1111))
    moving = [c.stroke_mm for c in p.cylinders]
    assert all(s > 0.5 for s in moving)
    f = p.step(cmd(7.5, 0b1111, estop=True))
    assert f.status & Status.ESTOP
    # the host keeps asking to extend and to lower: ignored, latched
    frames = [p.step(cmd(10.0, 0b1111, lift=-1)) for _ in range(300)]
    assert all(fr.status & Status.ESTOP for fr in frames)  # latched
    assert p.spool == pytest.approx(-1.0)  # the valve drives every cylinder back (vent)
    assert frames[-1].status & Status.LIFT_UP  # lift ignored too
    # DESIGN.md §5: the safe state releases force, it never freezes a pressing shield
    assert all(s < 0.5 for s in frames[-1].position_mm)


# -- contact --------------------------------------------------------------------------------
def test_contact_appears_past_the_contact_angle_and_feedback_is_the_pair_minimum() -> None:
    patient = dataclasses.replace(PATIENT, asymmetry_deg=(0.3, 0.3, 0.3))
    p = plant(patient, sensors=QUIET)
    c_left = patient.contact_deg[0]
    c_right = c_left + patient.asymmetry_deg[0]
    margin = math.degrees(patient.breathing_mm / LEVER_MM[0]) + 1e-3
    seen_one_sided = False
    for _ in range(round(8.0 / DT_S)):
        f = p.step(cmd(5.4, 0b0001))
        angle = f.angle_deg[0]
        left, right = p.true_force_n[0], p.true_force_n[1]
        assert p.joint_true_force_n(1) == min(left, right)
        if angle < c_left - margin:
            assert left == 0.0 and right == 0.0
        if c_left + margin < angle < c_right - margin:
            assert left > 0.0 and right == 0.0
            assert p.joint_true_force_n(1) == 0.0
            seen_one_sided = True
        if angle > c_right + 0.1:
            assert left > right > 0.0
            break
    else:
        raise AssertionError("joint 1 never pressed with both sensors")
    assert seen_one_sided
    # the other keels never touched
    assert p.true_force_n[2:] == [0.0] * 5


def test_joint_4_feedback_is_p4_alone() -> None:
    p = plant(sensors=QUIET)
    press(p, 4, 2.0, valve_v=6.0)
    assert JOINT_SENSORS[3] == (6,)
    assert p.joint_true_force_n(4) == p.true_force_n[6] >= 2.0


def test_pressing_past_contact_stiffens() -> None:
    # dF/dθ rises with indentation: the same small stroke costs more force deeper in
    p = plant(sensors=QUIET, breathing_scale=0.0)
    press(p, 1, 1.0)
    hold(p, 0.2)
    f1, s1 = p.joint_true_force_n(1), p.cylinders[0].stroke_mm
    press(p, 1, 5.0)
    hold(p, 0.2)
    f2, s2 = p.joint_true_force_n(1), p.cylinders[0].stroke_mm
    press(p, 1, 6.0)
    hold(p, 0.2)
    f3, s3 = p.joint_true_force_n(1), p.cylinders[0].stroke_mm
    assert (f3 - f2) / (s3 - s2) > (f2 - f1) / (s2 - s1) > 0.0


# -- lift -----------------------------------------------------------------------------------
def test_lift_status_bits() -> None:
    p = plant(start_raised=False)
    assert p.step(cmd()).status & Status.LIFT_DOWN
    n = round(LIFT_TIME_S / DT_S)
    frames = [p.step(cmd(lift=1)) for _ in range(n)]
    for f in frames[1:-1]:
        assert f.status & Status.LIFT_MOVING
        assert not f.status & (Status.LIFT_UP | Status.LIFT_DOWN)
    assert frames[-1].status & Status.LIFT_UP
    f = p.step(cmd())
    assert f.status & Status.LIFT_UP and not f.status & Status.LIFT_MOVING
    half = [p.step(cmd(lift=-1)) for _ in range(n // 2)]
    assert half[-1].status & Status.LIFT_MOVING
    p.step(cmd())  # a pause: neither end, not moving
    assert not p.step(cmd()).status & (Status.LIFT_MOVING | Status.LIFT_UP | Status.LIFT_DOWN)
    rest = [p.step(cmd(lift=-1)) for _ in range(n - n // 2)]
    assert rest[-1].status & Status.LIFT_DOWN


# -- events ---------------------------------------------------------------------------------
def test_shift_raises_the_force_on_a_pressing_joint() -> None:
    p = plant(sensors=QUIET, breathing_scale=0.0)
    press(p, 2, 4.0)
    hold(p, 0.3)
    before = p.joint_true_force_n(2)
    p.shift(2, 0.3)  # the body comes 0.3 mm closer
    hold(p, 0.05)
    after = p.joint_true_force_n(2)
    assert after > before + 0.5
    assert p.joint_true_force_n(1) == 0.0  # other keels unaffected
    p.shift(2, -0.6)
    hold(p, 0.05)
    assert p.joint_true_force_n(2) < before


def test_set_leak_makes_a_locked_joint_lose_force_faster() -> None:
    normal, leaky = plant(sensors=QUIET), plant(sensors=QUIET)
    for q in (normal, leaky):
        press(q, 1, 5.0)
    leaky.set_leak(1, 1.0)
    hold(normal, 3.0)
    hold(leaky, 3.0)
    assert normal.joint_true_force_n(1) > 3.0  # tissue relaxation alone
    assert leaky.joint_true_force_n(1) < 0.5 * normal.joint_true_force_n(1)


def test_supply_pressure_drop_limits_the_force() -> None:
    def stalled(supply_kpa: float) -> tuple[ShieldPlant, float]:
        p = plant(sensors=QUIET, supply_kpa=supply_kpa, breathing_scale=0.0)
        peak = 0.0
        for _ in range(round(4.0 / DT_S)):
            p.step(cmd(10.0, 0b0001))
            peak = max(peak, p.true_force_n[0] + p.true_force_n[1])
        return p, peak

    _, peak_nominal = stalled(120.0)
    low, peak_low = stalled(25.0)
    f_max = 25.0 * PISTON_AREA_MM2 * 1e-3
    assert abs(low.cylinders[0].force_p_n) <= f_max + 1e-9
    # the keel's torque balance: tissue force × lever·dθ/ds ≤ the cylinder's push, which is the
    # supply bound plus the air-spring charge of one step of flow (see the report on the model)
    lever = LEVER_MM[0] * dangle_dstroke_rad_per_mm(1, low.cylinders[0].stroke_mm)
    v_flow = V_FLOW_MAX_MM_S * math.sqrt(25.0 / 120.0)
    assert peak_low * lever <= f_max + K_AIR_N_PER_MM * DT_S * v_flow + 0.1
    assert peak_low < 0.5 * peak_nominal


def test_zero_supply_moves_nothing() -> None:
    p = plant(supply_kpa=0.0)
    hold(p, 0.01)
    for _ in range(200):
        f = p.step(cmd(10.0, 0b1111))
    assert f.position_mm == (0.0,) * 4


def test_contact_angles_of_every_table2_patient_are_reachable() -> None:
    for patient in TABLE2_PATIENTS:
        for j, (c, rng) in enumerate(zip(patient.contact_deg, JOINT_RANGE_DEG, strict=True)):
            asym = patient.asymmetry_deg[j] if j < 3 else 0.0
            assert 0.0 < c + asym < rng
