"""The real-time control loop thread (DESIGN.md §4): the only code that talks to the board.

Every 5 ms, on absolute deadlines (:mod:`backend.service.timing`)::

    read the newest board frame → safety supervisor → commands from the API → state machine,
    lift, sequencer / impedance controller → write one command frame → publish sample, events

It never waits on the network, the database or a client: commands arrive in a
:class:`queue.SimpleQueue` and are answered through :class:`LoopRequest`; samples and events go
into :class:`Ring` buffers that readers drain at their own pace; the snapshot the API reads is
one immutable object replaced each cycle. JSON encoding happens on the web side.

Start-up: the board boots with its deadman latched and control off. If its first frames show
the shield stowed (lift down, every joint straight) with no latch but the deadman, the loop
acknowledges it and starts in STOWED. Otherwise it starts in FAULT: a person checks the patient
and resets, and the shield is released and put away from where it is.

Faults: any safety trip or board link loss latches FAULT (E-STOP: ESTOP) and the sequencer
vents. ``reset`` (an authorised person) first clears the board's latches — the board must
confirm — then the supervisor's, then releases and lowers the shield (RETRACTING → LOWERING →
STOWED). After a link loss nothing resumes by itself.
"""

from __future__ import annotations

import dataclasses
import gc
import logging
import math
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any, NamedTuple

from backend.control.fuzzy_fast import FastFuzzy
from backend.control.params import ControlParams, Strategy
from backend.control.safety import CycleInput, SafetyLimits, SafetySupervisor
from backend.control.sequencer import DT_S, FitSequencer, JointPhase, Phase
from backend.experiments.run import expected_contact_deg, shared_fuzzy
from backend.service import priority
from backend.service.requests import LoopReply, LoopRequest
from backend.service.ring import Ring, TupleRing
from backend.service.states import LATCHED, Command, Event, Refused, State, StateMachine
from backend.service.timing import GC_WATCH, Deadlines, GcPacer
from backend.service.training import Scenario, Step, TrainingRun
from device.board import Board, BoardInfo, LinkStats
from device.frames import (
    ALL_JOINTS_MASK,
    N_JOINTS,
    N_SENSORS,
    VALVE_CENTRE_V,
    VALVE_MIN_V,
    CommandFrame,
    Fault,
    SensorFrame,
    Status,
)
from device.sim.patients import VirtualPatient
from device.sim_board import SimBoard

log = logging.getLogger("shieldcare.loop")

SAMPLE_RING = 4096  #: ~20 s of samples at 200 Hz for the live readers
EVENT_RING = 2048
#: the freeze after warm-up comes this long (s) after the first session ends: the recorder
#: stores the session and its metrics meanwhile (FLUSH_PERIOD_S 0.25 s)
WARM_FREEZE_DELAY_S = 10.0
GC_YOUNG_THRESHOLD = 300  #: the interpreter's default is 700 (see ControlLoop.start)
STOWED_MAX_DEG = 0.5  #: at start, a joint bent less than this counts as straight
FAULT_TAIL_S = 2.0  #: after a fault, the session records the release this long, then ends
RESET_WAIT_CYCLES = 40  #: how long reset waits for the board to confirm its acknowledgement
LINK_EVERY = 10  #: board link statistics copied into the snapshot every this many cycles
_BOARD_FAULTS = int(Fault.SUPPLY | Fault.WATCHDOG | Fault.OVERRUN) | 0x7F
_LIFT_UP, _LIFT_DOWN = int(Status.LIFT_UP), int(Status.LIFT_DOWN)
_HATCH = int(Status.HATCH_OPEN)
_STARTUP_LATCHES = int(Status.ESTOP | Status.CEILING)
_LATCHES = int(Status.DEADMAN | Status.ESTOP | Status.CEILING)  #: cleared by an acknowledgement

_MSG_LINK_LOST = (
    "The connection to the control box was lost. The box released the shield by itself. "
    "Check its cable, then reset."
)

#: what a caregiver reads for each state (the UI's "current step")
STEP_TEXT = {
    State.STOWED: "The shield is stowed in the bed.",
    State.RAISING: "The shield is rising under the patient.",
    State.RAISED: "The shield is up; ready to fit.",
    State.FITTING: "Fitting joint {joint} of 4.",
    State.FITTED: "Fitted: holding the contact force.",
    State.RETRACTING: "Releasing the keels.",
    State.LOWERING: "Lowering the shield into the bed.",
    State.FAULT: "Fault: {fault}",
    State.ESTOP: "Emergency stop.",
}


class Sample(NamedTuple):
    """One 200 Hz sample as published (forces N, angles deg, time s since the loop started)."""

    n: int
    t_s: float
    force_n: tuple[float, ...]  #: the seven sensors (NaN stays NaN)
    angle_deg: tuple[float, ...]
    cmd_deg: tuple[float, ...]  #: the controller's commanded angle per joint (reference)
    target_n: float
    state: str
    joint: int  #: the joint being driven, 0 for none
    faults: int  #: the board's fault bits
    status: int  #: the board's status bits
    session: int  #: the loop's key of the fitting session being recorded, 0 for none


_F = 2 + N_SENSORS  # where the flat tuple's angles start
_A = _F + N_JOINTS  # … and the commanded angles
_C = _A + N_JOINTS  # … and the scalars after them


def pack_sample(s: Sample) -> tuple[Any, ...]:
    """``s`` as one flat tuple of numbers and strings (the ring's form: ring.TupleRing)."""
    if len(s.force_n) != N_SENSORS or len(s.angle_deg) != N_JOINTS or len(s.cmd_deg) != N_JOINTS:
        raise ValueError(f"a sample has {N_SENSORS} forces and {N_JOINTS} angles and commands")
    return (s.n, s.t_s, *s.force_n, *s.angle_deg, *s.cmd_deg, s.target_n, s.state, s.joint,
            s.faults, s.status, s.session)


def unpack_sample(t: tuple[Any, ...]) -> Sample:
    """The inverse of :func:`pack_sample`."""
    return Sample(t[0], t[1], t[2:_F], t[_F:_A], t[_A:_C], *t[_C:])


class LoopEvent(NamedTuple):
    """Something that happened, for the event stream, the live clients and the audit trail."""

    n: int  #: number in the event ring
    t_s: float  #: loop time
    wall: str  #: ISO-8601 UTC
    kind: str  #: state, fault, command, sequencer, board, and the bed's raised/fitted/...
    state: str  #: the state after it
    source: str  #: who or what: user:…, key:…, safety, board, loop
    message: str
    data: dict[str, Any]


@dataclass(frozen=True, slots=True)
class Snapshot:
    """The loop's state as the API reads it (immutable, replaced every cycle)."""

    state: str = State.STOWED.value
    step: str = ""
    available: tuple[str, ...] = ()
    joint: int = 0
    joint_phase: tuple[str, ...] = ("idle",) * N_JOINTS
    strategy: str = "favic"
    target_n: float = 6.0
    patient: str | None = None
    training: dict[str, Any] | None = None  #: the training run, None in clinical use
    hatch_open: bool = False
    fault: dict[str, Any] | None = None  #: the latched fault: code, message, joint, t
    trips: tuple[dict[str, Any], ...] = ()
    board_connected: bool = False
    board_needs_ack: bool = True
    board_status: int = 0
    board_faults: int = 0
    supply_kpa: float = math.nan
    t_s: float = 0.0
    cycles: int = 0


@dataclass
class LoopConfig:
    """What the loop runs with (the API changes params and limits between fits)."""

    params: ControlParams = field(default_factory=ControlParams)
    limits: SafetyLimits = field(default_factory=SafetyLimits)
    period_s: float = 0.005
    hatch_source: str = "api"  #: "api" (PUT /bed/hatch) or "board" (the board's input)
    sim_bmi: float | None = None  #: the simulator's patient BMI (expected contact), if known
    realtime: bool = True  #: ask for a real-time priority for the loop thread (priority.py)
    #: "auto": the interpreter collects young objects as they come (short, frequent pauses in
    #: whichever thread allocates); "paced": the loop collects in its own slack (GcPacer)
    gc_mode: str = "auto"


def _now_iso() -> str:
    return datetime.now(UTC).isoformat(timespec="milliseconds")


class ControlLoop:
    """The loop thread. ``submit()`` from any thread; everything else happens in the thread."""

    def __init__(
        self,
        board: Board,
        config: LoopConfig | None = None,
        *,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.board = board
        self.config = config or LoopConfig()
        self.samples: TupleRing[Sample] = TupleRing(SAMPLE_RING, pack_sample, unpack_sample)
        self.events: Ring[LoopEvent] = Ring(EVENT_RING)
        self.timing = Deadlines(self.config.period_s, clock=clock)
        self._gc = GcPacer()
        self.snapshot = Snapshot()
        self.board_info: BoardInfo | None = None
        self.link: LinkStats | None = None
        self.error: str | None = None  #: why the thread stopped, if it did on its own
        self.scheduling = "normal"  #: the loop thread's priority: fifo, nice or normal
        self._clock = clock
        self._requests: queue.SimpleQueue[LoopRequest] = queue.SimpleQueue()
        self._urgent: queue.SimpleQueue[LoopRequest] = queue.SimpleQueue()  #: E-STOPs
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._sm = StateMachine()
        self._supervisor = SafetySupervisor(self.config.limits)
        self._seq: FitSequencer | None = None
        self._fuzzy: FastFuzzy | None = None
        self._frame: SensorFrame | None = None
        self._t0 = 0.0
        self._n = 0
        self._cmd_seq = 0
        self._hatch_api = False
        self._fault: dict[str, Any] | None = None
        self._link_losses = 0
        self._pending_reset: tuple[LoopRequest, int] | None = None
        self._after_write: list[LoopRequest] = []  #: E-STOPs answered after this cycle's write
        self._started = False  # the start-up check is done
        self._patient: str | None = None
        # the fitting session being recorded (backend/service/recorder.py stores it)
        self._session = 0  #: its key, 0 for none
        self._session_count = 0
        self._session_flags: set[str] = set()  #: fitted, aborted, fault
        self._session_end_at: float | None = None  #: a fault's tail: end the session then
        self._warm_freeze_at: float | None = None  #: loop time of the freeze after warm-up
        self._warm_frozen = False
        self._training: TrainingRun | None = None
        self._default_patient: VirtualPatient | None = (
            board.plant.patient if isinstance(board, SimBoard) else None
        )
        self._target_n = self.config.params.sequencer.target_n
        self._strategy = self.config.params.strategy
        self._cycle = CycleInput(None)

    # -- life cycle ----------------------------------------------------------------------------
    def start(self) -> None:
        """Connect the board (raises BoardError) and start the thread."""
        # the fuzzy table takes ~0.4 s to build: never inside a cycle
        self._fuzzy = shared_fuzzy(self.config.params.impedance.fuzzy_spec())
        # A full garbage collection walks every object of the process (FastAPI, pydantic,
        # numpy…): 30 ms with the GIL held, six missed cycles. Move what exists now out of
        # the collector's reach; later collections see only what is created afterwards.
        # Both before connect(): a serial board's reader thread must not starve meanwhile.
        gc.collect()
        gc.freeze()
        # Young collections walk every young object that is still alive, and the count that
        # triggers them is allocations minus deallocations — old objects dying (samples
        # leaving the ring) let the young set grow to ~3000 before 700 is reached. A lower
        # count means smaller young sets; in the 30-minute soak the worst pauses stayed at
        # 3–4 ms all the same (docs/PERFORMANCE.md, soak notes of 2026-12-14).
        gc.set_threshold(GC_YOUNG_THRESHOLD, *gc.get_threshold()[1:])
        GC_WATCH.install()
        self.board.connect()
        self.board_info = self.board.identity
        self.link = self.board.link
        self._thread = threading.Thread(target=self._run, name="control-loop", daemon=True)
        self._thread.start()

    def stop(self, timeout_s: float = 2.0) -> None:
        """Stop the thread (the board is left venting) and close the board."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
        self.board.close()

    @property
    def alive(self) -> bool:
        """The thread is running."""
        return self._thread is not None and self._thread.is_alive()

    def submit(self, request: LoopRequest) -> None:
        """Hand a request to the loop (any thread). It is taken at the next cycle."""
        if not self.alive:
            reason = self.error or "the control loop is not running"
            request.complete(LoopReply(False, self._sm.state.value, reason))
            return
        if request.kind == Command.ESTOP.value:
            self._urgent.put(request)
            self._wake.set()  # handled within the current sleep, not at the next deadline
            return
        self._requests.put(request)

    def _loop_t(self) -> float:
        """The loop's time (s): DT_S per cycle. The controller, the supervisor and the
        simulated plant all step by DT_S a cycle, so this — not the wall clock — is their time
        (it stays theirs when training runs the loop faster than real time)."""
        return self._n * DT_S

    # -- the thread ----------------------------------------------------------------------------
    def _run(self) -> None:
        self.scheduling = priority.promote(self.config.realtime)
        self._t0 = self._clock()
        self.timing.start()
        paced = self.config.gc_mode == "paced"
        if paced:
            self._gc.install()
        try:
            while not self._stop.is_set():
                late = self.timing.wait(self._wake, self._urgent_now)
                self._cycle_once(late > self.config.period_s * 0.5)
                if self._warm_freeze_at is not None and self._loop_t() >= self._warm_freeze_at:
                    self._freeze_warm()  # after the write: in the slack of the period
                if paced:
                    self._gc.step()  # after the write: in the slack of the period
        except Exception as exc:  # never leave the board pressing: vent and say why
            log.exception("control loop crashed")
            self.error = f"control loop stopped: {exc}"
            self._latch("loop_error", self.error, None, "loop")
            self._publish_snapshot()
        finally:
            if paced:
                self._gc.uninstall()
            try:
                self._write_safe()
            except Exception:
                log.exception("could not send the safe command at loop exit")

    def _write_safe(self) -> None:
        self._cmd_seq = (self._cmd_seq + 1) & 0xFFFF
        estop = self._sm.state is State.ESTOP
        self.board.write(CommandFrame(VALVE_MIN_V, ALL_JOINTS_MASK, 0, estop, self._cmd_seq))

    def _cycle_once(self, late: bool) -> None:
        now = self._loop_t()
        self._n += 1
        board = self.board
        frame = board.read_latest()
        if frame is not None:
            self._frame = frame
        for ev in board.take_events():
            self._on_board_event(ev.kind, ev.message, ev.code)
        if self._n % LINK_EVERY == 1:
            link = board.link
            self.link = link
            if self._started and link.link_losses > self._link_losses:
                self._link_losses = link.link_losses
                self._latch("link_lost", _MSG_LINK_LOST, None, "board")
        if not self._started:
            self._startup(frame, now)
        else:
            self._supervise(frame, late, now)
        self._take_requests(now)
        self._progress(now)
        if self._training is not None:
            self._training_tick(now)
        self._write(now)
        if self._after_write:
            written = time.monotonic()
            for req in self._after_write:
                req.complete(LoopReply(True, self._sm.state.value,
                                       data={"written_monotonic_s": written}))
            self._after_write.clear()
        self._publish_sample(now)
        self._publish_snapshot()

    # -- start-up ------------------------------------------------------------------------------
    def _startup(self, frame: SensorFrame | None, now: float) -> None:
        if frame is None:
            if self._n > 200:  # 1 s without a frame from a board that said hello
                self._started = True
                self._latch("no_frames", "The control box sends no readings. Check its "
                                "cable and power, then reset.", None, "board")
            return
        if not self.board.link.needs_ack:
            self._started = True
            # a link lost and found again during the start-up handshake, before the service
            # had control, is not a fault: the shield was checked stowed; from now on it is
            self._link_losses = self.board.link.link_losses
            self._emit("loop", "loop", "control loop started; the shield is stowed", {})
            return
        stowed = bool(frame.status & _LIFT_DOWN) and all(
            a == a and a < STOWED_MAX_DEG for a in frame.angle_deg
        )
        if stowed and not frame.status & _STARTUP_LATCHES and not frame.faults & _BOARD_FAULTS:
            self.board.acknowledge()  # nothing is up or pressing: take control
            if self._n > 40:
                self._started = True
                self._latch("ack_refused", "The control box does not accept control. "
                                "Check it, then reset.", None, "board")
            return
        self._started = True
        self._latch(
            "not_stowed",
            "The service started while the shield was not stowed or the control box reported a "
            "fault. Make sure the patient is safe, then reset: the shield will be released and "
            "lowered.", None, "loop",
        )

    # -- safety -------------------------------------------------------------------------------
    def _supervise(self, frame: SensorFrame | None, late: bool, now: float) -> None:
        seq = self._seq
        cyc = self._cycle
        cyc.frame = frame
        # a missed deadline matters while the shield is up or moving; stowed, nothing is
        # controlled (a busy machine at start-up must not latch a fault over nothing)
        cyc.late = late and self._sm.state is not State.STOWED
        fitting = seq is not None and seq.phase in (Phase.FITTING, Phase.HOLDING)
        cyc.moving_joint = seq.active if (seq is not None and fitting) else None
        cyc.fitting = seq is not None and seq.phase is Phase.FITTING
        if self._pending_reset is not None:
            return  # the board is clearing its latches; the supervisor is reset after it
        trips = self._supervisor.check(cyc)
        if trips:
            first = trips[0]
            for t in trips:
                self._emit("trip", "safety", t.message,
                           {"code": str(t.code), "joint": t.joint, "action": str(t.action)})
            self._latch(str(first.code), first.message, first.joint, "safety")

    def _latch(self, code: str, message: str, joint: int | None, source: str) -> None:
        """Latch FAULT (ESTOP stays ESTOP), vent, and answer a reset that was waiting."""
        now = self._loop_t()
        if self._fault is None or self._sm.state not in (State.FAULT, State.ESTOP):
            self._fault = {"code": code, "message": message, "joint": joint, "t_s": now,
                           "time": _now_iso(), "source": source}
        if self._pending_reset is not None:
            req, _ = self._pending_reset
            self._pending_reset = None
            req.complete(LoopReply(False, self._sm.state.value, message))
        self._transition(Event.FAULT, source, now)
        if self._seq is not None:
            self._seq.vent(now, message, joint)
        self._emit("fault", source, message, {"code": code, "joint": joint})

    def _latch_sequencer_vent(self, seq: FitSequencer) -> None:
        """Latch the vent the fit's sequencer made itself as a FAULT, naming its joint."""
        self._latch("sequencer_vent", seq.abort_reason or "the fit was stopped", seq.vent_joint,
                    "loop")

    # -- commands -----------------------------------------------------------------------------
    def _take_requests(self, now: float) -> None:
        if self._pending_reset is not None:
            self._check_reset(now)
        while True:
            try:
                req = self._requests.get_nowait()
            except queue.Empty:
                return
            if not req.take():
                continue  # the API gave up on it (503): never carried out late
            try:
                reply = self._handle(req, now)
            except Exception as exc:  # a bug must not kill the loop: refuse, keep control
                log.exception("request %s failed", req.kind)
                reply = LoopReply(False, self._sm.state.value, f"internal error: {exc}")
            if reply is not None:
                req.complete(reply)

    def _hatch_open(self) -> bool:
        if self.config.hatch_source == "board":
            return self._frame is not None and bool(self._frame.status & _HATCH)
        return self._hatch_api

    def _fault_cleared(self) -> bool:
        f = self._frame
        link = self.board.link
        return link.connected and f is not None and not f.faults & _BOARD_FAULTS

    def _handle(self, req: LoopRequest, now: float) -> LoopReply | None:
        kind = req.kind
        sm = self._sm
        if kind == "hatch":
            self._hatch_api = bool(req.args["open"])
            self._emit("hatch", req.source, "hip hatch " + ("open" if self._hatch_api else
                       "closed"), {"open": self._hatch_api})
            return LoopReply(True, sm.state.value, data={"hatch_open": self._hatch_open()})
        if kind == "config":
            return self._configure(req)
        if kind == "training":
            return self._train(req, now)
        try:
            cmd = Command(kind)
        except ValueError:
            return LoopReply(False, sm.state.value, f"unknown command {kind!r}")
        reason = sm.allowed(cmd, hatch_open=self._hatch_open(),
                            fault_cleared=self._fault_cleared())
        if reason is not None:
            self._emit("refused", req.source, reason, {"command": kind})
            return LoopReply(False, sm.state.value, reason)
        if cmd is Command.ESTOP:
            self._estop(req, now)
            self._after_write.append(req)  # answered once the stop is on the wire
            return None
        if cmd is Command.RESET:
            f = self._frame
            if self.board.link.needs_ack or (f is not None and f.status & _LATCHES):
                self.board.acknowledge()  # the board's own latches clear first, confirmed
                self._pending_reset = (req, self._n)
                return None  # answered when the board confirms (or refuses)
            return self._finish_reset(req, now)
        if cmd is Command.FIT:
            return self._start_fit(req, now)
        if cmd is Command.RAISE:
            self._transition(cmd, req.source, now)
            return LoopReply(True, sm.state.value)
        # RETRACT
        seq = self._seq
        if seq is not None and seq.phase is Phase.VENTING and sm.state in (
            State.FITTING, State.FITTED
        ):  # the sequencer vented this very cycle: latch its fault now and say so
            self._latch_sequencer_vent(seq)
            reason = f"a fault stopped the fit: {self._fault_text()}"
            self._emit("refused", req.source, reason, {"command": req.kind})
            return LoopReply(False, sm.state.value, reason)
        self._transition(cmd, req.source, now)
        if self._seq is not None and sm.state is State.RETRACTING:
            self._seq.start_retract(now)
        return LoopReply(True, sm.state.value)

    def _estop(self, req: LoopRequest, now: float) -> None:
        self._transition(Command.ESTOP, req.source, now)
        self._fault = {"code": "estop", "message": "Emergency stop pressed.", "joint": None,
                       "t_s": now, "time": _now_iso(), "source": req.source}
        if self._pending_reset is not None:  # a reset waiting for the board is overruled
            pending, _ = self._pending_reset
            self._pending_reset = None
            pending.complete(LoopReply(False, self._sm.state.value, "the emergency stop was "
                                       "pressed during the reset"))
        if self._seq is not None:
            self._seq.vent(now, "emergency stop", None)

    def _urgent_now(self) -> None:
        """E-STOPs that arrived during the sleep: on the wire now, between deadlines."""
        taken = []
        while True:
            try:
                req = self._urgent.get_nowait()
            except queue.Empty:
                break
            if req.take():
                taken.append(req)
        if not taken:
            return
        now = self._loop_t()
        for req in taken:
            self._estop(req, now)
        if not self._started:  # the start-up handshake owns the wire: the next cycle sends it
            self._after_write.extend(taken)
            return
        self._write_safe()
        written = time.monotonic()
        for req in taken:
            req.complete(LoopReply(True, self._sm.state.value,
                                   data={"written_monotonic_s": written}))
        self._publish_snapshot()

    def _check_reset(self, now: float) -> None:
        assert self._pending_reset is not None
        req, n0 = self._pending_reset
        f = self._frame
        cleared = (
            self._n - n0 >= 2  # a frame from after the acknowledgement
            and not self.board.link.needs_ack
            and f is not None
            and not f.status & _LATCHES
        )
        if cleared:
            self._pending_reset = None
            req.complete(self._finish_reset(req, now))
        elif self._n - n0 > RESET_WAIT_CYCLES:
            self._pending_reset = None
            req.complete(LoopReply(False, self._sm.state.value, "the control box did not clear "
                                   "its fault: check it (cable, power, emergency stop button), "
                                   "then reset again"))

    def _finish_reset(self, req: LoopRequest, now: float) -> LoopReply:
        self._supervisor.reset()
        self._transition(Command.RESET, req.source, now, fault_cleared=True)
        self._fault = None
        # release whatever is still bent from its measured state, then lower
        seq = self._new_sequencer()
        seq.vent(now, "reset: releasing the keels", None)
        self._seq = seq
        return LoopReply(True, self._sm.state.value)

    def _new_sequencer(self, target_n: float | None = None) -> FitSequencer:
        params = self.config.params
        fuzzy = self._fuzzy if params.strategy is Strategy.FAVIC else None
        bmi = self.config.sim_bmi
        expected = expected_contact_deg(bmi) if bmi is not None else None
        seq = FitSequencer(params, expected, fuzzy)
        if target_n is not None:
            seq.target_n = target_n
        return seq

    def _start_fit(self, req: LoopRequest, now: float) -> LoopReply:
        target = float(req.args.get("target_n", self.config.params.sequencer.target_n))
        strategy = req.args.get("strategy")
        params = self.config.params
        if strategy is not None and strategy != params.strategy.value:
            params = params.model_copy(update={"strategy": Strategy(strategy)})
        if params.strategy is Strategy.FAVIC and self._fuzzy is None:
            return LoopReply(False, self._sm.state.value, "the fuzzy system is not ready")
        fuzzy = self._fuzzy if params.strategy is Strategy.FAVIC else None
        # on the simulator the virtual patient is the body being fitted, whatever the record
        # says; on a real shield the patient record's BMI sets where contact is expected
        bmi = self.config.sim_bmi if self.config.sim_bmi is not None else req.args.get("bmi")
        expected = expected_contact_deg(bmi) if bmi is not None else None
        seq = FitSequencer(params, expected, fuzzy)
        self._transition(Command.FIT, req.source, now)
        seq.start_fit(now, target)
        self._seq = seq
        self._patient = req.args.get("patient")
        self._target_n = target
        self._strategy = params.strategy
        self._begin_session(req, params, target)
        return LoopReply(True, self._sm.state.value,
                         data={"target_n": target, "strategy": params.strategy.value})

    # -- training on the simulator (backend/service/training.py) -----------------------------
    def _train(self, req: LoopRequest, now: float) -> LoopReply:
        state = self._sm.state
        board = self.board
        if not isinstance(board, SimBoard):
            return LoopReply(False, state.value, "training needs the simulator board; this "
                             "service drives the real shield")
        if req.args.get("action") == "repair":  # any state: what the scenario broke is fixed
            if self._training is None:
                return LoopReply(False, state.value, "not in training mode")
            self._training.stop_script()
            board.repair()
            self._emit("training", req.source, "the scenario's faults were repaired",
                       {"active": True, "repaired": True, **self._training.info()})
            return LoopReply(True, state.value, data={"training": self._training.info()})
        if state is not State.STOWED or self._session:
            return LoopReply(False, state.value, "training can start or stop only while the "
                             "shield is stowed (reset a fault first; POST /training/repair "
                             "fixes what the scenario broke)")
        if req.args.get("action") == "stop":
            run = self._training
            self._training = None
            self.timing.period_s = self.config.period_s
            board.restore_link()
            if self._default_patient is not None:  # and every injected fault is gone
                board.replace_patient(self._default_patient)
                self.config.sim_bmi = self._default_patient.bmi
            self._emit("training", req.source, "training mode ended",
                       {"active": False, **(run.info() if run else {})})
            return LoopReply(True, state.value, data={"training": None})
        scenario: Scenario = req.args["scenario"]
        patient: VirtualPatient = req.args["patient"]
        speed = float(req.args.get("speed", 1.0))
        run = TrainingRun(scenario, patient, speed, req.args.get("strategy"), self.events.head)
        board.restore_link()
        board.replace_patient(patient)
        run.setup(board)
        self.config.sim_bmi = patient.bmi
        self.timing.period_s = self.config.period_s / speed
        self._training = run
        self._emit("training", req.source, f"training: {scenario.title} on {patient.id}"
                   f" at ×{speed:g}", {"active": True, **run.info()})
        return LoopReply(True, state.value, data={"training": run.info()})

    def _training_tick(self, now: float) -> None:
        run = self._training
        if run is None or not isinstance(self.board, SimBoard):
            return

        def fired(step: Step, t_s: float) -> None:
            self._emit("scenario", "scenario", step.text, {"action": step.action,
                                                             **step.args})

        run.tick(now, self.board, fired)

    # -- the fitting session (what the recorder stores) ---------------------------------------
    def _begin_session(self, req: LoopRequest, params: ControlParams, target: float) -> None:
        if self._session:
            self._end_session("interrupted")
        self._session_count += 1
        self._session = self._session_count
        self._session_flags = set()
        self._session_end_at = None
        info = self.board_info
        self._emit("session_start", req.source, "fitting session started", {
            "session": self._session, "patient": req.args.get("patient"),
            "strategy": params.strategy.value, "target_n": target,
            "params": params.model_dump(mode="json"),
            "limits": dataclasses.asdict(self.config.limits),
            "board_kind": info.kind if info else None, "board_id": info.board_id if info else None,
            "training": self._training is not None, "operator": req.source,
            "virtual_patient": self._training.patient.id if self._training else None,
            "scenario": self._training.scenario.id if self._training else None,
            "first_sample": self._n,
        })

    def _end_session(self, outcome: str) -> None:
        if not self._session:
            return
        self._emit("session_end", "loop", f"fitting session ended: {outcome}",
                   {"session": self._session, "outcome": outcome, "last_sample": self._n})
        self._session = 0
        self._session_end_at = None
        if not self._warm_frozen and self._warm_freeze_at is None:
            self._warm_freeze_at = self._loop_t() + WARM_FREEZE_DELAY_S

    def _freeze_warm(self) -> None:
        """Once, after the first session has been stored: move what the service built on the
        way (query caches, compiled statements, the recorder's and the routes' first-use
        objects: ~10 000) out of the collector's reach, as start() did with what existed then.

        Why: left in the oldest generation they are walked by every full collection — 3–5 ms
        with the GIL held, a late or missed cycle. Only the young generations are collected
        first (~1 ms, in this cycle's slack): an old object that is already garbage stays
        frozen, a bounded one-time cost; from here on the old generation holds only what is
        created later.
        """
        self._warm_freeze_at = None
        self._warm_frozen = True
        gc.collect(1)
        gc.freeze()

    def _session_progress(
        self, before: State, after: State, trigger: Command | Event, now: float
    ) -> None:
        if not self._session:
            return
        flags = self._session_flags
        if after is State.FITTED:
            flags.add("fitted")
        elif trigger is Event.FIT_ABORTED:
            flags.add("aborted")
        elif after in LATCHED and "fault" not in flags:
            flags.add("fault")
            self._session_end_at = now + FAULT_TAIL_S  # record the release, then end
        elif after is State.STOWED:
            outcome = ("fault" if "fault" in flags else "aborted" if "aborted" in flags
                       else "fitted" if "fitted" in flags else "retracted")
            self._end_session(outcome)

    def _configure(self, req: LoopRequest) -> LoopReply:
        state = self._sm.state
        if state in (State.FITTING, State.FITTED, State.RETRACTING):
            return LoopReply(False, state.value, "settings can only change while no fit is in "
                             "progress: retract the shield first")
        params = req.args.get("params")
        limits = req.args.get("limits")
        if params is not None:
            self.config.params = params
            spec = params.impedance.fuzzy_spec()
            self._fuzzy = shared_fuzzy(spec)  # cached per spec; built by the API beforehand
        if limits is not None:
            self.config.limits = limits
            self._supervisor = SafetySupervisor(limits)
        return LoopReply(True, state.value)

    def _transition(
        self, trigger: Command | Event, source: str, now: float, *, fault_cleared: bool = False
    ) -> None:
        before = self._sm.state
        try:
            after = self._sm.apply(trigger, t_s=max(now, 0.0), hatch_open=self._hatch_open(),
                                   fault_cleared=fault_cleared, source=source)
        except Refused as exc:
            log.debug("dropped %s in %s: %s", trigger, before, exc.reason)
            return
        if after is not before:
            self._session_progress(before, after, trigger, now)
            if self._training is not None:
                if after is State.FITTING:
                    self._training.anchor("fit", now)
                elif after is State.FITTED:
                    self._training.anchor("fitted", now)
            self._emit("state", source, f"{before.value} → {after.value}",
                       {"from": before.value, "to": after.value, "trigger": str(trigger)})
            bed = {State.RAISED: "raised", State.FITTED: "fitted", State.STOWED: "retracted",
                   State.FAULT: "fault", State.ESTOP: "fault"}.get(after)
            if bed is not None and not (bed == "retracted" and before is not State.LOWERING):
                self._emit(bed, source, STEP_TEXT[after].format(joint=0, fault=self._fault_text()),
                           {"from": before.value})

    def _fault_text(self) -> str:
        return self._fault["message"] if self._fault else ""

    # -- progress: lift and sequencer events ------------------------------------------------
    def _progress(self, now: float) -> None:
        state = self._sm.state
        frame = self._frame
        seq = self._seq
        if seq is not None and seq.events:
            evs, seq.events = seq.events, []
            for e in evs:
                self._emit("sequencer", "loop", e.message, {"event": e.kind, "joint": e.joint})
        if frame is None:
            return
        if state is State.RAISING and frame.status & _LIFT_UP:
            self._transition(Event.LIFT_UP_REACHED, "board", now)
        elif state is State.LOWERING and frame.status & _LIFT_DOWN:
            self._transition(Event.LOWERED, "board", now)
        elif state in (State.FITTING, State.FITTED, State.RETRACTING) and seq is not None and (
            seq.phase is Phase.VENTING and seq.t_fit_start is not None
        ):  # a fit's sequencer made itself safe (e.g. a joint whose sensors read nothing): a
            # fault to latch whatever a caregiver asked for since — a RETRACT taken in the
            # cycle after the vent must not let the shield stow and fit again unacknowledged.
            # (A reset's own sequencer vents on purpose while RETRACTING: it never fitted.)
            self._latch_sequencer_vent(seq)
        elif state is State.RETRACTING:
            if seq is None or seq.phase is Phase.RETRACTED:
                self._transition(Event.RETRACTED, "loop", now)
        elif state is State.FITTING and seq is not None:
            if seq.phase is Phase.HOLDING:
                self._transition(Event.FITTED, "loop", now)
            elif seq.phase is Phase.RETRACTING:  # the sequencer gave up
                self._transition(Event.FIT_ABORTED, "loop", now)
        elif state is State.FITTED and seq is not None and seq.phase is Phase.RETRACTING:
            self._transition(Event.FIT_ABORTED, "loop", now)

    # -- the command frame --------------------------------------------------------------------
    def _write(self, now: float) -> None:
        state = self._sm.state
        seq = self._seq
        frame = self._frame
        lift = 0
        estop = state is State.ESTOP and self._pending_reset is None
        valve, mask = VALVE_CENTRE_V, 0
        if state in (State.FAULT, State.ESTOP) or not self._started:
            valve, mask = VALVE_MIN_V, ALL_JOINTS_MASK  # the safe state: release force
        elif seq is not None and frame is not None and state in (
            State.FITTING, State.FITTED, State.RETRACTING
        ):
            a = seq.update(frame, now)
            valve, mask = a.valve_v, a.solenoid_mask
        elif state is State.RAISING:
            lift = 1
        elif state is State.LOWERING:
            lift = -1
            valve, mask = VALVE_MIN_V, ALL_JOINTS_MASK  # keels kept straight on the way down
        self._cmd_seq = (self._cmd_seq + 1) & 0xFFFF
        self.board.write(CommandFrame(valve, mask, lift, estop, self._cmd_seq))

    # -- publishing ---------------------------------------------------------------------------
    def _publish_sample(self, now: float) -> None:
        f = self._frame
        if f is None:
            return
        seq = self._seq
        cmd = tuple(jc.cmd_deg for jc in seq.joints) if seq is not None else (0.0,) * N_JOINTS
        target = seq.target_n if seq is not None else self._target_n
        self.samples.push(Sample(
            self._n, round(now, 4), f.force_n, f.angle_deg, cmd, target, self._sm.state.value,
            (seq.active or 0) if seq is not None else 0, f.faults, f.status, self._session,
        ))
        end = self._session_end_at
        if end is not None and now >= end:
            self._end_session("fault")

    def _publish_snapshot(self) -> None:
        sm = self._sm
        state = sm.state
        seq = self._seq
        f = self._frame
        link = self.link
        joint = (seq.active or 0) if seq is not None else 0
        self.snapshot = Snapshot(
            state=state.value,
            step=STEP_TEXT[state].format(joint=joint or 1, fault=self._fault_text()),
            available=tuple(c.value for c in sm.available(
                hatch_open=self._hatch_open(), fault_cleared=self._fault_cleared())),
            joint=joint,
            joint_phase=tuple(jc.phase.value for jc in seq.joints) if seq is not None
            else (JointPhase.IDLE.value,) * N_JOINTS,
            strategy=self._strategy.value,
            target_n=self._target_n,
            patient=self._patient,
            training=self._training.info() if self._training is not None else None,
            hatch_open=self._hatch_open(),
            fault=dict(self._fault) if self._fault else None,
            board_connected=bool(link and link.connected),
            board_needs_ack=bool(link is None or link.needs_ack),
            board_status=f.status if f else 0,
            board_faults=f.faults if f else 0,
            supply_kpa=f.supply_kpa if f else math.nan,
            t_s=self._loop_t(),
            cycles=self._n,
        )

    def _emit(self, kind: str, source: str, message: str, data: dict[str, Any]) -> None:
        self.events.push(LoopEvent(
            self.events.head, round(self._loop_t(), 4), _now_iso(), kind,
            self._sm.state.value, source, message, data,
        ))

    def _on_board_event(self, kind: str, message: str, code: int | None) -> None:
        self._emit("board", "board", message, {"event": kind, "code": code})
        if kind == "link_lost" and self._started:
            self._link_losses = self.board.link.link_losses
            self._latch("link_lost", _MSG_LINK_LOST, None, "board")
