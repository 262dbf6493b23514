"""A pressure sensor that freezes while its keel presses, caught by the supervisor in a whole
simulated fit (sequencer, supervisor and plant as the loop wires them: a trip vents).

Before 2026-12-16 the stuck rule waited 100 frames and 0.2° of bending: a P4 frozen at 1–5 N
during the regulation was caught only once the true force had reached 9–31 N (a bug hunt). With
20 frames and 0.05° it trips while the true force is still near the target (at most 6.2 N).
"""

from __future__ import annotations

import pytest

from backend.control.params import ControlParams
from backend.control.safety import CycleInput, SafetyLimits, SafetySupervisor, TripCode
from backend.control.sequencer import FitSequencer, JointPhase, Phase
from backend.experiments.run import expected_contact_deg
from device.frames import CommandFrame
from device.sim.patients import get_patient
from device.sim.plant import DT_S, PlantConfig, ShieldPlant


@pytest.mark.parametrize(("patient", "sensor", "joint", "level_n"), [
    ("person3", 6, 4, 3.0),  # P4, keel 4's single sensor
    ("person9", 6, 4, 1.0),
    ("person3", 0, 1, 2.0),  # one of keel 1's pair
])
def test_a_sensor_frozen_while_its_joint_regulates_trips_before_the_force_grows(
        patient: str, sensor: int, joint: int, level_n: float) -> None:
    p = get_patient(patient)
    plant = ShieldPlant(p, PlantConfig(start_raised=True))
    seq = FitSequencer(ControlParams(), expected_contact_deg(p.bmi))
    sup = SafetySupervisor(SafetyLimits())
    cyc = CycleInput(None)
    frame = plant.step(CommandFrame(5.0, 0, 0, False, 0))
    seq.start_fit(plant.t_s)
    frozen_at: float | None = None
    tripped = []
    peak = 0.0
    for n in range(int(25.0 / DT_S)):
        jc = seq.joints[joint - 1]
        if (frozen_at is None and seq.active == joint and jc.phase is JointPhase.REGULATE
                and frame.force_n[sensor] > level_n):
            plant.inject_sensor_fault(sensor, "stuck")
            frozen_at = plant.true_force_n[sensor]
        cyc.frame = frame
        cyc.moving_joint = seq.active if seq.phase in (Phase.FITTING, Phase.HOLDING) else None
        cyc.fitting = seq.phase is Phase.FITTING
        new = sup.check(cyc)
        if new:
            tripped.extend(new)
            seq.vent(plant.t_s, new[0].message, new[0].joint)
        if tripped:  # the loop's safe command once anything has tripped
            valve, mask = 0.0, 0xF
        else:
            a = seq.update(frame, plant.t_s)
            valve, mask = a.valve_v, a.solenoid_mask
        frame = plant.step(CommandFrame(valve, mask, 0, False, (n + 1) & 0xFFFF))
        if frozen_at is not None:
            peak = max(peak, plant.true_force_n[sensor])
        if tripped and plant.true_force_n[sensor] < 0.5:
            break
    assert frozen_at is not None, "the joint never regulated past the level"
    assert [t.code for t in tripped][:1] == [TripCode.SENSOR_STUCK]
    assert tripped[0].joint == joint
    assert peak < 6.5  # near the 6 N target, far under the 7.5 N trip
