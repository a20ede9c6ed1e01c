"""Strict YAML loader for scenarios.

A scenario file is data only. The loader walks the dataclasses of :mod:`dg_env.params`: every
key must be a field's YAML key (``latitude_deg``, ``systematic_dph``, …), every value the
field's type and inside its range, and every error names the key and the file. Numbers are
coerced (PyYAML reads ``1e-5`` as a string), booleans are not numbers, and datasheet units are
converted to SI here, once.

A file may start from another scenario with ``extends: <name or relative path>``; its sections
are merged key by key over the base before validation.

Every numeric field has a range that keeps the model finite (:mod:`dg_env.params.limits`), and
the file itself is read defensively (:mod:`dg_env.files.yaml_mapping`: size, YAML 1.2 numbers, no
duplicate keys, no aliases); an ``extends`` chain has at most :data:`MAX_EXTENDS_DEPTH` bases,
a trajectory CSV at most :data:`MAX_CSV_BYTES`. Messages quote at most 80 characters of an
offending value, and never the content of a file given to ``extends:`` or ``csv:``
(``docs/scenarios.md``, "Limits of a scenario").

Examples
--------
>>> sc = load_scenario("paper")
>>> round(sc.vehicle.latitude_rad / DEG, 6), sc.n_steps
(60.0, 300)
>>> {"nominal", "paper", "urban"} <= set(bundled_scenarios())
True
"""

from __future__ import annotations

import dataclasses
import re
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, get_args, get_origin

import numpy as np

from dg_env.files.package_data import SCENARIO_DIR
from dg_env.files.yaml_mapping import short_repr
from dg_env.params import DEG, MAX_LATITUDE_DEG, Episode, Scenario, Vehicle
from dg_env.params import limits as lim
from dg_env.physics.kinematics import kinematics
from dg_env.scenarios.builder import build_section, describe_value, field_bounds, string_keys
from dg_env.scenarios.extends import MAX_EXTENDS_DEPTH, raw_with_bases
from dg_env.scenarios.paths import bundled_scenarios, resolve_scenario_path
from dg_env.scenarios.scenario_error import ScenarioError
from dg_env.scenarios.trajectory_csv import MAX_CSV_BYTES, read_trajectory_csv

MAX_NAME_CHARS = 100
"""Longest ``name:``."""


MAX_DESCRIPTION_CHARS = 10_000
"""Longest ``description:``."""


_BAD_NAME = re.compile(r"[/\\\x00-\x1f\x7f]|\.\.")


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
    raw = raw_with_bases(path)
    explicit_name = "name" in raw
    name = raw.pop("name", path.stem)
    description = raw.pop("description", "")
    for key, value in (("name", name), ("description", description)):
        if not isinstance(value, str):
            raise ScenarioError(
                f"{path}: key {key!r} must be a string, got {describe_value(value)}"
            )
    if explicit_name:
        _check_name(name, f"{path}: name")
    if len(description) > MAX_DESCRIPTION_CHARS:
        raise ScenarioError(f"{path}: description: more than {MAX_DESCRIPTION_CHARS} characters")
    body = _build_scenario_body(raw, f"{path}:")
    episode = body.get("episode", Episode())
    if episode.n_steps < lim.MIN_STEPS:
        raise ScenarioError(
            f"{path}: episode.duration_s / episode.dt_s: {episode.n_steps} steps, fewer than "
            f"{lim.MIN_STEPS}"
        )
    traj = body.get("trajectory")
    if traj is not None and traj.csv:
        lat = body.get("vehicle", Vehicle()).latitude_rad
        table = read_trajectory_csv(Path(traj.csv), lat, episode.duration_s, f"{path}: trajectory")
        body["trajectory"] = dataclasses.replace(traj, table=table)
    try:
        scenario = Scenario(name=name, description=description, **body)
    except ValueError as exc:  # cross-section checks in Scenario.__post_init__
        raise ScenarioError(f"{path}: {exc}") from exc
    _check_leg_latitude(scenario, f"{path}: trajectory.legs")
    return scenario


def _check_name(name: str, where: str) -> None:
    # a name becomes part of run folders' names: no path separators, no "..", no control
    # characters, nothing a shell or a file system would read otherwise
    if not name or name != name.strip() or len(name) > MAX_NAME_CHARS or _BAD_NAME.search(name):
        raise ScenarioError(
            f"{where}: must be 1 to {MAX_NAME_CHARS} characters without '/', '\\', '..', "
            f"control characters or surrounding spaces, got {short_repr(name, 60)}"
        )


def _check_leg_latitude(scenario: Scenario, where: str) -> None:
    # legs move the latitude (φ̇ = V_N / R): it must stay inside the poles' limit wherever the
    # discretization samples it (the steps' nodes and midpoints)
    if not scenario.trajectory.legs:
        return
    t = np.arange(2 * scenario.n_steps + 1) * (0.5 * scenario.episode.dt_s)
    lat = np.abs(kinematics(scenario, t).latitude_rad)
    if not np.all(lat < MAX_LATITUDE_DEG * DEG):
        j = int(np.argmax(~(lat < MAX_LATITUDE_DEG * DEG)))
        raise ScenarioError(
            f"{where}: the latitude reaches {lat[j] / DEG:.2f} deg at t = {t[j]:g} s; "
            f"|latitude| must stay below {MAX_LATITUDE_DEG:g} deg"
        )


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
    string_keys(raw, where)
    unknown = sorted(set(raw) - set(known))
    if unknown:
        allowed = ", ".join(["description", "extends", "name", *sorted(known)])
        raise ScenarioError(
            f"{where} unknown key {short_repr(unknown[0], 40)}; allowed keys: {allowed}"
        )
    body: dict[str, Any] = {}
    for key, fld in known.items():
        if key not in raw:
            if fld.default_factory is dataclasses.MISSING:
                raise ScenarioError(f"{where} required section {key!r} is missing")
            continue
        body[fld.name] = build_section(hints[fld.name], raw[key], f"{where} {key}")
    return body


__all__ = [
    "DEG",
    "MAX_CSV_BYTES",
    "MAX_EXTENDS_DEPTH",
    "SCENARIO_DIR",
    "ScenarioError",
    "bundled_scenarios",
    "field_bounds",
    "load_scenario",
    "resolve_scenario_path",
    "scenario_from_dict",
]
