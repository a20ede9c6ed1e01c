"""Frozen scenario parameters, in SI units.

One dataclass per concern, composed into a :class:`Scenario`. Every field is SI (rad, rad/s,
m/s, m/s², s); datasheet units (deg/h, arcmin, mg, deg) exist only in the YAML files under
``configs/scenarios/`` and are converted once, at load, by :mod:`dg_env.config`. The YAML key,
its unit factor and its allowed range are stated in each field's ``metadata`` so the loader and
the documentation share one source.

References
----------
``../shared/paper/MODEL.md``: legend of the paper's Fig. 4 and the values the paper leaves out.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

DEG = math.pi / 180.0
"""One degree [rad]."""
ARCMIN = DEG / 60.0
"""One arc minute [rad]."""
DEG_PER_H = DEG / 3600.0
"""One degree per hour [rad/s]."""
DEG_PER_S = DEG
"""One degree per second [rad/s]."""
DEG_PER_MIN = DEG / 60.0
"""One degree per minute [rad/s]."""
G0 = 9.80665
"""Standard gravity g [m/s²] (also the unit behind ``mg``)."""
MILLI_G = 1e-3 * G0
"""One milli-g [m/s²]."""

SystematicTruth = Literal["fixed", "prior"]
LegKind = Literal["straight", "turn", "speed", "stop"]


def _f(
    yaml_key: str,
    scale: float = 1.0,
    *,
    default: Any = dataclasses.MISSING,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    hi_open: bool = True,
    doc: str = "",
) -> Any:
    """A dataclass field carrying its YAML key, unit factor (YAML → SI) and allowed range."""
    meta = {
        "yaml": yaml_key,
        "scale": scale,
        "lo": lo,
        "hi": hi,
        "lo_open": lo_open,
        "hi_open": hi_open,
        "doc": doc,
    }
    if default is dataclasses.MISSING:
        return field(metadata=meta)
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class Vehicle:
    """Vehicle trajectory: a straight run at constant speed, or a constant-rate turn."""

    latitude_rad: float = _f(
        "latitude_deg",
        DEG,
        default=60 * DEG,
        lo=-89.0,
        hi=89.0,
        lo_open=True,
        hi_open=True,
        doc="latitude φ; |φ| < 89 deg since V_E / (R cos φ) blows up at the poles",
    )
    heading_rad: float = _f("heading_deg", DEG, default=45 * DEG, doc="true heading (course)")
    speed_mps: float = _f("speed_mps", default=20.0, lo=0.0, hi_open=False, doc="ground speed")
    turn_rate_radps: float = _f(
        "turn_rate_dps", DEG_PER_S, default=0.0, doc="constant heading rate (0: straight run)"
    )


@dataclass(frozen=True)
class Leg:
    """One leg of a trajectory, flown from where the previous leg ended.

    ``straight``: constant heading and speed. ``turn``: constant rate ``turn_rate_dps`` at
    constant speed. ``speed``: straight, speed ramped linearly to ``speed_mps`` over the leg.
    ``stop``: standing still (V = 0); the speed entering it must already be 0 (end the leg
    before with ``kind: speed, speed_mps: 0``).
    """

    kind: LegKind = _f("kind", doc="straight, turn, speed or stop")
    duration_s: float = _f("duration_s", lo=0.0, lo_open=True, hi_open=False, doc="leg length")
    turn_rate_radps: float = _f(
        "turn_rate_dps", DEG_PER_S, default=0.0, doc="heading rate of a 'turn' leg (only)"
    )
    speed_mps: float | None = _f(
        "speed_mps", default=None, lo=0.0, hi_open=False, doc="speed at the end of a 'speed' leg"
    )

    def __post_init__(self) -> None:
        if (self.kind == "turn") != (self.turn_rate_radps != 0.0):
            raise ValueError(
                "turn_rate_dps: a 'turn' leg needs a nonzero rate and only a 'turn' leg has one"
                f" (kind {self.kind!r}, turn_rate {self.turn_rate_radps / DEG_PER_S} deg/s)"
            )
        if (self.kind == "speed") != (self.speed_mps is not None):
            raise ValueError(
                "speed_mps: a 'speed' leg needs its final speed and only a 'speed' leg has one"
                f" (kind {self.kind!r})"
            )


@dataclass(frozen=True)
class Trajectory:
    """A deterministic trajectory: legs from the vehicle's initial state, or a CSV table.

    Without legs and table the vehicle section alone defines the run (straight, or one
    constant-rate turn). With legs, latitude follows φ̇ = V_N / R in closed form; after the
    last leg the vehicle goes straight on. A CSV (columns ``time_s, heading_deg, speed_mps``
    and optionally ``latitude_deg``, times increasing from 0) is interpolated linearly; without
    a latitude column the vehicle's latitude is held.
    """

    legs: tuple[Leg, ...] = _f("legs", default=(), doc="list of legs")
    csv: str = _f("csv", default="", doc="CSV file, relative to the scenario file")
    table: tuple[tuple[float, float, float, float], ...] = field(default=())
    """Rows (t [s], heading [rad], speed [m/s], latitude [rad] or NaN), read from ``csv`` by
    the loader (SI)."""

    def __post_init__(self) -> None:
        if self.legs and self.csv:
            raise ValueError("legs, csv: give one of them, not both")

    @property
    def is_set(self) -> bool:
        """True when legs or a table define the run (the vehicle gives the initial state)."""
        return bool(self.legs) or bool(self.table)


@dataclass(frozen=True)
class ErrorSource:
    """One instrument error: a systematic (constant) part plus a first-order Gauss-Markov part.

    Units are those of the quantity: rad/s for a gyro drift, m/s² for the accelerometer. In
    YAML the keys carry the datasheet unit of their section (``systematic_dph`` for a gyro,
    ``systematic_mps2`` for the accelerometer).
    """

    systematic: float = _f(
        "systematic_{u}", doc="systematic value (its truth if fixed; P0 = value²)"
    )
    random_rms: float = _f("random_rms_{u}", lo=0.0, hi_open=False, doc="stationary RMS σ")
    random_mu_per_s: float = _f(
        "random_mu_per_s", lo=0.0, lo_open=True, hi_open=False, doc="damping μ [1/s]"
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
        hi_open=False,
        doc="white noise of the accelerometer signal y1, RMS per sample",
    )


@dataclass(frozen=True)
class Outage:
    """A GNSS outage on a fixed schedule: no velocity (no y2 update) for t in [start, end)."""

    start_s: float = _f("start_s", lo=0.0, hi_open=False, doc="outage start")
    duration_s: float = _f("duration_s", lo=0.0, lo_open=True, hi_open=False, doc="its length")


@dataclass(frozen=True)
class Gnss:
    """GNSS receiver velocity error, and the outage schedule."""

    velocity_noise_rms_mps: float = _f(
        "velocity_noise_rms_mps",
        default=0.1,
        lo=0.0,
        lo_open=True,
        hi_open=False,
        doc="white noise of the GNSS north velocity (measurement y2), RMS per sample",
    )
    outages: tuple[Outage, ...] = _f("outages", default=(), doc="list of outages")
    markov_rms_mps: float = _f(
        "markov_rms_mps",
        default=0.0,
        lo=0.0,
        hi_open=False,
        doc="stationary RMS of a first-order Gauss-Markov GNSS velocity error in y2 (truth "
        "only: the filter does not model it)",
    )
    markov_tau_s: float = _f(
        "markov_tau_s",
        default=60.0,
        lo=0.0,
        lo_open=True,
        hi_open=False,
        doc="correlation time τ of that error",
    )
    outlier_probability: float = _f(
        "outlier_probability",
        default=0.0,
        lo=0.0,
        hi=1.0,
        hi_open=False,
        doc="probability per sample of a spike on the GNSS velocity (y2)",
    )
    outlier_mps: float = _f(
        "outlier_mps", default=0.0, lo=0.0, hi_open=False, doc="spike magnitude (sign random)"
    )

    @property
    def has_faults(self) -> bool:
        """True when the truth's y2 carries Gauss-Markov errors or outliers."""
        return self.markov_rms_mps > 0.0 or (
            self.outlier_probability > 0.0 and self.outlier_mps > 0.0
        )

    def available(self, t_s: Any) -> Any:
        """True where the GNSS gives a velocity at times ``t_s`` (outside every outage)."""
        t = np.asarray(t_s, dtype=float)
        out = np.zeros(t.shape, dtype=bool)
        for o in self.outages:
            out |= (t >= o.start_s) & (t < o.start_s + o.duration_s)
        return ~out


@dataclass(frozen=True)
class InitialErrors:
    """Standard deviations of the initial tilt, heading and velocity errors.

    The truth is drawn from N(0, σ²) each episode; the filter starts at x̂0 = 0 with these σ².
    """

    tilt_rad: float = _f("tilt_arcmin", ARCMIN, default=ARCMIN, lo=0.0, hi_open=False)
    heading_rad: float = _f("heading_deg", DEG, default=DEG, lo=0.0, hi_open=False)
    velocity_mps: float = _f("velocity_mps", default=0.03, lo=0.0, hi_open=False)


@dataclass(frozen=True)
class ControlLimits:
    """Largest correction the torquers and the integrator can apply (action ±1 maps to these)."""

    omega_x_radps: float = _f(
        "omega_x_dps",
        DEG_PER_S,
        default=1.0 * DEG_PER_S,
        lo=0.0,
        lo_open=True,
        hi_open=False,
        doc="X torquer rate ω_x^k limit",
    )
    omega_z_radps: float = _f(
        "omega_z_dps",
        DEG_PER_S,
        default=1.0 * DEG_PER_S,
        lo=0.0,
        lo_open=True,
        hi_open=False,
        doc="Z torquer rate ω_z^k limit",
    )
    accel_mps2: float = _f(
        "accel_mps2",
        default=0.1,
        lo=0.0,
        lo_open=True,
        hi_open=False,
        doc="integrator correction limit",
    )


@dataclass(frozen=True)
class Reward:
    """Weights of r = −[(γ/γ_ref)² + w_β (β/β_ref)² + w_u ‖a‖²] on the true errors."""

    heading_ref_rad: float = _f(
        "heading_ref_arcmin", ARCMIN, default=10 * ARCMIN, lo=0.0, lo_open=True, hi_open=False
    )
    tilt_ref_rad: float = _f(
        "tilt_ref_arcmin", ARCMIN, default=10 * ARCMIN, lo=0.0, lo_open=True, hi_open=False
    )
    tilt_weight: float = _f("tilt_weight", default=1.0, lo=0.0, hi_open=False)
    action_weight: float = _f("action_weight", default=0.01, lo=0.0, hi_open=False)


@dataclass(frozen=True)
class Episode:
    """Step, duration and divergence limit of an episode."""

    dt_s: float = _f("dt_s", default=1.0, lo=0.0, lo_open=True, hi_open=False, doc="step h")
    duration_s: float = _f("duration_s", default=300.0, lo=0.0, lo_open=True, hi_open=False)
    divergence_limit_rad: float = _f(
        "divergence_limit_deg",
        DEG,
        default=10 * DEG,
        lo=0.0,
        lo_open=True,
        hi_open=False,
        doc="episode terminates when the true |γ| or |β| exceeds this",
    )

    @property
    def n_steps(self) -> int:
        """Number of steps h in the episode."""
        return max(1, round(self.duration_s / self.dt_s))


@dataclass(frozen=True)
class Mismatch:
    """How the truth differs from the filter's model (:mod:`dg_env.mismatch`); none by default."""

    drift_factor: float = _f(
        "drift_factor",
        default=1.0,
        lo=0.0,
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
        "latitude_deg", DEG, default=None, lo=-89.0, hi=89.0, lo_open=True, hi_open=True
    )
    heading_rad: Range | None = _f("heading_deg", DEG, default=None)
    speed_mps: Range | None = _f("speed_mps", default=None, lo=0.0, hi_open=False)
    drift_scale: Range | None = _f("drift_scale", default=None, lo=0.0, hi_open=False)
    noise_scale: Range | None = _f("noise_scale", default=None, lo=0.0, lo_open=True, hi_open=False)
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


@dataclass(frozen=True)
class Scenario:
    """A complete scenario: trajectory, instrument errors, GNSS, prior, limits, reward, episode."""

    name: str
    description: str
    instrument: Instrument = field(metadata={"yaml": "instrument"})
    vehicle: Vehicle = field(default_factory=Vehicle, metadata={"yaml": "vehicle"})
    trajectory: Trajectory = field(default_factory=Trajectory, metadata={"yaml": "trajectory"})
    gnss: Gnss = field(default_factory=Gnss, metadata={"yaml": "gnss"})
    initial: InitialErrors = field(
        default_factory=InitialErrors, metadata={"yaml": "initial_errors"}
    )
    limits: ControlLimits = field(
        default_factory=ControlLimits, metadata={"yaml": "control_limits"}
    )
    reward: Reward = field(default_factory=Reward, metadata={"yaml": "reward"})
    episode: Episode = field(default_factory=Episode, metadata={"yaml": "episode"})
    mismatch: Mismatch = field(default_factory=Mismatch, metadata={"yaml": "mismatch"})
    filter_options: FilterOptions = field(
        default_factory=FilterOptions, metadata={"yaml": "filter"}
    )
    randomize: Randomize = field(default_factory=Randomize, metadata={"yaml": "randomize"})

    def __post_init__(self) -> None:
        traj = self.trajectory
        if traj.is_set and self.vehicle.turn_rate_radps != 0.0:
            raise ValueError(
                "vehicle.turn_rate_dps: must be 0 when a trajectory is given (turn in a leg)"
            )
        speed = self.vehicle.speed_mps
        for i, leg in enumerate(traj.legs):
            if leg.kind == "stop" and speed != 0.0:
                raise ValueError(
                    f"trajectory.legs[{i}]: a 'stop' leg entered at {speed} m/s; end the leg "
                    "before it with kind: speed, speed_mps: 0"
                )
            if leg.speed_mps is not None:
                speed = leg.speed_mps
        if self.randomize.is_set:
            for ok, what in (
                (
                    not traj.is_set and self.vehicle.turn_rate_radps == 0.0,
                    "straight runs only (no trajectory, vehicle.turn_rate_dps 0)",
                ),
                (not self.mismatch.is_set, "not with a mismatch section"),
                (not self.filter_options.gating, "not with an innovation gate"),
            ):
                if not ok:
                    raise ValueError(f"randomize: {what}")

    @property
    def n_steps(self) -> int:
        """Number of steps in an episode."""
        return self.episode.n_steps

    @property
    def error_sources(self) -> tuple[ErrorSource, ErrorSource, ErrorSource]:
        """The three error sources in state order: gyro X, gyro Z, accelerometer."""
        ins = self.instrument
        return (ins.gyro_x, ins.gyro_z, ins.accelerometer)

    @property
    def filter_is_exact(self) -> bool:
        """True when every initial state is drawn from the filter's own prior (``nominal``).

        Then the Kalman filter is the exact conditional mean and KF + LQG is the proven
        optimum of the quadratic cost; with fixed systematic values (``paper``) it is not, nor
        with GNSS faults the filter does not model or an innovation gate (a nonlinear filter).
        A randomized scenario is not either: even where its filter knows the drawn values, the
        ``lqg`` agent is built on the nominal run, so there is no proven optimum to compare to.
        """
        return (
            not self.mismatch.is_set
            and not self.gnss.has_faults
            and not self.randomize.is_set
            and not self.filter_options.gating
            and all(src.systematic_truth == "prior" for src in self.error_sources)
        )

    @property
    def time_invariant(self) -> bool:
        """True when the model matrices are the same at every step (no turn, no trajectory)."""
        return self.vehicle.turn_rate_radps == 0.0 and not self.trajectory.is_set

    def replace(self, **changes: Any) -> Scenario:
        """A copy with top-level sections replaced (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)
