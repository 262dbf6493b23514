"""Helpers for the board tests: a minimal 200 Hz host loop and a wall-clock poll."""

from __future__ import annotations

import time
from collections.abc import Callable

from device.frames import CommandFrame, SensorFrame
from device.serial_board import SerialBoard
from device.sim.pacing import Pacer

PERIOD_S = 0.005
ACK_RETRY_CYCLES = 30


def hold(seq: int) -> CommandFrame:
    """Valve centred, everything locked: a command that moves nothing."""
    return CommandFrame(5.0, 0, 0, False, seq)


class Host:
    """The control loop in miniature: read_latest → write, every 5 ms on absolute deadlines."""

    def __init__(self, board: SerialBoard) -> None:
        self.board = board
        self.seq = 0
        self.cycle = 0
        self.frames: list[tuple[int, SensorFrame]] = []  #: (cycle, frame)
        # Late by more than a period, skip the missed deadlines as the real loop does
        # (backend/service/timing.py) rather than run them back to back: three back-to-back
        # reads find no new frame and the host would declare a steady link lost.
        self.pacer = Pacer(PERIOD_S, max_catchup_s=PERIOD_S)
        self.pacer.start()

    def run(
        self,
        n: int,
        command: Callable[[int], CommandFrame] = hold,
        until: Callable[[Host], bool] | None = None,
        write: bool = True,
    ) -> bool:
        """Up to ``n`` cycles; True as soon as ``until`` holds (checked after each read)."""
        for _ in range(n):
            self.cycle += 1
            frame = self.board.read_latest()
            if frame is not None:
                self.frames.append((self.cycle, frame))
            if until is not None and until(self):
                return True
            if write:
                self.seq = (self.seq + 1) & 0xFFFF
                self.board.write(command(self.seq))
            self.pacer.wait()
        return until is None

    @property
    def last(self) -> SensorFrame:
        return self.frames[-1][1]

    def acknowledge(self, n: int = 200, command: Callable[[int], CommandFrame] = hold) -> None:
        """Acknowledge and run until the board confirmed it (fails the test otherwise).

        Asks again every ACK_RETRY_CYCLES while unanswered: on a loaded machine a spurious
        link loss (the emulator starved for 15 ms) cancels a pending acknowledgement.
        """
        for k in range(n):
            if k % ACK_RETRY_CYCLES == 0:
                self.board.acknowledge()
            self.run(1, command)
            if any(e.kind == "acknowledged" for e in self.board.take_events()):
                return
        raise AssertionError(f"not acknowledged: {self.board.link}")


def wait_for(predicate: Callable[[], bool], timeout_s: float, poll_s: float = 0.002) -> bool:
    """Poll ``predicate`` until true or ``timeout_s`` (wall) passes."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(poll_s)
    return predicate()
