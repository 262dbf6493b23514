"""What machine a benchmark ran on, in the docs/PERFORMANCE.md format.

Every bench prints this in its JSON (``machine``). The CPU model and clock are part of it because
this workplace's machines of one kind are not all the same: on 2026-12-16 the same commit ran
``bench/simulate.py`` 2.2× slower than on 2026-12-14, on a machine with the same cores, memory
and Python but another CPU. Figures from two machines are comparable only if this string says
they came from the same one.
"""

from __future__ import annotations

import os
import platform
from pathlib import Path

_CPUINFO = Path("/proc/cpuinfo")


def cpu_model(cpuinfo: str) -> str | None:
    """``"<model name> @ <MHz> MHz"`` of the first processor in a /proc/cpuinfo text, or None.

    The clock is the one the kernel reported at that moment (it varies with frequency scaling),
    rounded to the MHz; without a ``cpu MHz`` line only the model is given.
    """
    model: str | None = None
    mhz: str | None = None
    for line in cpuinfo.splitlines():
        key, sep, value = line.partition(":")
        if not sep:
            if model is not None:  # the first processor's block has ended
                break
            continue
        key, value = key.strip(), value.strip()
        if key == "model name" and model is None and value:
            model = " ".join(value.split())
        elif key == "cpu MHz" and mhz is None and value:
            try:
                mhz = f"{float(value):.0f}"
            except ValueError:
                mhz = None
    if model is None:
        return None
    return f"{model} @ {mhz} MHz" if mhz else model


def describe() -> str:
    """Cores, memory, CPU, Python and OS, e.g. ``2 cores, 24 GiB, AMD EPYC @ 2246 MHz,
    Python 3.11.7, Debian 12``; a part that cannot be read is left out."""
    parts = [f"{os.cpu_count()} cores"]
    try:
        mem = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
        parts.append(f"{mem / 2**30:.0f} GiB")
    except (ValueError, OSError, AttributeError):
        pass
    try:
        cpu = cpu_model(_CPUINFO.read_text(encoding="utf-8", errors="replace"))
    except OSError:
        cpu = None
    parts.append(cpu or platform.processor() or platform.machine())
    parts.append(f"Python {platform.python_version()}")
    os_name = platform.system()
    try:
        info = platform.freedesktop_os_release()
        os_name = info.get("NAME", os_name).split()[0] + " " + info.get("VERSION_ID", "")
    except OSError:
        pass
    parts.append(os_name.strip())
    return ", ".join(p for p in parts if p)
