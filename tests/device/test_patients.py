"""Virtual patients (device/sim/patients.py): Table 2, derived bodies, custom JSON files."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from device.geometry import JOINT_RANGE_DEG
from device.sim.patients import (
    MAX_CONTACT_FRAC,
    MIN_CONTACT_FRAC,
    TABLE2_PATIENTS,
    PatientFileError,
    derive_patient,
    get_patient,
    load_patients,
    total_bending_deg,
)

# The paper's Table 2, as printed: gender, age, weight/kg, height/cm, BMI
TABLE2 = [
    ("Person1", "male", 27, 92.5, 175, 30.2),
    ("Person2", "male", 24, 70, 175, 22.8),
    ("Person3", "female", 24, 63, 181, 19.4),
    ("Person4", "male", 23, 75, 176, 24.2),
    ("Person5", "male", 25, 71, 173, 23.7),
    ("Person6", "male", 24, 70, 175, 22.8),
    ("Person7", "male", 24, 69, 170, 23.9),
    ("Person8", "male", 23, 60, 170, 20.8),
    ("Person9", "male", 25, 60, 175, 19.6),
    ("Person10", "male", 25, 93, 178, 29.4),
]
REPO = Path(__file__).resolve().parents[2]


def test_the_ten_subjects_of_table_2() -> None:
    assert len(TABLE2_PATIENTS) == 10
    for p, (label, sex, age, w, h, bmi) in zip(TABLE2_PATIENTS, TABLE2, strict=True):
        got = (p.label, p.sex, p.age, p.weight_kg, p.height_cm, p.bmi)
        assert got == (label, sex, age, w, h, bmi)
        assert p.id == label.lower()
        assert get_patient(p.id) is p


def test_unknown_builtin_patient_lists_the_valid_ids() -> None:
    with pytest.raises(KeyError, match="person1, person2"):
        get_patient("person11")


@pytest.mark.parametrize("p", TABLE2_PATIENTS, ids=lambda p: p.id)
def test_contact_angles_inside_the_joint_ranges(p: Any) -> None:
    for a, rng in zip(p.contact_deg, JOINT_RANGE_DEG, strict=True):
        assert MIN_CONTACT_FRAC * rng - 1e-3 <= a <= MAX_CONTACT_FRAC * rng + 1e-3
    assert all(s > 0 for s in p.stiffness_scale)
    assert all(0.0 < a < 0.5 for a in p.asymmetry_deg)
    assert 0.0 < p.breathing_mm < 1.0
    assert 0.2 <= p.breathing_hz <= 0.3


def test_heavier_bodies_need_less_bending() -> None:
    # §2.1: BMI 30.2 needs ~15° of total bending, BMI 19.6 ~45°
    assert total_bending_deg(30.2) == pytest.approx(15.0)
    assert total_bending_deg(19.6) == pytest.approx(45.0)
    by_bmi = sorted(TABLE2_PATIENTS, key=lambda p: p.bmi)
    for lighter in by_bmi:
        for heavier in by_bmi:
            if heavier.bmi >= lighter.bmi + 2.0:  # beyond the per-subject spread
                assert sum(heavier.contact_deg) < sum(lighter.contact_deg), (heavier.id, lighter.id)
    heaviest, lightest = by_bmi[-1], by_bmi[0]
    assert sum(heaviest.contact_deg) == pytest.approx(15.0, rel=0.15)
    assert sum(lightest.contact_deg) == pytest.approx(total_bending_deg(lightest.bmi), rel=0.15)


def test_derivation_is_deterministic() -> None:
    a = derive_patient("x", "X", "male", 40, 80.0, 180.0)
    b = derive_patient("x", "X", "male", 40, 80.0, 180.0)
    assert a == b
    assert a.bmi == round(80.0 / 1.8**2, 1)
    assert derive_patient("y", "Y", "male", 40, 80.0, 180.0) != a


# -- custom files ---------------------------------------------------------------------------
def write(tmp_path: Path, data: Any, name: str = "p.json") -> Path:
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else json.dumps(data), encoding="utf-8")
    return path


def test_the_documented_example_file_loads() -> None:
    patients = load_patients(REPO / "docs" / "examples" / "patients.json")
    assert [p.id for p in patients] == ["ward3-bed12", "ward3-bed14"]
    full = patients[1]
    assert full.contact_deg == (4.5, 3.2, 3.0, 2.1)
    assert full.stiffness_scale == (0.7, 0.8, 0.8, 1.1)
    assert full.breathing_hz == 0.28


def test_a_valid_file_list_or_object(tmp_path: Path) -> None:
    spec = {"id": "bob", "weight_kg": 80, "height_cm": 180, "stiffness_scale": 1.5,
            "contact_deg": [5, 4, 4, 3]}
    for data in ([spec], {"patients": [spec]}):
        (p,) = load_patients(write(tmp_path, data))
        assert p.id == "bob" and p.label == "bob"
        assert p.stiffness_scale == (1.5,) * 4
        assert p.contact_deg == (5, 4, 4, 3)
        derived = derive_patient("bob", "bob", "unknown", 0, 80, 180)
        assert p.asymmetry_deg == derived.asymmetry_deg  # omitted fields derived as for Table 2


GOOD = {"id": "ann", "weight_kg": 60, "height_cm": 165}


@pytest.mark.parametrize(
    ("patient", "field", "why"),
    [
        ({"id": "ann", "height_cm": 165}, "weight_kg", "Field required"),
        ({**GOOD, "weight_kg": 500}, "weight_kg", "less than 300"),
        ({**GOOD, "height_cm": "tall"}, "height_cm", "valid number"),
        ({**GOOD, "colour": "blue"}, "colour", "Extra inputs"),
        ({**GOOD, "contact_deg": [5, 4, 4]}, "contact_deg", "needs 4 angles"),
        ({**GOOD, "contact_deg": [5, 40, 4, 3]}, "contact_deg", "joint 2 must be within"),
        ({**GOOD, "stiffness_scale": 50}, "stiffness_scale", "within 0.05–10"),
        ({**GOOD, "stiffness_scale": [1, 1]}, "stiffness_scale", "one number or 4"),
        ({**GOOD, "asymmetry_deg": [0, 0, 9]}, "asymmetry_deg", "within ±3°"),
        ({**GOOD, "breathing_hz": 5}, "breathing_hz", "less than or equal to 1"),
        ({**GOOD, "id": "has space"}, "id", "pattern"),
    ],
)
def test_each_invalid_patient_is_named_with_its_field(
    tmp_path: Path, patient: dict[str, Any], field: str, why: str
) -> None:
    path = write(tmp_path, [{"id": "first", "weight_kg": 70, "height_cm": 170}, patient])
    with pytest.raises(PatientFileError) as err:
        load_patients(path)
    msg = str(err.value)
    assert msg.startswith(f"{path}: patient #2 ('{patient['id']}'): ")
    assert f"{field}: " in msg
    assert why in msg


@pytest.mark.parametrize(
    ("content", "why"),
    [
        ("{not json", "not valid JSON"),
        ("[]", "non-empty list"),
        ('{"people": []}', "non-empty list"),
        ('"bob"', "non-empty list"),
        ("[42]", "patient #1: patient: "),
        (json.dumps([GOOD, {**GOOD, "age": 3}]), "patient #2 ('ann'): duplicate id 'ann'"),
    ],
)
def test_invalid_files(tmp_path: Path, content: str, why: str) -> None:
    with pytest.raises(PatientFileError, match=None) as err:
        load_patients(write(tmp_path, content))
    assert why in str(err.value)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(PatientFileError, match="no such file"):
        load_patients(tmp_path / "nope.json")
