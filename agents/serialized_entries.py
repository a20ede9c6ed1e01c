"""The pickled (``:serialized:``) entries of an SB3 zip's ``data`` JSON, read without unpickling:
from the readable copy SB3 stores beside each, or from the pickle's opcodes (:mod:`pickletools`
parses, never imports or calls)."""

from __future__ import annotations

import base64
import contextlib
import pickletools
import re
from typing import Any

from stable_baselines3.common.type_aliases import TrainFreq, TrainFrequencyUnit
from stable_baselines3.common.utils import ConstantSchedule, FloatSchedule, LinearSchedule

from dg_env.agents.model_files import is_number

SERIALIZED = ":serialized:"
"""SB3's marker of a cloudpickled entry of a zip's ``data`` JSON."""


def serialized_keys(data: dict[str, Any]) -> list[str]:
    """The entries of ``data`` that SB3 would unpickle."""
    return [k for k, v in data.items() if isinstance(v, dict) and SERIALIZED in v]


def pickle_ops(entry: dict[str, Any]) -> list[tuple[str, Any]]:
    """The (opcode, argument) pairs of an entry's pickle, parsed; a ValueError if malformed."""
    try:
        raw = base64.b64decode(str(entry[SERIALIZED]).encode(), validate=True)
        return [(op.name, arg) for op, arg, _ in pickletools.genops(raw)]
    except Exception as exc:  # base64 or opcode errors: parsing only, nothing runs
        raise ValueError(f"malformed pickle ({exc})") from exc


_STRING_OPS = {"SHORT_BINUNICODE", "BINUNICODE", "UNICODE", "BINUNICODE8"}
_INT_OPS = {"BININT", "BININT1", "BININT2", "LONG1", "INT"}
_FRAMING = {"PROTO", "FRAME", "MEMOIZE", "PUT", "BINPUT", "LONG_BINPUT", "STOP"}


def class_reference(entry: dict[str, Any]) -> tuple[str, str] | None:
    """``(module, name)`` if the entry's pickle is a bare class reference (how cloudpickle
    stores an importable class), else None; a ValueError for a malformed pickle."""
    ops = [(name, arg) for name, arg in pickle_ops(entry) if name not in _FRAMING]
    if len(ops) == 3 and ops[2][0] == "STACK_GLOBAL" and all(n in _STRING_OPS for n, _ in ops[:2]):
        return str(ops[0][1]), str(ops[1][1])
    if len(ops) == 1 and ops[0][0] == "GLOBAL":  # protocol < 4: "module name"
        module, _, name = str(ops[0][1]).partition(" ")
        return module, name
    return None


_METHOD_REPR = re.compile(r"<function ([A-Za-z_]\w*)\.\w+ at 0x[0-9a-f]+>")


def class_names(entry: dict[str, Any]) -> list[str]:
    """The qualified names a stored class may have, most trusted first: the reference its
    pickle holds, then the readable copy's (``__module__`` and the class named by its
    methods' reprs, ``<function ActorCriticPolicy.__init__ at 0x…>``)."""
    names = []
    with contextlib.suppress(ValueError):  # a malformed pickle: the readable copy only
        if (ref := class_reference(entry)) is not None:
            names.append(".".join(ref))
    module = entry.get("__module__")
    owners = {
        m.group(1)
        for v in entry.values()
        if isinstance(v, str) and (m := _METHOD_REPR.fullmatch(v))
    }
    if isinstance(module, str) and len(owners) == 1:
        names.append(f"{module}.{owners.pop()}")
    return names


def train_freq(entry: dict[str, Any]) -> TrainFreq | None:
    """A ``TrainFreq(frequency, unit)`` read from the opcodes of its pickle, or None if the
    pickle holds anything else (its references must be exactly TrainFreq's two classes)."""
    strings: list[str] = []
    ints: list[int] = []
    try:
        ops = pickle_ops(entry)
    except ValueError:
        return None
    for name, arg in ops:
        if name in _STRING_OPS:
            strings.append(str(arg))
        elif name in _INT_OPS:
            ints.append(int(arg))
        elif name not in _FRAMING | {
            "STACK_GLOBAL",
            "BINGET",
            "LONG_BINGET",
            "GET",
            "TUPLE1",
            "TUPLE2",
            "REDUCE",
            "NEWOBJ",
        }:
            return None
    module = "stable_baselines3.common.type_aliases"
    units = {u.value: u for u in TrainFrequencyUnit}
    if (
        len(ints) == 1
        and len(strings) == 4
        and strings[0] == module
        and strings[1:3] == ["TrainFreq", "TrainFrequencyUnit"]
        and strings[3] in units
    ):
        return TrainFreq(ints[0], units[strings[3]])
    return None


_NUMBER = r"[-+]?(?:\d+\.?\d*(?:[eE][-+]?\d+)?|\.\d+(?:[eE][-+]?\d+)?|inf|nan)"
_CONSTANT_RE = re.compile(rf"ConstantSchedule\(val=({_NUMBER})\)")
_LINEAR_RE = re.compile(
    rf"LinearSchedule\(start=({_NUMBER}), end=({_NUMBER}), end_fraction=({_NUMBER})\)"
)
SCHEDULE_TYPES = {
    "<class 'stable_baselines3.common.utils.FloatSchedule'>",
    "<class 'stable_baselines3.common.utils.ConstantSchedule'>",
    "<class 'stable_baselines3.common.utils.LinearSchedule'>",
}
"""The ``:type:`` of the schedule entries :func:`schedule` rebuilds."""


def _schedule_from_repr(text: str) -> ConstantSchedule | LinearSchedule | None:
    if m := _CONSTANT_RE.fullmatch(text.strip()):
        return ConstantSchedule(float(m.group(1)))
    if m := _LINEAR_RE.fullmatch(text.strip()):
        return LinearSchedule(*(float(g) for g in m.groups()))
    return None


def schedule(entry: dict[str, Any]) -> FloatSchedule | None:
    """A schedule rebuilt from the numbers SB3 stores beside its pickle
    (``ConstantSchedule(val=0.0003)``), or None if they are not there."""
    kind = entry.get(":type:")
    inner: ConstantSchedule | LinearSchedule | None = None
    if kind == "<class 'stable_baselines3.common.utils.FloatSchedule'>":
        inner = _schedule_from_repr(str(entry.get("value_schedule", "")))
    elif kind == "<class 'stable_baselines3.common.utils.ConstantSchedule'>":
        if is_number(entry.get("val")):
            inner = ConstantSchedule(float(entry["val"]))
    elif kind == "<class 'stable_baselines3.common.utils.LinearSchedule'>":
        values = [entry.get(k) for k in ("start", "end", "end_fraction")]
        if all(is_number(v) for v in values):
            inner = LinearSchedule(*(float(v) for v in values))  # type: ignore[arg-type]
    return None if inner is None else FloatSchedule(inner)
