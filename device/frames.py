"""The two frames that cross the board seam: what the board reports and what the host commands.

Sensor order everywhere (index → sensor): 0 P1,1  1 P1,2  2 P2,1  3 P2,2  4 P3,1  5 P3,2  6 P4.
Joints are numbered 1 (bottom) … 4 (top); joint j's solenoid is bit j-1 of the mask.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntFlag

N_SENSORS = 7
N_JOINTS = 4
SENSOR_NAMES = ("P1,1", "P1,2", "P2,1", "P2,2", "P3,1", "P3,2", "P4")
#: sensor indices whose minimum is each joint's force feedback (paper §2.1)
JOINT_SENSORS: tuple[tuple[int, ...], ...] = ((0, 1), (2, 3), (4, 5), (6,))

VALVE_CENTRE_V = 5.0  #: proportional valve closed centre (MPYE 0–10 V)
VALVE_MIN_V = 0.0
VALVE_MAX_V = 10.0


class Status(IntFlag):
    """Board status bits (sensor frame)."""

    LIFT_DOWN = 0x0001  #: shield fully lowered into the bed
    LIFT_UP = 0x0002  #: shield fully raised
    LIFT_MOVING = 0x0004
    DEADMAN = 0x0008  #: no valid command within the deadman time: board is in its safe state
    ESTOP = 0x0010  #: E-STOP latched on the board
    CEILING = 0x0020  #: board-side force ceiling tripped (latched)
    HATCH_OPEN = 0x0040  #: bed hip hatch input reads open (where wired)


class Fault(IntFlag):
    """Board fault bits (sensor frame): bits 0–6 are one per sensor, then board-level faults."""

    SENSOR_0 = 0x0001
    SENSOR_1 = 0x0002
    SENSOR_2 = 0x0004
    SENSOR_3 = 0x0008
    SENSOR_4 = 0x0010
    SENSOR_5 = 0x0020
    SENSOR_6 = 0x0040
    SUPPLY = 0x0080  #: supply pressure out of range
    WATCHDOG = 0x0100  #: the board restarted from its watchdog
    OVERRUN = 0x0200  #: the board's own cycle overran


@dataclass(frozen=True, slots=True)
class SensorFrame:
    """One board report (200 Hz).

    ``raw`` are 12-bit ADC counts; ``force_n`` the same through the calibration (N, may be NaN
    when a sensor is out of range); ``position_mm`` cylinder strokes 0–45 mm; ``angle_deg`` joint
    bending angles; ``supply_kpa`` supply gauge pressure; ``board_time_us`` the board's own clock;
    ``cmd_seq`` the sequence number of the last command the board applied.
    """

    raw: tuple[int, ...]
    force_n: tuple[float, ...]
    position_mm: tuple[float, ...]
    angle_deg: tuple[float, ...]
    supply_kpa: float
    board_time_us: int
    status: int
    faults: int
    cmd_seq: int


@dataclass(frozen=True, slots=True)
class CommandFrame:
    """One host command (200 Hz).

    ``valve_v`` proportional valve voltage 0–10 V (5 V closed centre, above 5 V extends the open
    cylinders); ``solenoid_mask`` bit j-1 open → joint j's cylinder is connected to the valve,
    closed → locked; ``lift`` −1 lower, 0 hold, +1 raise; ``estop`` latches E-STOP on the board;
    ``ack_faults`` acknowledges (clears) the board's latched deadman/ceiling state; ``seq`` wraps
    at 2¹⁶.
    """

    valve_v: float
    solenoid_mask: int
    lift: int
    estop: bool
    seq: int
    ack_faults: bool = False


#: every joint's solenoid bit: all cylinders connected to the valve
ALL_JOINTS_MASK = (1 << N_JOINTS) - 1


def safe_command(seq: int, estop: bool = False) -> CommandFrame:
    """The command of the safe state (DESIGN.md §5): release force — the valve fully toward
    retraction with every cylinder open to it, lift held. Never valve centred with the
    cylinders locked: that would hold a pressing shield where it is."""
    return CommandFrame(VALVE_MIN_V, ALL_JOINTS_MASK, 0, estop, seq & 0xFFFF)
