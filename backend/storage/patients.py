"""Patients: create, read, update, list (issue 4's part; issue 5 adds search, delete, export).

Plain functions over :class:`Database`; they return dicts (JSON-ready), never ORM objects, so
no session outlives its call.
"""

from __future__ import annotations

from typing import Any

from sqlalchemy import select
from sqlalchemy.exc import IntegrityError

from backend.storage.db import Database
from backend.storage.models import Patient, utcnow

FIELDS = ("identifier", "name", "bed", "height_cm", "weight_kg", "notes", "target_n")


class DuplicatePatient(ValueError):
    """Another patient already has this identifier."""


def patient_dict(p: Patient) -> dict[str, Any]:
    """A patient as the API shows it."""
    return {
        "id": p.id, "identifier": p.identifier, "name": p.name, "bed": p.bed,
        "height_cm": p.height_cm, "weight_kg": p.weight_kg, "bmi": p.bmi, "notes": p.notes,
        "target_n": p.target_n, "created_at": p.created_at.isoformat(),
        "updated_at": p.updated_at.isoformat(),
        "deleted": p.deleted_at is not None,
    }


def find_patient(db: Database, identifier: str) -> dict[str, Any] | None:
    """The (not deleted) patient with this identifier, case ignored; None if there is none."""
    with db.session() as s:
        p = s.scalar(select(Patient).where(
            Patient.identifier_key == identifier.lower(), Patient.deleted_at.is_(None)))
        return patient_dict(p) if p is not None else None


def list_patients(db: Database, *, limit: int = 100, offset: int = 0) -> list[dict[str, Any]]:
    """Patients that are not deleted, by identifier."""
    with db.session() as s:
        rows = s.scalars(select(Patient).where(Patient.deleted_at.is_(None))
                         .order_by(Patient.identifier_key).limit(limit).offset(offset))
        return [patient_dict(p) for p in rows]


def create_patient(db: Database, values: dict[str, Any]) -> dict[str, Any]:
    """A new patient; DuplicatePatient if the identifier is taken."""
    try:
        with db.session() as s:
            p = Patient(**{k: values.get(k) for k in FIELDS})
            s.add(p)
            s.flush()
            return patient_dict(p)
    except IntegrityError:
        raise DuplicatePatient(
            f"a patient with the identifier {values['identifier']!r} already exists") from None


def update_patient(db: Database, identifier: str, values: dict[str, Any]) -> dict[str, Any] | None:
    """Change the given fields; None if there is no such patient."""
    try:
        with db.session() as s:
            p = s.scalar(select(Patient).where(
                Patient.identifier_key == identifier.lower(), Patient.deleted_at.is_(None)))
            if p is None:
                return None
            for k, v in values.items():
                if k in FIELDS:
                    setattr(p, k, v)
            p.updated_at = utcnow()
            s.flush()
            return patient_dict(p)
    except IntegrityError:
        raise DuplicatePatient(
            f"a patient with the identifier {values.get('identifier')!r} already exists"
        ) from None
