"""What a scenario varies beyond the paper: model mismatch, the filter's options, randomization."""

from __future__ import annotations

from dataclasses import dataclass, field

from dg_env.params import limits as lim
from dg_env.params.fields import param_field as _f
from dg_env.params.fields import probability_field as _p
from dg_env.params.units import DEG, DEG_PER_S, MAX_LATITUDE_DEG


@dataclass(frozen=True)
class Mismatch:
    """How the truth differs from the filter's model (:mod:`dg_env.physics.mismatch`); none by
    default."""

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
class ProceduralTrajectory:
    """Legs drawn per episode (``randomize.trajectory``; the law: :mod:`dg_env.sim.procedural`).

    Each episode flies a drawn number of legs from its drawn initial state, each a turn, a
    speed change, a stop (a deceleration toward 0) or straight on, then goes straight on.
    """

    legs: Range | None = _f(
        "legs",
        default=None,
        lo=1.0,
        hi=float(lim.MAX_PROCEDURAL_LEGS),
        hi_open=False,
        doc="number of legs, uniform on these whole numbers (None: no trajectory drawn)",
    )
    leg_duration_s: Range | None = _f(
        "leg_duration_s",
        default=(30.0, 120.0),
        lo=0.0,
        lo_open=True,
        hi=lim.MAX_DURATION_S,
        hi_open=False,
        doc="range of each leg's length (uniform)",
    )
    turn_probability: float = _p(
        "turn_probability",
        "a leg is a turn",
        default=0.4,
    )
    speed_probability: float = _p(
        "speed_probability",
        "a leg ramps the speed to a speed drawn like the episode's",
        default=0.3,
    )
    stop_probability: float = _p(
        "stop_probability",
        "a leg decelerates toward 0 (reaching it if the acceleration limit allows)",
        default=0.1,
    )
    turn_rate_rad: Range | None = _f(
        "turn_rate_dps",
        DEG_PER_S,
        default=(0.5, 3.0),
        lo=lim.MIN_TURN_RATE_DPS,
        hi=lim.MAX_TURN_RATE_DPS,
        hi_open=False,
        doc="range of a turn's |rate| (uniform; the sign is + or − alike)",
    )
    max_accel_mps2: float = _f(
        "max_accel_mps2",
        default=2.0,
        lo=0.0,
        lo_open=True,
        hi=lim.MAX_VEHICLE_ACCEL_MPS2,
        hi_open=False,
        doc="largest |acceleration| of a speed change or a stop",
    )

    def __post_init__(self) -> None:
        total = self.turn_probability + self.speed_probability + self.stop_probability
        if total > 1.0:
            raise ValueError(
                "turn_probability + speed_probability + stop_probability: must be <= 1 (the "
                f"rest is straight legs), got {total:g}"
            )
        if self.legs is not None and any(n != int(n) for n in self.legs):
            raise ValueError(f"legs: must be whole numbers, got {list(self.legs)}")
        if self.legs is not None and (self.leg_duration_s is None or self.turn_rate_rad is None):
            raise ValueError("leg_duration_s, turn_rate_dps: needed with legs")

    @property
    def is_set(self) -> bool:
        """True when episodes draw legs."""
        return self.legs is not None


@dataclass(frozen=True)
class Randomize:
    """Per-episode domain randomization: each set range is drawn uniformly every episode.

    No fixed trajectory (no ``trajectory`` section, no turn rate): the drawn latitude,
    heading and speed replace the vehicle's, and the episode runs straight at constant speed
    unless ``trajectory`` draws its legs. Beyond the five ranges, an episode may stand
    still, take its heading near 0 or 180 deg, scale its correction limits, have one GNSS
    outage, or give its filter the nominal levels (the distributions:
    :mod:`dg_env.sim.randomize`). ``drift_scale`` multiplies both gyro drifts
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
    mismatch_probability: float = _p(
        "mismatch_probability",
        "probability that an episode's filter keeps the nominal drift and noise levels "
        "while its truth has the drawn ones (a model mismatch of the levels)",
        default=0.0,
    )
    stop_probability: float = _p(
        "stop_probability",
        "probability that an episode stands still (speed 0) instead of its drawn speed",
        default=0.0,
    )
    heading_axis_probability: float = _p(
        "heading_axis_probability",
        "probability that the heading is drawn within heading_axis_width_deg of 0 or 180 "
        "deg (equally likely, uniform there) instead of from heading_deg",
        default=0.0,
    )
    heading_axis_width_rad: float = _f(
        "heading_axis_width_deg",
        DEG,
        default=5.0 * DEG,
        lo=0.0,
        hi=90.0,
        hi_open=False,
        doc="half-width of the windows around 0 and 180 deg",
    )
    control_limit_scale: Range | None = _f(
        "control_limit_scale",
        default=None,
        lo=0.0,
        lo_open=True,
        floor=lim.MIN_LIMIT_SCALE,
        hi=lim.MAX_LIMIT_SCALE,
        hi_open=False,
        doc="each correction limit (X, Z torquer, integrator) × a factor drawn log-uniformly "
        "from this range, independently per axis",
    )
    outage_probability: float = _p(
        "outage_probability",
        "probability that an episode has one GNSS outage (no y2), of a length drawn from "
        "outage_duration_s, starting uniformly in the episode",
        default=0.0,
    )
    outage_duration_s: Range | None = _f(
        "outage_duration_s",
        default=None,
        lo=0.0,
        lo_open=True,
        hi=lim.MAX_DURATION_S,
        hi_open=False,
        doc="range of the outage's length (uniform)",
    )

    trajectory: ProceduralTrajectory = field(
        default_factory=ProceduralTrajectory, metadata={"yaml": "trajectory"}
    )
    """Legs drawn per episode (off unless ``legs`` is given)."""

    def __post_init__(self) -> None:
        if (self.outage_probability > 0.0) != (self.outage_duration_s is not None):
            raise ValueError(
                "outage_probability, outage_duration_s: give both (a probability > 0 and the "
                "range of lengths) or neither"
            )

    @property
    def draws_more(self) -> bool:
        """True when a second draw is needed: stops, axis headings, limits, outages, mismatch."""
        return (
            self.mismatch_probability > 0.0
            or self.stop_probability > 0.0
            or self.heading_axis_probability > 0.0
            or self.control_limit_scale is not None
            or self.outage_probability > 0.0
            or self.trajectory.is_set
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
        """True when anything is drawn per episode."""
        return any(r is not None for r in self.ranges) or self.draws_more


@dataclass(frozen=True)
class Weave:
    """Heading manoeuvres for active sensing (the ``weave`` section; :mod:`dg_env.sim.weave_route`).

    With a ``heading_rate_limit_dps``, the weave env (``DirectionalGyroWeave-v0``) takes a
    fourth action: a heading rate relative to the route, within ±this limit. The vehicle's
    heading, and with it V_N, V_E, ω_η and the model matrices, follow it every step; the cost
    adds ``route_weight`` (e/``route_ref_m``)² for the cross-track distance e from the route.
    The three-action envs ignore the section: there the vehicle follows the route.
    """

    heading_rate_limit_rad: float | None = _f(
        "heading_rate_limit_dps",
        DEG_PER_S,
        default=None,
        lo=lim.MIN_WEAVE_RATE_DPS,
        lo_open=False,
        hi=lim.MAX_TURN_RATE_DPS,
        hi_open=False,
        doc="largest |heading rate| the fourth action commands (action ±1); None: no weave",
    )
    route_ref_m: float = _f(
        "route_ref_m",
        default=50.0,
        lo=0.0,
        lo_open=True,
        floor=lim.MIN_ROUTE_REF_M,
        hi=1e6,
        hi_open=False,
        doc="cross-track distance that costs route_weight per step",
    )
    route_weight: float = _f(
        "route_weight",
        default=1.0,
        lo=0.0,
        hi=1e6,
        hi_open=False,
        doc="weight of (cross-track distance / route_ref_m)² in the cost",
    )

    @property
    def is_set(self) -> bool:
        """True when the scenario allows weaving."""
        return self.heading_rate_limit_rad is not None
