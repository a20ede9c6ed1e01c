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

import csv
import dataclasses
import difflib
import io
import math
import re
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, get_args, get_origin

import numpy as np

from dg_env.files.package_data import SCENARIO_DIR, WEAVE_SCENARIO_DIR
from dg_env.files.yaml_mapping import YamlBudget, read_yaml_mapping, short_repr
from dg_env.params import DEG, MAX_LATITUDE_DEG, Episode, Scenario, Vehicle
from dg_env.params import limits as lim
from dg_env.physics.kinematics import kinematics

MAX_EXTENDS_DEPTH = 32
"""Most bases in an ``extends`` chain (the bundled scenarios use 2)."""
MAX_CSV_BYTES = 2**20
"""Largest trajectory CSV [bytes], checked before it is parsed."""
MAX_CSV_ROWS = 100_000
"""Most rows in a trajectory CSV."""
MAX_PATH_CHARS = 1024
"""Longest ``extends:`` or ``csv:`` value."""
MAX_NAME_CHARS = 100
"""Longest ``name:``."""
MAX_DESCRIPTION_CHARS = 10_000
"""Longest ``description:``."""
_DECIMAL = re.compile(r"^[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?$")
_BAD_NAME = re.compile(r"[/\\\x00-\x1f\x7f]|\.\.")
_BAD_PATH = re.compile(r"[\x00-\x1f\x7f]")


class ScenarioError(ValueError):
    """A scenario file or name that cannot be loaded; the message names the key and the file."""


def bundled_scenarios() -> dict[str, Path]:
    """Bundled scenario names mapped to their YAML files (the suite of the three-action envs)."""
    return {p.stem: p for p in sorted(SCENARIO_DIR.glob("*.yaml"))}


def weave_scenarios() -> dict[str, Path]:
    """The weave scenarios' names mapped to their YAML files (the four-action env's suite,
    :mod:`dg_env.sim.weave_route`); a name resolves like a bundled one."""
    return {p.stem: p for p in sorted(WEAVE_SCENARIO_DIR.glob("*.yaml"))}


def resolve_scenario_path(name_or_path: str | Path) -> Path:
    """The YAML file of a bundled scenario name or an explicit path.

    Raises
    ------
    ScenarioError
        If it is neither; the message lists the bundled names.
    """
    text = str(name_or_path)
    bundled = bundled_scenarios() | weave_scenarios()
    if text in bundled:
        return bundled[text]
    if _BAD_PATH.search(text) or len(text) > MAX_PATH_CHARS:
        raise ScenarioError(f"scenario {short_repr(text, 60)}: not a name or a path")
    path = Path(text)
    if path.suffix in (".yaml", ".yml") or _exists(path):
        if not _is_file(path):
            raise ScenarioError(f"scenario file {path} does not exist")
        return path
    raise ScenarioError(
        f"unknown scenario {short_repr(text, 60)}; bundled scenarios: "
        f"{', '.join(sorted(bundled))} (or give a path to a .yaml file)"
    )


def _is_file(path: Path) -> bool:
    # Path.is_file, False where the OS refuses the name (too long, a loop, a NUL)
    try:
        return path.is_file()
    except (OSError, ValueError, RuntimeError):
        return False


def _exists(path: Path) -> bool:
    try:
        return path.exists()
    except (OSError, ValueError, RuntimeError):
        return False


def _resolved(path: Path) -> Path:
    try:
        return path.resolve()
    except (OSError, ValueError, RuntimeError) as exc:
        raise ScenarioError(f"scenario file {path} cannot be resolved ({exc})") from None


def _top_keys() -> set[str]:
    sections = {f.metadata["yaml"] for f in dataclasses.fields(Scenario) if "yaml" in f.metadata}
    return sections | {"name", "description", "extends"}


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def _raw_with_bases(path: Path) -> dict[str, Any]:
    # the file, then its bases, one budget of bytes and nodes for the whole chain; a base's
    # content is never quoted in a message (it may be any readable file)
    budget = YamlBudget()
    chain: list[dict[str, Any]] = []
    seen: list[Path] = []
    current = _resolved(path)
    allowed = _top_keys()
    while True:
        if current in seen:
            raise ScenarioError(f"{seen[0]}: circular 'extends' through {current}")
        if len(seen) > MAX_EXTENDS_DEPTH:
            raise ScenarioError(
                f"{seen[0]}: an 'extends' chain of more than {MAX_EXTENDS_DEPTH} bases"
            )
        base = bool(seen)
        try:
            data = read_yaml_mapping(
                current, ScenarioError, "scenario", budget, quote=not base, strict=True
            )
        except ScenarioError as exc:
            if not base:
                raise
            raise ScenarioError(f"{seen[0]} extends {exc}") from None
        if base and not all(isinstance(k, str) and k in allowed for k in data):
            raise ScenarioError(
                f"{seen[-1]}: extends {current}, which is not a scenario file (a top-level key "
                "is not a scenario section)"
            )
        _anchor_csv(data, current)
        seen.append(current)
        chain.append(data)
        base_ref = data.pop("extends", None)
        if base_ref is None:
            break
        current = _resolved(_base_path(current, base_ref))
    merged: dict[str, Any] = {}
    for data in reversed(chain):
        merged = _merge(merged, data)
    return merged


def _path_value(value: Any, where: str) -> str:
    # the text of an extends: or csv: value, checked before it reaches the file system
    if not isinstance(value, str) or not value:
        raise ScenarioError(f"{where}: expected a file name or path, got {_describe(value)}")
    if len(value) > MAX_PATH_CHARS or _BAD_PATH.search(value):
        raise ScenarioError(
            f"{where}: not a usable path (control characters, or more than {MAX_PATH_CHARS} "
            "characters)"
        )
    return value


def _base_path(path: Path, base_ref: Any) -> Path:
    # a sibling of the extending file (with or without its suffix), then a bundled name; never
    # the current directory, so a file loads the same from wherever it is loaded
    ref = _path_value(base_ref, f"{path}: extends")
    for candidate in (path.parent / ref, path.parent / f"{ref}.yaml"):
        if _is_file(candidate):
            if candidate.suffix.lower() not in (".yaml", ".yml"):
                raise ScenarioError(f"{path}: extends {short_repr(ref, 60)}: not a .yaml file")
            return candidate
    bundled = bundled_scenarios()
    if ref in bundled:
        return bundled[ref]
    raise ScenarioError(
        f"{path}: extends {short_repr(ref, 60)}: neither a file beside it nor a bundled "
        "scenario (dg_env.bundled_scenarios())"
    )


def _anchor_csv(data: dict[str, Any], path: Path) -> None:
    # a trajectory CSV is named relative to the file that names it, whatever extends it
    traj = data.get("trajectory")
    if isinstance(traj, dict) and isinstance(traj.get("csv"), str) and traj["csv"]:
        ref = _path_value(traj["csv"], f"{path}: trajectory.csv")
        traj["csv"] = str(_resolved(path.parent / ref))


CSV_COLUMNS = ("time_s", "heading_deg", "speed_mps", "latitude_deg")
"""Columns of a trajectory CSV; the last is optional."""


def _csv_rows(path: Path, where: str) -> list[tuple[int, list[str]]]:
    # (line, cells) of the non-comment rows; the file's content is never quoted
    if not _is_file(path):
        raise ScenarioError(f"{where}.csv: trajectory file {path} does not exist")
    if path.suffix.lower() != ".csv":
        raise ScenarioError(f"{where}.csv: {path} is not a .csv file")
    try:
        with path.open("rb") as fh:
            raw = fh.read(MAX_CSV_BYTES + 1)
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot be read ({type(exc).__name__})") from None
    if len(raw) > MAX_CSV_BYTES:
        raise ScenarioError(f"{path}: larger than {MAX_CSV_BYTES} bytes")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{path}: not UTF-8 text (byte {exc.start})") from None
    reader = csv.reader(io.StringIO(text, newline=""))
    rows: list[tuple[int, list[str]]] = []
    try:
        for row in reader:
            if row and not row[0].lstrip().startswith("#"):
                rows.append((reader.line_num, row))
            if len(rows) > MAX_CSV_ROWS + 1:
                raise ScenarioError(f"{path}: more than {MAX_CSV_ROWS} rows")
    except csv.Error as exc:
        raise ScenarioError(f"{path} line {reader.line_num}: not a CSV table ({exc})") from None
    return rows


def _csv_number(text: str, where: str) -> float:
    cell = text.strip()
    if not _DECIMAL.match(cell):
        raise ScenarioError(f"{where}: expected a number")
    value = float(cell)
    if not math.isfinite(value):
        raise ScenarioError(f"{where}: must be finite")
    return value


def read_trajectory_csv(
    path: Path, latitude_rad: float, duration_s: float, where: str
) -> tuple[tuple[float, float, float, float], ...]:
    """Rows (t [s], heading [rad], speed [m/s], latitude [rad]) of a trajectory CSV, in SI.

    The header must be ``time_s,heading_deg,speed_mps`` or that plus ``,latitude_deg``; times
    start at 0, increase strictly and reach the episode's end (at most ``MAX_DURATION_S``);
    speeds are in [0, 300] m/s; |latitude| < MAX_LATITUDE_DEG (89 deg); |heading| ≤ 36 000 deg;
    between rows the (unwrapped) heading turns at most 45 deg/s and the speed changes by at
    most 100 m/s². Without a latitude column, ``latitude_rad`` is held. The file is a ``.csv``
    of at most :data:`MAX_CSV_BYTES` and :data:`MAX_CSV_ROWS` rows, UTF-8.

    Raises
    ------
    ScenarioError
        Naming the file, the line and the column (never quoting the file's content).
    """
    rows = _csv_rows(path, where)
    if not rows:
        raise ScenarioError(f"{path}: empty trajectory file")
    header = tuple(c.strip() for c in rows[0][1])
    if header not in (CSV_COLUMNS[:3], CSV_COLUMNS):
        raise ScenarioError(
            f"{path} line {rows[0][0]}: header must be {','.join(CSV_COLUMNS[:3])}"
            "[,latitude_deg] (the file's is not shown)"
        )
    table: list[tuple[float, float, float, float]] = []
    lines: list[int] = []
    bounds = {
        "time_s": (0.0, lim.MAX_DURATION_S),
        "heading_deg": (-lim.MAX_TABLE_HEADING_DEG, lim.MAX_TABLE_HEADING_DEG),
        "speed_mps": (0.0, lim.MAX_SPEED_MPS),
    }
    for line, row in rows[1:]:
        if len(row) != len(header):
            raise ScenarioError(
                f"{path} line {line}: expected {len(header)} values, got {len(row)}"
            )
        vals = [
            _csv_number(v, f"{path} line {line}, column {c}")
            for v, c in zip(row, header, strict=True)
        ]
        for v, c in zip(vals, header, strict=True):
            lo, hi = bounds.get(c, (-math.inf, math.inf))
            if not lo <= v <= hi:
                raise ScenarioError(
                    f"{path} line {line}, column {c}: must be in [{lo:g}, {hi:g}], got {v}"
                )
        t, heading, speed = vals[0], vals[1] * DEG, vals[2]
        lat = vals[3] * DEG if len(vals) == 4 else latitude_rad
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
        lines.append(line)
    if len(table) < 2 or table[-1][0] < duration_s:
        end = table[-1][0] if table else None
        raise ScenarioError(
            f"{path}: the table must reach the episode's end ({duration_s} s); last time {end}"
        )
    _check_table_rates(np.asarray(table), lines, path)
    return tuple(table)


def _check_table_rates(tab: np.ndarray, lines: list[int], path: Path) -> None:
    # the slopes the kinematics use (heading unwrapped, as dg_env.physics.kinematics does)
    dt = np.diff(tab[:, 0])
    for col, values, limit, unit in (
        ("heading_deg", np.unwrap(tab[:, 1]) / DEG, lim.MAX_TURN_RATE_DPS, "deg/s"),
        ("speed_mps", tab[:, 2], lim.MAX_VEHICLE_ACCEL_MPS2, "m/s²"),
    ):
        rate = np.abs(np.diff(values)) / dt
        if np.any(rate > limit):
            j = int(np.argmax(rate > limit))
            raise ScenarioError(
                f"{path} line {lines[j + 1]}, column {col}: changes at {rate[j]:.4g} {unit} "
                f"since the row before, more than {limit:g} {unit}"
            )


def _is_range(hint: Any) -> bool:
    # tuple[float, float] | None: a [low, high] list in YAML
    return any(get_origin(a) is tuple and get_args(a) == (float, float) for a in get_args(hint))


def _range(value: Any, meta: dict[str, Any], where: str) -> tuple[float, float]:
    if not isinstance(value, list) or len(value) != 2:
        raise ScenarioError(f"{where}: expected a list [low, high], got {_describe(value)}")
    low, high = (_number(v, where) for v in value)
    for v in (low, high):
        _check_range(v, meta, where)
    if low > high:
        raise ScenarioError(f"{where}: low must be <= high, got [{low}, {high}]")
    return low * meta["scale"], high * meta["scale"]


def _is_optional_number(hint: Any) -> bool:
    args = get_args(hint)
    return get_origin(hint) in (typing.Union, types.UnionType) and type(None) in args


def _describe(value: Any) -> str:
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
    if isinstance(value, str) and _DECIMAL.match(value.strip()):
        # a quoted number ("1e-5"): decimal notation only, as the YAML reader's own numbers
        return float(value)
    raise ScenarioError(f"{where}: expected a number, got {_describe(value)}")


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


def _string_keys(raw: dict[Any, Any], where: str) -> None:
    for key in raw:
        if not isinstance(key, str):
            raise ScenarioError(f"{where}: key {short_repr(key, 40)} is not a string")


def _build(cls: type, raw: Any, where: str, unit: tuple[str, float] | None = None) -> Any:
    """Build dataclass ``cls`` from the mapping ``raw``, strictly."""
    if not isinstance(raw, dict):
        raise ScenarioError(f"{where}: expected a mapping, got {type(raw).__name__}")
    _string_keys(raw, where)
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
                raise ScenarioError(f"{here}: expected true or false, got {_describe(value)}")
            kwargs[fld.name] = value
        elif _is_optional_number(hint) and value is None:
            continue
        elif _is_range(hint):
            kwargs[fld.name] = _range(value, meta, here)
        elif get_origin(hint) is typing.Literal:
            choices = get_args(hint)
            if not isinstance(value, str) or value not in choices:
                raise ScenarioError(
                    f"{here}: must be one of {list(choices)}, got {_describe(value)}"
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
    explicit_name = "name" in raw
    name = raw.pop("name", path.stem)
    description = raw.pop("description", "")
    for key, value in (("name", name), ("description", description)):
        if not isinstance(value, str):
            raise ScenarioError(f"{path}: key {key!r} must be a string, got {_describe(value)}")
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
    _string_keys(raw, where)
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
        body[fld.name] = _build(hints[fld.name], raw[key], f"{where} {key}")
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
