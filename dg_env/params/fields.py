"""The dataclass field that carries its YAML key, unit factor and allowed range."""

from __future__ import annotations

import dataclasses
from dataclasses import field
from typing import Any


def param_field(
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
