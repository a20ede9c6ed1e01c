"""The typed builder: a YAML mapping to the frozen dataclasses, every key, type, unit and range
checked."""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
import types
import typing
from collections.abc import Mapping
from typing import Any, get_args, get_origin

from dg_env.files.yaml_mapping import short_repr
from dg_env.scenarios.scenario_error import ScenarioError

DECIMAL_NUMBER = re.compile(r"^[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?$")


def _is_range(hint: Any) -> bool:
    # tuple[float, float] | None: a [low, high] list in YAML
    return any(get_origin(a) is tuple and get_args(a) == (float, float) for a in get_args(hint))


def _range(value: Any, meta: dict[str, Any], where: str) -> tuple[float, float]:
    if not isinstance(value, list) or len(value) != 2:
        raise ScenarioError(f"{where}: expected a list [low, high], got {describe_value(value)}")
    low, high = (_number(v, where) for v in value)
    for v in (low, high):
        _check_range(v, meta, where)
    if low > high:
        raise ScenarioError(f"{where}: low must be <= high, got [{low}, {high}]")
    return low * meta["scale"], high * meta["scale"]


def _is_optional_number(hint: Any) -> bool:
    args = get_args(hint)
    return get_origin(hint) in (typing.Union, types.UnionType) and type(None) in args


def describe_value(value: Any) -> str:
    # what a message shows of an offending value: its type and at most 80 characters
    text = short_repr(value)
    return text if text.startswith(("a ", "an ")) else f"{type(value).__name__} {text}"


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool):
        raise ScenarioError(f"{where}: expected a number, got a boolean ({value!r})")
    if isinstance(value, int):
        try:
            return float(value)
        except OverflowError:
            raise ScenarioError(f"{where}: must be finite, got {short_repr(value)}") from None
    if isinstance(value, float):
        return value
    if isinstance(value, str) and DECIMAL_NUMBER.match(value.strip()):
        # a quoted number ("1e-5"): decimal notation only, as the YAML reader's own numbers
        return float(value)
    raise ScenarioError(f"{where}: expected a number, got {describe_value(value)}")


def field_bounds(meta: Mapping[str, Any], unit: str | None = None) -> dict[str, Any]:
    """A field's range (``lo``, ``hi``, ``lo_open``, ``hi_open``, ``floor``) in YAML units,
    for the unit ``unit`` of a ``{u}`` key (``"dph"``, ``"mps2"``)."""
    out = {k: meta.get(k) for k in ("lo", "hi", "lo_open", "hi_open", "floor")}
    bounds = meta.get("unit_bounds") or {}
    if unit is not None and unit in bounds:
        out["lo"], out["hi"] = bounds[unit]
    return out


def _check_range(value: float, meta: Mapping[str, Any], where: str) -> None:
    if not math.isfinite(value):
        raise ScenarioError(f"{where}: must be finite, got {value}")
    lo, hi = meta.get("lo"), meta.get("hi")
    if lo is not None and (value < lo or (meta["lo_open"] and value == lo)):
        rel = ">" if meta["lo_open"] else ">="
        raise ScenarioError(f"{where}: must be {rel} {lo}, got {value}")
    if hi is not None and (value > hi or (meta["hi_open"] and value == hi)):
        rel = "<" if meta["hi_open"] else "<="
        raise ScenarioError(f"{where}: must be {rel} {hi}, got {value}")
    floor = meta.get("floor")
    if floor is not None and value < floor:
        raise ScenarioError(
            f"{where}: must be >= {floor:g} (the floor that keeps the model finite), got {value}"
        )


def string_keys(raw: dict[Any, Any], where: str) -> None:
    for key in raw:
        if not isinstance(key, str):
            raise ScenarioError(f"{where}: key {short_repr(key, 40)} is not a string")


def build_section(cls: type, raw: Any, where: str, unit: tuple[str, float] | None = None) -> Any:
    """Build dataclass ``cls`` from the mapping ``raw``, strictly."""
    if not isinstance(raw, dict):
        raise ScenarioError(f"{where}: expected a mapping, got {type(raw).__name__}")
    string_keys(raw, where)
    hints = typing.get_type_hints(cls)
    kwargs: dict[str, Any] = {}
    known: set[str] = set()
    for fld in dataclasses.fields(cls):
        meta = dict(fld.metadata)
        if "yaml" not in meta:
            continue
        if "lo_open" in meta:
            unit_name = unit[0] if unit and "{u}" in meta["yaml"] else None
            meta.update(field_bounds(fld.metadata, unit_name))
        key = meta["yaml"].format(u=unit[0]) if unit else meta["yaml"]
        known.add(key)
        here = f"{where}.{key}"
        if key not in raw:
            if fld.default is dataclasses.MISSING and fld.default_factory is dataclasses.MISSING:
                raise ScenarioError(f"{here}: required key is missing")
            continue
        value = raw[key]
        hint = hints[fld.name]
        if dataclasses.is_dataclass(hint):
            kwargs[fld.name] = build_section(typing.cast(type, hint), value, here, meta.get("unit"))
        elif get_origin(hint) is tuple and dataclasses.is_dataclass(get_args(hint)[0]):
            if not isinstance(value, list):
                raise ScenarioError(f"{here}: expected a list, got {type(value).__name__}")
            item = typing.cast(type, get_args(hint)[0])
            kwargs[fld.name] = tuple(
                build_section(item, v, f"{here}[{i}]") for i, v in enumerate(value)
            )
        elif hint is str:
            if not isinstance(value, str):
                raise ScenarioError(f"{here}: expected a string, got {type(value).__name__}")
            kwargs[fld.name] = value
        elif hint is bool:
            if not isinstance(value, bool):
                raise ScenarioError(f"{here}: expected true or false, got {describe_value(value)}")
            kwargs[fld.name] = value
        elif _is_optional_number(hint) and value is None:
            continue
        elif _is_range(hint):
            kwargs[fld.name] = _range(value, meta, here)
        elif get_origin(hint) is typing.Literal:
            choices = get_args(hint)
            if not isinstance(value, str) or value not in choices:
                raise ScenarioError(
                    f"{here}: must be one of {list(choices)}, got {describe_value(value)}"
                )
            kwargs[fld.name] = value
        else:
            number = _number(value, here)
            _check_range(number, meta, here)
            scale = meta["scale"] * (unit[1] if unit and "{u}" in meta["yaml"] else 1.0)
            kwargs[fld.name] = number * scale
    unknown = sorted(set(raw) - known)
    if unknown:
        raise ScenarioError(
            f"{where}: unknown key {short_repr(unknown[0], 40)}; {_allowed(known, unknown[0], cls)}"
        )
    try:
        return cls(**kwargs)
    except ValueError as exc:  # cross-field checks in the dataclasses' __post_init__
        raise ScenarioError(f"{where}: {exc}") from exc


ALLOWED_LIST_CHARS = 120
"""Longest list of allowed keys an unknown-key error spells out in full."""


def _allowed(known: set[str], key: Any, cls: type) -> str:
    # the section's keys, or, for a long section, the closest ones and how many there are
    names = sorted(known)
    listing = ", ".join(names)
    if len(listing) <= ALLOWED_LIST_CHARS:
        return f"allowed keys: {listing}"
    close = difflib.get_close_matches(str(key), names, n=3, cutoff=0.5)
    hint = f"closest: {', '.join(close)}; " if close else ""
    return f"{hint}{len(names)} allowed keys (help(dg_env.params.{cls.__name__}) lists them)"
