"""The software plant: the whole shield against a virtual patient, stepped at 5 ms (§3).

``ShieldPlant.step(cmd)`` applies one command frame for one sample period and returns the
sensor frame the board would report. It never sleeps: batch runs go as fast as the CPU allows;
:mod:`device.sim.pacing` paces it at real time for the service. Deterministic for a seed.
"""

from __future__ import annotations

import dataclasses
import math
import random
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from device.frames import (
    JOINT_SENSORS,
    N_JOINTS,
    CommandFrame,
    SensorFrame,
    Status,
)
from device.geometry import (
    JOINT_RANGE_DEG,
    KINEMATIC_LINEAR,
    LEVER_MM,
    STROKE_MM,
    stroke_to_angle_deg,
)
from device.sim.patients import VirtualPatient
from device.sim.pneumatics import (
    SUPPLY_NOMINAL_KPA,
    V_FLOW_MAX_MM_S,
    VALVE_TAU_S,
    Cylinder,
    valve_opening,
)
from device.sim.sensors import SensorBank, SensorModel
from device.sim.tissue import Tissue

DT_S = 0.005
LIFT_TIME_S = 3.0  #: the shield's lift from stowed to raised (a timed, interlocked motion)

# Constants of the inlined hot path in ShieldPlant.step (computed as device.geometry does).
_LIN = KINEMATIC_LINEAR
_QUAD = 1.0 - KINEMATIC_LINEAR
_QUAD2 = 2.0 * (1.0 - KINEMATIC_LINEAR)
_DEG2RAD = math.pi / 180.0  # exactly the factor math.radians multiplies by
_POPCOUNT = tuple(bin(m).count("1") for m in range(16))  #: open solenoids per 4-bit mask
_OPEN_FLAGS = tuple(tuple(bool(m >> j & 1) for j in range(N_JOINTS)) for m in range(16))
# IntFlag arithmetic costs ~1 µs a step; the frame carries a plain int anyway
_LIFT_DOWN = int(Status.LIFT_DOWN)
_LIFT_UP = int(Status.LIFT_UP)
_LIFT_MOVING = int(Status.LIFT_MOVING)
_ESTOP = int(Status.ESTOP)
#: a keel's sensors as (sensor index, its tissue, contact angle in rad)
_KeelSensors = tuple[tuple[int, Tissue, float], ...]


def _fast_frame_constructor() -> Callable[..., SensorFrame]:
    """``SensorFrame(raw, force_n, position_mm, angle_deg, supply_kpa, board_time_us, status,
    faults, cmd_seq)``, about 0.6 µs faster — a twentieth of a plant step.

    A frozen dataclass's ``__init__`` sets each field through ``object.__setattr__``, which
    looks the name up every time; this sets the slots through their descriptors, giving the
    same frozen object (tests/device/test_plant.py compares the two). If SensorFrame ever gains
    a ``__post_init__`` or loses its slots, the class itself is used.
    """
    names = [f.name for f in dataclasses.fields(SensorFrame)]
    if hasattr(SensorFrame, "__post_init__") or tuple(names) != SensorFrame.__slots__:
        return SensorFrame
    new = object.__new__
    s_raw, s_force, s_pos, s_ang, s_sup, s_time, s_status, s_faults, s_seq = (
        getattr(SensorFrame, n).__set__ for n in names
    )

    def make(raw: tuple[int, ...], force_n: tuple[float, ...], position_mm: tuple[float, ...],
             angle_deg: tuple[float, ...], supply_kpa: float, board_time_us: int, status: int,
             faults: int, cmd_seq: int) -> SensorFrame:
        frame: SensorFrame = new(SensorFrame)
        s_raw(frame, raw)
        s_force(frame, force_n)
        s_pos(frame, position_mm)
        s_ang(frame, angle_deg)
        s_sup(frame, supply_kpa)
        s_time(frame, board_time_us)
        s_status(frame, status)
        s_faults(frame, faults)
        s_seq(frame, cmd_seq)
        return frame

    return make


_sensor_frame = _fast_frame_constructor()


@dataclass(frozen=True, slots=True)
class PlantConfig:
    """Everything about the simulated world that is not the patient."""

    dt_s: float = DT_S
    substeps: int = 1
    seed: int = 0
    sensors: SensorModel = field(default_factory=SensorModel)
    supply_kpa: float = SUPPLY_NOMINAL_KPA
    tissue_scale: float = 1.0  #: multiplies every patient's tissue stiffness (robustness sweeps)
    breathing_scale: float = 1.0
    start_raised: bool = False


def noise_generator(seed: int) -> np.random.Generator:
    """The sensor-noise generator of a plant seeded with ``seed`` (any int, negative too)."""
    return np.random.default_rng([seed & 0xFFFF_FFFF_FFFF_FFFF, 0x5E45])


class ShieldPlant:
    """Valve, four cylinders, keels, seven sensors and the patient's tissue.

    ``cylinders``, ``tissues`` and the patient's contact angles and breathing are bound into
    the stepping loop at construction: change their state freely, but do not replace them.
    """

    def __init__(self, patient: VirtualPatient, config: PlantConfig | None = None) -> None:
        self.patient = patient
        self.config = cfg = config or PlantConfig()
        self.rng = random.Random(cfg.seed)
        self.t_s = 0.0
        self._h = cfg.dt_s / max(cfg.substeps, 1)
        self.cylinders = [Cylinder() for _ in range(N_JOINTS)]
        self.tissues = [
            Tissue(patient.stiffness_scale[j] * cfg.tissue_scale, self._h)
            for j, sensors in enumerate(JOINT_SENSORS)
            for _ in sensors
        ]
        # the measurement noise has its own numpy stream, seeded from the plant's seed
        self.sensors = SensorBank(cfg.sensors, self.rng, noise_rng=noise_generator(cfg.seed))
        self.supply_kpa = cfg.supply_kpa
        self.spool = 0.0
        self.lift_pos = 1.0 if cfg.start_raised else 0.0  # 0 stowed … 1 raised
        self.lift_cmd = 0
        self.estop = False
        self.last_seq = 0
        self.true_force_n = [0.0] * len(self.tissues)
        # body surface offsets (mm at the contact) from shifts of the patient
        self.shift_mm = [0.0] * N_JOINTS
        self._phase = [self.rng.uniform(0.0, 2.0 * math.pi) for _ in range(N_JOINTS)]
        # per sensor: (joint index, contact angle in rad)
        self._contact_rad: list[tuple[int, float]] = []
        for j, sensors in enumerate(JOINT_SENSORS):
            for k, _ in enumerate(sensors):
                asym = patient.asymmetry_deg[j] if (k == 1 and j < 3) else 0.0
                self._contact_rad.append((j, math.radians(patient.contact_deg[j] + asym)))
        self._spool_a = math.exp(-cfg.dt_s / VALVE_TAU_S)
        self._substeps = max(cfg.substeps, 1)
        # breathing at the body surface: amplitude (mm) and angular frequency (rad/s)
        self._breath_amp = cfg.breathing_scale * patient.breathing_mm
        self._breath_w = 2.0 * math.pi * patient.breathing_hz
        # Per keel, what the hot loop of step() needs, bundled once: joint index, cylinder,
        # lever (mm), range (deg), breathing phase and its sensors as (index, tissue, contact
        # angle in rad). Iterating these tuples is much cheaper than indexing parallel lists.
        self._keels: list[tuple[int, Cylinder, float, float, float, _KeelSensors]] = []
        for j, sensors in enumerate(JOINT_SENSORS):
            keel_sensors = tuple((i, self.tissues[i], self._contact_rad[i][1]) for i in sensors)
            self._keels.append((j, self.cylinders[j], LEVER_MM[j], JOINT_RANGE_DEG[j],
                                self._phase[j], keel_sensors))
        #: each joint's stroke (mm) and angle (deg) at the end of the last step, for the frame
        self._stroke_mm = [c.stroke_mm for c in self.cylinders]
        self._angle_deg = [stroke_to_angle_deg(j + 1, s) for j, s in enumerate(self._stroke_mm)]

    # -- faults and events ----------------------------------------------------------------
    def inject_sensor_fault(self, sensor: int, fault: str | None) -> None:
        """Sensor 0…6: 'dropout', 'stuck', 'nan', 'out_of_range' or None to clear."""
        self.sensors.inject(sensor, fault)

    def set_leak(self, joint: int, tau_s: float) -> None:
        """Make joint 1…4's locked cylinder leak with time constant ``tau_s``."""
        self.cylinders[joint - 1].leak_tau_s = tau_s

    def shift(self, joint: int, mm: float) -> None:
        """The patient moves: the body surface at joint 1…4 comes ``mm`` closer (negative: away)."""
        self.shift_mm[joint - 1] += mm

    # -- stepping --------------------------------------------------------------------------
    def indentation_mm(self, sensor: int, stroke_mm: float, t_s: float) -> float:
        """Indentation (mm) under a sensor at a stroke and time, breathing and shifts included."""
        j, contact = self._contact_rad[sensor]
        theta = math.radians(stroke_to_angle_deg(j + 1, stroke_mm))
        p = self.patient
        breath = self.config.breathing_scale * p.breathing_mm * math.sin(
            2.0 * math.pi * p.breathing_hz * t_s + self._phase[j]
        )
        return LEVER_MM[j] * (theta - contact) + breath + self.shift_mm[j]

    def step(self, cmd: CommandFrame) -> SensorFrame:
        """Apply ``cmd`` for one period and return the board's sensor frame."""
        # Hot path (one call per 5 ms sample of every batch run): the keel kinematics of
        # device.geometry are inlined (same expressions, so the same floats: each joint's angle
        # is computed once per stroke and reused for the frame), locals replace attribute
        # look-ups, and joints out of contact skip the tissue's load preview.
        if cmd.estop:
            self.estop = True
        if self.estop:
            # E-STOP on the board releases force (DESIGN.md §5): every cylinder to the valve,
            # the valve fully toward retraction — never a locked, pressing shield
            mask, u_cmd = 0xF, -1.0
        else:
            mask, u_cmd = cmd.solenoid_mask & 0xF, valve_opening(cmd.valve_v)
        self.spool = u_cmd + (self.spool - u_cmd) * self._spool_a
        open_flags = _OPEN_FLAGS[mask]
        n_open = _POPCOUNT[mask]
        supply = self.supply_kpa
        v_flow = 0.0
        if n_open:
            p_supply = supply if supply > 0.0 else 0.0
            v_flow = self.spool * V_FLOW_MAX_MM_S * math.sqrt(p_supply / SUPPLY_NOMINAL_KPA)
            v_flow /= n_open
        h = self._h
        breath_amp = self._breath_amp
        w = self._breath_w
        true_f = self.true_force_n
        shift = self.shift_mm
        angles = self._angle_deg
        strokes = self._stroke_mm
        sin = math.sin
        for _ in range(self._substeps):
            self.t_s += h
            t = self.t_s
            for j, cyl, lever, rng_deg, phase, keel_sensors in self._keels:
                # body surface motion at this keel (mm): breathing plus any shift
                surf = breath_amp * sin(w * t + phase) + shift[j]
                # stroke → angle, as geometry.stroke_to_angle_deg (u clipped to 0…1)
                s0 = cyl.stroke_mm
                u = s0 / STROKE_MM
                u = 0.0 if u < 0.0 else (1.0 if u > 1.0 else u)
                angle = rng_deg * (_LIN * u + _QUAD * u * u)
                theta = angle * _DEG2RAD
                open_ = open_flags[j]
                if not open_ and cyl.velocity_mm_s == 0.0 and cyl.force_p_n != 0.0:
                    # locked and held by stiction (most of a hold): the last sample's tissue
                    # forces tell the load well enough to know it stays held (the margin is
                    # far above what breathing changes in 5 ms); skip the full step
                    prev = 0.0
                    for _i, tis, _c in keel_sensors:
                        prev += tis.force_n
                    lever_j = lever * (rng_deg * (_LIN + _QUAD2 * u) / STROKE_MM * _DEG2RAD)
                    if cyl.hold_stuck(h, prev * lever_j):
                        angles[j] = angle
                        strokes[j] = s0
                        for i, tis, contact in keel_sensors:
                            d = lever * (theta - contact) + surf
                            true_f[i] = tis.step(d) if (d > 0.0 or tis.f_el > 0.0) else 0.0
                        continue
                # the tissue's load on the cylinder and its stiffness, through the lever
                load = 0.0
                k_load = 0.0
                lever_j = 0.0  # lever · dθ/ds, computed on first contact
                for _i, tis, contact in keel_sensors:
                    d = lever * (theta - contact) + surf
                    if d > 0.0:
                        if lever_j == 0.0:  # geometry.dangle_dstroke_rad_per_mm, inlined
                            lever_j = lever * (rng_deg * (_LIN + _QUAD2 * u) / STROKE_MM * _DEG2RAD)
                        f, k = tis.preview(d)  # force_at(d), tangent_n_per_mm(d)
                        load += f * lever_j
                        k_load += k * lever_j * lever_j
                if open_ or load > 0.0 or cyl.velocity_mm_s != 0.0 or cyl.force_p_n != 0.0:
                    cyl.step(h, v_flow if open_ else 0.0, load, k_load, supply, open_)
                    if cyl.stroke_mm != s0:
                        u = cyl.stroke_mm / STROKE_MM
                        u = 0.0 if u < 0.0 else (1.0 if u > 1.0 else u)
                        angle = rng_deg * (_LIN * u + _QUAD * u * u)
                        theta = angle * _DEG2RAD
                angles[j] = angle
                strokes[j] = cyl.stroke_mm
                for i, tis, contact in keel_sensors:
                    d = lever * (theta - contact) + surf
                    # a tissue at rest out of contact stays at zero: skip its update
                    true_f[i] = tis.step(d) if (d > 0.0 or tis.f_el > 0.0 or tis.force_n) else 0.0
        # the lift: a timed motion between stowed (0) and raised (1)
        lift = self.lift_cmd = 0 if self.estop else cmd.lift
        if lift:
            pos = self.lift_pos + lift * self.config.dt_s / LIFT_TIME_S
            self.lift_pos = min(max(pos, 0.0), 1.0)
        self.last_seq = cmd.seq
        raw, force = self.sensors.read(true_f)
        status = 0
        lift_pos = self.lift_pos
        if lift_pos <= 0.0:
            status = _LIFT_DOWN
        elif lift_pos >= 1.0:
            status = _LIFT_UP
        if self.lift_cmd and 0.0 < lift_pos < 1.0:
            status |= _LIFT_MOVING
        if self.estop:
            status |= _ESTOP
        return _sensor_frame(
            raw,
            force,
            tuple(strokes),
            tuple(angles),
            supply,
            round(self.t_s * 1e6),
            status,
            0,
            cmd.seq,
        )

    def joint_true_force_n(self, joint: int) -> float:
        """True contact force (N) fed back for joint 1…4: the minimum of its sensor pair."""
        idx = JOINT_SENSORS[joint - 1]
        return min(self.true_force_n[i] for i in idx)

    @property
    def max_stroke_mm(self) -> float:
        """Cylinder stroke (mm)."""
        return STROKE_MM
