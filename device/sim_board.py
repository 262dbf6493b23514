"""SimBoard: the software plant in-process behind the Board interface and the board's own logic.

Deterministic: the plant steps once per ``write()`` (one 5 ms board cycle), on the plant's own
clock, never the wall clock; the same seed and commands give the same frames. A command written
at cycle k is applied for cycle k and its frame is what the next ``read_latest()`` returns — as
the real board, one period later. ``idle()`` runs board cycles without a command (a host that
stopped), which is how the deadman shows here. ``plant`` is exposed for fault injection
(``plant.inject_sensor_fault``, ``plant.supply_kpa`` …).
"""

from __future__ import annotations

import math
import time
from dataclasses import replace

from device.board import BoardError, BoardEvent, BoardInfo, EventLog, LinkStats
from device.board_logic import BoardLogic, BoardLogicConfig, vent_command
from device.frames import CommandFrame, SensorFrame
from device.messages import PROTOCOL_VERSION, AckResult, Capability
from device.sim.patients import VirtualPatient
from device.sim.plant import PlantConfig, ShieldPlant

SOFTWARE_FIRMWARE = (0, 1, 0)  #: the software board's "firmware" version (SimBoard, emulator)
SOFTWARE_CAPABILITIES = int(
    Capability.HATCH_INPUT
    | Capability.LIFT_LIMITS
    | Capability.SUPPLY_SENSOR
    | Capability.FORCE_CEILING
    | Capability.EMULATOR
)
US_PER_S = 1_000_000


class SimBoard:
    """The plant and the board logic, stepped by the loop's writes."""

    kind = "sim"

    def __init__(
        self,
        patient: VirtualPatient,
        config: PlantConfig | None = None,
        logic_config: BoardLogicConfig | None = None,
    ) -> None:
        self.plant = ShieldPlant(patient, config)
        self.logic = BoardLogic(logic_config)
        self._period_us = round(self.plant.config.dt_s * US_PER_S)
        self._events = EventLog()
        self._latest: SensorFrame | None = None
        self._last_frame_t = -math.inf
        self._connected = False
        self._needs_ack = True
        self._ack_requested = False
        self._frames = 0
        self._superseded = 0
        self._silent = 0
        self._sent = 0
        self._cut = False
        self._losses = 0

    # -- the Board interface -----------------------------------------------------------------
    def connect(self) -> None:
        """Nothing to open; the board is as after reset (DEADMAN latched, control off)."""
        if not self._connected:
            self._connected = True
            self._events.add("connected", f"simulated board, patient {self.plant.patient.id}")

    def read_latest(self) -> SensorFrame | None:
        """The frame of the last cycle if not read yet, else None."""
        frame, self._latest = self._latest, None
        self._silent = 0 if frame is not None else self._silent + 1
        return frame

    def write(self, cmd: CommandFrame) -> None:
        """Apply ``cmd`` (the vent command while control is off) for one board cycle."""
        self._require_connected()
        if self._cut:  # the cable is pulled: nothing reaches the board, which runs on alone
            self._cycle(self.board_time_us)
            self._latest = None  # … and nothing comes back
            return
        out = cmd if not self._needs_ack else vent_command(cmd.seq, cmd.estop)
        asked = self._ack_requested
        if asked != out.ack_faults:  # ACK_FAULTS goes out only for acknowledge()
            out = replace(out, ack_faults=asked)
        self._ack_requested = False
        now = self.board_time_us
        acks = self.logic.on_command(out, now)
        self._sent += 1
        if asked:
            self._on_ack(acks[-1])
        self._cycle(now)

    def acknowledge(self) -> bool:
        """The next write carries ACK_FAULTS; control returns if the board clears every latch."""
        self._require_connected()
        self._ack_requested = True
        return True

    def take_events(self) -> list[BoardEvent]:
        """Events since the last call."""
        return self._events.take()

    @property
    def identity(self) -> BoardInfo | None:
        """The software board (None until connected)."""
        if not self._connected:
            return None
        cfg = self.plant.config
        return BoardInfo(
            kind=self.kind,
            protocol_version=PROTOCOL_VERSION,
            firmware=SOFTWARE_FIRMWARE,
            board_id=f"sim:{self.plant.patient.id}:seed{cfg.seed}",
            capabilities=SOFTWARE_CAPABILITIES,
            sensor_period_us=self._period_us,
            deadman_ms=self.logic.config.deadman_us // 1000,
            force_ceiling_mn=round(self.logic.config.force_ceiling_n * 1000),
        )

    @property
    def link(self) -> LinkStats:
        """Always connected once connect() ran; no wire, so no errors."""
        return LinkStats(
            connected=self._connected,
            needs_ack=self._needs_ack,
            frames_received=self._frames,
            frames_superseded=self._superseded,
            last_frame_age_s=time.monotonic() - self._last_frame_t,
            silent_cycles=self._silent,
            link_losses=self._losses,
            commands_sent=self._sent,
        )

    def close(self) -> None:
        """Nothing to release."""
        self._connected = False

    # -- simulation extras -------------------------------------------------------------------
    @property
    def board_time_us(self) -> int:
        """The board clock: the plant's time in µs."""
        return round(self.plant.t_s * US_PER_S)

    @property
    def applied(self) -> CommandFrame:
        """What the board drives now (the host's command, or vent while latched)."""
        return self.logic.outputs()

    def idle(self, cycles: int = 1) -> None:
        """Run ``cycles`` board cycles with no command from the host."""
        self._require_connected()
        for _ in range(cycles):
            self._cycle(self.board_time_us)

    def cut_link(self) -> None:
        """Training: the cable is pulled. No frame comes back, the board's deadman makes it
        safe, and the link counts as lost (control is off until acknowledged again)."""
        if not self._cut:
            self._cut = True
            self._losses += 1
            self._needs_ack = True
            self._events.add("link_lost", "simulated link cut: no frames from the board")

    def restore_link(self) -> None:
        """Training: the cable is back; control stays off until a person acknowledges."""
        if self._cut:
            self._cut = False
            self._events.add("reconnected", "simulated link back: control off until ack")

    def repair(self) -> None:
        """Training: a technician fixes what a scenario broke — every sensor reads again, no
        cylinder leaks, the supply is nominal, the cable is in. The body stays where it is."""
        from device.sim.pneumatics import LEAK_TAU_S, SUPPLY_NOMINAL_KPA

        plant = self.plant
        for i in range(len(plant.true_force_n)):
            plant.inject_sensor_fault(i, None)
        for j in range(1, len(plant.cylinders) + 1):
            plant.set_leak(j, LEAK_TAU_S)
        plant.supply_kpa = SUPPLY_NOMINAL_KPA
        self.restore_link()
        self._events.add("board_info", "simulated faults repaired")

    def replace_patient(self, patient: VirtualPatient, config: PlantConfig | None = None) -> None:
        """Training: another body on the bed (only while the shield is stowed). The plant is
        rebuilt; its clock goes on from where it was, so the board time never steps back."""
        t = self.plant.t_s
        self.plant = ShieldPlant(patient, config or self.plant.config)
        self.plant.t_s = t
        self._events.add("board_info", f"simulated patient now {patient.id}")

    # -- internals ---------------------------------------------------------------------------
    def _cycle(self, now_us: int) -> None:
        logic = self.logic
        logic.tick(now_us)
        report = logic.report(self.plant.step(logic.outputs()))
        for notice in logic.take_notices():  # code NONE: informational
            kind = "board_fault" if notice.code else "board_info"
            self._events.add(kind, notice.text, int(notice.code))
        if self._latest is not None:
            self._superseded += 1
        self._latest = report
        self._frames += 1
        self._last_frame_t = time.monotonic()

    def _on_ack(self, result: AckResult) -> None:
        if result is AckResult.OK:
            self._needs_ack = False
            self._events.add("acknowledged", "board latches cleared: control on", int(result))
        else:
            self._events.add(
                "ack_refused", f"board still latched (status 0x{self.logic.status:04x})",
                int(result),
            )

    def _require_connected(self) -> None:
        if not self._connected:
            raise BoardError("board not connected: call connect() first")
