"""The control loop thread on the simulator board: the cycle of DESIGN.md §4, faults, E-STOP.

Real threads and the real SimBoard (the plant behind the board's own safety logic); the loop
runs at 200 Hz on the wall clock, so these tests take a few seconds of real time each.
"""

from __future__ import annotations

import gc
import math
import time
from collections.abc import Iterator

import pytest

from backend.service import loop as loop_module
from backend.service.loop import ControlLoop, LoopConfig
from backend.service.requests import LoopReply, LoopRequest
from device.frames import SensorFrame, Status
from device.sim.patients import get_patient
from device.sim.plant import PlantConfig
from device.sim_board import SimBoard


def _loop(**plant: object) -> ControlLoop:
    patient = get_patient("person1")
    board = SimBoard(patient, PlantConfig(seed=0, **plant))  # type: ignore[arg-type]
    return ControlLoop(board, LoopConfig(sim_bmi=patient.bmi))


@pytest.fixture
def loop() -> Iterator[ControlLoop]:
    lp = _loop()
    lp.start()
    yield lp
    lp.stop()


def cmd(loop: ControlLoop, kind: str, **args: object) -> LoopReply:
    req = LoopRequest(kind, dict(args), source="user:test")
    loop.submit(req)
    reply = req.wait(2.0)
    assert reply is not None, f"{kind}: no answer from the loop"
    return reply


def wait_state(loop: ControlLoop, state: str, timeout_s: float) -> None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if loop.snapshot.state == state:
            return
        time.sleep(0.01)
    raise AssertionError(f"not {state} after {timeout_s} s: {loop.snapshot}")


def ready(loop: ControlLoop, timeout_s: float = 3.0) -> None:
    """Until the loop has cycled, stowed, and the board confirmed the start-up acknowledgement
    (a new Snapshot says "stowed" before the first cycle)."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        snap = loop.snapshot
        if snap.cycles > 0 and snap.state == "stowed" and not snap.board_needs_ack:
            return
        time.sleep(0.01)
    raise AssertionError(f"not ready after {timeout_s} s: {loop.snapshot}")


def start_fit(loop: ControlLoop, raised_within_s: float = 5.0) -> None:
    """Hatch open, raise, wait until raised, fit to 6 N (each command accepted)."""
    assert cmd(loop, "hatch", open=True).ok
    assert cmd(loop, "raise").ok
    wait_state(loop, "raised", raised_within_s)
    assert cmd(loop, "fit", target_n=6.0).ok


def fit_to_joint_2(loop: ControlLoop, raised_within_s: float = 5.0) -> None:
    """Start a fit and wait until joint 1 is fitted and pressing and joint 2 is moving."""
    start_fit(loop, raised_within_s)
    end = time.monotonic() + 10.0
    while loop.snapshot.joint < 2 and time.monotonic() < end:
        time.sleep(0.01)
    assert loop.snapshot.joint >= 2 and loop.snapshot.state == "fitting"


def kinds(loop: ControlLoop) -> list[str]:
    events, _, _ = loop.events.read(0)
    return [e.kind for e in events]


def test_starts_stowed_with_control_on(loop: ControlLoop) -> None:
    ready(loop)  # control came on by itself: nobody acknowledged
    assert loop.snapshot.fault is None
    assert "loop" in kinds(loop)


def test_raise_refused_while_hatch_closed_then_whole_cycle(
    loop: ControlLoop, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(loop_module, "WARM_FREEZE_DELAY_S", 0.5)
    reply = cmd(loop, "raise")
    assert not reply.ok and "hatch is closed" in reply.reason
    assert loop.snapshot.state == "stowed"
    assert cmd(loop, "hatch", open=True).ok
    assert cmd(loop, "raise").state == "raising"
    assert not cmd(loop, "fit", target_n=6.0).ok  # not raised yet: refused, not queued
    wait_state(loop, "raised", 5.0)
    reply = cmd(loop, "fit", target_n=6.0, patient="p")
    assert reply.ok and reply.state == "fitting"
    wait_state(loop, "fitted", 15.0)
    latest = loop.samples.latest()
    assert latest is not None
    for j, pair in enumerate(((0, 1), (2, 3), (4, 5), (6,))):
        feedback = min(latest.force_n[i] for i in pair)
        assert abs(feedback - 6.0) < 0.4, (j + 1, latest.force_n)
    assert max(latest.force_n) < 8.0
    assert cmd(loop, "retract").state == "retracting"
    wait_state(loop, "stowed", 10.0)
    got = kinds(loop)
    for k in ("raised", "fitted", "retracted", "session_start", "session_end"):
        assert k in got
    events, _, _ = loop.events.read(0)
    start = next(e for e in events if e.kind == "session_start")
    end = next(e for e in events if e.kind == "session_end")
    assert start.data["session"] == end.data["session"] == 1
    assert start.data["patient"] == "p" and start.data["params"]["strategy"] == "favic"
    assert end.data["outcome"] == "fitted"
    last = loop.samples.latest()
    assert last is not None and last.session == 0  # stowed again: not recording
    timing = loop.timing.snapshot()
    assert timing.cycles > 1000 and 190 < timing.rate_hz < 210
    # the first session stored: what the service built meanwhile is frozen, once
    frozen = gc.get_freeze_count()
    end_t = time.monotonic() + 3.0
    while not loop._warm_frozen and time.monotonic() < end_t:
        time.sleep(0.05)
    assert loop._warm_frozen and loop._warm_freeze_at is None
    assert gc.get_freeze_count() > frozen


def test_estop_latches_vents_and_reset_releases(loop: ControlLoop) -> None:
    start_fit(loop)
    time.sleep(1.5)  # joint 1 pressing
    reply = cmd(loop, "estop")
    assert reply.ok and reply.state == "estop"
    time.sleep(0.3)
    board = loop.board
    assert isinstance(board, SimBoard)
    applied = board.applied
    assert applied.valve_v == 0.0 and applied.solenoid_mask == 0b1111  # venting
    assert loop.snapshot.board_status & Status.ESTOP  # latched on the board too
    for kind in ("raise", "fit", "retract"):
        assert not cmd(loop, kind).ok
    assert loop.snapshot.state == "estop"  # latched
    time.sleep(0.5)
    assert max(board.plant.true_force_n) < 0.5  # released
    reply = cmd(loop, "reset")
    assert reply.ok, reply.reason
    wait_state(loop, "stowed", 8.0)
    assert loop.snapshot.fault is None
    ends = [e for e in loop.events.read(0)[0] if e.kind == "session_end"]
    assert [e.data["outcome"] for e in ends] == ["fault"]  # E-STOP ends it as a fault


def test_safety_trip_latches_fault_until_reset(loop: ControlLoop) -> None:
    cmd(loop, "hatch", open=True)
    cmd(loop, "raise")
    wait_state(loop, "raised", 5.0)
    board = loop.board
    assert isinstance(board, SimBoard)
    board.plant.supply_kpa = 20.0  # the air supply fails
    wait_state(loop, "fault", 1.0)
    fault = loop.snapshot.fault
    assert fault is not None and "supply" in fault["message"].lower()
    assert not cmd(loop, "fit", target_n=6.0).ok
    reply = cmd(loop, "reset")  # the cause is still there
    assert not reply.ok and loop.snapshot.state == "fault"
    board.plant.supply_kpa = 110.0
    time.sleep(0.05)
    reply = cmd(loop, "reset")
    assert reply.ok, reply.reason
    wait_state(loop, "stowed", 8.0)


def test_a_request_the_loop_never_took_is_never_carried_out() -> None:
    lp = _loop()
    lp.start()
    try:
        cmd(lp, "hatch", open=True)
        req = LoopRequest("raise", source="user:test")
        assert req.cancel()  # the API gave up before the loop took it (503)
        lp.submit(req)
        time.sleep(0.1)
        assert req.reply is None and lp.snapshot.state == "stowed"
    finally:
        lp.stop()


def test_not_stowed_at_start_latches_fault() -> None:
    lp = _loop(start_raised=True)
    lp.start()
    try:
        wait_state(lp, "fault", 2.0)
        fault = lp.snapshot.fault
        assert fault is not None and fault["code"] == "not_stowed"
        reply = cmd(lp, "reset")
        assert reply.ok, reply.reason
        wait_state(lp, "stowed", 8.0)  # released and lowered from where it was
    finally:
        lp.stop()


def test_samples_carry_nan_not_zero_for_a_dead_sensor(loop: ControlLoop) -> None:
    board = loop.board
    assert isinstance(board, SimBoard)
    board.plant.inject_sensor_fault(2, "nan")
    wait_state(loop, "fault", 1.0)
    latest = loop.samples.latest()
    assert latest is not None and math.isnan(latest.force_n[2])


class _BreakingBoard(SimBoard):
    """A board whose reads raise once ``broken`` is set: a bug inside the loop's cycle."""

    broken = False

    def read_latest(self) -> SensorFrame | None:
        if self.broken:
            raise RuntimeError("simulated bug")
        return super().read_latest()


def test_a_crashing_loop_leaves_the_shield_venting_and_says_so() -> None:
    patient = get_patient("person1")
    board = _BreakingBoard(patient, PlantConfig(seed=0))
    lp = ControlLoop(board, LoopConfig(sim_bmi=patient.bmi))
    lp.start()
    try:
        start_fit(lp)
        time.sleep(1.0)
        board.broken = True
        end = time.monotonic() + 2.0
        while lp.alive and time.monotonic() < end:
            time.sleep(0.01)
        assert not lp.alive
        assert lp.error is not None and "simulated bug" in lp.error
        applied = board.applied
        assert applied.valve_v == 0.0 and applied.solenoid_mask == 0b1111  # the vent command
        assert lp.snapshot.state == "fault"
        req = LoopRequest("raise", source="user:test")
        lp.submit(req)
        reply = req.wait(0.5)
        assert reply is not None and not reply.ok and "simulated bug" in reply.reason
    finally:
        lp.stop()
