"""Keel kinematics: cylinder stroke ↔ joint angle (device/geometry.py)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from device.geometry import (
    JOINT_RANGE_DEG,
    STROKE_MM,
    angle_to_stroke_mm,
    dangle_dstroke_rad_per_mm,
    stroke_to_angle_deg,
)

JOINTS = (1, 2, 3, 4)
STROKES = np.linspace(0.0, STROKE_MM, 451)


def test_the_paper_ranges_and_stroke() -> None:
    assert JOINT_RANGE_DEG == (20.0, 15.0, 15.0, 10.0)  # paper §2.1: 60° in all
    assert STROKE_MM == 45.0


@pytest.mark.parametrize("joint", JOINTS)
def test_ends_of_the_stroke_are_the_ends_of_the_range(joint: int) -> None:
    assert stroke_to_angle_deg(joint, 0.0) == 0.0
    assert stroke_to_angle_deg(joint, STROKE_MM) == pytest.approx(JOINT_RANGE_DEG[joint - 1])
    assert angle_to_stroke_mm(joint, 0.0) == 0.0
    assert angle_to_stroke_mm(joint, JOINT_RANGE_DEG[joint - 1]) == pytest.approx(STROKE_MM)


@pytest.mark.parametrize("joint", JOINTS)
def test_inverse_over_the_whole_range(joint: int) -> None:
    for s in STROKES:
        assert angle_to_stroke_mm(joint, stroke_to_angle_deg(joint, s)) == pytest.approx(
            s, abs=1e-9
        )
    for a in np.linspace(0.0, JOINT_RANGE_DEG[joint - 1], 301):
        assert stroke_to_angle_deg(joint, angle_to_stroke_mm(joint, a)) == pytest.approx(
            a, abs=1e-9
        )


@pytest.mark.parametrize("joint", JOINTS)
def test_strictly_monotone(joint: int) -> None:
    angles = [stroke_to_angle_deg(joint, s) for s in STROKES]
    assert all(b > a for a, b in itertools.pairwise(angles))


@pytest.mark.parametrize("joint", JOINTS)
def test_clipping(joint: int) -> None:
    rng = JOINT_RANGE_DEG[joint - 1]
    assert stroke_to_angle_deg(joint, -5.0) == 0.0
    assert stroke_to_angle_deg(joint, STROKE_MM + 10.0) == pytest.approx(rng)
    assert angle_to_stroke_mm(joint, -1.0) == 0.0
    assert angle_to_stroke_mm(joint, rng + 5.0) == pytest.approx(STROKE_MM)


@pytest.mark.parametrize("joint", JOINTS)
def test_slope_matches_a_finite_difference(joint: int) -> None:
    h = 1e-4
    for s in np.linspace(0.5, STROKE_MM - 0.5, 45):
        fd = math.radians(
            stroke_to_angle_deg(joint, s + h) - stroke_to_angle_deg(joint, s - h)
        ) / (2 * h)
        assert dangle_dstroke_rad_per_mm(joint, s) == pytest.approx(fd, rel=1e-7)


@pytest.mark.parametrize("joint", JOINTS)
def test_slope_positive_and_rising(joint: int) -> None:
    # the lever arm grows as the keel bends: dθ/ds rises along the stroke
    slopes = [dangle_dstroke_rad_per_mm(joint, s) for s in STROKES]
    assert min(slopes) > 0.0
    assert all(b > a for a, b in itertools.pairwise(slopes))
