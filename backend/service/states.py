"""The shield's declared state machine (DESIGN.md §4–5): states, commands, events, one table.

Pure code: no clock, no I/O, no threads. The control loop owns one :class:`StateMachine`, hands
it every command (from the API) and event (from the board, the sequencer and the safety
supervisor) with the time of its own monotonic clock, and gets back the new state — or a
:class:`Refused` whose reason, in plain words, is what the API answers 409 with. Nothing is
queued: a command that is not allowed now is refused and forgotten. ``TABLE`` is total: every
state × every command or event has either a :class:`Go` (the next state, perhaps guarded by an
input the caller passes) or a refusal reason. ``describe()`` renders it as docs/STATES.md
(``python -m backend.service.states > docs/STATES.md``; a test keeps the two equal); the design
decisions are in ``NOTES`` and rendered there too.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass
from enum import StrEnum
from types import MappingProxyType
from typing import Final, TypeAlias


class State(StrEnum):
    """Where the shield is (DESIGN.md §4)."""

    STOWED = "stowed"
    RAISING = "raising"
    RAISED = "raised"
    FITTING = "fitting"
    FITTED = "fitted"  #: holding the fit, supervised
    RETRACTING = "retracting"
    LOWERING = "lowering"
    FAULT = "fault"
    ESTOP = "estop"


class Command(StrEnum):
    """What a person or the bed asks for through the API."""

    RAISE = "raise"
    FIT = "fit"
    RETRACT = "retract"
    ESTOP = "estop"
    RESET = "reset"


class Event(StrEnum):
    """What the control loop reports (lift, sequencer, safety supervisor, board link)."""

    LIFT_UP_REACHED = "lift_up_reached"
    FITTED = "fitted"
    RETRACTED = "retracted"
    LOWERED = "lowered"  #: the lift reached its bottom end
    FAULT = "fault"  #: any safety trip or link loss
    FIT_ABORTED = "fit_aborted"  #: the sequencer gave up on the fit without a safety trip


Trigger: TypeAlias = Command | Event
TRIGGERS: Final[tuple[Trigger, ...]] = (*Command, *Event)
LATCHED: Final = frozenset({State.FAULT, State.ESTOP})
HISTORY_LEN: Final = 100  #: state changes kept in ``StateMachine.history``


class Guard(StrEnum):
    """An input the caller passes with a command; the guarded transition needs it true."""

    HATCH_OPEN = "hatch open"  #: the bed reports its hip hatch open (interlock)
    FAULT_CLEARED = "fault cleared"  #: the board reports no fault and no E-STOP any more


@dataclass(frozen=True, slots=True)
class Go:
    """An allowed transition to ``to``; with a ``guard``, only when its input is true."""

    to: State
    guard: Guard | None = None
    refused: str = ""  #: the reason when the guard's input is false

    def __post_init__(self) -> None:
        if (self.guard is None) != (self.refused == ""):
            raise ValueError("a guarded transition needs a refusal reason; an unguarded, none")


Outcome: TypeAlias = Go | str  #: the next state, or why not


class Refused(ValueError):
    """A command or event that is not allowed in the current state; nothing has changed."""

    def __init__(
        self, reason: str, state: State | None = None, trigger: Trigger | None = None
    ) -> None:
        super().__init__(reason)
        self.reason = reason
        self.state = state
        self.trigger = trigger


# -- the words of the refusals ------------------------------------------------------------------
HATCH_CLOSED: Final = "the bed's hip hatch is closed: open it, then raise the shield"
_STILL_FAULT: Final = "the control box still reports the fault: remove its cause, then reset"
_STILL_ESTOP: Final = (
    "the control box still reports the emergency stop or a fault: remove the cause, then reset"
)
_IS: Final[Mapping[State, str]] = {
    State.STOWED: "it is stowed",
    State.RAISING: "it is still rising",
    State.RAISED: "it is raised",
    State.FITTING: "it is fitting",
    State.FITTED: "it is fitted",
    State.RETRACTING: "it is retracting",
    State.LOWERING: "it is being lowered",
    State.FAULT: "a fault is latched",
    State.ESTOP: "the emergency stop is on",
}
_ONLY_WHEN: Final[Mapping[Command, str]] = {
    Command.RAISE: "raise is only possible when the shield is stowed",
    Command.FIT: "fit is only possible when the shield is raised",
    Command.RETRACT: "retract is only possible while the shield is rising, raised, fitting or "
    "fitted",
}
_LATCHED_HINT: Final[Mapping[State, str]] = {
    State.FAULT: "the shield releases its force by itself; make sure the patient is safe, then "
    "reset (reset retracts and lowers the shield)",
    State.ESTOP: "make sure the patient is safe, then reset (reset retracts and lowers the shield)",
}
_OVERRIDES: Final[Mapping[tuple[State, Command], str]] = {
    (State.RAISING, Command.RAISE): "the shield is already rising",
    (State.RAISED, Command.RAISE): "the shield is already raised",
    (State.FITTING, Command.FIT): "a fit is already in progress",
    (State.FITTED, Command.FIT): "the shield is already fitted; retract it before fitting again",
    (State.STOWED, Command.RETRACT): "the shield is already stowed: there is nothing to retract",
    (State.RETRACTING, Command.RETRACT): "the shield is already retracting",
    (State.LOWERING, Command.RETRACT): "the shield is already being lowered",
}


def _refusal(state: State, trigger: Trigger) -> str:
    """The plain-words reason for a (state, trigger) pair that has no transition."""
    if isinstance(trigger, Event):
        where = _IS[state].removeprefix("it is ")
        return f"the event '{trigger}' does not apply while " + (
            f"the shield is {where}" if state not in LATCHED else where
        )
    if (state, trigger) in _OVERRIDES:
        return _OVERRIDES[state, trigger]
    if trigger is Command.RESET:
        return f"there is nothing to reset: no fault or emergency stop is latched ({_IS[state]})"
    if state in LATCHED:
        return f"{trigger} is not possible while {_IS[state]}: {_LATCHED_HINT[state]}"
    return f"{_ONLY_WHEN[trigger]}; {_IS[state]}"


# -- the table ----------------------------------------------------------------------------------
S, C, E = State, Command, Event
_GO: Final[dict[tuple[State, Trigger], Go]] = {
    # the cycle of DESIGN.md §4
    (S.STOWED, C.RAISE): Go(S.RAISING, Guard.HATCH_OPEN, HATCH_CLOSED),
    (S.RAISING, E.LIFT_UP_REACHED): Go(S.RAISED),
    (S.RAISED, C.FIT): Go(S.FITTING),
    (S.FITTING, E.FITTED): Go(S.FITTED),
    (S.FITTED, C.RETRACT): Go(S.RETRACTING),
    (S.RETRACTING, E.RETRACTED): Go(S.LOWERING),
    (S.LOWERING, E.LOWERED): Go(S.STOWED),
    # putting the shield away early: retract from wherever it is up; an aborted fit
    (S.RAISING, C.RETRACT): Go(S.LOWERING),
    (S.RAISED, C.RETRACT): Go(S.LOWERING),
    (S.FITTING, C.RETRACT): Go(S.RETRACTING),
    (S.FITTING, E.FIT_ABORTED): Go(S.RETRACTING),
    (S.FITTED, E.FIT_ABORTED): Go(S.RETRACTING),
    # the latches: E-STOP from anywhere; a fault from anywhere (ESTOP stays ESTOP)
    **{(s, C.ESTOP): Go(S.ESTOP) for s in State},
    **{(s, E.FAULT): Go(S.ESTOP if s is S.ESTOP else S.FAULT) for s in State},
    (S.FAULT, C.RESET): Go(S.RETRACTING, Guard.FAULT_CLEARED, _STILL_FAULT),
    (S.ESTOP, C.RESET): Go(S.RETRACTING, Guard.FAULT_CLEARED, _STILL_ESTOP),
}
del S, C, E

#: (state, command or event) → the next state or the reason it is refused; total
TABLE: Final[Mapping[tuple[State, Trigger], Outcome]] = MappingProxyType(
    {(s, t): _GO.get((s, t)) or _refusal(s, t) for s in State for t in TRIGGERS}
)

NOTES: Final[tuple[str, ...]] = (
    "Commands are never queued: one that is not allowed now is refused (HTTP 409, the reason "
    "below) and nothing changes; the caller sends it again when it is allowed.",
    "There is no separate `lower` command: `retract` puts the shield away from wherever it is "
    "up. From RAISING (the lift reverses) or RAISED (the keels are straight) it goes to "
    "LOWERING; from FITTING (the fit is cancelled) or FITTED to RETRACTING, which goes on to "
    "LOWERING by itself when the keels are back (`retracted`) and to STOWED when the lift is "
    "down (`lowered`).",
    "`fit_aborted` (the sequencer gave up without a safety trip, e.g. a joint could not settle) "
    "→ RETRACTING → LOWERING → STOWED: an aborted fit puts the shield away, and trying again "
    "starts with `raise`, which checks the hatch again. The table depends on the state alone, "
    "so RETRACTING always ends the same way, and a patient being repositioned never lies over "
    "a raised shield.",
    '`fault` is any safety trip (the supervisor\'s "patient not in position" included) or link '
    "loss: FAULT from every state. `estop` is valid in every state: ESTOP from every state, "
    "FAULT included. A fault during ESTOP keeps ESTOP, the stronger latch; `estop` in ESTOP "
    "and `fault` in FAULT are accepted and change nothing.",
    "`reset` is valid only in FAULT or ESTOP and only when the caller says the board reports "
    "the fault cleared. It goes to RETRACTING, never back to where the shield was: whatever "
    "is still bent retracts from its measured position, the lift lowers, and the shield ends "
    "STOWED (from a stowed shield that takes a cycle or two). Who may reset (a supervisor) is "
    "the API's check, not this table's.",
    "The hatch interlock applies to `raise` only: refused while the bed reports its hip hatch "
    "closed. A wrong state is reported before a closed hatch.",
    "Loop events that do not apply in the current state (e.g. `fitted` arriving after a "
    "retract) are refused like commands; the loop logs and drops them.",
    "FITTING(joint n): the joint being fitted is not part of the state; the sequencer's active "
    "joint goes in the loop's snapshot.",
    "`StateMachine.history` keeps the last 100 state changes with the caller's monotonic time "
    "(it must not go backwards); an accepted trigger that leaves the state as it is is not "
    "recorded.",
)


def check(state: State, trigger: Trigger, *, hatch_open: bool, fault_cleared: bool) -> str | None:
    """None when ``trigger`` is allowed in ``state`` with these inputs, else the reason."""
    outcome = TABLE.get((state, trigger))
    if outcome is None:
        raise ValueError(f"unknown command or event: {trigger!r}")
    if isinstance(outcome, str):
        return outcome
    if outcome.guard is Guard.HATCH_OPEN and not hatch_open:
        return outcome.refused
    if outcome.guard is Guard.FAULT_CLEARED and not fault_cleared:
        return outcome.refused
    return None


@dataclass(frozen=True, slots=True)
class Transition:
    """One state change: when (the caller's monotonic seconds), from what, by what, to what."""

    t_s: float
    before: State
    trigger: Trigger
    after: State
    source: str | None = None  #: who or what: a user, an API key, "board", "safety" …


class StateMachine:
    """The shield's state; owned by the control loop thread (not thread-safe)."""

    def __init__(self, initial: State = State.STOWED, history_len: int = HISTORY_LEN) -> None:
        self._state = State(initial)
        self._history: deque[Transition] = deque(maxlen=history_len)

    @property
    def state(self) -> State:
        """The current state."""
        return self._state

    @property
    def latched(self) -> bool:
        """True in FAULT or ESTOP: only ``estop`` and an authorised ``reset`` leave it."""
        return self._state in LATCHED

    @property
    def history(self) -> tuple[Transition, ...]:
        """The last state changes, oldest first."""
        return tuple(self._history)

    def allowed(self, cmd: Trigger, *, hatch_open: bool, fault_cleared: bool) -> str | None:
        """None when ``cmd`` (a command or an event) is allowed now, else the reason."""
        return check(self._state, cmd, hatch_open=hatch_open, fault_cleared=fault_cleared)

    def available(self, *, hatch_open: bool, fault_cleared: bool) -> tuple[Command, ...]:
        """The commands allowed now (e.g. which buttons the UI enables)."""
        return tuple(
            c
            for c in Command
            if self.allowed(c, hatch_open=hatch_open, fault_cleared=fault_cleared) is None
        )

    def apply(
        self,
        cmd_or_event: Trigger,
        *,
        t_s: float,
        hatch_open: bool = False,
        fault_cleared: bool = False,
        source: str | None = None,
    ) -> State:
        """Take a command or event at monotonic time ``t_s``; return the new state.

        Raises :class:`Refused` (nothing changes) when it is not allowed, ValueError for a
        non-finite time or one earlier than the last recorded change.
        """
        if not math.isfinite(t_s) or (self._history and t_s < self._history[-1].t_s):
            raise ValueError(f"t_s must be finite and must not go backwards, got {t_s!r}")
        reason = self.allowed(cmd_or_event, hatch_open=hatch_open, fault_cleared=fault_cleared)
        if reason is not None:
            raise Refused(reason, self._state, cmd_or_event)
        outcome = TABLE[self._state, cmd_or_event]
        assert isinstance(outcome, Go)
        if outcome.to is not self._state:
            self._history.append(Transition(t_s, self._state, cmd_or_event, outcome.to, source))
            self._state = outcome.to
        return self._state


# -- the document -------------------------------------------------------------------------------
def _cell(outcome: Outcome) -> str:
    if isinstance(outcome, str):
        return "—"
    return outcome.to.name + (f" if {outcome.guard}" if outcome.guard else "")


def _table(triggers: tuple[Trigger, ...]) -> list[str]:
    rows = ["| state | " + " | ".join(f"`{t}`" for t in triggers) + " |"]
    rows.append("|---" * (len(triggers) + 1) + "|")
    rows += [
        f"| {s.name} | " + " | ".join(_cell(TABLE[s, t]) for t in triggers) + " |" for s in State
    ]
    return rows


def describe() -> str:
    """The table as Markdown: docs/STATES.md."""
    out = [
        "# Shield states",
        "",
        "The state machine of DESIGN.md §4–5, declared in `backend/service/states.py`. This file "
        "is generated from it by `python -m backend.service.states > docs/STATES.md`; "
        "`tests/service/test_states.py` fails when the two differ. A cell is the next state, "
        "`—` a refusal (reasons below); state and command names in the API are lower case.",
        "",
        "## Commands (API)",
        "",
        *_table(tuple(Command)),
        "",
        "## Events (control loop)",
        "",
        *_table(tuple(Event)),
        "",
        "An event that does not apply is refused with \"the event '…' does not apply while …\".",
        "",
        "## Refusals (HTTP 409)",
        "",
        "| state | command | reason |",
        "|---|---|---|",
    ]
    for s in State:
        for c in Command:
            outcome = TABLE[s, c]
            if isinstance(outcome, str):
                out.append(f"| {s.name} | `{c}` | {outcome} |")
            elif outcome.guard is not None:
                out.append(f"| {s.name} | `{c}` without {outcome.guard} | {outcome.refused} |")
    out += ["", "## Decisions", "", *(f"- {n}" for n in NOTES), ""]
    return "\n".join(out)


if __name__ == "__main__":
    print(describe(), end="")
