"""Commands handed from the API (asyncio) to the control loop thread, and their answers.

The API builds a :class:`LoopRequest`, submits it and waits (with a timeout) for the loop's
:class:`LoopReply`. The loop *takes* a request at the start of a cycle, or skips it if the API
has already given up on it: ``take()`` and ``cancel()`` race under a lock, so a request that
timed out (503) is never carried out later — nothing half done, nothing queued.
"""

from __future__ import annotations

import asyncio
import contextlib
import threading
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True, slots=True)
class LoopReply:
    """The loop's answer: ``ok`` and the state afterwards, or the refusal's reason."""

    ok: bool
    state: str
    reason: str = ""
    data: dict[str, Any] = field(default_factory=dict)


class LoopRequest:
    """One command for the loop: ``kind`` (a state-machine command, or ``hatch`` / ``params``),
    its arguments and who sent it. Completed exactly once."""

    __slots__ = ("_aio", "_done", "_fut", "_lock", "_state", "args", "kind", "reply", "source")

    def __init__(
        self,
        kind: str,
        args: dict[str, Any] | None = None,
        source: str = "system",
        aio_loop: asyncio.AbstractEventLoop | None = None,
    ) -> None:
        self.kind = kind
        self.args = args or {}
        self.source = source
        self.reply: LoopReply | None = None
        self._lock = threading.Lock()
        self._state = "pending"  # pending → taken → done, or pending → cancelled
        self._done = threading.Event()
        self._aio = aio_loop
        self._fut: asyncio.Future[LoopReply] | None = (
            aio_loop.create_future() if aio_loop is not None else None
        )

    # -- loop side ----------------------------------------------------------------------------
    def take(self) -> bool:
        """The loop starts on it; False if the API gave up first (then skip it)."""
        with self._lock:
            if self._state != "pending":
                return False
            self._state = "taken"
            return True

    def complete(self, reply: LoopReply) -> None:
        """The loop's answer (once)."""
        self.reply = reply
        self._state = "done"
        self._done.set()
        if self._fut is not None and self._aio is not None:
            # RuntimeError: the event loop has closed, nobody is waiting any more
            with contextlib.suppress(RuntimeError):
                self._aio.call_soon_threadsafe(self._resolve, reply)

    def _resolve(self, reply: LoopReply) -> None:
        if self._fut is not None and not self._fut.done():
            self._fut.set_result(reply)

    # -- API side -----------------------------------------------------------------------------
    def cancel(self) -> bool:
        """Give up if the loop has not taken it yet; True when it will never be carried out."""
        with self._lock:
            if self._state == "pending":
                self._state = "cancelled"
                return True
            return False

    @property
    def taken(self) -> bool:
        """The loop has started on it (its answer is coming)."""
        return self._state in ("taken", "done")

    def wait(self, timeout_s: float) -> LoopReply | None:
        """Block (a thread, not the event loop) until answered; None on timeout."""
        self._done.wait(timeout_s)
        return self.reply

    async def wait_async(self, timeout_s: float) -> LoopReply | None:
        """Await the answer (asyncio); None on timeout."""
        if self._fut is None:
            raise RuntimeError("created without an event loop: use wait()")
        try:
            return await asyncio.wait_for(asyncio.shield(self._fut), timeout_s)
        except TimeoutError:
            return self.reply
