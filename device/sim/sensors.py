"""The seven simulated pressure sensors: bias, gain error, noise, latency, ADC, faults (§3).

Each reading is the true contact force of ``latency_samples`` samples ago (one 5 ms sample by
default) times (1 + gain error) plus bias plus Gaussian noise, through the calibration to 12-bit
counts. Injectable faults per sensor: ``dropout`` (reads 0 counts: out of range, NaN force),
``stuck`` (freezes the last counts), ``nan`` (the force reads NaN while counts look plausible, as
a board whose conversion failed), ``out_of_range`` (saturated at 4095 counts).

Speed: ``read`` runs once per 5 ms sample in every batch simulation, so it avoids per-sample
function calls. The noise is drawn in blocks from a numpy Generator (one call per
``NOISE_BLOCK`` samples instead of seven ``random.gauss`` per sample); gain error, bias and the
calibration are folded into one affine map per sensor, and the count → force conversion is a
table built from :meth:`~device.calibration.SensorCalibration.to_force`.
"""

from __future__ import annotations

import functools
import math
import random
from dataclasses import dataclass

import numpy as np

from device.calibration import (
    ADC_MAX,
    DEFAULT_CALIBRATION,
    SensorCalibration,
)
from device.frames import N_SENSORS

SENSOR_FAULTS = ("dropout", "stuck", "nan", "out_of_range")
#: samples of noise drawn per numpy call (×7 sensors); changing it does not change the stream
NOISE_BLOCK = 1024
_NO_NOISE = [0.0] * N_SENSORS  # never mutated


@functools.lru_cache(maxsize=64)
def _force_of_count(cal: SensorCalibration) -> tuple[float, ...]:
    """``cal.to_force(n)`` for every count n = 0…4095 (shared: building it takes ~2 ms)."""
    return tuple(cal.to_force(n) for n in range(ADC_MAX + 1))


@dataclass(frozen=True, slots=True)
class SensorModel:
    """Sensor imperfections shared by the seven sensors (N, N rms)."""

    noise_rms_n: float = 0.1
    bias_max_n: float = 0.02  #: each sensor's bias is drawn within ±this
    gain_err_max: float = 0.005  #: each sensor's relative gain error within ±this
    latency_samples: int = 1


class SensorBank:
    """Turns true forces into raw counts and calibrated forces, with faults.

    ``rng`` draws each sensor's bias and gain error; the measurement noise comes from
    ``noise_rng`` (a numpy Generator; by default seeded from ``rng``), so a bank built from the
    same seeds gives the same readings.
    """

    def __init__(
        self,
        model: SensorModel,
        rng: random.Random,
        calibration: tuple[SensorCalibration, ...] | None = None,
        noise_rng: np.random.Generator | None = None,
    ) -> None:
        self.model = model
        self.calibration = calibration or (DEFAULT_CALIBRATION,) * N_SENSORS
        if len(self.calibration) != N_SENSORS:
            raise ValueError(f"need {N_SENSORS} sensor calibrations, got {len(self.calibration)}")
        self._bias = [rng.uniform(-model.bias_max_n, model.bias_max_n) for _ in range(N_SENSORS)]
        self._gain = [1.0 + rng.uniform(-model.gain_err_max, model.gain_err_max)
                      for _ in range(N_SENSORS)]
        # Per sensor, gain error, bias and calibration folded into one affine map of the true
        # force: counts = round(a·f + c + cal.gain·noise), clipped to 0…4095 — what
        # cal.to_counts(f·(1 + gain error) + bias + noise) gives, up to rounding of the last
        # bit; and the calibrated force of every count as a table of cal.to_force.
        self._a = [c.gain * g for c, g in zip(self.calibration, self._gain, strict=True)]
        self._c = [c.gain * b + c.offset
                   for c, b in zip(self.calibration, self._bias, strict=True)]
        self._force_of_count = [_force_of_count(c) for c in self.calibration]
        self._per_sensor = list(zip(self._a, self._c, self._force_of_count, strict=True))
        # latency: a ring of the last ``latency_samples`` true-force vectors, oldest at _hist_i
        self._hist: list[list[float]] = [[0.0] * N_SENSORS
                                         for _ in range(max(model.latency_samples, 0))]
        self._hist_i = 0
        self._noise_rng = noise_rng if noise_rng is not None else np.random.default_rng(
            rng.getrandbits(64))
        # pre-drawn noise in counts, one row of 7 a sample (see _draw_noise)
        self._noise_rows: list[list[float]] = []
        self._noise_i = 0
        self._noise_for = math.nan  # the noise rms the rows were scaled for
        self.faults: dict[int, str] = {}
        self._last_raw = [self.calibration[i].to_counts(0.0) for i in range(N_SENSORS)]

    def inject(self, sensor: int, fault: str | None) -> None:
        """Set (or clear with None) a fault on sensor 0…6."""
        if not 0 <= sensor < N_SENSORS:
            raise ValueError(f"sensor index must be 0–{N_SENSORS - 1}, got {sensor}")
        if fault is None:
            self.faults.pop(sensor, None)
            return
        if fault not in SENSOR_FAULTS:
            raise ValueError(
                f"unknown sensor fault {fault!r}; choose from {', '.join(SENSOR_FAULTS)}"
            )
        self.faults[sensor] = fault

    def _draw_noise(self, noise_rms_n: float) -> None:
        """Draw the next NOISE_BLOCK samples of noise, in counts, for the 7 sensors."""
        scale = noise_rms_n * np.asarray([c.gain for c in self.calibration])
        z = self._noise_rng.standard_normal((NOISE_BLOCK, N_SENSORS))
        self._noise_rows = (z * scale).tolist()
        self._noise_for = noise_rms_n
        self._noise_i = 0

    def read(self, true_force_n: list[float]) -> tuple[tuple[int, ...], tuple[float, ...]]:
        """Raw counts and calibrated forces (N, NaN when invalid) for this sample."""
        hist = self._hist
        if hist:  # latency: read the oldest stored sample, store this one in its place
            k = self._hist_i
            f_in = hist[k]
            hist[k] = list(true_force_n)
            k += 1
            self._hist_i = 0 if k == len(hist) else k
        else:
            f_in = true_force_n
        noise = self.model.noise_rms_n
        if noise:
            if self._noise_i >= len(self._noise_rows) or noise != self._noise_for:
                self._draw_noise(noise)
            noise_row = self._noise_rows[self._noise_i]
            self._noise_i += 1
        else:
            noise_row = _NO_NOISE
        raws: list[int] = []
        forces: list[float] = []
        # all three have N_SENSORS items by construction; zip(strict=True) would double the
        # cost of this loop (a keyword call to a builtin is slow in CPython 3.11)
        for f, (a, c, table), e in zip(f_in, self._per_sensor, noise_row):  # noqa: B905
            raw = round(a * f + c + e)
            raw = 0 if raw < 0 else (ADC_MAX if raw > ADC_MAX else raw)  # the ADC saturates
            raws.append(raw)
            forces.append(table[raw])
        if self.faults:
            self._apply_faults(raws, forces)
        self._last_raw = raws
        return tuple(raws), tuple(forces)

    def _apply_faults(self, raws: list[int], forces: list[float]) -> None:
        """Overwrite the faulted sensors' readings in place ("nan": counts as measured)."""
        for i, fault in self.faults.items():
            if fault == "dropout":
                raws[i] = 0
                forces[i] = math.nan
            elif fault == "stuck":
                raw = raws[i] = self._last_raw[i]
                forces[i] = self._force_of_count[i][raw]
            elif fault == "out_of_range":
                raws[i] = ADC_MAX
                forces[i] = math.nan
            else:  # "nan"
                forces[i] = math.nan
