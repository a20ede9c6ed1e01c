"""The vehicle's motion: a straight run or a turn (``vehicle``), or legs (``trajectory``)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from dg_env.params import limits as lim
from dg_env.params.fields import duration_field
from dg_env.params.fields import param_field as _f
from dg_env.params.units import DEG, DEG_PER_S, MAX_LATITUDE_DEG

LegKind = Literal["straight", "turn", "speed", "stop"]


@dataclass(frozen=True)
class Vehicle:
    """Vehicle trajectory: a straight run at constant speed, or a constant-rate turn."""

    latitude_rad: float = _f(
        "latitude_deg",
        DEG,
        default=60 * DEG,
        lo=-MAX_LATITUDE_DEG,
        hi=MAX_LATITUDE_DEG,
        lo_open=True,
        hi_open=True,
        doc="latitude φ; |φ| < 89 deg since V_E / (R cos φ) blows up at the poles",
    )
    heading_rad: float = _f(
        "heading_deg",
        DEG,
        default=45 * DEG,
        lo=-lim.MAX_HEADING_DEG,
        hi=lim.MAX_HEADING_DEG,
        hi_open=False,
        doc="true heading (course)",
    )
    speed_mps: float = _f(
        "speed_mps",
        default=20.0,
        lo=0.0,
        hi=lim.MAX_SPEED_MPS,
        hi_open=False,
        doc="ground speed",
    )
    turn_rate_radps: float = _f(
        "turn_rate_dps",
        DEG_PER_S,
        default=0.0,
        lo=-lim.MAX_TURN_RATE_DPS,
        hi=lim.MAX_TURN_RATE_DPS,
        hi_open=False,
        doc="constant heading rate (0: straight run)",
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
    duration_s: float = duration_field("leg length")
    turn_rate_radps: float = _f(
        "turn_rate_dps",
        DEG_PER_S,
        default=0.0,
        lo=-lim.MAX_TURN_RATE_DPS,
        hi=lim.MAX_TURN_RATE_DPS,
        hi_open=False,
        doc="heading rate of a 'turn' leg (only)",
    )
    speed_mps: float | None = _f(
        "speed_mps",
        default=None,
        lo=0.0,
        hi=lim.MAX_SPEED_MPS,
        hi_open=False,
        doc="speed at the end of a 'speed' leg",
    )

    def __post_init__(self) -> None:
        if (self.kind == "turn") != (self.turn_rate_radps != 0.0):
            raise ValueError(
                "turn_rate_dps: a 'turn' leg needs a nonzero rate and only a 'turn' leg has one"
                f" (kind {self.kind!r}, turn_rate {self.turn_rate_radps / DEG_PER_S} deg/s)"
            )
        if self.kind == "turn" and abs(self.turn_rate_radps) < lim.MIN_TURN_RATE_DPS * DEG_PER_S:
            raise ValueError(
                f"turn_rate_dps: a 'turn' leg needs |rate| >= {lim.MIN_TURN_RATE_DPS:g} deg/s, "
                f"got {self.turn_rate_radps / DEG_PER_S} deg/s"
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
