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
>>> {"nominal", "paper", "urban"} <= set(bundled_scenarios())
True
"""

from __future__ import annotations

import csv
import dataclasses
import math
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, get_args, get_origin

from dg_env.package_data import SCENARIO_DIR
from dg_env.params import DEG, MAX_LATITUDE_DEG, Episode, Scenario, Vehicle
from dg_env.yaml_files import read_yaml_mapping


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
    return read_yaml_mapping(path, ScenarioError, "scenario")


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
    _anchor_csv(data, path)
    base_ref = data.pop("extends", None)
    if base_ref is None:
        return data
    if not isinstance(base_ref, str):
        raise ScenarioError(f"{path}: key 'extends' must be a scenario name or path")
    return _merge(_raw_with_bases(_base_path(path, base_ref), (*seen, path)), data)


def _base_path(path: Path, base_ref: str) -> Path:
    # a sibling of the extending file (with or without its suffix), then a bundled name; never
    # the current directory, so a file loads the same from wherever it is loaded
    for candidate in (path.parent / base_ref, path.parent / f"{base_ref}.yaml"):
        if candidate.is_file():
            return candidate
    bundled = bundled_scenarios()
    if base_ref in bundled:
        return bundled[base_ref]
    raise ScenarioError(
        f"{path}: 'extends: {base_ref}' is neither a file beside it nor a bundled scenario "
        f"({', '.join(sorted(bundled))})"
    )


def _anchor_csv(data: dict[str, Any], path: Path) -> None:
    # a trajectory CSV is named relative to the file that names it, whatever extends it
    traj = data.get("trajectory")
    if isinstance(traj, dict) and isinstance(traj.get("csv"), str) and traj["csv"]:
        traj["csv"] = str((path.parent / traj["csv"]).resolve())


CSV_COLUMNS = ("time_s", "heading_deg", "speed_mps", "latitude_deg")
"""Columns of a trajectory CSV; the last is optional."""


def read_trajectory_csv(
    path: Path, latitude_rad: float, duration_s: float, where: str
) -> tuple[tuple[float, float, float, float], ...]:
    """Rows (t [s], heading [rad], speed [m/s], latitude [rad]) of a trajectory CSV, in SI.

    The header must be ``time_s,heading_deg,speed_mps`` or that plus ``,latitude_deg``; times
    start at 0, increase strictly and reach the episode's end; speeds are ≥ 0; |latitude| <
    MAX_LATITUDE_DEG (89 deg). Without a latitude column, ``latitude_rad`` is held.

    Raises
    ------
    ScenarioError
        Naming the file, the line and the column.
    """
    if not path.is_file():
        raise ScenarioError(f"{where}.csv: trajectory file {path} does not exist")
    with path.open(newline="") as fh:
        rows = [r for r in csv.reader(fh) if r and not r[0].lstrip().startswith("#")]
    if not rows:
        raise ScenarioError(f"{path}: empty trajectory file")
    header = tuple(c.strip() for c in rows[0])
    if header not in (CSV_COLUMNS[:3], CSV_COLUMNS):
        raise ScenarioError(
            f"{path} line 1: header must be {','.join(CSV_COLUMNS[:3])}[,latitude_deg], "
            f"got {','.join(header)}"
        )
    table: list[tuple[float, float, float, float]] = []
    for line, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise ScenarioError(
                f"{path} line {line}: expected {len(header)} values, got {len(row)}"
            )
        vals = [
            _number(v.strip(), f"{path} line {line}, column {c}")
            for v, c in zip(row, header, strict=True)
        ]
        for v, c in zip(vals, header, strict=True):
            if not math.isfinite(v):
                raise ScenarioError(f"{path} line {line}, column {c}: must be finite, got {v}")
        t, heading, speed = vals[0], vals[1] * DEG, vals[2]
        lat = vals[3] * DEG if len(vals) == 4 else latitude_rad
        if speed < 0:
            raise ScenarioError(f"{path} line {line}, column speed_mps: must be >= 0, got {speed}")
        if len(vals) == 4 and not abs(vals[3]) < MAX_LATITUDE_DEG:
            raise ScenarioError(
                f"{path} line {line}, column latitude_deg: |value| must be < "
                f"{MAX_LATITUDE_DEG:g}, got {vals[3]}"
            )
        if table and not t > table[-1][0]:
            raise ScenarioError(
                f"{path} line {line}, column time_s: times must increase, got {t} after "
                f"{table[-1][0]}"
            )
        if not table and t != 0.0:
            raise ScenarioError(f"{path} line {line}, column time_s: must start at 0, got {t}")
        table.append((t, heading, speed, lat))
    if len(table) < 2 or table[-1][0] < duration_s:
        end = table[-1][0] if table else None
        raise ScenarioError(
            f"{path}: the table must reach the episode's end ({duration_s} s); last time {end}"
        )
    return tuple(table)


def _is_range(hint: Any) -> bool:
    # tuple[float, float] | None: a [low, high] list in YAML
    return any(get_origin(a) is tuple and get_args(a) == (float, float) for a in get_args(hint))


def _range(value: Any, meta: dict[str, Any], where: str) -> tuple[float, float]:
    if not isinstance(value, list) or len(value) != 2:
        raise ScenarioError(f"{where}: expected a list [low, high], got {value!r}")
    low, high = (_number(v, where) for v in value)
    for v in (low, high):
        _check_range(v, meta, where)
    if low > high:
        raise ScenarioError(f"{where}: low must be <= high, got [{low}, {high}]")
    return low * meta["scale"], high * meta["scale"]


def _is_optional_number(hint: Any) -> bool:
    args = get_args(hint)
    return get_origin(hint) in (typing.Union, types.UnionType) and type(None) in args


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
        elif get_origin(hint) is tuple and dataclasses.is_dataclass(get_args(hint)[0]):
            if not isinstance(value, list):
                raise ScenarioError(f"{here}: expected a list, got {type(value).__name__}")
            item = typing.cast(type, get_args(hint)[0])
            kwargs[fld.name] = tuple(_build(item, v, f"{here}[{i}]") for i, v in enumerate(value))
        elif hint is str:
            if not isinstance(value, str):
                raise ScenarioError(f"{here}: expected a string, got {type(value).__name__}")
            kwargs[fld.name] = value
        elif hint is bool:
            if not isinstance(value, bool):
                raise ScenarioError(f"{here}: expected true or false, got {value!r}")
            kwargs[fld.name] = value
        elif _is_optional_number(hint) and value is None:
            continue
        elif _is_range(hint):
            kwargs[fld.name] = _range(value, meta, here)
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
    try:
        return cls(**kwargs)
    except ValueError as exc:  # cross-field checks in the dataclasses' __post_init__
        raise ScenarioError(f"{where}: {exc}") from exc


def load_scenario(name_or_path: str | Path | Scenario | Mapping[str, Any]) -> Scenario:
    """Load a scenario from a bundled name, a YAML path, or pass a :class:`Scenario` through.

    A mapping is read as ``dataclasses.asdict`` of a :class:`Scenario` (SI field names, not
    the YAML's keys): the form a Gymnasium ``EnvSpec`` takes through ``to_json``, so that
    ``gym.make(EnvSpec.from_json(env.spec.to_json()))`` rebuilds the same env.

    Raises
    ------
    ScenarioError
        Naming the key and the file for malformed YAML, an unknown key, a wrong type or an
        out-of-range value; listing the bundled names for an unknown scenario name.
    """
    if isinstance(name_or_path, Scenario):
        return name_or_path
    if isinstance(name_or_path, Mapping):
        return scenario_from_dict(name_or_path)
    path = resolve_scenario_path(name_or_path)
    raw = _raw_with_bases(path)
    name = raw.pop("name", path.stem)
    description = raw.pop("description", "")
    for key, value in (("name", name), ("description", description)):
        if not isinstance(value, str):
            raise ScenarioError(f"{path}: key {key!r} must be a string, got {value!r}")
    body = _build_scenario_body(raw, f"{path}:")
    traj = body.get("trajectory")
    if traj is not None and traj.csv:
        lat = body.get("vehicle", Vehicle()).latitude_rad
        duration = body.get("episode", Episode()).duration_s
        table = read_trajectory_csv(Path(traj.csv), lat, duration, f"{path}: trajectory")
        body["trajectory"] = dataclasses.replace(traj, table=table)
    try:
        return Scenario(name=name, description=description, **body)
    except ValueError as exc:  # cross-section checks in Scenario.__post_init__
        raise ScenarioError(f"{path}: {exc}") from exc


def scenario_from_dict(data: Mapping[str, Any]) -> Scenario:
    """The :class:`Scenario` whose ``dataclasses.asdict`` is ``data`` (lists read as tuples).

    Every field is required and checked for its type, and the dataclasses' own checks run, so
    a mapping that ``asdict`` could not have produced is refused, naming the field.

    Examples
    --------
    >>> import json
    >>> sc = load_scenario("urban")
    >>> scenario_from_dict(json.loads(json.dumps(dataclasses.asdict(sc)))) == sc
    True
    """
    out = _from_dict(Scenario, data, "scenario")
    assert isinstance(out, Scenario)
    return out


def _from_dict(kind: Any, value: Any, where: str) -> Any:
    origin, args = get_origin(kind), get_args(kind)
    if dataclasses.is_dataclass(kind) and isinstance(kind, type):
        if not isinstance(value, Mapping):
            raise ScenarioError(f"{where}: expected a mapping, got {type(value).__name__}")
        hints = typing.get_type_hints(kind)
        names = [f.name for f in dataclasses.fields(kind)]
        unknown = sorted(set(value) - set(names))
        missing = [n for n in names if n not in value]
        if unknown or missing:
            raise ScenarioError(
                f"{where}: unknown fields {unknown} / missing fields {missing} of {kind.__name__}"
            )
        fields = {n: _from_dict(hints[n], value[n], f"{where}.{n}") for n in names}
        try:
            return kind(**fields)
        except ValueError as exc:
            raise ScenarioError(f"{where}: {exc}") from exc
    if origin in (types.UnionType, typing.Union):
        if value is None and type(None) in args:
            return None
        (inner,) = [a for a in args if a is not type(None)]
        return _from_dict(inner, value, where)
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise ScenarioError(f"{where}: expected a list, got {type(value).__name__}")
        items = args[:1] * len(value) if len(args) == 2 and args[1] is Ellipsis else args
        if len(items) != len(value):
            raise ScenarioError(f"{where}: expected {len(items)} items, got {len(value)}")
        pairs = enumerate(zip(items, value, strict=True))
        return tuple(_from_dict(t, v, f"{where}[{i}]") for i, (t, v) in pairs)
    if origin is typing.Literal:
        if value not in args:
            raise ScenarioError(f"{where}: expected one of {list(args)}, got {value!r:.80}")
        return value
    if kind is float and isinstance(value, int | float) and not isinstance(value, bool):
        return float(value)
    if kind in (int, bool, str) and type(value) is kind:
        return value
    raise ScenarioError(f"{where}: expected {getattr(kind, '__name__', kind)}, got {value!r:.80}")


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
    "scenario_from_dict",
]
