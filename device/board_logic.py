"""The board's own safety logic (deadman, force ceiling, E-STOP latch), as pure code.

Shared by :class:`device.sim_board.SimBoard` and the emulator, and the reference for the STM32
firmware (device/PROTOCOL.md §8). No I/O, no clock: the caller hands in the board time (µs).

One board cycle::

    acks = logic.on_command(cmd, now_us)   # for each valid COMMAND received (§8 steps 1–5)
    logic.tick(now_us)                     # the deadman
    frame = plant.step(logic.outputs())    # the host's command, or the vent command if latched
    report = logic.report(frame)           # ceiling, sensor and supply faults; status, cmd_seq
    notices = logic.take_notices()         # FAULT reports to send (rising edges)

The safe state releases force: every solenoid open and the valve driven to retract, lift held —
never a frozen, pressing joint (never valve centred with the cylinders locked).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace

from device.calibration import RAW_MAX_VALID
from device.frames import (
    N_JOINTS,
    N_SENSORS,
    SENSOR_NAMES,
    CommandFrame,
    Fault,
    SensorFrame,
    Status,
)
from device.messages import AckResult, FaultCode

DEADMAN_US = 50_000  #: no valid command for this long → safe state, DEADMAN latched
FORCE_CEILING_N = 9.0  #: board ceiling, a margin above the host's 8 N so the host trips first
VENT_VALVE_V = 0.0  #: valve fully towards retraction (as the host's own venting)
VENT_MASK = (1 << N_JOINTS) - 1  #: every cylinder connected to the valve: nothing held pressing
SUPPLY_MIN_KPA = 60.0  #: board's supply fault range, wider than the host's 80–140 kPa
SUPPLY_MAX_KPA = 200.0
LATCHES = Status.DEADMAN | Status.ESTOP | Status.CEILING
_LATCHES = int(LATCHES)
_SENSOR_BITS = tuple(1 << i for i in range(N_SENSORS))


def vent_command(seq: int, estop: bool = False) -> CommandFrame:
    """The board's safe state as a command: all solenoids open, valve retracting, lift held."""
    return CommandFrame(VENT_VALVE_V, VENT_MASK, 0, estop, seq & 0xFFFF)


@dataclass(frozen=True, slots=True)
class BoardLogicConfig:
    """The board's safety settings (announced in IDENTIFY)."""

    deadman_us: int = DEADMAN_US
    force_ceiling_n: float = FORCE_CEILING_N
    supply_min_kpa: float = SUPPLY_MIN_KPA
    supply_max_kpa: float = SUPPLY_MAX_KPA

    def __post_init__(self) -> None:
        """Refuse settings that disable a rule."""
        if self.deadman_us <= 0:
            raise ValueError("deadman_us must be positive")
        if not 0.0 < self.force_ceiling_n < math.inf:
            raise ValueError("force_ceiling_n must be a positive number of newtons")
        if not self.supply_min_kpa < self.supply_max_kpa:
            raise ValueError("supply range is empty")


@dataclass(frozen=True, slots=True)
class BoardNotice:
    """A FAULT report the board sends (rising edge of a fault or latch)."""

    code: FaultCode
    faults: int  #: Fault bits after the event
    text: str  #: ≤ 40 printable ASCII characters


class BoardLogic:
    """Latches, deadman timer and the applied command of one board (from reset)."""

    def __init__(self, config: BoardLogicConfig | None = None, now_us: int = 0) -> None:
        self.config = config or BoardLogicConfig()
        self.latched = int(Status.DEADMAN)  #: after reset the board is safe, DEADMAN latched
        self.cmd_seq = 0  #: SEQ of the last valid COMMAND taken (echoed in SENSOR)
        self.faults = 0  #: Fault bits of the last report
        self.hatch_open = True  #: the bed's hip-hatch input
        self._last_cmd_us = now_us
        self._commanded: CommandFrame | None = None  #: the host's last command (outputs)
        self._over_ceiling = False  #: a force above the ceiling in the last report
        self._notices: deque[BoardNotice] = deque(maxlen=64)

    @property
    def status(self) -> int:
        """The board's own status bits (latches, hatch); the plant adds the lift bits."""
        return self.latched | (int(Status.HATCH_OPEN) if self.hatch_open else 0)

    def on_command(self, cmd: CommandFrame, now_us: int) -> tuple[AckResult, ...]:
        """Take one valid COMMAND (PROTOCOL.md §8 steps 1–5); the ACK results it earns."""
        acks: list[AckResult] = []
        if cmd.estop and not self.latched & Status.ESTOP:  # rising edge: the host repeats it
            self.latched |= int(Status.ESTOP)
            acks.append(AckResult.OK)
            self._notify(FaultCode.ESTOP, "E-STOP latched")
        if cmd.ack_faults:
            before = self.latched
            self.latched &= ~int(Status.DEADMAN)
            if not self._over_ceiling:
                self.latched &= ~int(Status.CEILING)
            if not cmd.estop:
                self.latched &= ~int(Status.ESTOP)
            if before & ~self.latched:
                self._notify(FaultCode.NONE, "latched state acknowledged")
            acks.append(AckResult.FAULT_PRESENT if self.latched & _LATCHES else AckResult.OK)
        self._last_cmd_us = now_us
        self._commanded = cmd
        self.cmd_seq = cmd.seq
        return tuple(acks)

    def tick(self, now_us: int) -> None:
        """The deadman: no valid command for ``deadman_us`` → latch DEADMAN (safe state)."""
        if self.latched & Status.DEADMAN:
            return
        if now_us - self._last_cmd_us >= self.config.deadman_us:
            self.latched |= int(Status.DEADMAN)
            ms = self.config.deadman_us // 1000
            self._notify(FaultCode.DEADMAN, f"no command for {ms} ms: vented")

    def outputs(self) -> CommandFrame:
        """What the board drives now: the host's command, or the vent command while latched.

        ``estop`` is always False here: the latch is the board's; the actuators only vent.
        """
        cmd = self._commanded
        if self.latched & _LATCHES or cmd is None:
            return vent_command(self.cmd_seq)
        lift = cmd.lift
        if lift > 0 and not self.hatch_open:  # interlock: raise only with the hatch open
            lift = 0
        return CommandFrame(cmd.valve_v, cmd.solenoid_mask, lift, False, cmd.seq)

    def report(self, frame: SensorFrame) -> SensorFrame:
        """The SENSOR report for a measured ``frame``: checks the ceiling and the sensors, then
        adds the board's status and fault bits and ``cmd_seq``."""
        ceiling = self.config.force_ceiling_n
        faults = 0
        over: int | None = None
        for i, (raw, force) in enumerate(zip(frame.raw, frame.force_n, strict=True)):
            if force != force:  # NaN: no valid reading
                faults |= _SENSOR_BITS[i]
            # a saturated sensor may be an overload: the board treats it as above its ceiling
            if (force > ceiling or raw >= RAW_MAX_VALID) and over is None:
                over = i
        supply = frame.supply_kpa
        if not self.config.supply_min_kpa <= supply <= self.config.supply_max_kpa:
            faults |= int(Fault.SUPPLY)
        self._over_ceiling = over is not None
        if over is not None and not self.latched & Status.CEILING:
            self.latched |= int(Status.CEILING)
            f = frame.force_n[over]
            value = "saturated" if f != f else f"{f:.1f} N"
            self._notify(FaultCode.FORCE_CEILING, f"{SENSOR_NAMES[over]} {value}: vented",
                         faults)
        self._fault_edges(self.faults, faults, supply)
        self.faults = faults
        return replace(
            frame, status=frame.status | self.status, faults=faults, cmd_seq=self.cmd_seq
        )

    def take_notices(self) -> list[BoardNotice]:
        """The FAULT reports due since the last call, oldest first."""
        out = list(self._notices)
        self._notices.clear()
        return out

    def _fault_edges(self, old: int, new: int, supply_kpa: float) -> None:
        rising = new & ~old
        for i, bit in enumerate(_SENSOR_BITS):
            if rising & bit:
                self._notify(FaultCode.SENSOR_RANGE, f"{SENSOR_NAMES[i]} no valid reading", new)
        if rising & Fault.SUPPLY:
            self._notify(FaultCode.SUPPLY_RANGE, f"supply {supply_kpa:.0f} kPa", new)

    def _notify(self, code: FaultCode, text: str, faults: int | None = None) -> None:
        self._notices.append(BoardNotice(code, self.faults if faults is None else faults, text))


class RateLimiter:
    """At most ``max_events`` in any ``window_us`` (the board's 10 FAULT and 10 ACK per s)."""

    def __init__(self, max_events: int = 10, window_us: int = 1_000_000) -> None:
        self.max_events = max_events
        self.window_us = window_us
        self._times: deque[int] = deque()
        self.suppressed = 0

    def allow(self, now_us: int) -> bool:
        """True (and counted) if one more event fits in the window now."""
        times = self._times
        while times and now_us - times[0] >= self.window_us:
            times.popleft()
        if len(times) >= self.max_events:
            self.suppressed += 1
            return False
        times.append(now_us)
        return True
