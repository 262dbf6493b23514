"""Training on the simulator (issue 7): virtual patients, scripted fault scenarios, speed.

A :class:`TrainingRun` lives in the control loop while the service is in training mode. Its
scenario's steps fire at scripted times after an anchor — the fit command (``fit``) or the
moment all four joints are fitted (``fitted``) — by acting on the simulated board's plant: a
sensor dropping out, a leaking cylinder, the supply pressure falling, the patient shifting, the
link cut. Each firing is a ``scenario`` event; what the trainee and the safety supervisor did
about it is read back from the loop's events by :mod:`backend.service.debrief`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from device.sim.patients import VirtualPatient, derive_patient
from device.sim_board import SimBoard

SPEEDS = (1.0, 2.0, 4.0)  #: real time, or faster for demonstrations


@dataclass(frozen=True, slots=True)
class Step:
    """One scripted fault: ``delay_s`` after the ``anchor`` (fit or fitted), do ``action``."""

    anchor: str  #: "fit" (the fit command) or "fitted" (all four joints fitted)
    delay_s: float
    action: str  #: sensor_dropout, leak, supply_ramp, shift, cut_link, restore_link
    args: dict[str, float] = field(default_factory=dict)
    text: str = ""  #: what happened, in a trainer's words


@dataclass(frozen=True, slots=True)
class Scenario:
    """A training scenario: its steps, and a set-up applied to the plant when it starts."""

    id: str
    title: str
    description: str
    steps: tuple[Step, ...] = ()
    setup_shift_mm: float = 0.0  #: the body this much further away from every keel


SCENARIOS: dict[str, Scenario] = {s.id: s for s in (
    Scenario("normal", "A normal fit", "Raise, fit the four joints, hold, retract. No fault."),
    Scenario(
        "no_contact", "Patient not in position",
        "The patient lies too far from the shield: a joint reaches the end of its range "
        "without touching. Expect the fit to stop with 'patient not in position'.",
        setup_shift_mm=40.0,
    ),
    Scenario(
        "sensor_dropout", "A sensor drops out",
        "While joint 2 is being fitted its left pressure sensor stops giving readings.",
        (Step("fit", 3.5, "sensor_dropout", {"sensor": 2},
              "the left sensor of joint 2 (P2,1) stopped giving readings"),),
    ),
    Scenario(
        "leak", "A leaking cylinder",
        "After the fit, joint 3's cylinder starts to leak: its force sinks during the hold.",
        (Step("fitted", 1.0, "leak", {"joint": 3, "tau_s": 1.5},
              "the cylinder of joint 3 started to leak"),),
    ),
    Scenario(
        "supply_falling", "Supply pressure falling",
        "During the fit the air supply pressure falls steadily until it is out of range.",
        (Step("fit", 2.0, "supply_ramp", {"from_kpa": 120.0, "to_kpa": 40.0, "over_s": 4.0},
              "the air supply pressure started to fall"),),
    ),
    Scenario(
        "patient_shift", "The patient shifts during the hold",
        "Two seconds into the hold the patient slowly moves towards joint 3.",
        (Step("fitted", 2.0, "shift", {"joint": 3, "mm": 2.5, "over_s": 2.0},
              "the patient started to move towards joint 3 (2.5 mm in 2 s)"),),
    ),
    Scenario(
        "link_lost", "The board link is lost",
        "During the fit the cable to the control box is pulled; it is plugged back 3 s later.",
        (Step("fit", 3.0, "cut_link", {}, "the cable to the control box was pulled"),
         Step("fit", 6.0, "restore_link", {}, "the cable was plugged back in")),
    ),
)}


def custom_patient(bmi: float, stiffness_scale: float = 1.0, breathing_mm: float = 0.015,
                   asymmetry_deg: float = 0.03, height_cm: float = 170.0) -> VirtualPatient:
    """A virtual body from BMI, tissue stiffness (× the default), breathing (mm) and left/right
    asymmetry (deg), the rest derived as for the paper's subjects."""
    import dataclasses

    weight = bmi * (height_cm / 100.0) ** 2
    p = derive_patient("custom", f"Custom BMI {bmi:g}", "unknown", 0, weight, height_cm, bmi)
    return dataclasses.replace(
        p,
        stiffness_scale=tuple(round(x * stiffness_scale, 3) for x in p.stiffness_scale),  # type: ignore[arg-type]
        breathing_mm=breathing_mm,
        asymmetry_deg=(asymmetry_deg,) * 3,
    )


@dataclass
class Fired:
    """A step that fired: loop time (s), the step."""

    t_s: float
    step: Step


class TrainingRun:
    """The scenario in progress (loop thread only)."""

    def __init__(self, scenario: Scenario, patient: VirtualPatient, speed: float,
                 strategy: str | None, started_event: int) -> None:
        self.scenario = scenario
        self.patient = patient
        self.speed = speed
        self.strategy = strategy
        self.started_event = started_event  #: the events ring number of the training start
        self.anchors: dict[str, float] = {}
        self.fired: list[Fired] = []
        self._pending = list(scenario.steps)
        self._ramps: list[tuple[float, Step, float]] = []  #: start, step, amount so far

    def info(self) -> dict[str, Any]:
        """For the snapshot and the API (the UI's banner)."""
        return {"scenario": self.scenario.id, "title": self.scenario.title,
                "patient": self.patient.id, "bmi": self.patient.bmi, "speed": self.speed,
                "strategy": self.strategy, "fired": len(self.fired),
                "steps": len(self.scenario.steps), "started_event": self.started_event}

    def stop_script(self) -> None:
        """No further step fires (until the next fit starts the script again)."""
        self._pending = []
        self._ramps = []

    def setup(self, board: SimBoard) -> None:
        """Apply the scenario's set-up to the (freshly replaced) plant."""
        if self.scenario.setup_shift_mm:
            for j in range(1, 5):
                board.plant.shift(j, -self.scenario.setup_shift_mm)

    def anchor(self, name: str, t_s: float) -> None:
        """The fit command was taken (``fit``) or the shield is fitted (``fitted``)."""
        if name == "fit":  # a new fit starts the script again
            self.anchors = {}
            self.fired = []
            self._pending = list(self.scenario.steps)
            self._ramps = []
        self.anchors.setdefault(name, t_s)

    def tick(self, t_s: float, board: SimBoard, emit: Callable[[Step, float], None]) -> None:
        """Fire the steps that are due; run the ramps in progress."""
        for step in list(self._pending):
            t0 = self.anchors.get(step.anchor)
            if t0 is not None and t_s >= t0 + step.delay_s:
                self._pending.remove(step)
                self.fired.append(Fired(t_s, step))
                self._apply(step, board, t_s)
                emit(step, t_s)
        for i, (start, step, done) in enumerate(self._ramps):
            a = step.args
            frac = min(max((t_s - start) / a["over_s"], 0.0), 1.0)
            if step.action == "supply_ramp":
                board.plant.supply_kpa = a["from_kpa"] + frac * (a["to_kpa"] - a["from_kpa"])
            else:  # shift: the body moves gradually, as a person does
                target = frac * a["mm"]
                board.plant.shift(int(a["joint"]), target - done)
                self._ramps[i] = (start, step, target)

    def _apply(self, step: Step, board: SimBoard, t_s: float) -> None:
        a = step.args
        plant = board.plant
        if step.action == "sensor_dropout":
            plant.inject_sensor_fault(int(a["sensor"]), "dropout")
        elif step.action == "leak":
            plant.set_leak(int(a["joint"]), a["tau_s"])
        elif step.action in ("shift", "supply_ramp"):
            self._ramps.append((t_s, step, 0.0))
        elif step.action == "cut_link":
            board.cut_link()
        elif step.action == "restore_link":
            board.restore_link()
        else:  # a scenario table error: never silently ignored
            raise ValueError(f"unknown scenario action {step.action!r}")
