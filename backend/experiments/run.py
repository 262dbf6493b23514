"""One simulated fit: a strategy on a virtual patient, through the fitting sequencer.

Records every 5 ms sample (true and measured forces, angles, references) and computes the
per-joint metrics on the TRUE contact force (the sensors are noisy; the tissue is not).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from backend.control.fuzzy_fast import FastFuzzy
from backend.control.fuzzy_rules import FuzzySpec
from backend.control.metrics import JointMetrics, hold_metrics, joint_metrics
from backend.control.params import ControlParams, Strategy
from backend.control.safety import CycleInput, SafetyLimits, SafetySupervisor
from backend.control.sequencer import DT_S, FitSequencer, JointPhase, Phase
from device.frames import JOINT_SENSORS, N_JOINTS, CommandFrame
from device.geometry import JOINT_RANGE_DEG
from device.sim.patients import VirtualPatient, total_bending_deg
from device.sim.plant import PlantConfig, ShieldPlant


def expected_contact_deg(bmi: float) -> tuple[float, ...]:
    """What the sequencer expects without a prior fit of this patient: BMI → bending (§2.1)."""
    frac = total_bending_deg(bmi) / sum(JOINT_RANGE_DEG)
    return tuple(frac * r for r in JOINT_RANGE_DEG)


@dataclass
class FitRun:
    """The record of one fit and its metrics."""

    strategy: str
    patient: str
    t_s: np.ndarray
    true_force_n: np.ndarray  #: (n, 7)
    meas_force_n: np.ndarray  #: (n, 7)
    angle_deg: np.ndarray  #: (n, 4)
    cmd_deg: np.ndarray  #: (n, 4)
    active: np.ndarray  #: (n,) joint whose solenoid is open, 0 for none
    joints: list[JointMetrics]
    hold: list[dict[str, float | None]] = field(default_factory=list)
    outcome: str = "fitted"
    abort_reason: str | None = None
    t_fitted_s: float | None = None
    trims: int = 0
    max_sensor_n: float = 0.0
    trips: list[dict[str, object]] = field(default_factory=list)  #: safety trips, in order
    joint_start_s: list[float | None] = field(default_factory=list)
    joint_locked_s: list[float | None] = field(default_factory=list)
    joint_phase: list[str] = field(default_factory=list)  #: each joint's final phase
    events: list[tuple[float, str, int | None, str]] = field(default_factory=list)

    def joint_true_force(self, joint: int) -> np.ndarray:
        """True feedback force of joint 1…4 (min of its sensor pair)."""
        return self.true_force_n[:, list(JOINT_SENSORS[joint - 1])].min(axis=1)


#: rmse_n's window: from settling to the end of the joint's regulation, at least this long
STEADY_WINDOW_MIN_S = 1.0

_FUZZY_CACHE: dict[FuzzySpec, FastFuzzy] = {}


def shared_fuzzy(spec: FuzzySpec) -> FastFuzzy:
    """One evaluator per fuzzy spec for the whole process: building the table takes ~0.4 s."""
    if spec not in _FUZZY_CACHE:
        _FUZZY_CACHE[spec] = FastFuzzy(spec)
    return _FUZZY_CACHE[spec]


def run_fit(
    patient: VirtualPatient,
    params: ControlParams,
    plant_config: PlantConfig | None = None,
    hold_s: float = 10.0,
    max_fit_s: float = 20.0,
    limits: SafetyLimits | None = None,
    record: bool = True,
) -> FitRun:
    """Fit all four joints (shield already raised), hold ``hold_s`` seconds, return the record.

    ``record=False`` keeps only time and the true forces (what the metrics need); the measured
    forces, angles, commands and active joint of the returned record are then empty.
    """
    cfg = plant_config or PlantConfig(start_raised=True)
    plant = ShieldPlant(patient, cfg)
    favic = params.strategy is Strategy.FAVIC
    fuzzy = shared_fuzzy(params.impedance.fuzzy_spec()) if favic else None
    seq = FitSequencer(params, expected_contact_deg(patient.bmi), fuzzy)
    n_max = int((max_fit_s + hold_s) / DT_S) + 1
    # plain lists while running (a numpy row write per sample costs more than the plant)
    t_l: list[float] = []
    tf_l: list[list[float]] = []
    mf_l: list[tuple[float, ...]] = []
    ang_l: list[tuple[float, ...]] = []
    cmd_l: list[list[float]] = []
    act_l: list[int] = []
    supervisor = SafetySupervisor(limits or SafetyLimits())
    cycle = CycleInput(None)
    trips: list[dict[str, object]] = []
    frame = plant.step(CommandFrame(5.0, 0, 0, False, 0))
    seq.start_fit(plant.t_s)
    n = 0
    hold_end: float | None = None
    for n in range(n_max):
        now = plant.t_s
        # one CycleInput, refilled each cycle: building a dataclass per sample costs a µs
        cycle.frame = frame
        cycle.moving_joint = seq.active if seq.phase in (Phase.FITTING, Phase.HOLDING) else None
        cycle.fitting = seq.phase is Phase.FITTING
        new = supervisor.check(cycle)
        if new:
            # the supervisor is independent of the controller: any trip vents the shield
            for trip in new:
                trips.append({"t_s": now, "code": str(trip.code), "joint": trip.joint,
                              "message": trip.message})
            seq.vent(now, new[0].message, new[0].joint)
        a = seq.update(frame, now)
        t_l.append(now)
        tf_l.append(list(plant.true_force_n))
        if record:
            mf_l.append(frame.force_n)
            ang_l.append(frame.angle_deg)
            cmd_l.append([jc.cmd_deg for jc in seq.joints])
            act_l.append(seq.active or 0)
        frame = plant.step(CommandFrame(a.valve_v, a.solenoid_mask, 0, False, (n + 1) & 0xFFFF))
        if seq.phase is Phase.HOLDING and hold_end is None:
            hold_end = now + hold_s
        if seq.phase in (Phase.RETRACTING, Phase.RETRACTED) and not trips:
            break
        if trips and seq.phase is Phase.RETRACTED:
            break
        if hold_end is not None and now >= hold_end:
            break
    t = np.array(t_l)
    tf = np.array(tf_l).reshape(-1, 7)
    mf = np.array(mf_l, dtype=float).reshape(-1, 7)
    ang = np.array(ang_l, dtype=float).reshape(-1, 4)
    cmd = np.array(cmd_l, dtype=float).reshape(-1, 4)
    act = np.array(act_l, dtype=np.int8)
    target = seq.target_n
    joints: list[JointMetrics] = []
    for jc in seq.joints:
        ft = tf[:, list(JOINT_SENSORS[jc.joint - 1])].min(axis=1)
        start = jc.t_start if jc.t_start is not None else float(t[-1])
        end = jc.t_locked if jc.t_locked is not None else float(t[-1])
        joints.append(joint_metrics(
                    t, ft, target, start, end, contact_end_s=float(t[-1]),
                    min_steady_window_s=STEADY_WINDOW_MIN_S,
                ))
    hold: list[dict[str, float | None]] = []
    if seq.t_fitted is not None:
        for j in range(1, N_JOINTS + 1):
            ft = tf[:, list(JOINT_SENSORS[j - 1])].min(axis=1)
            hold.append(hold_metrics(t, ft, target, seq.t_fitted, float(t[-1])).as_dict())
    locked = all(jc.phase in (JointPhase.LOCKED, JointPhase.TRIM) for jc in seq.joints)
    if trips:
        outcome = "fault"
    elif seq.t_fitted is not None and locked:
        outcome = "fitted"
    else:
        outcome = "aborted"
    return FitRun(
        strategy=params.strategy.value,
        patient=patient.id,
        t_s=t,
        true_force_n=tf,
        meas_force_n=mf,
        angle_deg=ang,
        cmd_deg=cmd,
        active=act,
        joints=joints,
        hold=hold,
        outcome=outcome,
        abort_reason=seq.abort_reason,
        t_fitted_s=seq.t_fitted,
        trims=seq.trims,
        max_sensor_n=float(tf.max()) if len(tf) else 0.0,
        trips=trips,
        joint_start_s=[jc.t_start for jc in seq.joints],
        joint_locked_s=[jc.t_locked for jc in seq.joints],
        joint_phase=[jc.phase.value for jc in seq.joints],
        events=[(e.t_s, e.kind, e.joint, e.message) for e in seq.events],
    )
