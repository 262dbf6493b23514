"""Scheduling priority for the control loop thread.

On a busy 2-core machine the scheduler, not the code, decides how late a sleeping thread wakes.
``promote()`` is called by the loop thread itself: it asks for ``SCHED_FIFO`` (a real-time
priority, below the kernel's own threads), else a negative nice value, else stays as it is and
says so. Either needs CAP_SYS_NICE (root, or ``cap_add: [SYS_NICE]`` in docker-compose.yml);
without it the loop runs at normal priority and only ``web_nice`` (the web threads below it)
helps. The loop sleeps ~90 % of each 5 ms period, so a real-time priority cannot starve the
machine.
"""

from __future__ import annotations

import logging
import os

log = logging.getLogger("shieldcare.loop")
FIFO_PRIORITY = 10  #: of 1–99; the kernel's own RT threads are at 50 and 99
NICE = -10


def promote(enabled: bool = True) -> str:
    """Raise the calling thread's priority; return what it got: fifo, nice or normal."""
    if not enabled:
        return "normal"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(FIFO_PRIORITY))
        return "fifo"
    except (OSError, AttributeError):
        pass
    try:
        os.setpriority(os.PRIO_PROCESS, 0, NICE)  # on Linux, 0 = the calling thread
        return "nice"
    except (OSError, AttributeError):
        log.warning("the control loop runs at normal priority (no CAP_SYS_NICE): its timing "
                    "depends on how busy the machine is")
        return "normal"
