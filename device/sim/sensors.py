"""The seven simulated pressure sensors: bias, gain error, noise, latency, ADC, faults (§3).

Each reading is the true contact force of the previous sample (one 5 ms sample of latency)
times (1 + gain error) plus bias plus Gaussian noise, through the calibration to 12-bit counts.
Injectable faults per sensor: ``dropout`` (reads 0 counts: out of range, NaN force), ``stuck``
(freezes the last counts), ``nan`` (the force reads NaN while counts look plausible, as a board
whose conversion failed), ``out_of_range`` (saturated at 4095 counts).
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

from device.calibration import ADC_MAX, DEFAULT_CALIBRATION, SensorCalibration
from device.frames import N_SENSORS

SENSOR_FAULTS = ("dropout", "stuck", "nan", "out_of_range")


@dataclass(frozen=True, slots=True)
class SensorModel:
    """Sensor imperfections shared by the seven sensors (N, N rms)."""

    noise_rms_n: float = 0.1
    bias_max_n: float = 0.02  #: each sensor's bias is drawn within ±this
    gain_err_max: float = 0.005  #: each sensor's relative gain error within ±this
    latency_samples: int = 1


class SensorBank:
    """Turns true forces into raw counts and calibrated forces, with faults."""

    def __init__(
        self,
        model: SensorModel,
        rng: random.Random,
        calibration: tuple[SensorCalibration, ...] | None = None,
    ) -> None:
        self.model = model
        self._rng = rng
        self.calibration = calibration or (DEFAULT_CALIBRATION,) * N_SENSORS
        self._bias = [rng.uniform(-model.bias_max_n, model.bias_max_n) for _ in range(N_SENSORS)]
        self._gain = [1.0 + rng.uniform(-model.gain_err_max, model.gain_err_max)
                      for _ in range(N_SENSORS)]
        self._delay: list[list[float]] = [[0.0] * max(model.latency_samples, 0)
                                          for _ in range(N_SENSORS)]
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
            raise ValueError(f"unknown sensor fault {fault!r}; choose from {', '.join(SENSOR_FAULTS)}")
        self.faults[sensor] = fault

    def read(self, true_force_n: list[float]) -> tuple[tuple[int, ...], tuple[float, ...]]:
        """Raw counts and calibrated forces (N, NaN when invalid) for this sample."""
        noise = self.model.noise_rms_n
        gauss = self._rng.gauss
        raws: list[int] = []
        forces: list[float] = []
        for i in range(N_SENSORS):
            q = self._delay[i]
            if q:
                f = q.pop(0)
                q.append(true_force_n[i])
            else:
                f = true_force_n[i]
            measured = f * self._gain[i] + self._bias[i] + (gauss(0.0, noise) if noise else 0.0)
            cal = self.calibration[i]
            raw = cal.to_counts(measured)
            fault = self.faults.get(i)
            force = math.nan
            if fault is None:
                force = cal.to_force(raw)
            elif fault == "dropout":
                raw = 0
            elif fault == "stuck":
                raw = self._last_raw[i]
                force = cal.to_force(raw)
            elif fault == "out_of_range":
                raw = ADC_MAX
            # "nan": counts as measured, force NaN
            self._last_raw[i] = raw
            raws.append(raw)
            forces.append(force)
        return tuple(raws), tuple(forces)
