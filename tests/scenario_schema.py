"""The scenario schema as the tests see it: every YAML key, from the params' own metadata.

Shared by ``tests/scenarios/test_fuzz_scenarios.py`` and
``tests/scenarios/test_scenario_properties.py`` so both follow the schema (a new field gets
fuzzed and drawn without editing them).
"""

from __future__ import annotations

import dataclasses
import types
import typing
from dataclasses import dataclass
from typing import Any, get_args, get_origin

from dg_env.params import Scenario
from dg_env.scenarios import field_bounds

Tree = dict[str, Any]
"""A YAML document to emit: mappings, lists of mappings, and leaves that are YAML tokens."""


@dataclass(frozen=True)
class FieldSpec:
    """One YAML key of the schema."""

    section: tuple[str, ...]
    """YAML path of the mapping that holds it; a list item is written ``legs[0]``."""
    key: str
    kind: str
    """number, optional (a number or null), range ([low, high]), bool, literal, str."""
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = True
    floor: float | None = None
    choices: tuple[Any, ...] = ()

    @property
    def dotted(self) -> str:
        """The key as messages name it: ``instrument.gyro_x.systematic_dph``."""
        return ".".join((*self.section, self.key))

    @property
    def numeric(self) -> bool:
        return self.kind in ("number", "optional", "range")


def _kind(hint: Any) -> str:
    if hint is str:
        return "str"
    if hint is bool:
        return "bool"
    if get_origin(hint) is typing.Literal:
        return "literal"
    args = get_args(hint)
    if get_origin(hint) in (typing.Union, types.UnionType) and type(None) in args:
        inner = [a for a in args if a is not type(None)]
        return "range" if get_origin(inner[0]) is tuple else "optional"
    return "number"


def _walk(cls: type, section: tuple[str, ...], unit: tuple[str, float] | None) -> list[FieldSpec]:
    out: list[FieldSpec] = []
    hints = typing.get_type_hints(cls)
    for fld in dataclasses.fields(cls):
        meta = fld.metadata
        if "yaml" not in meta:
            continue
        hint = hints[fld.name]
        key = meta["yaml"].format(u=unit[0]) if unit else meta["yaml"]
        if dataclasses.is_dataclass(hint):
            out += _walk(typing.cast(type, hint), (*section, key), meta.get("unit"))
        elif get_origin(hint) is tuple and dataclasses.is_dataclass(get_args(hint)[0]):
            out += _walk(typing.cast(type, get_args(hint)[0]), (*section, f"{key}[0]"), None)
        else:
            unit_name = unit[0] if unit and "{u}" in meta["yaml"] else None
            bounds = field_bounds(meta, unit_name) if "lo_open" in meta else {}
            kind = _kind(hint)
            choices = get_args(hint) if kind == "literal" else ()
            out.append(FieldSpec(section, key, kind, choices=choices, **bounds))
    return out


def scenario_fields() -> list[FieldSpec]:
    """Every key of a scenario file below its sections, in schema order."""
    return _walk(Scenario, (), None)


def context(spec: FieldSpec) -> Tree:
    """The keys a field's mapping needs around it to be valid (e.g. a leg's kind)."""
    last = spec.section[-1] if spec.section else ""
    if last == "legs[0]":
        kind = {"turn_rate_dps": "turn", "speed_mps": "speed"}.get(spec.key, "straight")
        leg: Tree = {"kind": kind, "duration_s": "10"}
        if kind == "turn":
            leg["turn_rate_dps"] = "1.0"
        if kind == "speed":
            leg["speed_mps"] = "20"
        return leg
    if last == "outages[0]":
        return {"start_s": "10", "duration_s": "5"}
    if spec.section == ("filter",) and spec.key == "gate_max_consecutive":
        return {"gate_probability": "0.99"}
    return {}


def tree_with(spec: FieldSpec, token: str) -> Tree:
    """A document (without ``extends``) setting ``spec``'s key to the YAML ``token``."""
    leaf: Tree = {**context(spec), spec.key: token}
    node: Any = leaf
    for part in reversed(spec.section):
        node = {part[:-3]: [node]} if part.endswith("[0]") else {part: node}
    return typing.cast(Tree, node)


def emit(tree: Tree, indent: int = 0) -> str:
    """Block-style YAML of ``tree`` (leaves are written as given: they are YAML tokens)."""
    pad = " " * indent
    lines: list[str] = []
    for key, value in tree.items():
        if isinstance(value, dict):
            lines.append(f"{pad}{key}:\n{emit(value, indent + 2)}")
        elif isinstance(value, list):
            lines.append(f"{pad}{key}:")
            for item in value:
                body = emit(item, indent + 4)
                lines.append(f"{pad}  - {body.lstrip()}")
        else:
            lines.append(f"{pad}{key}: {value}")
    return "\n".join(lines) + ("\n" if indent == 0 else "")
