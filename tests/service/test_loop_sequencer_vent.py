"""A fault the sequencer finds itself latches, whatever a caregiver asks in the same moment.

The loop is stepped cycle by cycle here (no thread), so the request lands in exactly the cycle
after the sequencer vented: the case a threaded test can only hit by luck. Before the fix a
RETRACT taken then moved the state to RETRACTING, the fault was never latched, and the shield
stowed and accepted a new raise and fit with the sensor still broken (DESIGN.md §5: faults
latch until a person acknowledges them).
"""

from __future__ import annotations

from collections.abc import Callable

import pytest

from backend.control.sequencer import Phase
from backend.experiments.run import shared_fuzzy
from backend.service.loop import ControlLoop, LoopConfig
from backend.service.requests import LoopRequest
from device.sim.patients import get_patient
from device.sim.plant import PlantConfig
from device.sim_board import SimBoard

P4 = 6  #: the sensor index of keel 4's single sensor


def _stepped_loop() -> tuple[ControlLoop, SimBoard]:
    patient = get_patient("person3")
    board = SimBoard(patient, PlantConfig(seed=0))
    lp = ControlLoop(board, LoopConfig(sim_bmi=patient.bmi, realtime=False))
    # what start() does before its thread, without the thread
    lp._fuzzy = shared_fuzzy(lp.config.params.impedance.fuzzy_spec())
    board.connect()
    lp.board_info = board.identity
    return lp, board


def _request(lp: ControlLoop, kind: str, **args: object) -> LoopRequest:
    req = LoopRequest(kind, dict(args), source="user:test")
    lp._requests.put(req)
    return req


def _cycles(lp: ControlLoop, n: int, until: Callable[[ControlLoop], bool]) -> None:
    for _ in range(n):
        lp._cycle_once(False)
        if until(lp):
            return
    raise AssertionError(f"not reached in {n} cycles: state {lp._sm.state.value}")


def _fit_until_the_sequencer_vents(lp: ControlLoop, board: SimBoard) -> None:
    board.plant.inject_sensor_fault(P4, "stuck")  # P4 reads ~0 N: joint 4 presses unseen
    for _ in range(60):  # the loop takes control from the board's first frames
        lp._cycle_once(False)
    _request(lp, "hatch", open=True)
    _request(lp, "raise")
    _cycles(lp, 2000, lambda x: x._sm.state.value == "raised")
    fit = _request(lp, "fit", target_n=6.0)
    _cycles(lp, 6000, lambda x: x._seq is not None and x._seq.phase is Phase.VENTING)
    assert fit.reply is not None and fit.reply.ok


@pytest.mark.parametrize("request_kind", [None, "retract"])
def test_a_sequencer_vent_latches_even_with_a_retract_in_the_next_cycle(
        request_kind: str | None) -> None:
    lp, board = _stepped_loop()
    _fit_until_the_sequencer_vents(lp, board)
    assert lp._sm.state.value == "fitting"  # vented inside this cycle's write; not latched yet
    retract = _request(lp, request_kind) if request_kind else None
    lp._cycle_once(False)
    assert lp._sm.state.value == "fault"
    assert lp._fault is not None and lp._fault["code"] == "sequencer_vent"
    assert lp._fault["joint"] == 4
    if retract is not None:
        assert retract.reply is not None and not retract.reply.ok
        assert retract.reply.reason.startswith("a fault stopped the fit: joint 4 is held back")
        refused = [e for e in lp.events.read(0)[0] if e.kind == "refused"]
        assert refused and refused[-1].data["command"] == "retract"
    # it stays latched: the shield never stows on its own, and a new fit is refused
    for _ in range(2000):
        lp._cycle_once(False)
    assert lp._sm.state.value == "fault"
    refit = _request(lp, "fit", target_n=6.0)
    lp._cycle_once(False)
    assert refit.reply is not None and not refit.reply.ok


def _until_state(lp: ControlLoop, states: tuple[str, ...], n: int) -> str:
    _cycles(lp, n, lambda x: x._sm.state.value in states)
    return lp._sm.state.value


@pytest.mark.parametrize("between", ["retract", "estop_and_reset"])
def test_a_second_fit_on_the_same_loop_fits_like_the_first(between: str) -> None:
    # after the shield has been lowered once its cylinders hold retract pressure and a piston
    # takes up to 55 ms to break away: the approach's stall rule must not read that as a
    # keel held back (a first version did, on every fit after the first — found in review)
    lp, _ = _stepped_loop()
    for _ in range(60):
        lp._cycle_once(False)
    _request(lp, "hatch", open=True)
    for k in range(2):
        _request(lp, "raise")
        assert _until_state(lp, ("raised",), 3000) == "raised"
        fit = _request(lp, "fit", target_n=6.0)
        state = _until_state(lp, ("fitted", "fault"), 10000)
        assert fit.reply is not None and fit.reply.ok
        assert state == "fitted", (k, lp._fault)
        if between == "retract":
            _request(lp, "retract")
        else:
            _request(lp, "estop")
            _until_state(lp, ("estop",), 10)
            for _ in range(200):  # the keels released
                lp._cycle_once(False)
            _request(lp, "reset")
        assert _until_state(lp, ("stowed",), 10000) == "stowed", lp._fault
