"""The instrument's error sources (``instrument``) and the initial errors (``initial_errors``)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from dg_env.params import limits as lim
from dg_env.params.fields import param_field as _f
from dg_env.params.units import ARCMIN, DEG, DEG_PER_H

SystematicTruth = Literal["fixed", "prior"]


@dataclass(frozen=True)
class ErrorSource:
    """One instrument error: a systematic (constant) part plus a first-order Gauss-Markov part.

    Units are those of the quantity: rad/s for a gyro drift, m/s² for the accelerometer. In
    YAML the keys carry the datasheet unit of their section (``systematic_dph`` for a gyro,
    ``systematic_mps2`` for the accelerometer).
    """

    systematic: float = _f(
        "systematic_{u}",
        hi_open=False,
        unit_bounds={
            "dph": (-lim.MAX_GYRO_DPH, lim.MAX_GYRO_DPH),
            "mps2": (-lim.MAX_ACCEL_ERROR_MPS2, lim.MAX_ACCEL_ERROR_MPS2),
        },
        doc="systematic value (its truth if fixed; P0 = value²)",
    )
    random_rms: float = _f(
        "random_rms_{u}",
        hi_open=False,
        unit_bounds={"dph": (0.0, lim.MAX_GYRO_DPH), "mps2": (0.0, lim.MAX_ACCEL_ERROR_MPS2)},
        doc="stationary RMS σ",
    )
    random_mu_per_s: float = _f(
        "random_mu_per_s",
        lo=0.0,
        lo_open=True,
        floor=lim.MIN_MU_PER_S,
        hi=lim.MAX_MU_PER_S,
        hi_open=False,
        doc="damping μ [1/s]",
    )
    systematic_truth: SystematicTruth = _f(
        "systematic_truth",
        default="fixed",
        doc="'fixed': truth equals the value every episode; 'prior': drawn from N(0, value²)",
    )


@dataclass(frozen=True)
class Instrument:
    """Gyro drifts about X and Z, accelerometer error, and the accelerometer signal noise."""

    gyro_x: ErrorSource = field(metadata={"yaml": "gyro_x", "unit": ("dph", DEG_PER_H)})
    gyro_z: ErrorSource = field(metadata={"yaml": "gyro_z", "unit": ("dph", DEG_PER_H)})
    accelerometer: ErrorSource = field(metadata={"yaml": "accelerometer", "unit": ("mps2", 1.0)})
    accel_noise_rms_mps2: float = _f(
        "accel_noise_rms_mps2",
        lo=0.0,
        lo_open=True,
        floor=lim.MIN_ACCEL_NOISE_MPS2,
        hi=lim.MAX_ACCEL_NOISE_MPS2,
        hi_open=False,
        doc="white noise of the accelerometer signal y1, RMS per sample",
    )


@dataclass(frozen=True)
class InitialErrors:
    """Standard deviations of the initial tilt, heading and velocity errors.

    The truth is drawn from N(0, σ²) each episode; the filter starts at x̂0 = 0 with these σ².
    """

    tilt_rad: float = _f("tilt_arcmin", ARCMIN, default=ARCMIN, lo=0.0, hi=600.0, hi_open=False)
    heading_rad: float = _f("heading_deg", DEG, default=DEG, lo=0.0, hi=90.0, hi_open=False)
    velocity_mps: float = _f("velocity_mps", default=0.03, lo=0.0, hi=100.0, hi_open=False)
