"""The fault matrix at the control loop (issue 8): each fault injected into the simulated
board during a fit, what must happen, and within how many 5 ms cycles (loop time, so the
bound holds on a busy machine too). The fault is injected in the loop's own thread, in its
board write (where the plant steps), so the loop time of the injection is exact — a test thread
the machine held off between reading the time and injecting would charge its delay to the
loop. Every bound allows 2 cycles more than the rule itself.

| fault | must happen | within |
|---|---|---|
| link cut (cable pulled) | FAULT latched, control off until a person resets | 3 silent cycles + 2 |
| NaN from a sensor | FAULT (SENSOR_INVALID), venting | 1 cycle + 2 |
| raw count out of range | FAULT (SENSOR_INVALID / board sensor fault), venting | 1 + 2 |
| supply pressure lost | FAULT (SUPPLY_PRESSURE / board supply fault), venting | 1 + 2 |
| force above the ceiling | FAULT (FORCE_CEILING / board ceiling), the joint vents | 2 + 2 |

After each: every cylinder open to the valve and the valve retracting (the host's vent command
within 3 cycles; with the cable cut, the board's deadman within 50 ms + 3 cycles), and the
true force released below 0.5 N within 1 s of loop time.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator

import pytest

from backend.service.loop import ControlLoop, LoopConfig
from device.frames import CommandFrame
from device.sim.patients import get_patient
from device.sim.plant import PlantConfig
from device.sim_board import SimBoard
from tests.service.test_loop import cmd, fit_to_joint_2, wait_state

CYCLE_S = 0.005


def _cut(b: SimBoard) -> None:
    b.cut_link()


def _nan(b: SimBoard) -> None:
    b.plant.inject_sensor_fault(0, "nan")


def _out_of_range(b: SimBoard) -> None:
    b.plant.inject_sensor_fault(0, "out_of_range")


def _supply(b: SimBoard) -> None:
    b.plant.supply_kpa = 10.0


def _press(b: SimBoard) -> None:
    b.plant.shift(1, 6.0)  # the body pushed 6 mm into locked joint 1 at once


FAULTS: list[tuple[str, Callable[[SimBoard], None], int]] = [
    ("link_cut", _cut, 3 + 2),
    ("nan_sensor", _nan, 1 + 2),
    ("out_of_range", _out_of_range, 1 + 2),
    ("supply_lost", _supply, 1 + 2),
    ("over_ceiling", _press, 2 + 2),
]


@pytest.fixture
def fitting() -> Iterator[tuple[ControlLoop, SimBoard]]:
    patient = get_patient("person1")
    board = SimBoard(patient, PlantConfig(seed=0))
    loop = ControlLoop(board, LoopConfig(sim_bmi=patient.bmi))
    loop.start()
    try:
        fit_to_joint_2(loop)  # joint 1 fitted and pressing
        yield loop, board
    finally:
        loop.stop()


def inject_at_the_next_write(
    loop: ControlLoop, board: SimBoard, inject: Callable[[SimBoard], None],
    monkeypatch: pytest.MonkeyPatch,
) -> float:
    """Run ``inject`` in the loop's thread just before its next board write; return the loop
    time (s) of that cycle."""
    at: list[float] = []
    failed: list[Exception] = []
    write = board.write

    def inject_then_write(cmd: CommandFrame) -> None:
        if not at:
            t = loop._loop_t()
            try:
                inject(board)
            except Exception as exc:  # for the test thread: the loop must not die of it
                failed.append(exc)
            finally:
                at.append(t)  # last: the test thread reads ``failed`` once it sees this
        write(cmd)

    monkeypatch.setattr(board, "write", inject_then_write)
    end = time.monotonic() + 2.0
    while not at and time.monotonic() < end:
        time.sleep(0.001)
    assert at, "the loop wrote nothing for 2 s"
    if failed:
        raise failed[0]
    return at[0]


@pytest.mark.parametrize(("name", "inject", "cycles"), FAULTS, ids=[f[0] for f in FAULTS])
def test_fault_during_a_fit(
    fitting: tuple[ControlLoop, SimBoard], name: str, inject: Callable[[SimBoard], None],
    cycles: int, monkeypatch: pytest.MonkeyPatch,
) -> None:
    loop, board = fitting
    t_inject = inject_at_the_next_write(loop, board, inject, monkeypatch)
    wait_state(loop, "fault", 2.0)
    faults = [e for e in loop.events.read(0)[0] if e.kind == "fault"]
    assert faults, "no fault event"
    took = faults[0].t_s - t_inject
    assert took <= cycles * CYCLE_S + 1e-9, f"{name}: FAULT after {took * 1e3:.0f} ms"
    # the vent command at once — or, with the cable cut, the board's own deadman 50 ms after
    # the last command it got
    vent_within = (0.050 if name == "link_cut" else 0.0) + 3 * CYCLE_S
    t0 = loop.snapshot.t_s
    while loop.snapshot.t_s - t0 < vent_within and board.applied.solenoid_mask != 0b1111:
        time.sleep(0.001)
    applied = board.applied
    assert applied.valve_v == 0.0 and applied.solenoid_mask == 0b1111, applied  # venting
    t0 = loop.snapshot.t_s
    while loop.snapshot.t_s - t0 < 1.0 and max(board.plant.true_force_n) >= 0.5:
        time.sleep(0.01)
    assert max(board.plant.true_force_n) < 0.5, "the force was not released within 1 s"
    assert not cmd(loop, "fit", target_n=6.0).ok  # latched: nothing resumes
    assert loop.snapshot.state == "fault"
