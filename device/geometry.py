"""Keel geometry: joint ranges and the cylinder-stroke ↔ joint-angle kinematics (paper §2.1)."""

from __future__ import annotations

import math

STROKE_MM = 45.0  #: cylinder stroke (paper §4.3)
JOINT_RANGE_DEG: tuple[float, ...] = (20.0, 15.0, 15.0, 10.0)  #: bending range per joint
#: distance from each joint axis to its contact sensors (mm); sets how stroke maps to indentation
LEVER_MM: tuple[float, ...] = (100.0, 100.0, 100.0, 100.0)
#: quadratic term of the stroke → angle map θ = range · (a·u + (1 − a)·u²), u = stroke / 45 mm;
#: the cylinder pushes the keel through a lever whose arm grows as the keel bends
KINEMATIC_LINEAR = 0.85
_LINEAR = KINEMATIC_LINEAR  # a; public name for device.sim.plant, which inlines the map


def stroke_to_angle_deg(joint: int, stroke_mm: float) -> float:
    """Joint angle (deg) for a cylinder stroke (mm), joint 1…4; stroke is clipped to 0–45 mm."""
    u = min(max(stroke_mm / STROKE_MM, 0.0), 1.0)
    return JOINT_RANGE_DEG[joint - 1] * (_LINEAR * u + (1.0 - _LINEAR) * u * u)


def angle_to_stroke_mm(joint: int, angle_deg: float) -> float:
    """Inverse of :func:`stroke_to_angle_deg` (angle clipped to the joint's range)."""
    rng = JOINT_RANGE_DEG[joint - 1]
    g = min(max(angle_deg / rng, 0.0), 1.0)
    a, c = 1.0 - _LINEAR, _LINEAR
    u = (-c + math.sqrt(c * c + 4.0 * a * g)) / (2.0 * a)
    return u * STROKE_MM


def dangle_dstroke_rad_per_mm(joint: int, stroke_mm: float) -> float:
    """Slope dθ/ds (rad/mm) of the kinematics at a stroke."""
    u = min(max(stroke_mm / STROKE_MM, 0.0), 1.0)
    deg_per_mm = JOINT_RANGE_DEG[joint - 1] * (_LINEAR + 2.0 * (1.0 - _LINEAR) * u) / STROKE_MM
    return math.radians(deg_per_mm)
