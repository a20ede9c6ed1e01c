"""Where a scenario's YAML file is: a bundled name or a path, checked before it is read."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from dg_env.files.package_data import SCENARIO_DIR, WEAVE_SCENARIO_DIR
from dg_env.files.yaml_mapping import short_repr
from dg_env.scenarios.builder import describe_value
from dg_env.scenarios.scenario_error import ScenarioError

MAX_PATH_CHARS = 1024
"""Longest ``extends:`` or ``csv:`` value."""


_BAD_PATH = re.compile(r"[\x00-\x1f\x7f]")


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
        if not is_file(path):
            raise ScenarioError(f"scenario file {path} {why_not_a_file(path)}")
        return path
    raise ScenarioError(
        f"unknown scenario {short_repr(text, 60)}; bundled scenarios: "
        f"{', '.join(sorted(bundled))} (or give a path to a .yaml file)"
    )


def is_file(path: Path) -> bool:
    # Path.is_file, False where the OS refuses the name (too long, a loop, a NUL)
    try:
        return path.is_file()
    except (OSError, ValueError, RuntimeError):
        return False


def why_not_a_file(path: Path) -> str:
    """Why ``path``, which :func:`is_file` refused, is not a file to read: ``"is a folder, not a
    file"`` or ``"does not exist"``."""
    try:
        if path.is_dir():
            return "is a folder, not a file"
    except (OSError, ValueError, RuntimeError):
        pass
    return "does not exist"


def _exists(path: Path) -> bool:
    try:
        return path.exists()
    except (OSError, ValueError, RuntimeError):
        return False


def resolved(path: Path) -> Path:
    try:
        return path.resolve()
    except (OSError, ValueError, RuntimeError) as exc:
        raise ScenarioError(f"scenario file {path} cannot be resolved ({exc})") from None


def path_value(value: Any, where: str) -> str:
    # the text of an extends: or csv: value, checked before it reaches the file system
    if not isinstance(value, str) or not value:
        raise ScenarioError(f"{where}: expected a file name or path, got {describe_value(value)}")
    if len(value) > MAX_PATH_CHARS or _BAD_PATH.search(value):
        raise ScenarioError(
            f"{where}: not a usable path (control characters, or more than {MAX_PATH_CHARS} "
            "characters)"
        )
    return value
