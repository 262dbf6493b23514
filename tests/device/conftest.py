"""Fixtures for the board tests: emulators on real ptys and SerialBoards, always stopped.

Every emulator and SerialBoard a test starts is stopped (threads joined) at teardown.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

import pytest

from device.emulator import Emulator, EmulatorConfig
from device.serial_board import SerialBoard


@pytest.fixture
def emulator() -> Iterator[Callable[..., Emulator]]:
    """A factory: ``emulator(**EmulatorConfig fields)`` starts one in a thread."""
    started: list[Emulator] = []

    def start(**kw: Any) -> Emulator:
        emu = Emulator(EmulatorConfig(**kw))
        emu.start()
        started.append(emu)
        return emu

    yield start
    for emu in started:
        emu.stop()


@pytest.fixture
def serial_board() -> Iterator[Callable[..., SerialBoard]]:
    """A factory: ``serial_board(port, **options)``, connected; closed at teardown."""
    boards: list[SerialBoard] = []

    def connect(port: str, **kw: Any) -> SerialBoard:
        board = SerialBoard(port, **kw)
        boards.append(board)
        board.connect()
        return board

    yield connect
    for board in boards:
        board.close()
