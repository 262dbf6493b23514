"""Safety supervisor: the always-on rules of DESIGN.md §5, checked once per 200 Hz loop cycle.

Pure code, independent of the controller: no I/O, no threads, no clock — the loop hands in each
cycle's board frame and what it is doing, and gets back the new trips. Rules ([§5 bullet]):

* FORCE_CEILING — any sensor's force above ``ceiling_n − ceiling_margin_n`` (7.5 N) for
  ``ceiling_samples`` frames in a row (2: one noisy sample is not a press, and a press still
  rising is released before it reaches ``ceiling_n``, 8 N, never above 10 N), or a single frame
  above ``ceiling_n + ceiling_margin_n`` (8.5 N); targets are accepted only in
  ``target_min_n``–``target_max_n``, 3–6.5 N (``validate_target_force``: the tighter sensor of a
  pair runs ~1 N above the feedback) [hard force ceiling].
* FORCE_RATE — the moving joint, in contact, rises faster than ``force_rate_limit_n_s``,
  measured (F[n] − F[n−4]) / (4·dt) [rate limits on force near contact].
* APPROACH_SPEED — the moving joint bends towards the body faster than
  ``approach_speed_limit_deg_s`` (same 4-sample span) while its force is above the contact
  threshold [rate limits on approach speed near contact].
* NO_CONTACT — while fitting, the moving joint is within ``range_margin_deg`` of the end of its
  range and still feels less than the contact threshold: "patient not in position".
* STALE_DATA — ``stale_cycles`` cycles in a row without a fresh frame (none, or its
  ``board_time_us`` did not advance) [stale data].
* SENSOR_INVALID — a force NaN (never read as 0 N), a raw count outside the calibration's valid
  range, a cylinder stroke or joint angle that is NaN or beyond its travel (``POSITION_TOL_MM``,
  ``ANGLE_TOL_DEG``), or a malformed frame [NaN or out-of-range sensor values].
* SENSOR_STUCK — a raw count identical for ``stuck_cycles`` frames while the sensor is pressed
  (above the contact threshold) and its joint bends by ``stuck_motion_deg``: a keel that moves
  against the body must change the reading; a quiet, still sensor may not.
* LOOP_OVERRUN — ``overrun_streak`` late cycles in a row [missed-deadline streak].
* SUPPLY_PRESSURE — supply outside ``supply_min_kpa``…``supply_max_kpa`` or NaN, when asked.
* BOARD_DEADMAN / BOARD_ESTOP / BOARD_CEILING / BOARD_FAULT — the board's own status and fault
  bits [board deadman, E-STOP; §6 status bits].

Every trip sends the loop to the safe state: release force (vent / retract), never freeze
pressing [safe state]; ``TripAction.VENT_JOINT`` names the joint to vent first. Trips latch until
``reset()``, a person's acknowledgement [link loss]. A joint's feedback force is the minimum of
its sensors (``JOINT_SENSORS``, paper §2.1); a NaN in the pair makes it NaN, never 0 N.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum

from device.calibration import RAW_MAX_VALID, RAW_MIN_VALID
from device.frames import (
    JOINT_SENSORS,
    N_JOINTS,
    N_SENSORS,
    SENSOR_NAMES,
    Fault,
    SensorFrame,
    Status,
)
from device.geometry import (  # JOINT_RANGE_DEG re-exported: the loop passes it in CycleInput
    JOINT_RANGE_DEG,
    STROKE_MM,
)

HARD_MAX_CEILING_N = 10.0  #: no configuration may set the force ceiling above this
RATE_SPAN_SAMPLES = 4  #: force rate and approach speed are taken over this many sample periods

#: joint (1–4) of each sensor index
SENSOR_JOINT: tuple[int, ...] = tuple(
    j + 1 for s in range(N_SENSORS) for j, pair in enumerate(JOINT_SENSORS) if s in pair
)
#: each joint's feedback sensors as a pair (a single sensor pairs with itself)
_JOINT_PAIRS: tuple[tuple[int, int], ...] = tuple((p[0], p[-1]) for p in JOINT_SENSORS)
assert all(1 <= len(p) <= 2 for p in JOINT_SENSORS)
_HIST = RATE_SPAN_SAMPLES + 1  # ring length: F[n] and F[n−4]


#: the highest target must stay this far below the ceiling (N): the pair's tighter sensor runs
#: ~1 N above the feedback, and the trip comes ceiling_margin_n below the ceiling
TARGET_HEADROOM_N = 1.5
#: bounds on the rules' limits, so that no setting switches a rule off: contact against stiff
#: tissue rises at 50–150 N/s (the default limit 150); a healthy joint bends toward the body in
#: contact at up to ~22°/s and the cylinder cannot do more than ~41°/s; the supply is
#: nominally 120 kPa (the low-supply trip at 80)
MAX_FORCE_RATE_LIMIT_N_S = 500.0
MAX_APPROACH_SPEED_DEG_S = 40.0
MAX_SUPPLY_KPA = 300.0
MIN_SUPPLY_MIN_KPA = 50.0
#: a stroke reading beyond the cylinder's 0–45 mm travel by more than this is a bad reading (mm)
POSITION_TOL_MM = 0.5
#: an angle beyond the joint's 0…range by more than this is a bad reading (deg)
ANGLE_TOL_DEG = 1.0


@dataclass(frozen=True, slots=True)
class SafetyLimits:
    """The supervisor's limits (forces N, pressures kPa, speeds per s, cycles of ``dt_s``)."""

    ceiling_n: float = 8.0
    ceiling_samples: int = 2  #: consecutive frames above the trip level that make a trip
    ceiling_margin_n: float = 0.5  #: trip at ceiling − margin, so the force never passes it
    target_min_n: float = 3.0
    #: the highest target that can be held: the tighter sensor of a pair runs up to ~1 N above
    #: the pair's minimum (the feedback), and the trip comes at ceiling − margin (7.5 N)
    target_max_n: float = 6.5
    contact_threshold_n: float = 0.15
    stale_cycles: int = 3
    #: a pressed sensor's raw count unchanged for this many frames while its joint bends
    #: ``stuck_motion_deg``. Was 100 frames and 0.2° until 2026-12-16, when a bug hunt showed a
    #: P4 frozen at 1–5 N during the regulation caught only after the true force reached
    #: 9–31 N; at 20 frames and 0.05° the same cases trip with the true force at most 6.2 N.
    #: Not fewer: with a real sensor's noise nearer 1 count than the simulator's ~20, a
    #: healthy count repeats 10 frames in a row often enough to trip some fits, 20 not; and
    #: 0.05° is five steps of the board's angle, above the stroke pot's own noise
    stuck_cycles: int = 20
    stuck_motion_deg: float = 0.05  #: …while the joint bent at least this much
    overrun_streak: int = 5
    supply_min_kpa: float = 80.0
    supply_max_kpa: float = 140.0
    force_rate_limit_n_s: float = 150.0
    approach_speed_limit_deg_s: float = 30.0
    range_margin_deg: float = 0.3
    dt_s: float = 0.005

    def __post_init__(self) -> None:
        """Refuse limits that would make the supervisor unsafe or meaningless."""
        c, lo, hi = self.ceiling_n, self.target_min_n, self.target_max_n
        hard = HARD_MAX_CEILING_N
        _require(
            0.0 < c <= hard, f"force ceiling must be above 0 and at most {hard:g} N, got {c:g} N"
        )
        _require(0.0 < lo < hi <= c, f"target range {lo:g}–{hi:g} N must lie within 0–{c:g} N")
        head = TARGET_HEADROOM_N
        _require(
            hi <= c - head + 1e-9,
            f"the highest target ({hi:g} N) must stay {head:g} N below the force ceiling "
            f"({c:g} N): the tighter sensor of a pair runs up to ~1 N above the feedback and the "
            f"supervisor trips {self.ceiling_margin_n:g} N below the ceiling. Set target_max_n to "
            f"at most {c - head:g} N, or the ceiling to at least {hi + head:g} N, in the same "
            "change",
        )
        m = self.ceiling_margin_n
        _require(0.0 <= m <= 2.0, f"ceiling margin must be within 0–2 N, got {m:g} N")
        _require(self.ceiling_samples >= 1, "ceiling_samples must be at least 1")
        thr = self.contact_threshold_n
        _require(0.0 < thr < lo, f"contact threshold must be in 0–{lo:g} N, got {thr:g} N")
        for name in ("stale_cycles", "stuck_cycles", "overrun_streak"):
            _require(getattr(self, name) >= 1, f"{name} must be at least 1")
        s_lo, s_hi = self.supply_min_kpa, self.supply_max_kpa
        _require(0.0 <= s_lo < s_hi, f"supply range {s_lo:g}–{s_hi:g} kPa is empty")
        _require(s_lo >= MIN_SUPPLY_MIN_KPA,
                 f"supply_min_kpa must be at least {MIN_SUPPLY_MIN_KPA:g} kPa, got {s_lo:g}")
        for name in ("force_rate_limit_n_s", "approach_speed_limit_deg_s", "dt_s"):
            _require(getattr(self, name) > 0.0, f"{name} must be positive")
        # upper bounds, so that no setting switches a rule off (1e300 N/s would)
        for name, top, unit in (("force_rate_limit_n_s", MAX_FORCE_RATE_LIMIT_N_S, "N/s"),
                                ("approach_speed_limit_deg_s", MAX_APPROACH_SPEED_DEG_S, "°/s"),
                                ("supply_max_kpa", MAX_SUPPLY_KPA, "kPa")):
            value = getattr(self, name)
            _require(value <= top, f"{name} must be at most {top:g} {unit}, got {value:g}")
        _require(self.range_margin_deg >= 0.0, "range_margin_deg must be ≥ 0")


def _require(ok: bool, message: str) -> None:
    """Raise ValueError(message) unless ``ok``."""
    if not ok:
        raise ValueError(message)


DEFAULT_LIMITS = SafetyLimits()


def validate_target_force(force_n: float, limits: SafetyLimits = DEFAULT_LIMITS) -> float:
    """Return ``force_n`` if it is a target the caregiver may choose, else raise ValueError."""
    lo, hi = limits.target_min_n, limits.target_max_n
    value = float(force_n)
    if not math.isfinite(value):
        raise ValueError(f"target force must be a number between {lo:g} and {hi:g} N, got {value}")
    if not lo <= value <= hi:
        raise ValueError(f"target force must be between {lo:g} and {hi:g} N, got {value:g} N")
    return value


class TripCode(StrEnum):
    """Why the supervisor tripped."""

    FORCE_CEILING = "FORCE_CEILING"
    STALE_DATA = "STALE_DATA"
    SENSOR_INVALID = "SENSOR_INVALID"
    SENSOR_STUCK = "SENSOR_STUCK"
    LOOP_OVERRUN = "LOOP_OVERRUN"
    SUPPLY_PRESSURE = "SUPPLY_PRESSURE"
    FORCE_RATE = "FORCE_RATE"
    APPROACH_SPEED = "APPROACH_SPEED"
    NO_CONTACT = "NO_CONTACT"
    BOARD_DEADMAN = "BOARD_DEADMAN"
    BOARD_ESTOP = "BOARD_ESTOP"
    BOARD_CEILING = "BOARD_CEILING"
    BOARD_FAULT = "BOARD_FAULT"


class TripAction(StrEnum):
    """What the trip asks for: always the safe state; VENT_JOINT names ``Trip.joint`` to vent
    first (the batch simulator's sequencer does; the service's safe state vents all four at
    once, docs/SAFETY.md)."""

    VENT_JOINT = "VENT_JOINT"
    SAFE_STATE = "SAFE_STATE"


@dataclass(frozen=True, slots=True)
class Trip:
    """One latched safety trip, with a message for the caregiver."""

    code: TripCode
    joint: int | None
    sensor: int | None
    message: str
    action: TripAction


@dataclass(slots=True)
class CycleInput:
    """What the supervisor sees in one loop cycle.

    ``frame`` None when no frame arrived; ``late`` the loop missed this cycle's deadline;
    ``moving_joint`` 1–4, the joint whose solenoid is open and driven (None: all locked);
    ``fitting`` the sequencer is fitting; ``supply_check`` the supply pressure must be in range.
    """

    frame: SensorFrame | None
    late: bool = False
    moving_joint: int | None = None
    fitting: bool = False
    joint_range_deg: tuple[float, ...] = JOINT_RANGE_DEG
    supply_check: bool = True


_BOARD_FAULT_NAMES = {
    Fault.SUPPLY: "air supply fault",
    Fault.WATCHDOG: "the control box restarted",
    Fault.OVERRUN: "the control box fell behind",
}
_SENSOR_FAULT_MASK = (1 << N_SENSORS) - 1  # Fault bits 0–6: one per sensor
# plain ints: IntFlag arithmetic costs microseconds a cycle in the 200 Hz loop
_ESTOP, _DEADMAN, _CEILING = int(Status.ESTOP), int(Status.DEADMAN), int(Status.CEILING)
_KNOWN_FAULT_MASK = int(_SENSOR_FAULT_MASK | Fault.SUPPLY | Fault.WATCHDOG | Fault.OVERRUN)

# Caregiver messages, what happened then what to do; _trip() fills {joint}, {sensor}, {lim} and
# {vent} ("the shield is releasing…"), {again} ("reset…; call service if it happens again").
_MSG_OVERRUN = (
    "The control computer fell behind its timing {lim.overrun_streak} times. {vent} {again}"
)
_MSG_STALE = (
    "The control box stopped sending readings. {vent} Check its cable and power, then reset."
)
_MSG_MALFORMED = "The control box sent an incomplete reading. {vent} {again}"
_MSG_SUPPLY = (
    "Air supply pressure {reading}, outside {lim.supply_min_kpa:g}–{lim.supply_max_kpa:g} kPa. "
    "{vent} Check the air pump and hoses, then reset."
)
_MSG_ESTOP = "The emergency stop is on. Make sure the patient is safe, then reset to continue."
_MSG_DEADMAN = "The control box lost contact with the computer and made itself safe. {again}"
_MSG_BOARD_CEILING = "The control box measured too much force and released the shield. {check}"
_MSG_BOARD_SENSOR = "The control box reports a fault on {sensor}. {vent} {again}"
_MSG_BOARD_FAULT = "The control box reports: {faults}. {vent} {again}"
_MSG_INVALID = "{sensor} gives no valid reading{why}. {vent} Check its connection, then reset."
_MSG_BAD_ANGLE = "The position or angle reading of joint {joint} is invalid. {vent} {again}"
_MSG_CEILING = (
    "Joint {joint} pressed too hard ({value:.1f} N, close to the {lim.ceiling_n:g} N limit). "
    "{vent} {check}"
)
_MSG_STUCK = "{sensor} shows a frozen reading while the joint moves. {vent} {again}"
_MSG_RATE = "Force on joint {joint} rose too fast ({value:.0f} N/s). {vent} {check}"
_MSG_SPEED = (
    "Joint {joint} moved too fast while touching the patient ({value:.0f} °/s). {vent} {check}"
)
_MSG_NO_CONTACT = (
    "Joint {joint} reached the end of its range without touching the patient: the patient is "
    "not in position. {vent} Reposition the patient, reset, then start the fit again."
)
_FILL = {
    "vent": "The shield is releasing its pressure.",
    "again": "Reset to continue; call service if it happens again.",
    "check": "Check the patient's position and comfort, then reset.",
}


class SafetySupervisor:
    """Checks every cycle against the limits; trips latch until ``reset()``. O(1) per cycle."""

    def __init__(self, limits: SafetyLimits = DEFAULT_LIMITS) -> None:
        self.limits = limits
        self._latched: list[Trip] = []
        self._keys: set[tuple[TripCode, int | None]] = set()
        self._last_time_us: int | None = None  # survives reset: a frozen clock stays stale
        self._clear_counters()

    def _clear_counters(self) -> None:
        self._stale = 0
        self._late = 0
        self._last_raw: list[int] = [-1] * N_SENSORS
        self._over_ceiling: list[int] = [0] * N_SENSORS
        self._same_raw = [0] * N_SENSORS  # fresh frames in a row with this raw while moving
        self._stuck_angle = [0.0] * N_SENSORS  # the joint's angle when that run began
        self._f_hist = [[math.nan] * _HIST for _ in range(N_JOINTS)]
        self._a_hist = [[math.nan] * _HIST for _ in range(N_JOINTS)]
        self._hist_pos = 0
        self._hist_len = 0

    @property
    def latched(self) -> tuple[Trip, ...]:
        """Every trip since the last reset, oldest first."""
        return tuple(self._latched)

    @property
    def tripped(self) -> bool:
        """True while any trip is latched."""
        return bool(self._latched)

    def reset(self) -> None:
        """A person acknowledged the fault: clear the latch and every counter and history."""
        self._latched.clear()
        self._keys.clear()
        self._clear_counters()

    def _trip(
        self,
        out: list[Trip],
        code: TripCode,
        joint: int | None,
        sensor: int | None,
        template: str,
        **values: object,
    ) -> None:
        """Latch and report a trip unless the same code+joint is latched already."""
        key = (code, joint)
        if key in self._keys:
            return
        label = "" if sensor is None else f"Pressure sensor {SENSOR_NAMES[sensor]} (joint {joint})"
        message = template.format(joint=joint, sensor=label, lim=self.limits, **_FILL, **values)
        action = TripAction.SAFE_STATE if joint is None else TripAction.VENT_JOINT
        trip = Trip(code, joint, sensor, message, action)
        self._keys.add(key)
        self._latched.append(trip)
        out.append(trip)

    def check(self, inp: CycleInput) -> list[Trip]:
        """Run every rule on this cycle; return the trips that are new (not yet latched)."""
        lim = self.limits
        out: list[Trip] = []
        moving = inp.moving_joint
        if moving is not None and not 1 <= moving <= N_JOINTS:
            raise ValueError(f"moving_joint must be 1–{N_JOINTS} or None, got {moving}")

        self._late = self._late + 1 if inp.late else 0
        if self._late >= lim.overrun_streak:
            self._trip(out, TripCode.LOOP_OVERRUN, None, None, _MSG_OVERRUN)

        frame = inp.frame
        fresh = frame is not None and (
            self._last_time_us is None or frame.board_time_us > self._last_time_us
        )
        if frame is not None:
            self._last_time_us = frame.board_time_us  # a clock that wraps is stale only once
        self._stale = 0 if fresh else self._stale + 1
        if self._stale >= lim.stale_cycles:
            self._trip(out, TripCode.STALE_DATA, None, None, _MSG_STALE)
        if frame is None or not fresh:
            return out
        if (
            len(frame.raw) != N_SENSORS
            or len(frame.force_n) != N_SENSORS
            or len(frame.angle_deg) != N_JOINTS
            or len(frame.position_mm) != N_JOINTS
        ):
            self._trip(out, TripCode.SENSOR_INVALID, None, None, _MSG_MALFORMED)
            return out
        for j, stroke in enumerate(frame.position_mm):
            # the inner loop runs on this stroke: a NaN, or one beyond the cylinder's travel (a
            # glitching encoder reading −50 mm while the piston is elsewhere), would have
            # it drive the valve to an end — and only the force ceiling would stop it, late
            if not (-POSITION_TOL_MM <= stroke <= STROKE_MM + POSITION_TOL_MM):
                self._trip(out, TripCode.SENSOR_INVALID, j + 1, None, _MSG_BAD_ANGLE)
        self._check_board(out, frame)
        self._check_sensors(out, frame, moving)
        self._check_joints(out, frame, inp)
        supply = frame.supply_kpa
        if inp.supply_check and not lim.supply_min_kpa <= supply <= lim.supply_max_kpa:
            reading = f"is {supply:.0f} kPa" if math.isfinite(supply) else "cannot be read"
            self._trip(out, TripCode.SUPPLY_PRESSURE, None, None, _MSG_SUPPLY, reading=reading)
        return out

    def _check_board(self, out: list[Trip], frame: SensorFrame) -> None:
        """The board's own status and fault bits."""
        status, faults = frame.status, frame.faults
        if status & _ESTOP:
            self._trip(out, TripCode.BOARD_ESTOP, None, None, _MSG_ESTOP)
        if status & _DEADMAN:
            self._trip(out, TripCode.BOARD_DEADMAN, None, None, _MSG_DEADMAN)
        if status & _CEILING:
            self._trip(out, TripCode.BOARD_CEILING, None, None, _MSG_BOARD_CEILING)
        if not faults:
            return
        for s in range(N_SENSORS):
            if faults & (1 << s):
                self._trip(out, TripCode.BOARD_FAULT, SENSOR_JOINT[s], s, _MSG_BOARD_SENSOR)
        board = [text for bit, text in _BOARD_FAULT_NAMES.items() if faults & bit]
        unknown = faults & ~_KNOWN_FAULT_MASK
        if unknown:
            board.append(f"unknown fault 0x{unknown:04X}")
        if board:
            faults_text = ", ".join(board)
            self._trip(out, TripCode.BOARD_FAULT, None, None, _MSG_BOARD_FAULT, faults=faults_text)

    def _check_sensors(self, out: list[Trip], frame: SensorFrame, moving: int | None) -> None:
        """Per sensor: invalid value, force ceiling, stuck raw count."""
        lim = self.limits
        # trip early enough that the force is released before it reaches the ceiling: a press
        # takes two frames to confirm plus the valve's reaction, while it may still be rising
        ceiling = lim.ceiling_n - lim.ceiling_margin_n
        stuck = lim.stuck_cycles
        last_raw, same_raw, stuck_angle = self._last_raw, self._same_raw, self._stuck_angle
        over = self._over_ceiling
        forces = frame.force_n
        isfinite = math.isfinite
        for s, raw in enumerate(frame.raw):
            f = forces[s]
            joint = SENSOR_JOINT[s]
            if not (isfinite(f) and RAW_MIN_VALID <= raw < RAW_MAX_VALID):
                why = " (beyond its range: possibly too much force)" if raw >= RAW_MAX_VALID else ""
                self._trip(out, TripCode.SENSOR_INVALID, joint, s, _MSG_INVALID, why=why)
            elif f > ceiling:
                # one sample above the ceiling can be sensor noise (0.1–0.5 N rms); a press
                # lasts: ``ceiling_samples`` frames in a row (10 ms at 200 Hz by default)
                over[s] += 1
                # …but one sample above the ceiling itself by the margin is no noise at all
                if over[s] >= lim.ceiling_samples or f > lim.ceiling_n + lim.ceiling_margin_n:
                    self._trip(out, TripCode.FORCE_CEILING, joint, s, _MSG_CEILING, value=f)
            else:
                over[s] = 0
            # a quiet sensor may repeat its count while nothing changes; a stuck one repeats it
            # while its keel moves against the body: count frames with the same raw value and
            # trip once the joint has also bent by ``stuck_motion_deg`` meanwhile
            if joint == moving and isfinite(f) and f > lim.contact_threshold_n:
                angle = frame.angle_deg[joint - 1]
                if raw == last_raw[s] and same_raw[s]:
                    same_raw[s] += 1
                else:
                    same_raw[s] = 1
                    stuck_angle[s] = angle
                # (the board's angle comes in 0.01° steps: compare with a little slack)
                bent = abs(angle - stuck_angle[s]) >= lim.stuck_motion_deg - 1e-9
                if same_raw[s] >= stuck and bent:
                    self._trip(out, TripCode.SENSOR_STUCK, joint, s, _MSG_STUCK)
            else:
                same_raw[s] = 0
            last_raw[s] = raw

    def _check_joints(self, out: list[Trip], frame: SensorFrame, inp: CycleInput) -> None:
        """Per joint feedback force history; force rate, approach speed, no contact."""
        lim = self.limits
        forces, angles = frame.force_n, frame.angle_deg
        pos = self._hist_pos
        back = (pos + 1) % _HIST  # slot of sample n−4 once the ring is full
        f_hist, a_hist = self._f_hist, self._a_hist
        for j, (s0, s1) in enumerate(_JOINT_PAIRS):
            f0, f1 = forces[s0], forces[s1]
            # min() would hide a NaN behind its partner: any NaN makes the feedback NaN
            f = math.nan if f0 != f0 or f1 != f1 else (f0 if f0 < f1 else f1)
            f_hist[j][pos] = f
            a_hist[j][pos] = angles[j]
            if not (-ANGLE_TOL_DEG <= angles[j] <= inp.joint_range_deg[j] + ANGLE_TOL_DEG):
                # NaN fails the comparison too
                self._trip(out, TripCode.SENSOR_INVALID, j + 1, None, _MSG_BAD_ANGLE)
        self._hist_pos = back
        self._hist_len = min(self._hist_len + 1, _HIST)

        moving = inp.moving_joint
        if moving is None:
            return
        j = moving - 1
        f = f_hist[j][pos]
        angle = angles[j]
        in_contact = f > lim.contact_threshold_n
        if in_contact and self._hist_len == _HIST:
            span_s = RATE_SPAN_SAMPLES * lim.dt_s
            rate = (f - f_hist[j][back]) / span_s
            if rate > lim.force_rate_limit_n_s:
                self._trip(out, TripCode.FORCE_RATE, moving, None, _MSG_RATE, value=rate)
            speed = (angle - a_hist[j][back]) / span_s
            if speed > lim.approach_speed_limit_deg_s:
                self._trip(out, TripCode.APPROACH_SPEED, moving, None, _MSG_SPEED, value=speed)
        if (
            inp.fitting
            and f < lim.contact_threshold_n
            and angle >= inp.joint_range_deg[j] - lim.range_margin_deg
        ):
            self._trip(out, TripCode.NO_CONTACT, moving, None, _MSG_NO_CONTACT)
