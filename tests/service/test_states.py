"""The declared state machine: every transition, every refusal, latches, reset, hatch, the doc."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from backend.service import states
from backend.service.states import (
    HATCH_CLOSED,
    HISTORY_LEN,
    LATCHED,
    TABLE,
    TRIGGERS,
    Command,
    Event,
    Go,
    Guard,
    Refused,
    State,
    StateMachine,
    Transition,
    Trigger,
    check,
    describe,
)

S, C, E = State, Command, Event
DOC = Path(__file__).resolve().parents[2] / "docs" / "STATES.md"
OPEN = {"hatch_open": True, "fault_cleared": True}  # every guard input true
INPUTS = [
    {"hatch_open": h, "fault_cleared": f} for h, f in itertools.product((False, True), repeat=2)
]

# The reviewed table, written out independently of the module: (state, trigger) → next state.
# Every pair not listed here must be refused.
EXPECTED: dict[tuple[State, Trigger], State] = {
    (S.STOWED, C.RAISE): S.RAISING,  # hatch open
    (S.RAISING, E.LIFT_UP_REACHED): S.RAISED,
    (S.RAISING, C.RETRACT): S.LOWERING,
    (S.RAISED, C.FIT): S.FITTING,
    (S.RAISED, C.RETRACT): S.LOWERING,
    (S.FITTING, E.FITTED): S.FITTED,
    (S.FITTING, C.RETRACT): S.RETRACTING,
    (S.FITTING, E.FIT_ABORTED): S.RETRACTING,
    (S.FITTED, C.RETRACT): S.RETRACTING,
    (S.FITTED, E.FIT_ABORTED): S.RETRACTING,
    (S.RETRACTING, E.RETRACTED): S.LOWERING,
    (S.LOWERING, E.LOWERED): S.STOWED,
    (S.FAULT, C.RESET): S.RETRACTING,  # fault cleared
    (S.ESTOP, C.RESET): S.RETRACTING,  # fault cleared
    **{(s, C.ESTOP): S.ESTOP for s in State},
    **{(s, E.FAULT): S.FAULT for s in State if s is not S.ESTOP},
    (S.ESTOP, E.FAULT): S.ESTOP,
}
GUARDED = {
    (S.STOWED, C.RAISE): Guard.HATCH_OPEN,
    (S.FAULT, C.RESET): Guard.FAULT_CLEARED,
    (S.ESTOP, C.RESET): Guard.FAULT_CLEARED,
}
ALL_PAIRS = [(s, t) for s in State for t in TRIGGERS]
REFUSED_PAIRS = [p for p in ALL_PAIRS if p not in EXPECTED]
REFUSED_COMMANDS = [p for p in REFUSED_PAIRS if isinstance(p[1], Command)]
REFUSED_EVENTS = [p for p in REFUSED_PAIRS if isinstance(p[1], Event)]


PATHS: dict[State, list[Trigger]] = {
    S.STOWED: [],
    S.RAISING: [C.RAISE],
    S.RAISED: [C.RAISE, E.LIFT_UP_REACHED],
    S.FITTING: [C.RAISE, E.LIFT_UP_REACHED, C.FIT],
    S.FITTED: [C.RAISE, E.LIFT_UP_REACHED, C.FIT, E.FITTED],
    S.RETRACTING: [C.RAISE, E.LIFT_UP_REACHED, C.FIT, E.FITTED, C.RETRACT],
    S.LOWERING: [C.RAISE, E.LIFT_UP_REACHED, C.FIT, E.FITTED, C.RETRACT, E.RETRACTED],
    S.FAULT: [C.RAISE, E.FAULT],
    S.ESTOP: [C.RAISE, C.ESTOP],
}


def machine(state: State) -> StateMachine:
    return StateMachine(initial=state)


def reach(state: State) -> StateMachine:
    """A machine driven to ``state`` from STOWED through allowed steps (its history non-empty)."""
    sm = StateMachine()
    for i, trigger in enumerate(PATHS[state]):
        sm.apply(trigger, t_s=float(i), hatch_open=True)
    assert sm.state is state
    return sm


def snapshot(sm: StateMachine) -> tuple[State, tuple[Transition, ...]]:
    return sm.state, sm.history


# -- the table --------------------------------------------------------------------------------
def test_table_is_total_and_well_formed():
    assert set(TABLE) == set(ALL_PAIRS)
    assert len(TABLE) == len(State) * (len(Command) + len(Event))
    for key, outcome in TABLE.items():
        assert isinstance(outcome, Go | str), key
        if isinstance(outcome, str):
            assert outcome.strip(), key
        else:
            assert outcome.to in State
            assert (outcome.guard is None) == (outcome.refused == ""), key


def test_table_is_the_reviewed_one():
    goes = {k: v.to for k, v in TABLE.items() if isinstance(v, Go)}
    assert goes == EXPECTED
    guards = {k: v.guard for k, v in TABLE.items() if isinstance(v, Go) and v.guard}
    assert guards == GUARDED


def test_commands_and_events_do_not_share_a_name():
    # StrEnum members hash and compare as their strings: a shared name would alias in TABLE
    assert not {c.value for c in Command} & {e.value for e in Event}
    assert len(TRIGGERS) == len(set(TRIGGERS))


def test_go_requires_a_reason_exactly_when_guarded():
    with pytest.raises(ValueError):
        Go(S.RAISING, Guard.HATCH_OPEN)
    with pytest.raises(ValueError):
        Go(S.RAISING, None, "why")


# -- allowed transitions ------------------------------------------------------------------------
@pytest.mark.parametrize(("state", "trigger"), list(EXPECTED), ids=str)
def test_every_allowed_transition(state, trigger):
    sm = machine(state)
    assert sm.allowed(trigger, **OPEN) is None
    assert sm.apply(trigger, t_s=1.0, source="test", **OPEN) is EXPECTED[state, trigger]
    assert sm.state is EXPECTED[state, trigger]
    if EXPECTED[state, trigger] is state:  # estop in ESTOP, fault in FAULT / ESTOP
        assert sm.history == ()
    else:
        assert sm.history == (Transition(1.0, state, trigger, sm.state, "test"),)


def test_the_whole_cycle():
    sm = StateMachine()
    steps: list[tuple[Trigger, State]] = [
        (C.RAISE, S.RAISING),
        (E.LIFT_UP_REACHED, S.RAISED),
        (C.FIT, S.FITTING),
        (E.FITTED, S.FITTED),
        (C.RETRACT, S.RETRACTING),
        (E.RETRACTED, S.LOWERING),
        (E.LOWERED, S.STOWED),
    ]
    for i, (trigger, after) in enumerate(steps):
        assert sm.apply(trigger, t_s=float(i), hatch_open=True) is after
    assert [h.after for h in sm.history] == [after for _, after in steps]
    assert [h.t_s for h in sm.history] == [float(i) for i in range(len(steps))]


# -- refusals -----------------------------------------------------------------------------------
@pytest.mark.parametrize(("state", "trigger"), REFUSED_PAIRS, ids=str)
@pytest.mark.parametrize("inputs", INPUTS, ids=str)
def test_every_refusal_has_a_reason_and_changes_nothing(state, trigger, inputs):
    sm = reach(state)
    before = snapshot(sm)
    reason = sm.allowed(trigger, **inputs)
    assert reason and reason.strip() and reason == TABLE[state, trigger]
    with pytest.raises(Refused) as info:
        sm.apply(trigger, t_s=5.0, **inputs)
    assert isinstance(info.value, ValueError)
    assert info.value.reason == str(info.value) == reason
    assert info.value.state is state and info.value.trigger is trigger
    assert snapshot(sm) == before


@pytest.mark.parametrize(("state", "cmd"), REFUSED_COMMANDS, ids=str)
def test_command_refusals_say_why_in_plain_words(state, cmd):
    reason = TABLE[state, cmd]
    assert isinstance(reason, str)
    assert "_" not in reason and reason == reason.strip() and len(reason) < 200
    assert not reason.endswith(".")
    if cmd is C.RESET:
        assert "nothing to reset" in reason
    elif state in LATCHED:
        assert "then reset" in reason


def test_the_example_reason_from_the_brief():
    expected = "raise is only possible when the shield is stowed; it is fitted"
    assert TABLE[S.FITTED, C.RAISE] == expected


@pytest.mark.parametrize(("state", "event"), REFUSED_EVENTS, ids=str)
def test_event_refusals_name_the_event_and_the_state(state, event):
    reason = TABLE[state, event]
    assert isinstance(reason, str) and f"'{event}'" in reason
    assert (
        ("latched" in reason or "emergency stop" in reason)
        if state in LATCHED
        else ("the shield is" in reason)
    )


def test_commands_are_never_queued():
    sm = machine(S.RAISING)
    with pytest.raises(Refused):
        sm.apply(C.FIT, t_s=0.0)
    assert sm.apply(E.LIFT_UP_REACHED, t_s=1.0) is S.RAISED  # the refused fit does not start now
    assert sm.available(hatch_open=True, fault_cleared=True) == (C.FIT, C.RETRACT, C.ESTOP)


def test_unknown_trigger_is_a_value_error_not_a_refusal():
    sm = StateMachine()
    with pytest.raises(ValueError, match="unknown") as info:
        sm.apply("lower", t_s=0.0)  # type: ignore[arg-type]
    assert not isinstance(info.value, Refused)


# -- the latches ----------------------------------------------------------------------------------
@pytest.mark.parametrize("state", list(State))
def test_fault_latches_from_every_state(state):
    sm = machine(state)
    latched = S.ESTOP if state is S.ESTOP else S.FAULT
    assert sm.apply(E.FAULT, t_s=0.0, source="safety") is latched
    assert sm.latched
    for trigger in TRIGGERS:
        if trigger in (C.ESTOP, C.RESET, E.FAULT):
            continue
        for inputs in INPUTS:
            assert sm.allowed(trigger, **inputs), trigger
    assert sm.allowed(C.RESET, hatch_open=True, fault_cleared=False)
    assert sm.apply(E.FAULT, t_s=1.0) is latched  # a second trip: still latched, nothing new
    assert sm.state is latched


@pytest.mark.parametrize("state", list(State))
@pytest.mark.parametrize("inputs", INPUTS, ids=str)
def test_estop_always_works(state, inputs):
    sm = machine(state)
    assert sm.allowed(C.ESTOP, **inputs) is None
    assert sm.apply(C.ESTOP, t_s=0.0, **inputs) is S.ESTOP
    assert sm.apply(C.ESTOP, t_s=0.0, **inputs) is S.ESTOP  # idempotent
    assert sm.latched
    assert [h.after for h in sm.history] == ([] if state is S.ESTOP else [S.ESTOP])


def test_a_fault_during_estop_keeps_estop_and_estop_overrides_fault():
    sm = machine(S.FITTED)
    sm.apply(C.ESTOP, t_s=0.0)
    assert sm.apply(E.FAULT, t_s=1.0) is S.ESTOP
    sm = machine(S.FITTED)
    sm.apply(E.FAULT, t_s=0.0)
    assert sm.apply(C.ESTOP, t_s=1.0) is S.ESTOP


# -- reset ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("state", sorted(LATCHED))
def test_reset_needs_the_fault_cleared_and_puts_the_shield_away(state):
    sm = machine(state)
    reason = sm.allowed(C.RESET, hatch_open=True, fault_cleared=False)
    assert reason and "still reports" in reason
    with pytest.raises(Refused, match="still reports"):
        sm.apply(C.RESET, t_s=0.0, hatch_open=True)
    assert sm.state is state and sm.history == ()
    assert sm.apply(C.RESET, t_s=1.0, fault_cleared=True, source="supervisor") is S.RETRACTING
    assert not sm.latched
    sm.apply(E.RETRACTED, t_s=2.0)
    assert sm.apply(E.LOWERED, t_s=3.0) is S.STOWED


@pytest.mark.parametrize("state", [s for s in State if s not in LATCHED])
def test_reset_is_refused_outside_the_latches(state):
    sm = machine(state)
    for inputs in INPUTS:
        reason = sm.allowed(C.RESET, **inputs)
        assert reason and reason.startswith("there is nothing to reset")


# -- the hatch interlock ------------------------------------------------------------------------
def test_raise_needs_the_hatch_open():
    sm = StateMachine()
    assert sm.allowed(C.RAISE, hatch_open=False, fault_cleared=True) == HATCH_CLOSED
    assert HATCH_CLOSED.startswith("the bed's hip hatch is closed")
    with pytest.raises(Refused, match="hip hatch is closed"):
        sm.apply(C.RAISE, t_s=0.0, hatch_open=False, fault_cleared=True)
    assert sm.state is S.STOWED and sm.history == ()
    assert sm.apply(C.RAISE, t_s=1.0, hatch_open=True) is S.RAISING


@pytest.mark.parametrize("state", [s for s in State if s is not S.STOWED])
def test_a_wrong_state_is_reported_before_a_closed_hatch(state):
    reason = check(state, C.RAISE, hatch_open=False, fault_cleared=False)
    assert reason and reason != HATCH_CLOSED


@pytest.mark.parametrize(
    ("state", "trigger"), [p for p in EXPECTED if p[1] is not C.RAISE], ids=str
)
def test_the_hatch_matters_only_to_raise(state, trigger):
    assert check(state, trigger, hatch_open=False, fault_cleared=True) is None


# -- history --------------------------------------------------------------------------------------
def test_history_is_bounded_and_ordered():
    sm = StateMachine()
    for i in range(HISTORY_LEN + 30):
        sm.apply(C.ESTOP if i % 2 == 0 else C.RESET, t_s=float(i), fault_cleared=True)
    assert len(sm.history) == HISTORY_LEN
    assert [h.t_s for h in sm.history] == [float(i) for i in range(30, HISTORY_LEN + 30)]
    assert isinstance(sm.history, tuple)


@pytest.mark.parametrize("t_s", [math.nan, math.inf, -math.inf, 4.0])
def test_time_must_be_finite_and_not_go_backwards(t_s):
    sm = StateMachine()
    sm.apply(C.ESTOP, t_s=5.0)
    before = snapshot(sm)
    with pytest.raises(ValueError, match="t_s"):
        sm.apply(C.RESET, t_s=t_s, fault_cleared=True)
    assert snapshot(sm) == before
    assert sm.apply(C.RESET, t_s=5.0, fault_cleared=True) is S.RETRACTING  # equal time is fine


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(TRIGGERS), st.booleans(), st.booleans()), max_size=60))
def test_random_sequences_keep_the_rules(steps):
    sm = StateMachine(history_len=10)
    for i, (trigger, hatch, cleared) in enumerate(steps):
        before = snapshot(sm)
        reason = sm.allowed(trigger, hatch_open=hatch, fault_cleared=cleared)
        try:
            after = sm.apply(trigger, t_s=float(i), hatch_open=hatch, fault_cleared=cleared)
        except Refused as exc:
            assert reason == exc.reason and snapshot(sm) == before
            continue
        assert reason is None
        assert after is EXPECTED[before[0], trigger]
        if before[0] in LATCHED:  # leaves a latch only by estop (to ESTOP) or a cleared reset
            assert after in LATCHED or (trigger is C.RESET and cleared)
        assert len(sm.history) <= 10


# -- the document -------------------------------------------------------------------------------
def test_the_doc_is_in_sync():
    assert DOC.read_text(encoding="utf-8") == describe(), (
        "docs/STATES.md is stale: python -m backend.service.states > docs/STATES.md"
    )


def test_the_doc_shows_every_state_and_trigger_and_reason():
    doc = describe()
    for s in State:
        assert f"| {s.name} |" in doc
    for t in TRIGGERS:
        assert f"`{t}`" in doc
    for (_, t), outcome in TABLE.items():
        if isinstance(t, Command):
            reason = outcome if isinstance(outcome, str) else outcome.refused
            assert reason in doc
    for note in states.NOTES:
        assert note in doc


@pytest.mark.parametrize("state", list(State))
def test_every_state_is_reachable_from_stowed(state):
    sm = reach(state)
    expected, at = [], S.STOWED
    for trigger in PATHS[state]:
        at = EXPECTED[at, trigger]
        expected.append(at)
    assert [h.after for h in sm.history] == expected
