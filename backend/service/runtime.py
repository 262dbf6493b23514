"""What the service runs: the board from the settings, the control loop, and the recorder.

:class:`Runtime` is built by the app's lifespan. The recorder thread
(backend/service/recorder.py) stores the fitting sessions and their samples and copies the
loop's events into the audit trail (batched, linked to their session), so the loop never
touches the database.
"""

from __future__ import annotations

import logging
import os
import threading

from backend.service import priority
from backend.service.loop import ControlLoop, LoopConfig
from backend.service.recorder import Recorder, actor_kind
from backend.settings import Settings
from backend.storage.audit import AuditLog
from device.board import Board, make_board

log = logging.getLogger("shieldcare.runtime")
#: the loop's event kinds copied to the audit trail (the recorder adds session_start/_end)
AUDITED = frozenset({"state", "fault", "trip", "board", "sequencer", "loop"})
__all__ = ["AUDITED", "Runtime", "actor_kind"]


class Runtime:
    """The board and the loop of one service process."""

    def __init__(
        self, settings: Settings, audit: AuditLog, *, board: object | None = None
    ) -> None:
        self.settings = settings
        self.audit = audit
        bmi = None
        if board is None:
            board = make_board(
                settings.board,
                patient_id=settings.sim_patient,
                seed=settings.sim_seed,
                serial_port=settings.serial_port,
            )
        if settings.board == "sim":
            from device.sim.patients import get_patient

            try:
                bmi = get_patient(settings.sim_patient).bmi
            except KeyError:
                bmi = None
        assert isinstance(board, Board)
        self.board: Board = board
        self.loop = ControlLoop(
            board,
            LoopConfig(
                period_s=settings.loop_period_s,
                hatch_source=settings.hatch_source,
                sim_bmi=bmi,
                realtime=settings.loop_realtime,
                gc_mode=settings.loop_gc,
            ),
        )
        self.recorder = Recorder(audit.db, self.loop.samples, self.loop.events, audited=AUDITED)
        #: what the service's other threads got (priority.lift_threads), for GET /health
        self.threads_priority = "not started"

    def start(self) -> None:
        """Mark the sessions a dead process left open ``interrupted``; connect the board and
        give the service's threads ``settings.service_nice`` (priority.lift_threads);
        start the loop thread (raises BoardError) and the recorder; then lower the
        calling thread's priority (``settings.web_nice``) — the web side's event loop, whose
        worker threads inherit it — so that on a busy machine the scheduler wakes the control
        loop first. Lowering a priority needs no privilege; the loop keeps the process's own."""
        try:
            self.recorder.recover()
        except Exception:  # not fatal: they are marked at the next start
            log.exception("could not mark the sessions left open as interrupted")
        # before the threads start, so that the recorder and the loop (until it turns
        # real-time) inherit it; the web side's workers inherit it from this thread
        self.threads_priority = priority.lift_threads(self.settings.service_nice)
        self.loop.start()
        self.recorder.start()
        nice = self.settings.web_nice
        if nice > 0 and hasattr(os, "setpriority"):
            try:
                tid = threading.get_native_id()
                os.setpriority(os.PRIO_PROCESS, tid, os.getpriority(os.PRIO_PROCESS, tid) + nice)
            except OSError as exc:  # not fatal: only the timing margin is smaller
                log.warning("could not lower the web threads' priority: %s", exc)

    def stop(self) -> None:
        """Stop and join the loop (the board is left in its safe state), then the recorder,
        which writes what is left."""
        self.loop.stop()
        self.recorder.stop()
