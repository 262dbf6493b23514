"""Finding the board's serial port by path, /dev/serial/by-id/ link, USB VID:PID or serial number.

Matching uses serial.tools.list_ports; every error lists the ports and by-id links found.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

from serial.tools import list_ports
from serial.tools.list_ports_common import ListPortInfo

from device.board import BoardError

#: STMicroelectronics' USB CDC virtual COM port, what the STM32 firmware enumerates as
DEFAULT_VID_PID = "0483:5740"
BY_ID_DIR = Path("/dev/serial/by-id")


class BoardNotFoundError(BoardError):
    """No port (or more than one) matches what was asked for."""


def parse_vid_pid(text: str) -> tuple[int, int]:
    """``"0483:5740"`` → (0x0483, 0x5740); ValueError for anything else."""
    parts = text.strip().split(":")
    try:
        if len(parts) != 2 or not all(1 <= len(p) <= 4 for p in parts):
            raise ValueError
        vid, pid = (int(p, 16) for p in parts)
    except ValueError:
        raise ValueError(
            f"USB VID:PID must be two hex numbers like 0483:5740, got {text!r}"
        ) from None
    return vid, pid


def describe_port(port: ListPortInfo) -> str:
    """One line: device, VID:PID, serial number, description."""
    ids = f"{port.vid:04x}:{port.pid:04x}" if port.vid is not None and port.pid is not None else "-"
    return f"{port.device} (VID:PID {ids}, serial {port.serial_number or '-'}, {port.description})"


def _found(ports: list[ListPortInfo]) -> str:
    by_id = sorted(str(p) for p in BY_ID_DIR.iterdir()) if BY_ID_DIR.is_dir() else []
    listed = "; ".join(describe_port(p) for p in ports) or "no serial ports"
    links = ", ".join(by_id) or "none"
    return f"found: {listed}; {BY_ID_DIR}: {links}"


def find_port(
    vid_pid: str | None = None,
    serial_number: str | None = None,
    path: str | None = None,
    *,
    ports: Iterable[ListPortInfo] | None = None,
) -> str:
    """The device path of the board.

    ``path`` (a device such as /dev/ttyACM0 or /dev/pts/3, or a /dev/serial/by-id/ link) wins
    and is returned as given, so a by-id link is re-followed on every reconnect. Otherwise the
    ports from ``list_ports.comports()`` (or ``ports``) are matched on ``vid_pid`` and/or
    ``serial_number``; exactly one must match. BoardNotFoundError lists what was found.
    """
    if path:
        if os.path.exists(path):
            return path
        available = list(ports) if ports is not None else list(list_ports.comports())
        raise BoardNotFoundError(f"serial port {path} does not exist; {_found(available)}")
    if vid_pid is None and serial_number is None:
        raise BoardNotFoundError(
            "no board port given: name a port (--serial-port) or a USB VID:PID or serial number"
        )
    want = parse_vid_pid(vid_pid) if vid_pid is not None else None
    available = list(ports) if ports is not None else list(list_ports.comports())
    matches = [
        p
        for p in available
        if (want is None or (p.vid, p.pid) == want)
        and (serial_number is None or p.serial_number == serial_number)
    ]
    asked = " and ".join(
        s
        for s in (
            f"USB VID:PID {vid_pid}" if vid_pid is not None else "",
            f"serial number {serial_number}" if serial_number is not None else "",
        )
        if s
    )
    if not matches:
        raise BoardNotFoundError(f"no serial port with {asked}; {_found(available)}")
    if len(matches) > 1:
        several = "; ".join(describe_port(p) for p in matches)
        raise BoardNotFoundError(
            f"{len(matches)} serial ports match {asked}: {several}; "
            "give the serial number or the port"
        )
    return str(matches[0].device)
