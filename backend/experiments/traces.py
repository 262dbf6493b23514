"""The part of a fit record a figure needs, small enough to pass between processes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from backend.experiments.run import FitRun
from device.frames import N_JOINTS

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class Trace:
    """Per-joint true feedback force and angle of one fit, with its landmarks (s, N, deg)."""

    strategy: str
    patient: str
    target_n: float
    t_s: FloatArray  #: (n,)
    force_n: FloatArray  #: (n, 4): true feedback force of joints 1…4 (min of each sensor pair)
    angle_deg: FloatArray  #: (n, 4)
    contact_s: tuple[float | None, ...]  #: per joint, first contact (None: never touched)
    t_fitted_s: float | None  #: start of the hold (None: the fit did not complete)
    outcome: str

    @classmethod
    def from_run(cls, run: FitRun, target_n: float) -> Trace:
        """Cut a :class:`FitRun` down to what the tracking figure draws."""
        force = np.column_stack([run.joint_true_force(j) for j in range(1, N_JOINTS + 1)])
        contact = tuple(
            float(m.contact_s) if m.contacted and np.isfinite(m.contact_s) else None
            for m in run.joints
        )
        return cls(
            strategy=run.strategy,
            patient=run.patient,
            target_n=float(target_n),
            t_s=np.asarray(run.t_s, dtype=np.float64).copy(),
            force_n=force.astype(np.float64),
            angle_deg=np.asarray(run.angle_deg, dtype=np.float64).copy(),
            contact_s=contact,
            t_fitted_s=run.t_fitted_s,
            outcome=run.outcome,
        )
