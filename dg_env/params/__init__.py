"""Frozen scenario parameters, in SI units.

One dataclass per concern, composed into a :class:`Scenario`. Every field is SI (rad, rad/s,
m/s, m/s², s); datasheet units (deg/h, arcmin, mg, deg) exist only in the YAML files under
``configs/scenarios/`` and are converted once, at load, by :mod:`dg_env.scenarios.loader`. The YAML
key, its unit factor and its allowed range are stated in each field's ``metadata`` so the loader and
the documentation share one source.

References
----------
``docs/model.md``, "Parameters of the paper scenario": the legend of the paper's Fig. 4 and the
values the paper leaves out.
"""

from dg_env.params.episode import ControlLimits, Episode, Reward
from dg_env.params.gnss import Gnss, Outage
from dg_env.params.instrument import ErrorSource, InitialErrors, Instrument, SystematicTruth
from dg_env.params.motion import Leg, LegKind, Trajectory, Vehicle
from dg_env.params.scenario import Scenario
from dg_env.params.units import (
    ARCMIN,
    DEG,
    DEG_PER_H,
    DEG_PER_MIN,
    DEG_PER_S,
    G0,
    MAX_LATITUDE_DEG,
    MILLI_G,
)
from dg_env.params.variations import (
    FilterOptions,
    Mismatch,
    ProceduralTrajectory,
    Randomize,
    Range,
    Weave,
)

__all__ = [
    "ARCMIN",
    "DEG",
    "DEG_PER_H",
    "DEG_PER_MIN",
    "DEG_PER_S",
    "G0",
    "MAX_LATITUDE_DEG",
    "MILLI_G",
    "ControlLimits",
    "Episode",
    "ErrorSource",
    "FilterOptions",
    "Gnss",
    "InitialErrors",
    "Instrument",
    "Leg",
    "LegKind",
    "Mismatch",
    "Outage",
    "ProceduralTrajectory",
    "Randomize",
    "Range",
    "Reward",
    "Scenario",
    "SystematicTruth",
    "Trajectory",
    "Vehicle",
    "Weave",
]
