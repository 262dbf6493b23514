"""Scheduling priority for the control loop thread.

On a busy 2-core machine the scheduler, not the code, decides how late a sleeping thread wakes.
``promote()`` is called by the loop thread itself: it asks for ``SCHED_FIFO`` (a real-time
priority, below the kernel's own threads), else a negative nice value, else stays as it is and
says so. Either needs CAP_SYS_NICE (root, or ``cap_add: [SYS_NICE]`` in docker-compose.yml);
without it the loop runs at normal priority and only ``web_nice`` (the web threads below it)
helps. The loop sleeps ~90 % of each 5 ms period, so a real-time priority cannot starve the
machine.

``lift_threads()`` is for every other thread of the service. They share the interpreter lock
with the loop: when the loop wakes and one of them holds the lock, the loop waits for it, and
if the scheduler has just given that thread's CPU to another program, the loop waits a whole
time slice (measured in the soak: 5–7 ms misses with the machine itself not stalled). A nice
value below the machine's ordinary programs (−5 by default, ``settings.service_nice``) keeps the
lock holder running; it is still a fair share, not a real-time priority, so a busy web thread
cannot starve the machine.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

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


def lift_threads(nice: int, skip: frozenset[int] = frozenset()) -> str:
    """Set the nice value of every thread of this process but ``skip`` (native ids) to
    ``nice`` (≤ 0); threads started later inherit it from the thread that starts them.

    Returns what happened, for ``/health``: ``"nice -5"``, ``"unchanged"`` (0 asked) or
    ``"refused: …"`` (no CAP_SYS_NICE and no nice rlimit: the threads keep their priority).
    """
    if nice > 0:
        raise ValueError(f"service_nice raises priority only (≤ 0), got {nice}")
    if nice == 0 or not hasattr(os, "setpriority"):
        return "unchanged"
    try:
        tids = [int(t.name) for t in Path("/proc/self/task").iterdir()]
    except OSError:
        tids = [0]  # no procfs: the calling thread only
    for tid in tids:
        if tid in skip:
            continue
        try:
            os.setpriority(os.PRIO_PROCESS, tid, nice)  # Linux: a thread id, this thread alone
        except ProcessLookupError:
            continue  # the thread ended meanwhile
        except OSError as exc:
            log.warning("the service's threads keep their priority (%s): the control loop may "
                        "wait for one that another program preempted", exc)
            return f"refused: {exc.strerror or exc}"
    return f"nice {nice}"
