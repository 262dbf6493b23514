"""The simulated sensor bank (device/sim/sensors.py): calibration, noise, latency, faults."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from device.calibration import ADC_MAX, DEFAULT_CALIBRATION, SensorCalibration
from device.frames import N_SENSORS
from device.sim.sensors import NOISE_BLOCK, SENSOR_FAULTS, SensorBank, SensorModel

IDEAL = SensorModel(noise_rms_n=0.0, bias_max_n=0.0, gain_err_max=0.0, latency_samples=0)


def bank(model: SensorModel = IDEAL, seed: int = 1, noise_seed: int = 2) -> SensorBank:
    return SensorBank(model, random.Random(seed), noise_rng=np.random.default_rng(noise_seed))


def test_ideal_sensors_are_the_calibration() -> None:
    sb = bank()
    for f in np.linspace(-5.0, 20.0, 251):
        raw, force = sb.read([float(f)] * N_SENSORS)
        counts = DEFAULT_CALIBRATION.to_counts(float(f))
        assert raw == (counts,) * N_SENSORS
        expected = DEFAULT_CALIBRATION.to_force(counts)
        for x in force:
            assert (math.isnan(x) and math.isnan(expected)) or x == expected


def test_per_sensor_calibration_is_used() -> None:
    cals = tuple(SensorCalibration(gain=180.0 + 5 * i, offset=800.0 + 10 * i) for i in range(7))
    sb = SensorBank(IDEAL, random.Random(0), calibration=cals)
    raw, force = sb.read([4.0] * N_SENSORS)
    assert raw == tuple(c.to_counts(4.0) for c in cals)
    assert force == tuple(c.to_force(r) for c, r in zip(cals, raw, strict=True))
    with pytest.raises(ValueError, match="7 sensor calibrations"):
        SensorBank(IDEAL, random.Random(0), calibration=cals[:6])


@pytest.mark.parametrize("rms", [0.1, 0.3, 0.5])
def test_noise_rms_close_to_configured(rms: float) -> None:
    sb = bank(SensorModel(noise_rms_n=rms, bias_max_n=0.0, gain_err_max=0.0, latency_samples=0))
    n = 3 * NOISE_BLOCK  # crosses block boundaries
    forces = np.array([sb.read([5.0] * N_SENSORS)[1] for _ in range(n)])
    assert forces.std(axis=0) == pytest.approx([rms] * N_SENSORS, rel=0.06)
    assert forces.mean(axis=0) == pytest.approx([5.0] * N_SENSORS, abs=4 * rms / math.sqrt(n))
    # independent sensors, independent samples
    corr = np.corrcoef(forces.T)
    assert np.abs(corr[~np.eye(N_SENSORS, dtype=bool)]).max() < 0.1
    lag1 = np.corrcoef(forces[:-1, 0], forces[1:, 0])[0, 1]
    assert abs(lag1) < 0.1


def test_bias_and_gain_error_within_their_bounds() -> None:
    model = SensorModel(noise_rms_n=0.0, bias_max_n=0.05, gain_err_max=0.01, latency_samples=0)
    for seed in range(20):
        sb = bank(model, seed=seed)
        f0 = np.array(sb.read([0.0] * N_SENSORS)[1])
        f10 = np.array(sb.read([10.0] * N_SENSORS)[1])
        quantum = 1.0 / DEFAULT_CALIBRATION.gain
        assert np.abs(f0).max() <= 0.05 + quantum
        assert np.abs((f10 - f0) / 10.0 - 1.0).max() <= 0.01 + 2 * quantum / 10.0


@pytest.mark.parametrize("latency", [1, 2, 3])
def test_latency_in_samples(latency: int) -> None:
    model = SensorModel(noise_rms_n=0.0, bias_max_n=0.0, gain_err_max=0.0, latency_samples=latency)
    sb = bank(model)
    inputs = [float(k) for k in range(1, 10)]
    out = [sb.read([f] * N_SENSORS)[1][0] for f in inputs]
    expected = [0.0] * latency + inputs[: len(inputs) - latency]
    assert out == pytest.approx(expected, abs=0.5 / DEFAULT_CALIBRATION.gain)


def test_same_seeds_same_readings_and_a_new_noise_seed_new_noise() -> None:
    model = SensorModel(noise_rms_n=0.2)
    forces = [[3.0 + 0.01 * k] * N_SENSORS for k in range(2 * NOISE_BLOCK + 5)]
    banks = [bank(model), bank(model), bank(model, noise_seed=99)]
    a, b, c = ([sb.read(f) for f in forces] for sb in banks)
    assert a == b
    assert a != c


# -- faults ---------------------------------------------------------------------------------
def test_dropout() -> None:
    sb = bank()
    sb.inject(3, "dropout")
    raw, force = sb.read([5.0] * N_SENSORS)
    assert raw[3] == 0
    assert math.isnan(force[3])
    assert all(force[i] == pytest.approx(5.0, abs=0.01) for i in range(N_SENSORS) if i != 3)


def test_stuck_freezes_the_last_counts() -> None:
    sb = bank()
    raw_before, _ = sb.read([2.0] * N_SENSORS)
    sb.inject(0, "stuck")
    for f in (4.0, 6.0, 0.5):
        raw, force = sb.read([f] * N_SENSORS)
        assert raw[0] == raw_before[0]
        assert force[0] == DEFAULT_CALIBRATION.to_force(raw_before[0])
        assert raw[1] == DEFAULT_CALIBRATION.to_counts(f)
    sb.inject(0, None)
    raw, _ = sb.read([6.0] * N_SENSORS)
    assert raw[0] == DEFAULT_CALIBRATION.to_counts(6.0)


def test_nan_keeps_plausible_counts() -> None:
    sb = bank()
    sb.inject(6, "nan")
    raw, force = sb.read([5.0] * N_SENSORS)
    assert raw[6] == DEFAULT_CALIBRATION.to_counts(5.0)
    assert math.isnan(force[6])


def test_out_of_range_saturates() -> None:
    sb = bank()
    sb.inject(2, "out_of_range")
    raw, force = sb.read([1.0] * N_SENSORS)
    assert raw[2] == ADC_MAX
    assert math.isnan(force[2])


def test_saturation_without_a_fault_is_also_invalid() -> None:
    raw, force = bank().read([30.0] + [1.0] * (N_SENSORS - 1))
    assert raw[0] == ADC_MAX
    assert math.isnan(force[0])


@pytest.mark.parametrize("fault", ["broken", "", "NaN", "Dropout"])
def test_unknown_fault_name(fault: str) -> None:
    with pytest.raises(ValueError, match=r"unknown sensor fault .*choose from dropout, stuck"):
        bank().inject(0, fault)


@pytest.mark.parametrize("sensor", [-1, 7, 100])
def test_bad_sensor_index(sensor: int) -> None:
    with pytest.raises(ValueError, match="sensor index must be 0–6"):
        bank().inject(sensor, "dropout")


def test_every_documented_fault_can_be_set_and_cleared() -> None:
    sb = bank()
    for i, fault in enumerate(SENSOR_FAULTS):
        sb.inject(i, fault)
    assert sb.faults == dict(enumerate(SENSOR_FAULTS))
    for i in range(len(SENSOR_FAULTS)):
        sb.inject(i, None)
    sb.inject(5, None)  # clearing a sensor without a fault is fine
    assert sb.faults == {}
