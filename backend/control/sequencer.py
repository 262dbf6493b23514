"""The fitting sequencer: joints 1 → 4 to the target force, supervised hold, retraction.

Per joint (DESIGN.md §1, §2; docs/CONTROL.md §2): APPROACH (position mode, fast, to
``search_margin_deg`` short of the expected contact angle) → SEARCH (the impedance law in free
space, its reference creeping on at ``search_speed_deg_s``, no adaptation; the command, reference
plus correction, moves at ~4–6°/s) until contact: the feedback force — the minimum of the
joint's sensor pair, P4 alone for joint 4 — above the contact threshold for ``contact_samples``
samples → REGULATE (the impedance law with adaptation; for CIC the reference re-anchored at the
measured contact angle, for AVIC/FAVIC φ_k seeded with it) → LOCKED once the low-passed force
has stayed within ±``lock_band_frac`` of the target (leaving it only beyond
``band_stay_factor`` × that band) for ``lock_dwell_s``. A joint whose reference reaches the end
of its range without contact aborts the fit ("no contact"); one held back in SEARCH while its
sensors read nothing vents (a sensor fault). A soft force limit holds any joint back above
``soft_limit_n``; ``vent()`` is the safe state after a safety trip.

HOLD: one proportional valve feeds all cylinders, so a locked joint cannot be regulated while
another moves. The sequencer watches every locked joint's low-passed force and, when one leaves
±``hold_band_n`` of the target, unlocks that one joint alone (the one furthest out), re-trims it
with the same law from its measured state until it is within ±``trim_band_n`` for
``trim_dwell_s`` (or ``trim_timeout_s`` passes), and locks it again.

RETRACT: joints 4 → 1, each in position mode back to 0, then locked.
Pure code: no clocks, no I/O — the caller passes each sensor frame and its time.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from enum import StrEnum

from backend.control.fuzzy_fast import FastFuzzy
from backend.control.impedance import ImpedanceLaw
from backend.control.params import ControlParams, plain_copy
from backend.control.pid import PositionPid
from device.frames import JOINT_SENSORS, N_JOINTS, N_SENSORS, VALVE_CENTRE_V, SensorFrame
from device.geometry import JOINT_RANGE_DEG, angle_to_stroke_mm, dangle_dstroke_rad_per_mm

DT_S = 0.005
RETRACTED_MM = 0.5  #: a stroke below this counts as fully retracted
VENT_VALVE_V = 0.0  #: valve fully open toward retraction
ALL_JOINTS_MASK = (1 << N_JOINTS) - 1
VENTED_DEG = 0.3  #: every joint below this angle: venting is complete
VENT_FIRST_S = 0.15  #: the tripped joint vents alone for this long (or until it is released)
_SPEED_ALPHA = DT_S / (0.02 + DT_S)  #: the lag predictor's 20 ms low-pass of the piston speed


class Phase(StrEnum):
    """Where the sequencer is as a whole."""

    IDLE = "idle"
    FITTING = "fitting"
    HOLDING = "holding"
    RETRACTING = "retracting"
    RETRACTED = "retracted"
    VENTING = "venting"  #: safe state after a safety trip: every cylinder open, valve retracting


class JointPhase(StrEnum):
    """Where one joint is."""

    IDLE = "idle"
    APPROACH = "approach"
    SEARCH = "search"
    REGULATE = "regulate"
    LOCKED = "locked"
    TRIM = "trim"
    RETRACT = "retract"
    STOWED = "stowed"


@dataclass(frozen=True, slots=True)
class Actuation:
    """What the sequencer asks of the valve and the solenoids this sample."""

    valve_v: float
    solenoid_mask: int


#: valve centred, every cylinder locked: what the sequencer asks while no joint is driven
IDLE_ACTUATION = Actuation(VALVE_CENTRE_V, 0)


@dataclass(slots=True)
class SeqEvent:
    """Something a person or the audit trail should know: time (s), kind, joint, words."""

    t_s: float
    kind: str
    joint: int | None
    message: str


class JointCtl:
    """Per-joint control state."""

    def __init__(self, joint: int, params: ControlParams, fuzzy: FastFuzzy | None) -> None:
        self.joint = joint
        self.law = ImpedanceLaw(params.strategy, params.impedance, fuzzy)
        self.pid = PositionPid(params.pid)
        self.phase = JointPhase.IDLE
        self.ref_deg = 0.0  #: θ_r, the reference anchored at contact
        self.cmd_deg = 0.0  #: θ_c, the commanded angle
        self.force_f = 0.0  #: low-passed feedback force (N)
        self.force_c = 0.0  #: lightly low-passed force for contact detection (N)
        self.contact_count = 0
        self.band_since: float | None = None
        self.t_start: float | None = None  #: when the joint started to move (s)
        self.t_contact: float | None = None
        self.t_locked: float | None = None
        self.t_phase = 0.0
        self.angle = 0.0  #: last measured angle (deg)
        self.limited = False  #: the soft force limit has acted on this joint
        self.blocked_n = 0  #: samples in a row the searching joint has lagged its command
        #: the last angles (deg) of an approaching joint, for the stall rule, kept from the
        #: moment it has started to move (``stall_arm_deg`` past where it started)
        self.angles: deque[float] = deque()
        self.angle_start = 0.0  #: the angle the joint's approach started from (deg)
        self.trim_failures = 0  #: re-trims in a row that timed out
        self.stroke_mm = 0.0  #: last measured cylinder stroke (mm)
        self.stroke_cmd = 0.0  #: the stroke last commanded to the inner loop (mm)
        self.stroke_contact = 0.0  #: stroke at contact (mm)
        self.force_contact = 0.0  #: force_c at contact (N)
        self.stroke_prev = 0.0  #: last sample's stroke while regulating (mm)
        self.speed_f = 0.0  #: low-passed piston speed while regulating (mm/s)


class FitSequencer:
    """Drives one fit of the four joints; call :meth:`update` once per 5 ms sample."""

    def __init__(
        self,
        params: ControlParams,
        expected_contact_deg: tuple[float, ...] | None = None,
        fuzzy: FastFuzzy | None = None,
    ) -> None:
        self.params = params
        self._sp = plain_copy(params.sequencer)
        #: angles the stall rule compares: the window and the sample that starts it
        self._stall_samples = round(self._sp.stall_window_s / DT_S) + 1
        if fuzzy is None and params.strategy.value == "favic":
            fuzzy = FastFuzzy(params.impedance.fuzzy_spec())
        self.joints = [JointCtl(j + 1, params, fuzzy) for j in range(N_JOINTS)]
        # without a prior fit of this patient, expect contact at half of each joint's range
        self.expected_deg = tuple(expected_contact_deg or (r * 0.5 for r in JOINT_RANGE_DEG))
        self.target_n = params.sequencer.target_n
        self.phase = Phase.IDLE
        self.active: int | None = None  #: joint (1–4) whose solenoid is open
        self.events: list[SeqEvent] = []
        self.abort_reason: str | None = None
        self.t_fit_start: float | None = None
        self.t_fitted: float | None = None
        self.trims = 0
        self._vent_joint: int | None = None
        self.vent_joint: int | None = None  #: the joint a vent was for (kept), None: all/none
        self._vent_started = 0.0
        self._t_s = 0.0  #: the time of the sample being processed (s)
        self._sensor_f = [0.0] * N_SENSORS  #: low-passed force of every sensor (N)
        sp = params.sequencer
        # low-pass coefficients: the lock test (50 ms); contact and the soft limit (noise,
        # 0.1–0.5 N rms, must not look like a touch or a press); the hold watch
        self._alphas = (
            DT_S / (0.05 + DT_S),
            DT_S / (sp.contact_filter_s + DT_S),
            DT_S / (sp.hold_filter_s + DT_S),
        )

    # -- commands ---------------------------------------------------------------------------
    def start_fit(self, t_s: float, target_n: float | None = None) -> None:
        """Begin fitting joint 1 (the target has been validated by the safety layer).

        Refused (ValueError, nothing changes) while venting: the safe state ends only when the
        shield has released and a person has reset the fault.
        """
        if self.phase is Phase.VENTING:
            raise ValueError("the shield is venting after a fault: wait, then reset")
        if target_n is not None:
            self.target_n = target_n
        self.phase = Phase.FITTING
        self.t_fit_start = t_s
        self._emit(t_s, "fit_started", None, f"fitting started, target {self.target_n:g} N")
        self._begin_joint(1, t_s, None)

    def start_retract(self, t_s: float) -> None:
        """Retract joints 4 → 1 from wherever they are (nothing to do while venting: that
        already releases every joint, faster)."""
        if self.phase is Phase.VENTING:
            return
        self.phase = Phase.RETRACTING
        for jc in self.joints:
            if jc.phase is not JointPhase.STOWED:
                jc.phase = JointPhase.LOCKED if jc.phase is not JointPhase.IDLE else jc.phase
        self.active = None
        self._emit(t_s, "retract_started", None, "retracting")
        self._next_retract(t_s, None)

    def abort(self, t_s: float, reason: str, joint: int | None = None) -> None:
        """Stop fitting (or holding), say why, and retract; nothing to abort otherwise."""
        if self.phase not in (Phase.FITTING, Phase.HOLDING):
            return
        self.abort_reason = reason
        self._emit(t_s, "fit_aborted", joint, reason)
        self.start_retract(t_s)
        self.phase = Phase.RETRACTING

    def vent(self, t_s: float, reason: str, joint: int | None = None) -> None:
        """Safe state after a safety trip (DESIGN.md §5): release force at once.

        Every solenoid opens and the valve drives full toward retraction, so all four cylinders
        back off together (the one valve's flow is shared) — never freeze a pressing shield.
        """
        if self.phase is not Phase.VENTING:
            self.abort_reason = reason
            self._emit(t_s, "venting", joint, reason)
            self._vent_joint = joint
            self.vent_joint = joint
            self._vent_started = t_s
        self.phase = Phase.VENTING
        self.active = None
        for jc in self.joints:
            jc.phase = JointPhase.RETRACT

    # -- the 200 Hz step ----------------------------------------------------------------------
    def update(self, frame: SensorFrame, t_s: float) -> Actuation:
        """One sample: read the frame, advance the active joint, return the actuation."""
        self._t_s = t_s
        if self.phase is Phase.VENTING:
            if max(frame.angle_deg) <= VENTED_DEG:
                for jc in self.joints:
                    jc.phase = JointPhase.STOWED
                self.phase = Phase.RETRACTED
                self._emit(t_s, "vented", None, "all joints released")
            vj = self._vent_joint
            if vj is not None:
                # the joint that tripped first, alone: the one valve's whole flow releases it
                # four times faster than shared; then every joint together. Ended by time or
                # angle, never by its force reading alone (that sensor may be the fault)
                if (
                    t_s - self._vent_started < VENT_FIRST_S
                    and frame.angle_deg[vj - 1] > VENTED_DEG
                ):
                    return Actuation(VENT_VALVE_V, 1 << (vj - 1))
                self._vent_joint = None
            return Actuation(VENT_VALVE_V, ALL_JOINTS_MASK)
        forces = self._joint_forces(frame)
        a_lock, a_contact, a_hold = self._alphas
        # every sensor lightly low-passed (noise must not look like a press) for the soft limit
        sensor_f = self._sensor_f
        for i, fi in enumerate(frame.force_n):
            if fi == fi:  # not NaN
                sensor_f[i] += a_contact * (fi - sensor_f[i])
        angles = frame.angle_deg
        # indexed, not zip(strict=True): that keyword alone doubles the loop's cost on 3.11
        for j in range(N_JOINTS):
            jc = self.joints[j]
            f = forces[j]
            jc.angle = angles[j]
            if f == f:
                jc.force_c += a_contact * (f - jc.force_c)
                a = a_hold if jc.phase in (JointPhase.LOCKED, JointPhase.TRIM) else a_lock
                jc.force_f += a * (f - jc.force_f)
        if self.active is None:
            if self.phase is Phase.HOLDING:
                self._maybe_trim(t_s)
            if self.active is None:
                return IDLE_ACTUATION
        jc = self.joints[self.active - 1]
        f = forces[jc.joint - 1]
        if not math.isfinite(f):
            # invalid feedback: hold still; the safety supervisor decides what happens next
            return Actuation(VALVE_CENTRE_V, 1 << (jc.joint - 1))
        angle = frame.angle_deg[jc.joint - 1]
        stroke = jc.stroke_mm = frame.position_mm[jc.joint - 1]
        self._advance(jc, f, angle, t_s)
        if self.active is None or self.joints[self.active - 1] is not jc:
            return IDLE_ACTUATION
        self._limit_force(jc, frame, angle)
        s_ref = jc.stroke_cmd = angle_to_stroke_mm(jc.joint, jc.cmd_deg)
        valve = VALVE_CENTRE_V + jc.pid.update(s_ref - stroke, DT_S)
        return Actuation(valve, 1 << (jc.joint - 1))

    def _limit_force(self, jc: JointCtl, frame: SensorFrame, angle: float) -> None:
        """Soft force limit, below the supervisor's hard ceiling, whatever the strategy.

        While any sensor of the moving joint reads above ``soft_limit_n`` the command may not
        press further: it is pulled back to the measured angle and then backs off at
        ``soft_backoff_deg_s`` until the force is under the limit again. The impedance
        correction follows, so the law resumes from there. The hard ceiling (8 N) stays with
        the safety supervisor; this keeps a stiff body from reaching it.
        """
        sp = self._sp
        idx = JOINT_SENSORS[jc.joint - 1]
        sf = self._sensor_f
        peak = sf[idx[0]] if len(idx) == 1 else max(sf[idx[0]], sf[idx[1]])
        if not peak > sp.soft_limit_n:  # NaN: the supervisor handles it
            return
        limited = min(jc.cmd_deg, angle) - sp.soft_backoff_deg_s * DT_S
        if limited < jc.cmd_deg:
            if jc.phase in (JointPhase.REGULATE, JointPhase.TRIM, JointPhase.SEARCH):
                jc.law.e_rad += math.radians(jc.cmd_deg - limited)
                jc.law.de_rad_s = max(jc.law.de_rad_s, 0.0)
            jc.cmd_deg = max(limited, 0.0)
            if not jc.limited:
                self._emit(
                    self._t_s, "force_limited", jc.joint,
                    f"joint {jc.joint} held back at {peak:.1f} N "
                    f"(soft limit {sp.soft_limit_n:g} N)",
                )
            jc.limited = True

    # -- internals ----------------------------------------------------------------------------
    @staticmethod
    def _joint_forces(frame: SensorFrame) -> list[float]:
        """Each joint's feedback: the minimum of its sensor pair (P4 alone); NaN stays NaN."""
        f = frame.force_n
        out = []
        for idx in JOINT_SENSORS:
            if len(idx) == 2:
                a, b = f[idx[0]], f[idx[1]]
                # NaN compares false: min() would silently pick the other sensor
                out.append(math.nan if a != a or b != b else (a if a < b else b))
            else:
                out.append(f[idx[0]])
        return out

    def _emit(self, t_s: float, kind: str, joint: int | None, msg: str) -> None:
        self.events.append(SeqEvent(t_s, kind, joint, msg))

    def _begin_joint(self, joint: int, t_s: float, angle: float | None) -> None:
        jc = self.joints[joint - 1]
        jc.phase = JointPhase.APPROACH
        jc.t_start = t_s
        jc.t_phase = t_s
        jc.contact_count = 0
        jc.band_since = None
        jc.angles = deque(maxlen=self._stall_samples)
        jc.angle_start = jc.angle
        jc.pid.reset()
        jc.cmd_deg = jc.angle if angle is None else angle
        self.active = joint
        self._emit(t_s, "joint_started", joint, f"joint {joint} moving toward the body")

    def _advance(self, jc: JointCtl, f: float, angle: float, t_s: float) -> None:
        sp = self._sp
        rng = JOINT_RANGE_DEG[jc.joint - 1]
        ph = jc.phase
        if ph in (JointPhase.APPROACH, JointPhase.SEARCH):
            jc.contact_count = jc.contact_count + 1 if jc.force_c > sp.contact_threshold_n else 0
            if jc.contact_count >= sp.contact_samples:
                self._on_contact(jc, angle, t_s)
                return
            if ph is JointPhase.APPROACH:
                pre = max(self.expected_deg[jc.joint - 1] - sp.search_margin_deg, 0.0)
                # the command runs no faster than the cylinder can follow (stroke speed), and
                # slows down over the last millimetres so the joint does not coast past it
                s_cmd = angle_to_stroke_mm(jc.joint, jc.cmd_deg)
                remaining_mm = angle_to_stroke_mm(jc.joint, pre) - s_cmd
                speed_mm_s = min(sp.fast_speed_mm_s, 5.0 + sp.approach_decel_per_s * remaining_mm)
                step = speed_mm_s * math.degrees(dangle_dstroke_rad_per_mm(jc.joint, s_cmd)) * DT_S
                jc.cmd_deg = min(jc.cmd_deg + step, pre, rng)
                if self._held_back(jc, angle, t_s):
                    return
                if t_s - jc.t_phase >= sp.approach_timeout_s:
                    self.vent(
                        t_s,
                        f"joint {jc.joint} did not reach the body's expected position within "
                        f"{sp.approach_timeout_s:g} s and its pressure sensors read no force: "
                        "something holds it back, or a sensor is faulty. The shield is "
                        "releasing; check the patient's position and the sensors, then reset.",
                        jc.joint,
                    )
                    return
                if jc.cmd_deg >= pre - 1e-9 and angle >= pre - sp.catch_up_deg:
                    # hand over to the force loop in free space: the reference creeps on
                    # toward the body and the impedance correction builds up (no adaptation
                    # before contact, or it winds up)
                    jc.phase = JointPhase.SEARCH
                    jc.ref_deg = jc.cmd_deg
                    jc.law.reset(0.0, 0.0)
                    jc.law.integrate = False
            else:
                jc.ref_deg = min(jc.ref_deg + sp.search_speed_deg_s * DT_S, rng)
                e = jc.law.update(f, self.target_n, DT_S)
                jc.cmd_deg = min(max(jc.ref_deg - math.degrees(e), 0.0), rng)
                # in free space the joint follows the creeping command closely; one held back
                # while its sensors read nothing is pressing on something they do not see
                if jc.cmd_deg - angle > sp.blocked_lag_deg:
                    jc.blocked_n += 1
                    if jc.blocked_n * DT_S >= sp.blocked_s:
                        self._vent_held_back(jc, t_s)
                        return
                else:
                    jc.blocked_n = 0
                if jc.ref_deg >= rng - 1e-9 or (jc.cmd_deg >= rng - 1e-9 and angle >= rng - 0.3):
                    self.abort(
                        t_s,
                        f"no contact: joint {jc.joint} reached the end of its range without "
                        "touching the body — the patient may not be in position",
                        jc.joint,
                    )
        elif ph in (JointPhase.REGULATE, JointPhase.TRIM):
            fb = self._predicted_force(jc, f) if ph is JointPhase.REGULATE else f
            e = jc.law.update(fb, self.target_n, DT_S)
            jc.cmd_deg = min(max(jc.ref_deg - math.degrees(e), 0.0), rng)
            band = (
                sp.lock_band_frac * self.target_n if ph is JointPhase.REGULATE else sp.trim_band_n
            )
            dwell = sp.lock_dwell_s if ph is JointPhase.REGULATE else sp.trim_dwell_s
            timeout = sp.regulate_timeout_s if ph is JointPhase.REGULATE else sp.trim_timeout_s
            # enter the band at ±band, stay in it within ±band × stay_factor (hysteresis),
            # so a force resting near the band's edge does not restart the dwell
            dev = abs(jc.force_f - self.target_n)
            if dev <= band or (jc.band_since is not None and dev <= band * sp.band_stay_factor):
                if jc.band_since is None:
                    jc.band_since = t_s
                if t_s - jc.band_since >= dwell - 1e-9:
                    self._lock(jc, t_s)
                    return
            else:
                jc.band_since = None
            if t_s - jc.t_phase >= timeout:
                acceptable = sp.accept_min_n <= jc.force_f <= sp.accept_max_n
                if ph is JointPhase.TRIM:
                    # locked again where it is; a joint that keeps failing is not held
                    jc.trim_failures += 1
                    self._emit(
                        t_s, "retrim_failed", jc.joint,
                        f"joint {jc.joint} could not be re-trimmed ({jc.force_f:.2f} N)",
                    )
                    if jc.trim_failures >= sp.max_trim_failures:
                        self.vent(
                            t_s,
                            f"joint {jc.joint} cannot hold its force ({jc.force_f:.2f} N after "
                            f"{jc.trim_failures} re-trims): the shield is releasing. Check the "
                            "patient's position and the air supply, then reset.",
                            jc.joint,
                        )
                        return
                    self._lock(jc, t_s, retrimmed=False)
                    return
                if acceptable:
                    # a law with a steady error (CIC) settles off target: lock it there if
                    # that is still inside the acceptance band, and say so
                    if ph is JointPhase.REGULATE:
                        self._emit(
                            t_s, "joint_off_target", jc.joint,
                            f"joint {jc.joint} settled at {jc.force_f:.2f} N, not "
                            f"{self.target_n:g} N; locked there",
                        )
                    self._lock(jc, t_s)
                else:
                    self.abort(
                        t_s,
                        f"joint {jc.joint} could not settle at {self.target_n:g} N within "
                        f"{timeout:g} s",
                        jc.joint,
                    )
        elif ph is JointPhase.RETRACT:
            jc.cmd_deg = max(jc.cmd_deg - sp.retract_speed_deg_s * DT_S, 0.0)
            if (jc.cmd_deg <= 0.0 and angle <= 0.2) or t_s - jc.t_phase > 6.0:
                jc.phase = JointPhase.STOWED
                self.active = None
                self._emit(t_s, "joint_retracted", jc.joint, f"joint {jc.joint} retracted")
                self._next_retract(t_s, jc.joint)

    def _held_back(self, jc: JointCtl, angle: float, t_s: float) -> bool:
        """The stall rule of an approaching joint (no sensor reads contact yet): its command
        more than ``stall_lag_deg`` ahead while its angle advanced less than
        ``stall_advance_deg`` over ``stall_window_s`` — pressing on something its sensors do
        not see. Vents and returns True then. Not in the search: a piston starting from rest
        there breaks away from stiction and stalls for a moment with its command 0.14° ahead
        (the constant-damping AVIC); the search has the ``blocked_lag_deg`` rule instead."""
        sp = self._sp
        angles = jc.angles
        if not angles and angle - jc.angle_start < sp.stall_arm_deg:
            # not yet moved: a piston starting from rest takes 20–55 ms to break away (longest
            # after the shield was lowered, its chambers at retract pressure), which is no
            # stall; a joint that never starts is the approach timeout's
            return False
        angles.append(angle)
        if (
            len(angles) == angles.maxlen
            and jc.cmd_deg - angle > sp.stall_lag_deg
            and angle - angles[0] < sp.stall_advance_deg
            and jc.force_c <= sp.contact_threshold_n  # a touch being confirmed slows it too
        ):
            self._vent_held_back(jc, t_s)
            return True
        return False

    def _vent_held_back(self, jc: JointCtl, t_s: float) -> None:
        self.vent(
            t_s,
            f"joint {jc.joint} is held back but its pressure sensors read no force: a sensor "
            "may be faulty. The shield is releasing; check the sensors, then reset.",
            jc.joint,
        )

    def _predicted_force(self, jc: JointCtl, f: float) -> float:
        """The force the law regulates after contact (N): f plus what the lag still holds.

        In contact the piston trails its command by s_c − s (mm of stroke); as it catches up
        the body gives about k̂ more per millimetre, k̂ (N/mm) the secant stiffness since
        contact, (force_c − force at contact) / (s − s_contact). Only the part of the lag the
        piston is closing counts: at most its speed (mm/s, 20 ms low-pass) ×
        ``predict_horizon_s``, so a piston at rest short of its command (stiction, the valve's
        deadband) predicts nothing and cannot bias the force the joint settles at. The law sees
        ``predict_gain`` × that in advance and stops pressing before the force arrives rather
        than after (the overshoot of the lagging pneumatic loop against stiff tissue). Strokes,
        not angles: the board reports them in 0.001 mm, angles only in 0.01°, too coarse for a
        lag of a few hundredths of a degree. It only ever adds; with no lag, a piston at rest
        or retreating, too little deflection yet to estimate k̂ (0.02 mm) or a non-finite
        stroke, the law sees f itself.
        """
        sp = self._sp
        stroke = jc.stroke_mm
        speed = (stroke - jc.stroke_prev) / DT_S
        jc.stroke_prev = stroke
        if speed == speed:  # not NaN: a bad sample must not poison the filter
            jc.speed_f += _SPEED_ALPHA * (speed - jc.speed_f)
        deflection = stroke - jc.stroke_contact
        # the command the piston is following: the stroke sent last sample
        lag = min(jc.stroke_cmd - stroke, jc.speed_f * sp.predict_horizon_s)
        if not (sp.predict_gain > 0.0 and deflection > 0.02 and lag > 0.0):
            return f
        k_hat = max(jc.force_c - jc.force_contact, 0.0) / deflection
        return f + sp.predict_gain * k_hat * lag

    def _on_contact(self, jc: JointCtl, angle: float, t_s: float) -> None:
        came_from_search = jc.phase is JointPhase.SEARCH
        jc.phase = JointPhase.REGULATE
        jc.t_contact = t_s
        jc.t_phase = t_s
        jc.stroke_contact = jc.stroke_prev = jc.stroke_mm
        jc.force_contact = jc.force_c
        jc.speed_f = 0.0
        sp = self._sp
        if not came_from_search or (sp.reanchor_frac > 0.0 and not jc.law.adaptive):
            # anchor the reference at the measured contact angle (x̂_e, eq. 3), moved
            # ``reanchor_frac`` of the way from where the search reference stands; the
            # correction takes up the difference so the command does not jump
            frac = 1.0 if not came_from_search else sp.reanchor_frac
            jc.ref_deg = jc.ref_deg + frac * (angle + sp.reanchor_offset_deg - jc.ref_deg)
            jc.law.e_rad = -math.radians(jc.cmd_deg - jc.ref_deg)
        # the reference stops where the body was found; adaptation starts now, from what the
        # contact itself tells: the body is D = θ_contact − θ_r beyond the reference, the
        # environment-position error δx_e of eq. 3 that φ_k exists to compensate (eq. 5)
        if sp.seed_phi_k and jc.law.adaptive:
            jc.law.phi_k = math.radians(angle - jc.ref_deg)
        jc.law.integrate = True
        jc.band_since = None
        self._emit(t_s, "contact", jc.joint, f"joint {jc.joint} touched the body at {angle:.1f}°")

    def _lock(self, jc: JointCtl, t_s: float, retrimmed: bool = True) -> None:
        was_trim = jc.phase is JointPhase.TRIM
        jc.phase = JointPhase.LOCKED
        jc.t_locked = t_s if not was_trim else jc.t_locked
        self.active = None
        if was_trim:
            if retrimmed:
                jc.trim_failures = 0
                self._emit(t_s, "joint_retrimmed", jc.joint, f"joint {jc.joint} re-trimmed")
            return
        self._emit(t_s, "joint_fitted", jc.joint, f"joint {jc.joint} fitted at {jc.force_f:.2f} N")
        if jc.joint < N_JOINTS:
            self._begin_joint(jc.joint + 1, t_s, None)
        else:
            self.phase = Phase.HOLDING
            self.t_fitted = t_s
            for other in self.joints:
                other.band_since = None
            self._emit(t_s, "fitted", None, "all four joints fitted; holding")

    def _maybe_trim(self, t_s: float) -> None:
        sp = self._sp
        worst: JointCtl | None = None
        worst_dev = sp.hold_band_n
        sf = self._sensor_f
        soft = sp.soft_limit_n
        target = self.target_n
        for jc in self.joints:
            if jc.phase is not JointPhase.LOCKED:
                continue
            dev = abs(jc.force_f - target)
            # a locked joint whose tighter sensor presses above the soft limit comes first
            idx = JOINT_SENSORS[jc.joint - 1]
            if sf[idx[0]] > soft or sf[idx[-1]] > soft:
                dev += 10.0
            if dev > worst_dev:
                worst, worst_dev = jc, dev
        if worst is None:
            return
        worst.phase = JointPhase.TRIM
        worst.t_phase = t_s
        worst.band_since = None
        worst.pid.reset()
        # from the measured state, never an old setpoint
        worst.ref_deg = worst.cmd_deg = worst.angle
        worst.law.reset(0.0, 0.0)
        worst.law.integrate = True
        self.active = worst.joint
        self.trims += 1


    def _next_retract(self, t_s: float, done: int | None) -> None:
        order = [j for j in range(N_JOINTS, 0, -1) if done is None or j < done]
        for j in order:
            jc = self.joints[j - 1]
            if jc.phase is not JointPhase.STOWED and jc.phase is not JointPhase.IDLE:
                jc.phase = JointPhase.RETRACT
                jc.t_phase = t_s
                jc.pid.reset()
                self.active = j
                return
        self.active = None
        self.phase = Phase.RETRACTED
        self._emit(t_s, "retracted", None, "all joints retracted")
