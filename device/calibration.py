"""Pressure-sensor calibration: raw 12-bit ADC counts ↔ contact force in newtons.

The paper's fit (§4.3) is counts = 195.298 · F + 837.397 with F in N (10 g–1.5 kg loads, i.e.
0.1–14.7 N, R² = 0.977): 14.7 N lands at 3708 counts, inside the 12-bit range, which is why
newtons are the unit assumed here. Gain and offset are kept per sensor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

GAIN_COUNTS_PER_N = 195.298
OFFSET_COUNTS = 837.397
ADC_MAX = 4095
#: counts below this (≈ −3.3 N, far under the zero-load offset even with 0.5 N rms noise)
#: mean a broken or unplugged sensor
RAW_MIN_VALID = 200
#: counts at or above this are saturated (≈ 16.7 N)
RAW_MAX_VALID = 4090


@dataclass(frozen=True, slots=True)
class SensorCalibration:
    """Linear calibration of one sensor: counts = gain · force_n + offset."""

    gain: float = GAIN_COUNTS_PER_N
    offset: float = OFFSET_COUNTS

    def to_counts(self, force_n: float) -> int:
        """Force (N) → the ADC reading, rounded and clipped to 0…4095."""
        counts = round(self.gain * force_n + self.offset)
        return min(max(counts, 0), ADC_MAX)

    def to_force(self, counts: int) -> float:
        """ADC reading → force (N); NaN when the reading is outside the valid range."""
        if counts < RAW_MIN_VALID or counts >= RAW_MAX_VALID:
            return math.nan
        return (counts - self.offset) / self.gain


DEFAULT_CALIBRATION = SensorCalibration()
