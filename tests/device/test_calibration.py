"""Pressure-sensor calibration: the paper's linear fit, round trip and invalid readings."""

from __future__ import annotations

import math

import numpy as np
import pytest

from device.calibration import (
    ADC_MAX,
    DEFAULT_CALIBRATION,
    RAW_MAX_VALID,
    RAW_MIN_VALID,
    SensorCalibration,
)

CAL = DEFAULT_CALIBRATION


def test_the_papers_fit() -> None:
    # §4.3: counts = 195.298 · F + 837.397
    assert CAL.to_counts(0.0) == 837
    assert CAL.to_counts(10.0) == 2790
    assert CAL.to_force(837) == pytest.approx(0.0, abs=0.5 / 195.298)
    assert CAL.to_force(2790) == pytest.approx(10.0, abs=0.5 / 195.298)


def test_round_trip_within_half_a_count() -> None:
    for f in np.linspace(-1.0, 16.0, 1701):
        assert CAL.to_force(CAL.to_counts(float(f))) == pytest.approx(f, abs=0.5 / CAL.gain + 1e-12)
    for n in range(RAW_MIN_VALID, RAW_MAX_VALID):
        assert CAL.to_counts(CAL.to_force(n)) == n


def test_counts_clip_to_12_bits() -> None:
    assert CAL.to_counts(-100.0) == 0
    assert CAL.to_counts(1e6) == ADC_MAX


@pytest.mark.parametrize("counts", [0, 1, RAW_MIN_VALID - 1, RAW_MAX_VALID, ADC_MAX])
def test_out_of_range_reads_nan(counts: int) -> None:
    assert math.isnan(CAL.to_force(counts))


def test_valid_range_edges() -> None:
    assert math.isfinite(CAL.to_force(RAW_MIN_VALID))
    assert math.isfinite(CAL.to_force(RAW_MAX_VALID - 1))


def test_an_invalid_reading_is_never_zero_newtons() -> None:
    # a dropped or saturated sensor must not look like "no contact"
    for n in range(ADC_MAX + 1):
        f = CAL.to_force(n)
        if not RAW_MIN_VALID <= n < RAW_MAX_VALID:
            assert math.isnan(f), n
    # and the zero-load reading is well inside the valid range
    assert RAW_MIN_VALID < CAL.to_counts(0.0) < RAW_MAX_VALID


def test_per_sensor_calibration() -> None:
    cal = SensorCalibration(gain=180.0, offset=900.0)
    assert cal.to_counts(0.0) == 900
    assert cal.to_counts(5.0) == 1800
    assert cal.to_force(1800) == pytest.approx(5.0)
