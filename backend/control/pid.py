"""Inner position loop: PID on cylinder stroke with output clamp and anti-windup (§4.3)."""

from __future__ import annotations

import math

from backend.control.params import PidParams, plain_copy


class PositionPid:
    """PID from stroke error (mm) to a valve voltage offset (V) about the 5 V closed centre.

    Anti-windup by conditional integration: the integral only grows while the output is not
    saturated in the direction of the error; the output is clamped to ±``out_limit_v``.
    """

    __slots__ = ("_integral", "_prev_err", "p")

    def __init__(self, params: PidParams) -> None:
        self.p = plain_copy(params)
        self._integral = 0.0
        self._prev_err: float | None = None

    def reset(self) -> None:
        """Forget the integral and the derivative history."""
        self._integral = 0.0
        self._prev_err = None

    def update(self, err_mm: float, dt_s: float) -> float:
        """One step: returns the voltage offset (V), within ±out_limit_v.

        A non-finite error (a NaN position) gives 0 V and leaves the state untouched: one bad
        sample must not poison the integral for good; the supervisor trips on it.
        """
        if not math.isfinite(err_mm):
            return 0.0
        p = self.p
        derr = 0.0 if self._prev_err is None else (err_mm - self._prev_err) / dt_s
        self._prev_err = err_mm
        lim = p.out_limit_v
        unclamped = p.kp * err_mm + p.ki * self._integral + p.kd * derr
        saturating = (unclamped >= lim and err_mm > 0) or (unclamped <= -lim and err_mm < 0)
        if not saturating:
            self._integral += err_mm * dt_s
        out = p.kp * err_mm + p.ki * self._integral + p.kd * derr
        return min(max(out, -lim), lim)
