"""The service's threads and their priorities (backend/service/priority.py), in a child
process so that the test run keeps its own."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from backend.service.priority import lift_threads

_CHILD = r"""
import json, os, sys, threading
from backend.service.priority import lift_threads

base = os.getpriority(os.PRIO_PROCESS, 0)

def permitted():
    try:  # decided independently of the code under test: may this process go below 0?
        os.setpriority(os.PRIO_PROCESS, 0, -1)
        os.setpriority(os.PRIO_PROCESS, 0, base)
        return True
    except OSError:
        return False

started, go, ids, later = threading.Event(), threading.Event(), {}, {}
def idle(name):
    ids[name] = threading.get_native_id()
    started.set()
    go.wait()
def starter():  # a thread started after lift_threads, by a lifted thread: inherits
    t = threading.Thread(target=lambda: later.update(
        nice=os.getpriority(os.PRIO_PROCESS, threading.get_native_id())))
    t.start(); t.join()
a = threading.Thread(target=idle, args=("a",)); a.start(); started.wait(); started.clear()
b = threading.Thread(target=idle, args=("b",)); b.start(); started.wait()
can = permitted()
result = lift_threads(int(sys.argv[1]), skip=frozenset({ids["b"]}))
nice = {k: os.getpriority(os.PRIO_PROCESS, v) for k, v in ids.items()}
nice["main"] = os.getpriority(os.PRIO_PROCESS, threading.get_native_id())
s = threading.Thread(target=starter); s.start(); s.join()
go.set(); a.join(); b.join()
print(json.dumps({"base": base, "permitted": can, "result": result, "nice": nice,
                  "later": later["nice"]}))
"""


def _run(nice: int) -> dict[str, object]:
    out = subprocess.run([sys.executable, "-c", _CHILD, str(nice)], capture_output=True,
                         text=True, check=True)
    result: dict[str, object] = json.loads(out.stdout)
    return result


def test_every_thread_but_the_skipped_one_gets_the_nice_value_and_new_ones_inherit_it() -> None:
    r = _run(-3)
    nice = r["nice"]
    assert isinstance(nice, dict)
    if r["permitted"]:
        assert r["result"] == "nice -3"
        assert nice["main"] == -3 and nice["a"] == -3  # every thread, not only the caller
        assert nice["b"] == r["base"]  # skipped (the loop thread, which has its own)
        assert r["later"] == -3  # a thread started afterwards inherits it
    else:  # no CAP_SYS_NICE here: said so, and nothing changed
        assert str(r["result"]).startswith("refused")
        assert set(nice.values()) == {r["base"]}


def test_zero_leaves_the_threads_alone_and_a_positive_value_is_refused() -> None:
    r = _run(0)
    assert r["result"] == "unchanged"
    assert isinstance(r["nice"], dict) and set(r["nice"].values()) == {r["base"]}
    with pytest.raises(ValueError, match="≤ 0"):
        lift_threads(3)
