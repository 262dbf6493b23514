"""The firmware's C unit tests (device/firmware/tests), run on the host build.

test_proto checks the C codec against device/protocol_vectors.json — the vectors the Python
codec is tested with — through a header generated from that JSON at build time; test_board_logic
mirrors tests/device/test_board_logic.py; test_app runs the main loop on a fake board. The ARM
image is checked too when the cross compiler is there (`make test` installs it).
"""

from __future__ import annotations

import json
import re
import shutil
import struct
import subprocess
from pathlib import Path

from tests.firmware.conftest import FIRMWARE, ROOT, make, missing

VECTORS = json.loads((ROOT / "device" / "protocol_vectors.json").read_text(encoding="utf-8"))


def run_c_test(build: Path, name: str) -> int:
    """Run one C test binary; the number of checks it ran (it must fail none)."""
    done = subprocess.run([str(build / name)], capture_output=True, text=True, timeout=60,
                          check=False)
    assert done.returncode == 0, done.stdout + done.stderr
    m = re.search(rf"^{name}: (\d+) checks, 0 failed$", done.stdout, re.M)
    assert m, done.stdout
    return int(m.group(1))


def test_c_codec_passes_the_protocol_vectors(host_build: Path) -> None:
    assert run_c_test(host_build, "test_proto") >= 150


def test_the_c_vectors_are_generated_from_the_json(host_build: Path) -> None:
    header = (host_build / "vectors.h").read_text(encoding="ascii")
    assert "protocol_vectors.json" in header
    names = [v["name"] for v in VECTORS["frames"]] + [s["name"] for s in VECTORS["streams"]]
    assert len(names) >= 19
    for name in names:  # every vector reaches the C test, none is left behind
        assert f'"{name}"' in header, name
    for frame in VECTORS["frames"]:
        wire = ", ".join(f"0x{b:02x}" for b in bytes.fromhex(frame["hex"]))
        assert wire in header, frame["name"]


def test_c_board_logic_mirrors_the_python_reference(host_build: Path) -> None:
    assert run_c_test(host_build, "test_board_logic") >= 100


def test_c_main_loop_on_a_fake_board(host_build: Path) -> None:
    """app.c with a hand-driven clock: session, timeouts, lift, overrun, watchdog, rate limit."""
    assert run_c_test(host_build, "test_app") >= 1000


def test_arm_image_links_with_a_vector_table_and_fits() -> None:
    if shutil.which("arm-none-eabi-gcc") is None:
        missing("no arm-none-eabi-gcc (`make firmware` installs Debian's)")
    done = make("arm")
    assert done.returncode == 0, done.stdout + done.stderr
    assert re.search(r"text\s+data\s+bss", done.stdout), done.stdout  # the size report
    image = (FIRMWARE / "build" / "arm" / "shieldcare-fw.bin").read_bytes()
    assert 1024 < len(image) <= 512 * 1024
    sp, reset, _nmi, hard_fault = struct.unpack_from("<4I", image)
    assert sp == 0x2001_0000  # the top of the 64 KiB SRAM
    for vector in (reset, hard_fault):  # Thumb entry points inside the image
        assert vector & 1 and 0x0800_0000 <= vector - 1 < 0x0800_0000 + len(image)
    usart1 = struct.unpack_from("<I", image, 4 * (16 + 37))[0]
    assert usart1 & 1 and usart1 != hard_fault
    # the SysTick vector (exception 15) runs the 5 ms cycle: a handler of its own, in the image
    systick = struct.unpack_from("<I", image, 4 * 15)[0]
    default = struct.unpack_from("<I", image, 4 * 2)[0]  # NMI: the default handler
    assert systick & 1 and 0x0800_0000 <= systick - 1 < 0x0800_0000 + len(image)
    assert systick not in (default, hard_fault, usart1, reset)
