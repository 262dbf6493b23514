"""The machine string every bench prints: it must tell two CPUs apart (bench/machine.py)."""

from __future__ import annotations

import os
import platform

from bench.machine import cpu_model, describe

_TWO_CPUS = """processor\t: 0
vendor_id\t: AuthenticAMD
model name\t: AMD EPYC  7B13
cpu MHz\t\t: 2245.780
cache size\t: 512 KB

processor\t: 1
vendor_id\t: AuthenticAMD
model name\t: Some Other CPU
cpu MHz\t\t: 1000.000
"""


def test_the_first_processors_model_and_clock_are_read() -> None:
    assert cpu_model(_TWO_CPUS) == "AMD EPYC 7B13 @ 2246 MHz"


def test_a_cpuinfo_without_a_clock_or_a_model() -> None:
    assert cpu_model("processor\t: 0\nmodel name\t: ARMv8 Processor\n") == "ARMv8 Processor"
    assert cpu_model("processor\t: 0\ncpu MHz\t: bad\nmodel name\t: X\n") == "X"
    # aarch64 kernels print no "model name" line at all
    assert cpu_model("processor\t: 0\nBogoMIPS\t: 50.00\nCPU part\t: 0xd0c\n") is None
    assert cpu_model("") is None


def test_describe_names_cores_python_and_this_cpu() -> None:
    text = describe()
    assert text.startswith(f"{os.cpu_count()} cores, ")
    assert f"Python {platform.python_version()}" in text
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            model = cpu_model(f.read())
    except OSError:
        model = None
    if model is not None:
        assert model.split(" @ ")[0] in text
