"""The fitting sequencer against the software plant: order, lock, no contact, hold, retract."""

import dataclasses
import math

import pytest

from backend.control.params import ControlParams, Strategy
from backend.control.sequencer import FitSequencer, JointPhase, Phase
from backend.experiments.run import expected_contact_deg
from device.codec import encode_sensor
from device.frames import CommandFrame
from device.geometry import JOINT_RANGE_DEG
from device.messages import SensorMsg
from device.protocol import Decoder
from device.sim.patients import get_patient
from device.sim.plant import PlantConfig, ShieldPlant


def _drive(plant, seq, seconds, until=None):
    frame = plant.step(CommandFrame(5.0, 0, 0, False, 0))
    for n in range(int(seconds / 0.005)):
        a = seq.update(frame, plant.t_s)
        frame = plant.step(CommandFrame(a.valve_v, a.solenoid_mask, 0, False, (n + 1) & 0xFFFF))
        if until is not None and until(seq):
            break
    return frame


def _new(patient_id="person2", strategy=Strategy.FAVIC, patient=None, **plant_kw):
    p = patient or get_patient(patient_id)
    plant = ShieldPlant(p, PlantConfig(start_raised=True, **plant_kw))
    seq = FitSequencer(ControlParams(strategy=strategy), expected_contact_deg(p.bmi))
    return plant, seq


def test_joints_fit_bottom_to_top_and_hold():
    plant, seq = _new()
    seq.start_fit(0.0)
    _drive(plant, seq, 20.0, until=lambda s: s.phase is Phase.HOLDING)
    assert seq.phase is Phase.HOLDING
    fitted = [e.joint for e in seq.events if e.kind == "joint_fitted"]
    assert fitted == [1, 2, 3, 4]
    assert all(jc.phase is JointPhase.LOCKED for jc in seq.joints)
    for j in range(1, 5):
        assert plant.joint_true_force_n(j) == pytest.approx(6.0, abs=0.3)


def test_feedback_is_the_minimum_of_the_sensor_pair():
    plant, seq = _new()
    frame = plant.step(CommandFrame(5.0, 0, 0, False, 0))
    frame = dataclasses.replace(frame, force_n=(1.0, 2.0, 4.0, 3.0, 5.5, 5.0, 6.0))
    assert seq._joint_forces(frame) == [1.0, 3.0, 5.0, 6.0]
    frame = dataclasses.replace(frame, force_n=(1.0, math.nan, 4.0, 3.0, 5.5, 5.0, 6.0))
    assert math.isnan(seq._joint_forces(frame)[0])  # NaN is never read as a force


def test_no_contact_aborts_and_retracts():
    base = get_patient("person2")
    far = dataclasses.replace(base, contact_deg=(JOINT_RANGE_DEG[0] + 5.0, 9.0, 9.0, 5.0))
    plant, seq = _new(patient=far)
    seq.start_fit(0.0)
    _drive(plant, seq, 15.0, until=lambda s: s.phase is Phase.RETRACTED)
    assert seq.abort_reason is not None and "no contact" in seq.abort_reason
    assert "joint 1" in seq.abort_reason
    assert seq.phase is Phase.RETRACTED
    assert plant.cylinders[0].stroke_mm < 1.0


def test_retract_runs_top_to_bottom_to_zero():
    plant, seq = _new()
    seq.start_fit(0.0)
    _drive(plant, seq, 20.0, until=lambda s: s.phase is Phase.HOLDING)
    seq.start_retract(plant.t_s)
    _drive(plant, seq, 30.0, until=lambda s: s.phase is Phase.RETRACTED)
    assert seq.phase is Phase.RETRACTED
    order = [e.joint for e in seq.events if e.kind == "joint_retracted"]
    assert order == [4, 3, 2, 1]
    assert all(c.stroke_mm < 1.0 for c in plant.cylinders)
    assert max(plant.true_force_n) == 0.0


def test_a_leaking_joint_is_retrimmed_during_the_hold():
    plant, seq = _new()
    seq.start_fit(0.0)
    _drive(plant, seq, 20.0, until=lambda s: s.phase is Phase.HOLDING)
    plant.set_leak(2, 5.0)  # joint 2 loses its pressure in seconds
    trims_before = seq.trims
    _drive(plant, seq, 10.0)
    assert seq.trims > trims_before
    assert any(e.kind == "joint_retrimmed" and e.joint == 2 for e in seq.events)
    assert plant.joint_true_force_n(2) == pytest.approx(6.0, abs=0.5)


def test_invalid_feedback_centres_the_valve():
    plant, seq = _new()
    seq.start_fit(0.0)
    frame = _drive(plant, seq, 0.3)
    bad = dataclasses.replace(frame, force_n=(math.nan, *frame.force_n[1:]))
    a = seq.update(bad, plant.t_s)
    assert a.valve_v == 5.0


def test_cic_settles_off_target_and_is_locked_in_the_comfort_band():
    plant, seq = _new(strategy=Strategy.CIC)
    seq.start_fit(0.0)
    _drive(plant, seq, 25.0, until=lambda s: s.phase is Phase.HOLDING)
    assert seq.phase is Phase.HOLDING
    for j in range(1, 5):
        assert 3.0 <= plant.joint_true_force_n(j) <= 8.0


def test_commands_during_venting_do_not_leave_the_safe_state():
    plant, seq = _new()
    seq.start_fit(0.0)
    _drive(plant, seq, 2.0)
    seq.vent(plant.t_s, "test trip", 1)
    with pytest.raises(ValueError, match="venting"):
        seq.start_fit(plant.t_s)
    seq.start_retract(plant.t_s)  # already releasing: nothing changes
    seq.abort(plant.t_s, "again")
    assert seq.phase is Phase.VENTING and seq.abort_reason == "test trip"
    _drive(plant, seq, 5.0, until=lambda s: s.phase is Phase.RETRACTED)
    assert seq.phase is Phase.RETRACTED
    assert max(plant.true_force_n) == 0.0


def test_abort_when_nothing_is_fitting_changes_nothing():
    _plant, seq = _new()
    seq.abort(0.0, "nothing to abort")
    assert seq.phase is Phase.IDLE and seq.abort_reason is None


def test_venting_releases_every_joint_even_if_the_tripped_sensor_reads_high():
    plant, seq = _new()
    seq.start_fit(0.0)
    _drive(plant, seq, 20.0, until=lambda s: s.phase is Phase.HOLDING)
    plant.inject_sensor_fault(2, "stuck")  # joint 2's P2,1 frozen at ~6 N
    seq.vent(plant.t_s, "joint 2 sensor stuck", 2)
    _drive(plant, seq, 5.0, until=lambda s: s.phase is Phase.RETRACTED)
    assert seq.phase is Phase.RETRACTED
    assert max(plant.true_force_n) == 0.0  # joints 1, 3 and 4 released too


def test_a_sensor_stuck_at_zero_on_the_single_p4_is_caught_by_the_joint_lagging():
    # P4 has no partner: with it frozen at 0 N only the joint's lag behind its command shows
    # that it presses on something. Caught, but late: see docs/CONTROL.md (open hazard)
    plant, seq = _new("person3")
    plant.inject_sensor_fault(6, "stuck")
    seq.start_fit(0.0)
    _drive(plant, seq, 25.0, until=lambda s: s.phase in (Phase.VENTING, Phase.RETRACTED))
    assert seq.phase is Phase.VENTING
    assert "joint 4 is held back" in (seq.abort_reason or "")


def _approach_blocked(sequencer_update=None):
    """person2 with P4 stuck at its unloaded count and the body at keel 4 3° nearer than the
    BMI predicts: joint 4 meets the body during its fast approach, its sensor blind."""
    p = get_patient("person2")
    expected = list(expected_contact_deg(p.bmi))
    expected[3] += 3.0
    plant = ShieldPlant(p, PlantConfig(start_raised=True))
    params = ControlParams()
    if sequencer_update:
        params = params.model_copy(
            update={"sequencer": params.sequencer.model_copy(update=sequencer_update)})
    seq = FitSequencer(params, tuple(expected))
    plant.inject_sensor_fault(6, "stuck")
    return plant, seq


def test_a_joint_held_back_during_its_approach_is_vented_not_pushed_forever():
    # before the stall rule the approach had no "held back" check and no timeout: joint 4
    # pressed ~30 N into the body for as long as the fit ran (found 2026-12-16)
    plant, seq = _approach_blocked()
    seq.start_fit(0.0)
    t_vent: list[float] = []
    frame = plant.step(CommandFrame(5.0, 0, 0, False, 0))
    for n in range(int(20.0 / 0.005)):
        a = seq.update(frame, plant.t_s)
        frame = plant.step(CommandFrame(a.valve_v, a.solenoid_mask, 0, False, (n + 1) & 0xFFFF))
        if seq.phase is Phase.VENTING and not t_vent:
            t_vent.append(plant.t_s)
    assert seq.phase in (Phase.VENTING, Phase.RETRACTED)
    assert "joint 4 is held back" in (seq.abort_reason or "")
    start = seq.joints[3].t_start
    assert start is not None and t_vent and t_vent[0] - start < 2.0
    assert plant.true_force_n[6] < 0.5  # released


def test_the_approach_times_out_if_nothing_else_stops_it():
    # the stall rule switched off: the approach timeout is the backstop
    plant, seq = _approach_blocked({"stall_lag_deg": 5.0})
    seq.start_fit(0.0)
    _drive(plant, seq, 20.0, until=lambda s: s.phase is Phase.VENTING)
    assert seq.phase is Phase.VENTING
    assert "did not reach the body's expected position within 3 s" in (seq.abort_reason or "")
    vent = [e for e in seq.events if e.kind == "venting"]
    start = seq.joints[3].t_start
    assert start is not None and vent and 3.0 <= vent[0].t_s - start < 3.01


def _regulating(gain=1.0, stroke=20.2, speed_mm_s=2.0, cmd_stroke=20.3):
    """Joint 1 regulating: touched at a stroke of 20.0 mm with 0.2 N, now at ``stroke`` with
    3.2 N (force_c), commanded to ``cmd_stroke``, its piston moving at ``speed_mm_s`` (steady,
    so the filter holds it)."""
    params = ControlParams()
    seq_p = params.sequencer.model_copy(update={"predict_gain": gain})
    seq = FitSequencer(params.model_copy(update={"sequencer": seq_p}))
    jc = seq.joints[0]
    jc.phase = JointPhase.REGULATE
    jc.stroke_contact = 20.0
    jc.force_contact = 0.2
    jc.force_c = 3.2
    jc.stroke_cmd = cmd_stroke  # what the inner loop was sent last sample
    jc.stroke_mm = stroke
    jc.speed_f = speed_mm_s
    jc.stroke_prev = stroke - speed_mm_s * 0.005
    return seq, jc


def test_lag_predictor_adds_what_the_piston_still_owes():
    seq, jc = _regulating()
    # secant since contact (3.2 − 0.2) N / 0.2 mm = 15 N/mm; lag 0.1 mm (the moving piston
    # closes up to 2 mm/s × 0.1 s = 0.2 mm of it): +15 × 0.1 = 1.5 N
    assert seq._predicted_force(jc, 2.9) == pytest.approx(2.9 + 1.5)
    seq, jc = _regulating(gain=0.5)
    assert seq._predicted_force(jc, 2.9) == pytest.approx(2.9 + 0.75)


def test_lag_predictor_counts_only_the_lag_the_piston_is_closing():
    # at 0.5 mm/s the piston closes 0.05 mm within the 0.1 s horizon, not the whole 0.1 mm lag
    seq, jc = _regulating(speed_mm_s=0.5)
    assert seq._predicted_force(jc, 2.9) == pytest.approx(2.9 + 15 * 0.05)
    # a piston at rest short of its command (stiction, the valve's deadband) predicts nothing,
    # so the predictor cannot shift the force the joint settles at
    seq, jc = _regulating(speed_mm_s=0.0)
    for _ in range(50):
        assert seq._predicted_force(jc, 5.9) == 5.9


def test_lag_predictor_starts_from_the_force_at_contact():
    # just past the minimum deflection the secant is taken from the contact force, not from 0:
    # (0.25 − 0.2) N / 0.021 mm ≈ 2.4 N/mm, not 0.25 / 0.021 ≈ 12 N/mm
    seq, jc = _regulating(stroke=20.021)
    jc.force_c = 0.25
    added = seq._predicted_force(jc, 0.25) - 0.25
    assert added == pytest.approx(0.05 / 0.021 * 0.2, rel=1e-6)  # lag: 2 mm/s × 0.1 s


@pytest.mark.parametrize(
    ("gain", "stroke", "cmd_stroke"),
    [
        (0.0, 20.2, 20.3),  # off
        (1.0, 20.2, 20.2),  # no lag
        (1.0, 20.2, 20.1),  # piston ahead of its command (retreating): never subtracts
        (1.0, 20.015, 20.3),  # too little deflection yet to estimate k̂
        (1.0, math.nan, 20.3),  # no stroke
    ],
)
def test_lag_predictor_passes_the_force_through_otherwise(gain, stroke, cmd_stroke):
    seq, jc = _regulating(gain=gain, stroke=stroke, cmd_stroke=cmd_stroke)
    jc.stroke_prev = 20.19  # a finite last sample, whatever this one is
    assert seq._predicted_force(jc, 2.9) == 2.9
    assert jc.speed_f == jc.speed_f  # a NaN stroke does not poison the speed filter


def _over_the_wire(frame):
    """The frame as the service receives it from the board: 0.01° angles, 0.001 mm strokes."""
    (msg,) = Decoder().feed(encode_sensor(frame, 0))
    assert isinstance(msg, SensorMsg)
    return msg.frame


@pytest.mark.parametrize("wire", [False, True], ids=["exact", "over-the-wire"])
def test_lag_predictor_takes_the_overshoot_out_on_stiff_tissue(wire):
    """person3's joint 1 against tissue ×1.5 rings to ~10 % without the predictor; with it the
    same, whether the frames are the simulator's floats or the board's fixed-point fields."""
    peaks = {}
    for gain in (0.0, 1.0):
        p = get_patient("person3")
        plant = ShieldPlant(p, PlantConfig(start_raised=True, tissue_scale=1.5))
        params = ControlParams()
        seq_p = params.sequencer.model_copy(update={"predict_gain": gain})
        params = params.model_copy(update={"sequencer": seq_p})
        seq = FitSequencer(params, expected_contact_deg(p.bmi))
        seq.start_fit(0.0)
        peak = 0.0
        frame = plant.step(CommandFrame(5.0, 0, 0, False, 0))
        for n in range(int(6.0 / 0.005)):
            a = seq.update(_over_the_wire(frame) if wire else frame, plant.t_s)
            frame = plant.step(CommandFrame(a.valve_v, a.solenoid_mask, 0, False, n + 1))
            peak = max(peak, plant.joint_true_force_n(1))
            if seq.joints[0].phase is JointPhase.LOCKED:
                break
        assert seq.joints[0].phase is JointPhase.LOCKED
        peaks[gain] = peak
    assert peaks[0.0] > 6.0 * 1.08  # the lagging loop overshoots this stiff body
    assert peaks[1.0] < 6.0 * 1.02  # the predictor stops the press before the force arrives
