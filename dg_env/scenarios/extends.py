"""A scenario's ``extends`` chain: each base read and merged under the file that extends it."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from dg_env.files.yaml_mapping import YamlBudget, read_yaml_mapping, short_repr
from dg_env.params import Scenario
from dg_env.scenarios.paths import (
    bundled_scenarios,
    is_file,
    path_value,
    resolved,
    weave_scenarios,
)
from dg_env.scenarios.scenario_error import ScenarioError

MAX_EXTENDS_DEPTH = 32
"""Most bases in an ``extends`` chain (the bundled scenarios use 2)."""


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


def raw_with_bases(path: Path) -> dict[str, Any]:
    # the file, then its bases, one budget of bytes and nodes for the whole chain; a base's
    # content is never quoted in a message (it may be any readable file)
    budget = YamlBudget()
    chain: list[dict[str, Any]] = []
    seen: list[Path] = []
    current = resolved(path)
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
        current = resolved(_base_path(current, base_ref))
    merged: dict[str, Any] = {}
    for data in reversed(chain):
        merged = _merge(merged, data)
    return merged


def _base_path(path: Path, base_ref: Any) -> Path:
    # a sibling of the extending file (with or without its suffix), then a bundled name; never
    # the current directory, so a file loads the same from wherever it is loaded
    ref = path_value(base_ref, f"{path}: extends")
    for candidate in (path.parent / ref, path.parent / f"{ref}.yaml"):
        if is_file(candidate):
            if candidate.suffix.lower() not in (".yaml", ".yml"):
                raise ScenarioError(f"{path}: extends {short_repr(ref, 60)}: not a .yaml file")
            return candidate
    # every name load_scenario takes: the bundled suite and the weave scenarios
    bundled = bundled_scenarios() | weave_scenarios()
    if ref in bundled:
        return bundled[ref]
    raise ScenarioError(
        f"{path}: extends {short_repr(ref, 60)}: neither a file beside it nor a bundled "
        "scenario (dg_env.bundled_scenarios(), dg_env.scenarios.weave_scenarios())"
    )


def _anchor_csv(data: dict[str, Any], path: Path) -> None:
    # a trajectory CSV is named relative to the file that names it, whatever extends it
    traj = data.get("trajectory")
    if isinstance(traj, dict) and isinstance(traj.get("csv"), str) and traj["csv"]:
        ref = path_value(traj["csv"], f"{path}: trajectory.csv")
        traj["csv"] = str(resolved(path.parent / ref))
