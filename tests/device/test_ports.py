"""Finding the board's port (device/ports.py): a path as given, USB VID:PID, serial number."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from serial.tools.list_ports_common import ListPortInfo

from device.ports import BoardNotFoundError, find_port, parse_vid_pid


def port(device: str, vid: int | None, pid: int | None, serial: str | None) -> ListPortInfo:
    info = ListPortInfo(device, skip_link_detection=True)
    info.vid, info.pid, info.serial_number = vid, pid, serial
    info.description = "STM32 Virtual ComPort" if vid == 0x0483 else "USB serial"
    return info


PORTS = [
    port("/dev/ttyACM0", 0x0483, 0x5740, "3400470012"),
    port("/dev/ttyACM1", 0x0483, 0x5740, "2200110099"),
    port("/dev/ttyUSB0", 0x0403, 0x6001, "FT12345"),
    port("/dev/ttyS0", None, None, None),
]


def test_a_path_is_returned_as_given(tmp_path: Path) -> None:
    master, slave = os.openpty()
    try:
        pts = os.ttyname(slave)
        assert find_port(path=pts) == pts
        link = tmp_path / "usb-STMicroelectronics_ShieldCare_3400470012-if00"
        link.symlink_to(pts)
        assert find_port(path=str(link)) == str(link)  # not resolved: re-followed on reconnect
    finally:
        os.close(master)
        os.close(slave)


def test_a_missing_path_lists_what_there_is() -> None:
    with pytest.raises(BoardNotFoundError) as err:
        find_port(path="/dev/serial/by-id/usb-nothing", ports=PORTS)
    text = str(err.value)
    assert "/dev/serial/by-id/usb-nothing does not exist" in text
    assert "/dev/ttyUSB0 (VID:PID 0403:6001, serial FT12345" in text and "/dev/serial/by-id" in text


def test_by_vid_pid_and_serial_number() -> None:
    assert find_port("0403:6001", ports=PORTS) == "/dev/ttyUSB0"
    assert find_port(serial_number="2200110099", ports=PORTS) == "/dev/ttyACM1"
    assert find_port("0483:5740", "3400470012", ports=PORTS) == "/dev/ttyACM0"
    with pytest.raises(BoardNotFoundError, match="2 serial ports match USB VID:PID 0483:5740"):
        find_port("0483:5740", ports=PORTS)
    found = r"no serial port with USB VID:PID 1209:0001; found: /dev/ttyACM0 .*/dev/ttyS0 \(VID"
    with pytest.raises(BoardNotFoundError, match=found):
        find_port("1209:0001", ports=PORTS)
    with pytest.raises(BoardNotFoundError, match="found: no serial ports"):
        find_port(serial_number="x", ports=[])


def test_bad_or_missing_criteria() -> None:
    assert parse_vid_pid(" 0483:5740 ") == (0x0483, 0x5740)
    for text in ("0483", "0483:", "xyz:1", "12345:1", "1:2:3"):
        with pytest.raises(ValueError, match="two hex numbers"):
            parse_vid_pid(text)
    with pytest.raises(BoardNotFoundError, match="no board port given"):
        find_port(ports=PORTS)
