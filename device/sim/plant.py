"""The software plant: the whole shield against a virtual patient, stepped at 5 ms (§3).

``ShieldPlant.step(cmd)`` applies one command frame for one sample period and returns the
sensor frame the board would report. It never sleeps: batch runs go as fast as the CPU allows;
:mod:`device.sim.pacing` paces it at real time for the service. Deterministic for a seed.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

from device.frames import (
    JOINT_SENSORS,
    N_JOINTS,
    CommandFrame,
    SensorFrame,
    Status,
)
from device.geometry import (
    LEVER_MM,
    STROKE_MM,
    dangle_dstroke_rad_per_mm,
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


@dataclass(frozen=True, slots=True)
class PlantConfig:
    """Everything about the simulated world that is not the patient."""

    dt_s: float = DT_S
    substeps: int = 1
    seed: int = 0
    sensors: SensorModel = SensorModel()
    supply_kpa: float = SUPPLY_NOMINAL_KPA
    tissue_scale: float = 1.0  #: multiplies every patient's tissue stiffness (robustness sweeps)
    breathing_scale: float = 1.0
    start_raised: bool = False


class ShieldPlant:
    """Valve, four cylinders, keels, seven sensors and the patient's tissue."""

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
        self.sensors = SensorBank(cfg.sensors, self.rng)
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
        cfg = self.config
        if cmd.estop:
            self.estop = True
        mask = 0 if self.estop else cmd.solenoid_mask
        u_cmd = 0.0 if self.estop else valve_opening(cmd.valve_v)
        a = self._spool_a
        self.spool = u_cmd + (self.spool - u_cmd) * a
        n_open = bin(mask & 0xF).count("1")
        supply = self.supply_kpa
        v_flow = 0.0
        if n_open:
            v_flow = self.spool * V_FLOW_MAX_MM_S * math.sqrt(max(supply, 0.0) / SUPPLY_NOMINAL_KPA)
            v_flow /= n_open
        h = self._h
        p = self.patient
        breath_amp = self.config.breathing_scale * p.breathing_mm
        w = 2.0 * math.pi * p.breathing_hz
        tissues = self.tissues
        contact = self._contact_rad
        true_f = self.true_force_n
        for _ in range(max(cfg.substeps, 1)):
            self.t_s += h
            t = self.t_s
            si = 0
            for j, sensors in enumerate(JOINT_SENSORS):
                cyl = self.cylinders[j]
                lever = LEVER_MM[j]
                # body surface motion at this keel (mm): breathing plus any shift
                surf = breath_amp * math.sin(w * t + self._phase[j]) + self.shift_mm[j]
                n = len(sensors)
                theta = math.radians(stroke_to_angle_deg(j + 1, cyl.stroke_mm))
                lever_j = lever * dangle_dstroke_rad_per_mm(j + 1, cyl.stroke_mm)
                load = 0.0
                k_load = 0.0
                for k in range(n):
                    tis = tissues[si + k]
                    d = lever * (theta - contact[si + k][1]) + surf
                    if d > 0.0 or tis.f_el > 0.0:
                        load += tis.force_at(d) * lever_j
                        k_load += tis.tangent_n_per_mm(d) * lever_j * lever_j
                open_ = bool(mask >> j & 1)
                if open_ or load > 0.0 or cyl.velocity_mm_s != 0.0 or cyl.force_p_n != 0.0:
                    cyl.step(h, v_flow if open_ else 0.0, load, k_load, supply, open_)
                    theta = math.radians(stroke_to_angle_deg(j + 1, cyl.stroke_mm))
                for k in range(n):
                    tis = tissues[si + k]
                    d = lever * (theta - contact[si + k][1]) + surf
                    true_f[si + k] = tis.step(d) if (d > 0.0 or tis.f_el > 0.0 or tis.force_n) else 0.0
                si += n
        self._step_lift(cmd.lift if not self.estop else 0)
        self.last_seq = cmd.seq
        raw, force = self.sensors.read(self.true_force_n)
        status = 0
        if self.lift_pos <= 0.0:
            status |= Status.LIFT_DOWN
        elif self.lift_pos >= 1.0:
            status |= Status.LIFT_UP
        if self.lift_cmd and 0.0 < self.lift_pos < 1.0:
            status |= Status.LIFT_MOVING
        if self.estop:
            status |= Status.ESTOP
        return SensorFrame(
            raw=raw,
            force_n=force,
            position_mm=tuple(c.stroke_mm for c in self.cylinders),
            angle_deg=tuple(
                stroke_to_angle_deg(j + 1, c.stroke_mm) for j, c in enumerate(self.cylinders)
            ),
            supply_kpa=supply,
            board_time_us=round(self.t_s * 1e6),
            status=int(status),
            faults=0,
            cmd_seq=cmd.seq,
        )

    def _step_lift(self, lift: int) -> None:
        self.lift_cmd = lift
        if lift:
            self.lift_pos = min(max(self.lift_pos + lift * self.config.dt_s / LIFT_TIME_S, 0.0), 1.0)

    def joint_true_force_n(self, joint: int) -> float:
        """True contact force (N) fed back for joint 1…4: the minimum of its sensor pair."""
        idx = JOINT_SENSORS[joint - 1]
        return min(self.true_force_n[i] for i in idx)

    @property
    def max_stroke_mm(self) -> float:
        """Cylinder stroke (mm)."""
        return STROKE_MM
