"""What the service runs: the board from the settings, the control loop, the audit of its events.

:class:`Runtime` is built by the app's lifespan. ``drain_events_forever()`` is an asyncio task
that copies the loop's events into the audit trail (in a worker thread, batched), so the loop
never touches the database.
"""

from __future__ import annotations

import asyncio
import logging
import os
import threading

from backend.service.loop import ControlLoop, LoopConfig, LoopEvent
from backend.settings import Settings
from backend.storage.audit import AuditLog
from device.board import Board, make_board

log = logging.getLogger("shieldcare.runtime")
AUDITED = frozenset({"state", "fault", "trip", "board", "sequencer", "loop"})
DRAIN_PERIOD_S = 0.1


def actor_kind(source: str) -> str:
    """The audit's actor kind for a loop event's source."""
    if source.startswith("user:"):
        return "user"
    if source.startswith("key:"):
        return "api_key"
    if source in ("safety", "board"):
        return source
    return "system"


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
            ),
        )
        self._cursor = 0

    def start(self) -> None:
        """Connect the board and start the loop thread (raises BoardError); then lower the
        calling thread's priority (``settings.web_nice``) — the web side's event loop, whose
        worker threads inherit it — so that on a busy machine the scheduler wakes the control
        loop first. Lowering a priority needs no privilege; the loop keeps the process's own."""
        self.loop.start()
        nice = self.settings.web_nice
        if nice > 0 and hasattr(os, "setpriority"):
            try:
                tid = threading.get_native_id()
                os.setpriority(os.PRIO_PROCESS, tid, os.getpriority(os.PRIO_PROCESS, tid) + nice)
            except OSError as exc:  # not fatal: only the timing margin is smaller
                log.warning("could not lower the web threads' priority: %s", exc)

    def stop(self) -> None:
        """Stop and join the loop; the board is left in its safe state."""
        self.loop.stop()
        self.drain_once()

    def drain_once(self) -> int:
        """Copy new loop events into the audit trail (blocking; a worker thread). Returns how
        many were recorded."""
        events, self._cursor, lost = self.loop.events.read(self._cursor)
        if lost:
            self.audit.record("system", "events_lost", {"count": lost}, kind="system")
        n = 0
        for ev in events:
            if ev.kind in AUDITED:
                self._record(ev)
                n += 1
        return n

    def _record(self, ev: LoopEvent) -> None:
        detail = {"message": ev.message, "state": ev.state, "t_s": ev.t_s, "time": ev.wall,
                  **ev.data}
        self.audit.record(ev.source, ev.kind, detail, kind=actor_kind(ev.source))

    async def drain_events_forever(self) -> None:
        """The asyncio task: drain every DRAIN_PERIOD_S until cancelled."""
        while True:
            try:
                await asyncio.to_thread(self.drain_once)
            except Exception:  # the audit must not take the service down; it logs
                log.exception("could not record loop events")
            await asyncio.sleep(DRAIN_PERIOD_S)
