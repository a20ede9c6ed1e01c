"""Strict YAML loader for scenarios.

A scenario file is data only. The loader walks the dataclasses of :mod:`dg_env.params`: every
key must be a field's YAML key (``latitude_deg``, ``systematic_dph``, …), every value the
field's type and inside its range, and every error names the key and the file. Numbers are
coerced (PyYAML reads ``1e-5`` as a string), booleans are not numbers, and datasheet units are
converted to SI here, once.

A file may start from another scenario with ``extends: <name or relative path>``; its sections
are merged key by key over the base before validation.

Examples
--------
>>> sc = load_scenario("paper")
>>> round(sc.vehicle.latitude_rad / DEG, 6), sc.n_steps
(60.0, 300)
>>> sorted(bundled_scenarios())[:2]
['nominal', 'paper']
"""

from __future__ import annotations

import dataclasses
import math
import typing
from pathlib import Path
from typing import Any, get_args, get_origin

import yaml

from dg_env.params import DEG, Scenario

SCENARIO_DIR = Path(__file__).resolve().parent.parent / "configs" / "scenarios"
"""Folder of the bundled scenario files."""


class ScenarioError(ValueError):
    """A scenario file or name that cannot be loaded; the message names the key and the file."""


def bundled_scenarios() -> dict[str, Path]:
    """Bundled scenario names mapped to their YAML files."""
    return {p.stem: p for p in sorted(SCENARIO_DIR.glob("*.yaml"))}


def resolve_scenario_path(name_or_path: str | Path) -> Path:
    """The YAML file of a bundled scenario name or an explicit path.

    Raises
    ------
    ScenarioError
        If it is neither; the message lists the bundled names.
    """
    text = str(name_or_path)
    bundled = bundled_scenarios()
    if text in bundled:
        return bundled[text]
    path = Path(text)
    if path.suffix in (".yaml", ".yml") or path.exists():
        if not path.is_file():
            raise ScenarioError(f"scenario file {path} does not exist")
        return path
    raise ScenarioError(
        f"unknown scenario {text!r}; bundled scenarios: {', '.join(sorted(bundled))} "
        "(or give a path to a .yaml file)"
    )


def _read_yaml(path: Path) -> dict[str, Any]:
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ScenarioError(f"{path}: malformed YAML: {exc}") from exc
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ScenarioError(f"{path}: top level must be a mapping, got {type(data).__name__}")
    return data


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def _raw_with_bases(path: Path, seen: tuple[Path, ...] = ()) -> dict[str, Any]:
    path = path.resolve()
    if path in seen:
        raise ScenarioError(f"{path}: circular 'extends'")
    data = _read_yaml(path)
    base_ref = data.pop("extends", None)
    if base_ref is None:
        return data
    if not isinstance(base_ref, str):
        raise ScenarioError(f"{path}: key 'extends' must be a scenario name or path")
    candidate = path.parent / base_ref
    base_path = candidate if candidate.is_file() else resolve_scenario_path(base_ref)
    return _merge(_raw_with_bases(base_path, (*seen, path)), data)


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool):
        raise ScenarioError(f"{where}: expected a number, got a boolean ({value!r})")
    if isinstance(value, (int, float)):
        return float(value)
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            pass
    raise ScenarioError(f"{where}: expected a number, got {type(value).__name__} {value!r}")


def _check_range(value: float, meta: dict[str, Any], where: str) -> None:
    if not math.isfinite(value):
        raise ScenarioError(f"{where}: must be finite, got {value}")
    lo, hi = meta.get("lo"), meta.get("hi")
    if lo is not None and (value < lo or (meta["lo_open"] and value == lo)):
        rel = ">" if meta["lo_open"] else ">="
        raise ScenarioError(f"{where}: must be {rel} {lo}, got {value}")
    if hi is not None and (value > hi or (meta["hi_open"] and value == hi)):
        rel = "<" if meta["hi_open"] else "<="
        raise ScenarioError(f"{where}: must be {rel} {hi}, got {value}")
    if meta.get("abs_lt") is not None and abs(value) >= meta["abs_lt"]:
        raise ScenarioError(f"{where}: |value| must be < {meta['abs_lt']}, got {value}")


def _build(cls: type, raw: Any, where: str, unit: tuple[str, float] | None = None) -> Any:
    """Build dataclass ``cls`` from the mapping ``raw``, strictly."""
    if not isinstance(raw, dict):
        raise ScenarioError(f"{where}: expected a mapping, got {type(raw).__name__}")
    hints = typing.get_type_hints(cls)
    kwargs: dict[str, Any] = {}
    known: set[str] = set()
    for fld in dataclasses.fields(cls):
        meta = dict(fld.metadata)
        if "yaml" not in meta:
            continue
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
            kwargs[fld.name] = _build(typing.cast(type, hint), value, here, meta.get("unit"))
        elif get_origin(hint) is typing.Literal:
            choices = get_args(hint)
            if value not in choices:
                raise ScenarioError(f"{here}: must be one of {list(choices)}, got {value!r}")
            kwargs[fld.name] = value
        else:
            number = _number(value, here)
            _check_range(number, meta, here)
            scale = meta["scale"] * (unit[1] if unit and "{u}" in meta["yaml"] else 1.0)
            kwargs[fld.name] = number * scale
    unknown = sorted(set(raw) - known)
    if unknown:
        raise ScenarioError(
            f"{where}: unknown key {unknown[0]!r}; allowed keys: {', '.join(sorted(known))}"
        )
    return cls(**kwargs)


def load_scenario(name_or_path: str | Path | Scenario) -> Scenario:
    """Load a scenario from a bundled name, a YAML path, or pass a :class:`Scenario` through.

    Raises
    ------
    ScenarioError
        Naming the key and the file for malformed YAML, an unknown key, a wrong type or an
        out-of-range value; listing the bundled names for an unknown scenario name.
    """
    if isinstance(name_or_path, Scenario):
        return name_or_path
    path = resolve_scenario_path(name_or_path)
    raw = _raw_with_bases(path)
    name = raw.pop("name", path.stem)
    description = raw.pop("description", "")
    for key, value in (("name", name), ("description", description)):
        if not isinstance(value, str):
            raise ScenarioError(f"{path}: key {key!r} must be a string, got {value!r}")
    body = _build_scenario_body(raw, f"{path}:")
    return Scenario(name=name, description=description, **body)


def _build_scenario_body(raw: dict[str, Any], where: str) -> dict[str, Any]:
    # Build through a stand-in for Scenario's sections (name/description handled above).
    hints = typing.get_type_hints(Scenario)
    known = {}
    for fld in dataclasses.fields(Scenario):
        if "yaml" in fld.metadata:
            known[fld.metadata["yaml"]] = fld
    unknown = sorted(set(raw) - set(known))
    if unknown:
        allowed = ", ".join(["description", "extends", "name", *sorted(known)])
        raise ScenarioError(f"{where} unknown key {unknown[0]!r}; allowed keys: {allowed}")
    body: dict[str, Any] = {}
    for key, fld in known.items():
        if key not in raw:
            if fld.default_factory is dataclasses.MISSING:
                raise ScenarioError(f"{where} required section {key!r} is missing")
            continue
        body[fld.name] = _build(hints[fld.name], raw[key], f"{where} {key}")
    return body


__all__ = [
    "DEG",
    "SCENARIO_DIR",
    "ScenarioError",
    "bundled_scenarios",
    "load_scenario",
    "resolve_scenario_path",
]
