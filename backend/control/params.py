"""Every controller and sequencer parameter in one settings object (paper Table 1 defaults).

Units: impedance parameters act on the joint angle in rad against a contact force in N (the
paper's Nm/rad with a unit lever); forces in N, angles in deg unless named ``_rad``; times in s.
"""

from __future__ import annotations

from enum import StrEnum
from types import SimpleNamespace
from typing import TypeVar, cast

from pydantic import BaseModel, ConfigDict, Field

from backend.control.fuzzy_rules import FuzzySpec

_M = TypeVar("_M", bound=BaseModel)


def plain_copy(model: _M) -> _M:
    """A plain-attribute copy of frozen settings for the 200 Hz path.

    Reading a pydantic field costs ~30 ns against ~10 ns for a plain attribute, and the loop
    reads dozens a sample. The copy has the same attribute names and values (nested models
    stay pydantic); it is only ever read.
    """
    return cast(_M, SimpleNamespace(**{k: getattr(model, k) for k in type(model).model_fields}))


class Strategy(StrEnum):
    """The three force-control laws of the paper, and AVIC with FAVIC's largest damping."""

    CIC = "cic"
    AVIC = "avic"
    FAVIC = "favic"
    AVIC_HIGH_B = "avic_b110"  #: AVIC with b = b0 + b_l, the fuzzy loop's damping ceiling


class ImpedanceParams(BaseModel):
    """Impedance law parameters (eq. 2, 4, 5, 7; Table 1)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    m0: float = Field(0.5, gt=0, le=10, description="inertia, Nm/(rad s²)")
    b0: float = Field(80.0, gt=0, le=1000, description="damping, Nm/(rad s)")
    k0: float = Field(50.0, gt=0, le=1000, description="stiffness, Nm/rad")
    lam_s: float = Field(0.01, gt=0, le=0.1, description="adaptation period λ, s")
    sigma: float = Field(0.5, ge=0, le=5, description="damping renewal rate σ")
    eta: float = Field(0.2, ge=0, le=5, description="stiffness renewal rate η")
    b_l: float = Field(30.0, ge=0, le=200, description="fuzzy damping output limit")
    k_l: float = Field(50.0, ge=0, le=200, description="fuzzy stiffness output limit")
    #: the adaptation integrates only while |f_e − f_d| is below this (N): no wind-up during
    #: the rise after contact (conditional integration)
    adapt_band_n: float = Field(12.0, gt=0, le=20, description="adaptation band, N")
    b_min: float = Field(10.0, gt=0, description="floor on the varied damping (stability)")
    k_min: float = Field(5.0, gt=0, description="floor on the varied stiffness (stability)")
    force_filter_s: float = Field(0.0, ge=0, le=0.5, description="f_e low-pass, s")
    rate_filter_s: float = Field(0.03, gt=0, le=1, description="δ_fc low-pass time constant")
    fuzzy_df_max_n: float = Field(4.0, gt=0, le=50, description="δ_f universe half-range, N")
    fuzzy_dfc_max_n_s: float = Field(120.0, gt=0, le=1000, description="δ_fc half-range, N/s")
    fuzzy_width_frac: float = Field(0.4, gt=0, le=3, description="Gaussian σ / grade spacing")

    def fuzzy_spec(self) -> FuzzySpec:
        """The fuzzy system's universes and output limits (b_l, k_l) from these parameters."""
        return FuzzySpec(
            df_max_n=self.fuzzy_df_max_n,
            dfc_max_n_s=self.fuzzy_dfc_max_n_s,
            b_limit=self.b_l,
            k_limit=self.k_l,
            width_frac=self.fuzzy_width_frac,
        )


class PidParams(BaseModel):
    """Inner cylinder-position PID (paper §4.3): stroke error in mm → valve volts about 5 V."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    kp: float = Field(3.5, ge=0, le=100, description="V/mm")
    ki: float = Field(0.01, ge=0, le=100, description="V/(mm s)")
    kd: float = Field(0.01, ge=0, le=10, description="V s/mm")
    out_limit_v: float = Field(5.0, gt=0, le=5.0, description="|output| about the 5 V centre")


class SequencerParams(BaseModel):
    """Joint-by-joint fitting, hold supervision and retraction."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    #: the target force (N) on each joint's feedback; the upper bound is the safety layer's
    #: target_max_n (6.5 N with the 8 N ceiling: see backend/control/safety.py)
    target_n: float = Field(6.0, ge=3.0, le=8.0)
    contact_threshold_n: float = Field(0.15, gt=0, le=2.0)
    contact_samples: int = Field(3, ge=1, le=20)
    contact_filter_s: float = Field(0.028, ge=0, le=0.2)
    #: fast approach, as cylinder stroke speed (the valve gives ~80 mm/s at most)
    fast_speed_mm_s: float = Field(60.0, gt=0, le=60)
    #: the fast approach slows to 5 mm/s + this × the remaining stroke (mm) near its end
    approach_decel_per_s: float = Field(15.0, gt=0, le=100)
    #: the search starts once the joint is within this of the end of the fast approach
    catch_up_deg: float = Field(0.1, gt=0, le=5)
    search_speed_deg_s: float = Field(1.5, gt=0, le=20)
    #: the fast approach stops this far short of the expected contact angle (deg)
    search_margin_deg: float = Field(1.2, ge=0, le=20)
    seed_phi_k: bool = True
    #: lag predictor (docs/CONTROL.md "The lag predictor"): while regulating after contact the
    #: law sees f + predict_gain·k̂·lag, the force the joint will add once the piston catches up
    #: with its command (k̂ the secant stiffness since contact, N per mm of stroke; lag the part
    #: of the commanded minus the measured stroke that the moving piston closes within
    #: predict_horizon_s); 0 turns it off (the laws as in the paper)
    predict_gain: float = Field(1.0, ge=0, le=5)
    predict_horizon_s: float = Field(0.1, gt=0, le=1)
    #: a searching joint lagging its command by more than this (deg) for ``blocked_s`` while
    #: no sensor reads contact is pressing on something unseen: vent (a sensor fault)
    blocked_lag_deg: float = Field(0.4, gt=0, le=5)
    blocked_s: float = Field(0.05, gt=0, le=2)
    #: in the fast approach, a joint whose command is more than ``stall_lag_deg`` ahead of it
    #: while its angle has advanced less than ``stall_advance_deg`` over the last
    #: ``stall_window_s``, and no sensor reads contact, is stopped by something unseen: vent.
    #: Healthy approaches (every strategy, the ten patients, tissue ×0.3–×3, two seeds)
    #: advance ≥ 0.1° per 45 ms whenever they lag by more than 0.1°; docs/CONTROL.md §2.
    stall_lag_deg: float = Field(0.1, gt=0, le=5)
    #: …watched only once the joint has moved this far from where its approach started (a
    #: piston breaking away from rest is no stall; one that never moves is the timeout's)
    stall_arm_deg: float = Field(0.1, gt=0, le=5)
    stall_advance_deg: float = Field(0.02, gt=0, le=1)
    stall_window_s: float = Field(0.045, ge=0.01, le=1)
    #: the fast approach takes at most ~0.8 s in healthy fits; one still approaching after
    #: this is held back short of its search (a sensor fault, or the body nearer than
    #: expected with its sensors blind): vent
    approach_timeout_s: float = Field(3.0, gt=0, le=30)
    reanchor_frac: float = Field(1.0, ge=0, le=1)
    reanchor_offset_deg: float = Field(0.0, ge=-5, le=5)
    lock_band_frac: float = Field(0.02, gt=0, le=0.2)
    band_stay_factor: float = Field(2.5, ge=1.0, le=5.0)
    lock_dwell_s: float = Field(0.6, ge=0.05, le=10)
    regulate_timeout_s: float = Field(3.0, gt=0, le=30)
    #: after the timeout, a joint whose force lies in this band (the comfortable 3–8 N, a
    #: margin below the ceiling) is locked where it is; otherwise the fit aborts
    accept_min_n: float = Field(3.0, ge=3.0, le=8.0)
    accept_max_n: float = Field(7.5, ge=3.0, le=8.0)
    hold_band_n: float = Field(0.065, gt=0, le=2)
    trim_band_n: float = Field(0.025, gt=0, le=1)
    trim_dwell_s: float = Field(0.1, ge=0, le=5)
    trim_timeout_s: float = Field(1.5, gt=0, le=30)
    #: re-trims of one joint in a row that time out before the fit is given up (vented)
    max_trim_failures: int = Field(3, ge=1, le=100)
    hold_filter_s: float = Field(0.11, gt=0, le=5)
    #: soft force limit on every sensor of the moving joint (N), under the 8 N hard ceiling
    soft_limit_n: float = Field(7.3, ge=3.0, le=8.0)
    soft_backoff_deg_s: float = Field(2.0, gt=0, le=30)
    retract_speed_deg_s: float = Field(15.0, gt=0, le=60)


class ControlParams(BaseModel):
    """The one settings object the control core reads."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    strategy: Strategy = Strategy.FAVIC
    impedance: ImpedanceParams = ImpedanceParams()
    pid: PidParams = PidParams()
    sequencer: SequencerParams = SequencerParams()
