"""The dataclass field that carries its YAML key, unit factor and allowed range."""

from __future__ import annotations

import dataclasses
from dataclasses import field
from typing import Any

from dg_env.params import limits as lim


def param_field(
    yaml_key: str,
    scale: float = 1.0,
    *,
    default: Any = dataclasses.MISSING,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    hi_open: bool = True,
    floor: float | None = None,
    unit_bounds: dict[str, tuple[float, float]] | None = None,
    doc: str = "",
) -> Any:
    """A dataclass field carrying its YAML key, unit factor (YAML → SI) and allowed range.

    ``lo``/``hi`` bound the YAML value (open or closed ends); ``floor`` is a smallest positive
    value for a field that must be > ``lo`` = 0 (what keeps the model finite, e.g. a noise σ
    that becomes R in S = H P Hᵀ + R); ``unit_bounds`` replaces ``lo``/``hi`` per unit of a
    ``{u}`` key (``{"dph": (…), "mps2": (…)}``: gyro and accelerometer errors share a class).
    """
    meta = {
        "yaml": yaml_key,
        "scale": scale,
        "lo": lo,
        "hi": hi,
        "lo_open": lo_open,
        "hi_open": hi_open,
        "floor": floor,
        "unit_bounds": dict(unit_bounds or {}),
        "doc": doc,
    }
    if default is dataclasses.MISSING:
        return field(metadata=meta)
    return field(default=default, metadata=meta)


def duration_field(doc: str, default: Any = dataclasses.MISSING) -> Any:
    """A duration [s] (``duration_s``: an episode, a leg, an outage): > 0, at most
    :data:`dg_env.params.limits.MAX_DURATION_S`."""
    return param_field(
        "duration_s",
        default=default,
        lo=0.0,
        lo_open=True,
        hi=lim.MAX_DURATION_S,
        hi_open=False,
        doc=doc,
    )


def probability_field(yaml_key: str, doc: str, default: float = 0.0) -> Any:
    """A probability: a number in [0, 1]."""
    return param_field(yaml_key, default=default, lo=0.0, hi=1.0, hi_open=False, doc=doc)
