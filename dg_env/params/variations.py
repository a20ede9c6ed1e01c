"""What a scenario varies beyond the paper: model mismatch, the filter's options, randomization."""

from __future__ import annotations

from dataclasses import dataclass

from dg_env.params import limits as lim
from dg_env.params.fields import param_field as _f
from dg_env.params.units import DEG, MAX_LATITUDE_DEG


@dataclass(frozen=True)
class Mismatch:
    """How the truth differs from the filter's model (:mod:`dg_env.mismatch`); none by default."""

    drift_factor: float = _f(
        "drift_factor",
        default=1.0,
        lo=0.0,
        hi=lim.MAX_DRIFT_SCALE,
        hi_open=False,
        doc="truth's gyro drifts (systematic and random, X and Z) = this × the filter's",
    )
    gyro_scale_factor: float = _f(
        "gyro_scale_factor_ppm",
        1e-6,
        default=0.0,
        lo=-1e5,
        hi=1e5,
        hi_open=False,
        doc="torquer scale-factor error ε on the compensated trihedron rates ω_ξ, ω_ζ",
    )
    vehicle_acceleration_sensed: bool = _f(
        "vehicle_acceleration_sensed",
        default=False,
        doc="the truth's accelerometer signal y1 contains a_N − a_E γ (the filter's does not)",
    )

    @property
    def is_set(self) -> bool:
        """True when the truth's model differs from the filter's."""
        return (
            self.drift_factor != 1.0
            or self.gyro_scale_factor != 0.0
            or self.vehicle_acceleration_sensed
        )


@dataclass(frozen=True)
class FilterOptions:
    """Options of the Kalman filter beyond its model (the ``filter`` section)."""

    gate_probability: float | None = _f(
        "gate_probability",
        default=None,
        lo=0.0,
        hi=1.0,
        lo_open=True,
        hi_open=False,
        doc="innovation gate: an update whose NIS exceeds the χ²(measurements taken) quantile "
        "at this probability is rejected (None: no gate; 1: a gate that never rejects)",
    )

    gate_max_consecutive: float | None = _f(
        "gate_max_consecutive",
        default=None,
        lo=1.0,
        hi=float(lim.MAX_STEPS),
        hi_open=False,
        doc="after this many rejections in a row the next update is accepted whatever its NIS "
        "(a hard gate otherwise locks out: a genuine large error keeps the NIS above the "
        "threshold, and the filter coasts for the rest of the episode); None: never forced",
    )

    def __post_init__(self) -> None:
        n = self.gate_max_consecutive
        if n is not None and n != int(n):
            raise ValueError(f"gate_max_consecutive: must be a whole number, got {n}")
        if n is not None and self.gate_probability is None:
            raise ValueError("gate_max_consecutive: needs gate_probability (there is no gate)")

    @property
    def gating(self) -> bool:
        """True when updates pass an innovation gate (the per-env covariance path)."""
        return self.gate_probability is not None


Range = tuple[float, float]
"""A closed interval (low, high), low ≤ high, drawn from uniformly."""


@dataclass(frozen=True)
class Randomize:
    """Per-episode domain randomization: each set range is drawn uniformly every episode.

    Straight constant-speed runs only (no trajectory, no turn rate): the drawn latitude,
    heading and speed replace the vehicle's. ``drift_scale`` multiplies both gyro drifts
    (systematic values and Gauss-Markov RMS, X and Z); ``noise_scale`` multiplies the white
    noises of y1 and y2. The filter always knows the drawn latitude, heading and speed (the
    GNSS and the map give them); it knows the drawn drift and noise levels when
    ``filter_knows_levels`` is true, and otherwise keeps the scenario's nominal levels.
    """

    latitude_rad: Range | None = _f(
        "latitude_deg",
        DEG,
        default=None,
        lo=-MAX_LATITUDE_DEG,
        hi=MAX_LATITUDE_DEG,
        lo_open=True,
        hi_open=True,
    )
    heading_rad: Range | None = _f(
        "heading_deg",
        DEG,
        default=None,
        lo=-lim.MAX_HEADING_DEG,
        hi=lim.MAX_HEADING_DEG,
        hi_open=False,
    )
    speed_mps: Range | None = _f(
        "speed_mps", default=None, lo=0.0, hi=lim.MAX_SPEED_MPS, hi_open=False
    )
    drift_scale: Range | None = _f(
        "drift_scale", default=None, lo=0.0, hi=lim.MAX_DRIFT_SCALE, hi_open=False
    )
    noise_scale: Range | None = _f(
        "noise_scale",
        default=None,
        lo=0.0,
        lo_open=True,
        floor=lim.MIN_NOISE_SCALE,
        hi=lim.MAX_NOISE_SCALE,
        hi_open=False,
    )
    filter_knows_levels: bool = _f(
        "filter_knows_levels",
        default=True,
        doc="the filter uses the drawn drift and noise levels (else the nominal ones)",
    )

    @property
    def ranges(self) -> tuple[Range | None, ...]:
        """The five ranges in draw order: latitude, heading, speed, drift, noise scale."""
        return (
            self.latitude_rad,
            self.heading_rad,
            self.speed_mps,
            self.drift_scale,
            self.noise_scale,
        )

    @property
    def is_set(self) -> bool:
        """True when any range is given."""
        return any(r is not None for r in self.ranges)
