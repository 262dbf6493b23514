"""Virtual patients: the ten subjects of the paper's Table 2 and custom bodies from JSON.

A patient fixes where each keel meets the body, how stiff the tissue is there, the left/right
asymmetry of each sensor pair and the breathing motion at the keel contacts. Table 2 gives only
sex, age, weight, height and BMI; the rest is derived from BMI (§2.1: BMI 30.2 needs ~15° of total
bending, BMI 19.6 ~45°) with a per-subject spread drawn from a seeded generator, so the same
patient is the same body in every run. See docs/CONTROL.md "Virtual patients".
"""

from __future__ import annotations

import dataclasses
import json
import random
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from device.geometry import JOINT_RANGE_DEG

#: fraction of a joint's range at which contact may lie at most (room to regulate past it)
MAX_CONTACT_FRAC = 0.85
MIN_CONTACT_FRAC = 0.12


@dataclass(frozen=True, slots=True)
class VirtualPatient:
    """One simulated body.

    contact_deg: joint angle (deg, relative to the keel below) at which keel j first touches;
    stiffness_scale: tissue stiffness per joint as a multiple of the default tissue;
    asymmetry_deg: for joints 1–3, how much later the right sensor (P·,2) touches than the left;
    breathing_mm / breathing_hz: motion of the body surface at the keel contacts.
    """

    id: str
    label: str
    sex: str
    age: int
    weight_kg: float
    height_cm: float
    bmi: float
    contact_deg: tuple[float, float, float, float]
    stiffness_scale: tuple[float, float, float, float]
    asymmetry_deg: tuple[float, float, float]
    breathing_mm: float = 0.015
    breathing_hz: float = 0.25
    notes: str = ""
    extra: dict[str, Any] = field(default_factory=dict)


def total_bending_deg(bmi: float) -> float:
    """Total bending (deg) the shield needs for a BMI, linear through the paper's two points."""
    return 15.0 + (30.2 - bmi) * (30.0 / 10.6)


def derive_patient(
    pid: str,
    label: str,
    sex: str,
    age: int,
    weight_kg: float,
    height_cm: float,
    bmi: float | None = None,
    seed: int = 0,
) -> VirtualPatient:
    """Build a patient from anthropometrics; ``seed`` draws the per-joint spread."""
    if bmi is None:
        bmi = weight_kg / (height_cm / 100.0) ** 2
    rng = random.Random(f"shieldcare-patient-{seed}-{pid}")
    frac = total_bending_deg(bmi) / sum(JOINT_RANGE_DEG)
    contact = []
    for rng_deg in JOINT_RANGE_DEG:
        f = min(max(frac * rng.uniform(0.95, 1.05), MIN_CONTACT_FRAC), MAX_CONTACT_FRAC)
        contact.append(round(f * rng_deg, 3))
    # Heavier bodies carry more soft tissue at the hips: softer contact, spread ×0.8…×1.25.
    base = (23.0 / bmi) ** 1.5
    stiff = [round(base * rng.uniform(0.8, 1.25), 3) for _ in JOINT_RANGE_DEG]
    asym = [round(rng.uniform(0.01, 0.05), 3) for _ in range(3)]
    return VirtualPatient(
        id=pid,
        label=label,
        sex=sex,
        age=age,
        weight_kg=weight_kg,
        height_cm=height_cm,
        bmi=round(bmi, 1),
        contact_deg=(contact[0], contact[1], contact[2], contact[3]),
        stiffness_scale=(stiff[0], stiff[1], stiff[2], stiff[3]),
        asymmetry_deg=(asym[0], asym[1], asym[2]),
        breathing_mm=round(0.010 + 0.010 * rng.random(), 4),
        breathing_hz=round(rng.uniform(0.2, 0.3), 3),
    )


# Table 2 of the paper: gender, age, weight/kg, height/cm, BMI as printed.
_TABLE2: tuple[tuple[str, int, float, float, float], ...] = (
    ("male", 27, 92.5, 175, 30.2),
    ("male", 24, 70, 175, 22.8),
    ("female", 24, 63, 181, 19.4),
    ("male", 23, 75, 176, 24.2),
    ("male", 25, 71, 173, 23.7),
    ("male", 24, 70, 175, 22.8),
    ("male", 24, 69, 170, 23.9),
    ("male", 23, 60, 170, 20.8),
    ("male", 25, 60, 175, 19.6),
    ("male", 25, 93, 178, 29.4),
)

TABLE2_PATIENTS: tuple[VirtualPatient, ...] = tuple(
    derive_patient(f"person{i}", f"Person{i}", sex, age, w, h, bmi)
    for i, (sex, age, w, h, bmi) in enumerate(_TABLE2, start=1)
)


def get_patient(pid: str) -> VirtualPatient:
    """A built-in patient by id (``person1`` … ``person10``); KeyError with the valid ids."""
    for p in TABLE2_PATIENTS:
        if p.id == pid:
            return p
    valid = ", ".join(p.id for p in TABLE2_PATIENTS)
    raise KeyError(f"unknown virtual patient {pid!r}; built-in patients are {valid}")


class PatientSpec(BaseModel):
    """JSON schema of one custom patient (see docs/CONTROL.md "Custom patients")."""

    model_config = ConfigDict(extra="forbid")

    id: str = Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.-]+$")
    label: str | None = None
    sex: str = "unknown"
    age: int = Field(default=0, ge=0, le=130)
    weight_kg: float = Field(gt=20, lt=300)
    height_cm: float = Field(gt=100, lt=230)
    bmi: float | None = Field(default=None, gt=10, lt=60)
    contact_deg: list[float] | None = None
    stiffness_scale: float | list[float] | None = None
    asymmetry_deg: list[float] | None = None
    breathing_mm: float | None = Field(default=None, ge=0, le=1.0)
    breathing_hz: float | None = Field(default=None, gt=0.05, le=1.0)
    notes: str = ""

    @field_validator("contact_deg")
    @classmethod
    def _contact(cls, v: list[float] | None) -> list[float] | None:
        if v is None:
            return v
        if len(v) != 4:
            raise ValueError("contact_deg needs 4 angles, one per joint")
        for j, (a, rng_deg) in enumerate(zip(v, JOINT_RANGE_DEG, strict=True), start=1):
            if not 0.5 <= a <= rng_deg:
                raise ValueError(
                    f"contact_deg of joint {j} must be within 0.5–{rng_deg:g}° (its range), got {a}"
                )
        return v

    @field_validator("stiffness_scale")
    @classmethod
    def _stiff(cls, v: float | list[float] | None) -> float | list[float] | None:
        vals = [v] if isinstance(v, float | int) else (v or [])
        if isinstance(v, list) and len(v) != 4:
            raise ValueError("stiffness_scale is one number or 4, one per joint")
        for x in vals:
            if not 0.05 <= x <= 10.0:
                raise ValueError(f"stiffness_scale must be within 0.05–10, got {x}")
        return v

    @field_validator("asymmetry_deg")
    @classmethod
    def _asym(cls, v: list[float] | None) -> list[float] | None:
        if v is None:
            return v
        if len(v) != 3 or any(not -3.0 <= x <= 3.0 for x in v):
            raise ValueError("asymmetry_deg needs 3 angles (joints 1–3) within ±3°")
        return v

    def build(self) -> VirtualPatient:
        """The patient this spec describes; omitted fields are derived as for Table 2."""
        p = derive_patient(
            self.id, self.label or self.id, self.sex, self.age, self.weight_kg, self.height_cm,
            self.bmi,
        )
        changes: dict[str, Any] = {"notes": self.notes}
        if self.contact_deg is not None:
            changes["contact_deg"] = tuple(self.contact_deg)
        if self.stiffness_scale is not None:
            s = self.stiffness_scale
            changes["stiffness_scale"] = tuple(s) if isinstance(s, list) else (float(s),) * 4
        if self.asymmetry_deg is not None:
            changes["asymmetry_deg"] = tuple(self.asymmetry_deg)
        if self.breathing_mm is not None:
            changes["breathing_mm"] = self.breathing_mm
        if self.breathing_hz is not None:
            changes["breathing_hz"] = self.breathing_hz
        return dataclasses.replace(p, **changes)


class PatientFileError(ValueError):
    """A custom-patient file that cannot be used; the message says where and why."""


def load_patients(path: str | Path) -> list[VirtualPatient]:
    """Read custom patients: a JSON list of patient objects, or ``{"patients": [...]}``."""
    p = Path(path)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise PatientFileError(f"{p}: no such file") from exc
    except json.JSONDecodeError as exc:
        raise PatientFileError(f"{p}: not valid JSON ({exc.msg} at line {exc.lineno})") from exc
    if isinstance(data, dict) and set(data) == {"patients"}:
        data = data["patients"]
    if not isinstance(data, list) or not data:
        raise PatientFileError(
            f'{p}: expected a non-empty list of patients or {{"patients": [...]}}'
        )
    out: list[VirtualPatient] = []
    seen: set[str] = set()
    for i, item in enumerate(data):
        # name the patient by position, and by id when it has one
        who = f"patient #{i + 1}"
        if isinstance(item, dict) and isinstance(item.get("id"), str):
            who += f" ({item['id']!r})"
        try:
            spec = PatientSpec.model_validate(item)
        except ValidationError as exc:
            errs = "; ".join(
                f"{'.'.join(str(x) for x in e['loc']) or 'patient'}: {e['msg']}"
                for e in exc.errors()
            )
            raise PatientFileError(f"{p}: {who}: {errs}") from exc
        if spec.id in seen:
            raise PatientFileError(f"{p}: {who}: duplicate id {spec.id!r}")
        seen.add(spec.id)
        out.append(spec.build())
    return out
