"""Patients: create, read, update, search, soft delete (the export: backend/storage/history.py).

Plain functions over :class:`Database`; they return dicts (JSON-ready), never ORM objects, so
no session outlives its call.
"""

from __future__ import annotations

from typing import Any

from sqlalchemy import func, or_, select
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


def find_patient(
    db: Database, identifier: str, *, include_deleted: bool = False
) -> dict[str, Any] | None:
    """The (not deleted) patient with this identifier, case ignored; None if there is none."""
    query = select(Patient).where(Patient.identifier_key == identifier.lower())
    if not include_deleted:
        query = query.where(Patient.deleted_at.is_(None))
    with db.session() as s:
        p = s.scalar(query)
        return patient_dict(p) if p is not None else None


def list_patients(
    db: Database,
    *,
    limit: int = 100,
    offset: int = 0,
    q: str | None = None,
    include_deleted: bool = False,
) -> list[dict[str, Any]]:
    """Patients by identifier: not deleted ones unless ``include_deleted``; with ``q``, those
    whose identifier, name or bed contains it (case ignored)."""
    query = select(Patient)
    if not include_deleted:
        query = query.where(Patient.deleted_at.is_(None))
    if q:
        needle = q.lower()
        query = query.where(or_(
            func.lower(Patient.identifier).contains(needle, autoescape=True),
            func.lower(Patient.name).contains(needle, autoescape=True),
            func.lower(Patient.bed).contains(needle, autoescape=True),
        ))
    with db.session() as s:
        rows = s.scalars(query.order_by(Patient.identifier_key).limit(limit).offset(offset))
        return [patient_dict(p) for p in rows]


def delete_patient(db: Database, identifier: str) -> bool:
    """Soft delete: the patient leaves the lists, the record and its sessions stay. False if
    there is no such (not deleted) patient."""
    with db.session() as s:
        p = s.scalar(select(Patient).where(
            Patient.identifier_key == identifier.lower(), Patient.deleted_at.is_(None)))
        if p is None:
            return False
        p.deleted_at = p.updated_at = utcnow()
        return True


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
