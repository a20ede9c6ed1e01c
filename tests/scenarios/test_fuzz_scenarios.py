"""Fuzz the scenario loader: malformed files, generated at collection time from a seed.

Each case is a small tree of files (the scenario, its bases, its CSV, files it should not read)
loaded by ``load_scenario`` in a forked child under a time limit (:data:`TIME_LIMIT_S`) and an
address-space limit (:data:`MEMORY_LIMIT_BYTES` beyond the parent's), which also measures its
peak RSS. Every case must end in a :class:`ScenarioError` (or load, where the case allows it:
then its env, v1's or the weave env's, must run finite inside the observation Box under corner
actions: 12 steps, or :data:`BOUND_STEPS` for a value at a documented bound or just inside an
open one), never another exception and never
past the limits; the message names the file (and the key, where one is involved), is at most
:data:`MAX_MESSAGE_CHARS` long, and never contains a line of a file that is not a scenario.

Each case is a test of its own, ``test_the_case_…[<class>-<k>]`` (the k-th case of its class);
the first :data:`FAST_PER_CLASS` of each class are the fast tier's sample, the others are
marked ``slow``. Run with ``-s`` for the summary (cases per class, time and memory per case).
"""

from __future__ import annotations

import dataclasses
import json
import os
import random
import select
import signal
import subprocess
import sys
import tempfile
import time
import traceback
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scenario_schema import FieldSpec, emit, scenario_fields, tree_with

from dg_env.files.yaml_mapping import MAX_YAML_BYTES, MAX_YAML_DEPTH, MAX_YAML_NODES
from dg_env.params import DEG
from dg_env.scenarios import MAX_CSV_BYTES, MAX_EXTENDS_DEPTH, ScenarioError, load_scenario

resource = pytest.importorskip("resource")  # POSIX: the cases run in forked, limited children
if not hasattr(os, "fork"):
    pytest.skip("the fuzz cases run in forked children", allow_module_level=True)

SEED = 20_240_607
TIME_LIMIT_S = 2.0
"""Longest load of one case [s] (the slowest measured here: about 0.3 s)."""
ENV_TIME_LIMIT_S = 30.0
"""Longest env check of a case that loads."""
BOUND_STEPS = 300
"""Steps of corner actions a scenario with a value at a documented bound runs (finite
observations inside the Box over a 300-step episode), through its autoreset where it is
shorter."""
MEMORY_LIMIT_BYTES = 1 << 30
"""Address space a case may add to the parent's (RLIMIT_AS in the child)."""
MAX_MESSAGE_CHARS = 300
MIN_CASES = 150
PAPER = Path(__file__).resolve().parents[2] / "dg_env" / "configs" / "scenarios" / "paper.yaml"
SECRET_LINES = (
    "root:x:0:0:root:/root:/bin/bash SECRET-7f3a",
    "AWS_SECRET_ACCESS_KEY=wJalrXUtnFEMI/K7MDENG/bPxRfiCY SECRET-7f3a",
    "password: hunter2 SECRET-7f3a",
    "-----BEGIN OPENSSH PRIVATE KEY----- SECRET-7f3a",
    "ghp_SECRET7f3aabcdefghijklmnop: token",
    '{"token": "SECRET-7f3a", "user": "admin"}',
    "[credentials] SECRET-7f3a",
    "time_s,heading_deg,SECRET-7f3a",
)
SECRET_TOKENS = ("SECRET-7f3a", "SECRET7f3a", "hunter2", "wJalrXUtnFEMI")


@dataclass
class Case:
    """One malformed (or edge) scenario: files relative to the case folder, and expectations."""

    cls: str
    name: str
    files: dict[str, str | bytes]
    expect: str = "error"
    """error: a ScenarioError; ok: loads; any: either."""
    names: tuple[str, ...] = ()
    """Substrings the message must contain (a key, a word)."""
    file: tuple[str, ...] = ()
    """Files (relative) of which the message must name one (default: the entry)."""
    entry: str = "s.yaml"
    secret: bool = False
    probe: tuple[str, float] | None = None
    """(attribute path of the Scenario, value) a case that loads must have."""
    cwd: str | None = None
    """Folder (relative) the child runs in: what lies there must not be read."""
    extra_secret_lines: tuple[str, ...] = ()
    steps: int = 12
    """Steps of corner actions the env check runs if it loads (a value at a documented bound:
    :data:`BOUND_STEPS`)."""


@dataclass
class Result:
    outcome: str
    message: str = ""
    load_s: float = 0.0
    peak_bytes: int | None = None
    env: str = ""
    probe: float | None = None
    problems: list[str] = field(default_factory=list)


# ------------------------------------------------------------------------------- generation


def _ext(body: str, base: str = "paper") -> str:
    return f"extends: {base}\n{body}"


def _doc(spec: FieldSpec, token: str) -> str:
    # a weave key on a weave scenario (paper has no route: its weave section is refused first)
    base = "weave-heading-1deg" if spec.dotted.startswith("weave.") else "paper"
    return _ext(emit(tree_with(spec, token)), base)


def _fmt(v: float) -> str:
    return repr(float(v))


def _wrong_tokens(spec: FieldSpec) -> list[str]:
    if spec.kind == "bool":
        return ["1", "yes", '"true"', "[true]", "on", "~"]
    if spec.kind == "literal":
        return ["maybe", "3", "[fixed]", "{a: b}", "true", "~"]
    if spec.kind == "str":
        return ["3", "[a.csv]", "{a: b}", "true", "1.5"]
    if spec.kind == "range":
        return ["5", "[1]", "[1, 2, 3]", "[a, b]", "{low: 1}", "fast", "[true, 1]", "[~, 1]"]
    tokens = ["fast", '"fast"', "[1, 2]", "{a: 1}", "true", "2001-12-14", "0x1A", "1:30", "1_0"]
    return tokens + ([] if spec.kind == "optional" else ["~"])


def _bound_cases(spec: FieldSpec) -> Iterator[tuple[str, str, str]]:
    # (case name, token, expect) at each end of the range and beyond
    assert spec.lo is not None and spec.hi is not None
    for end, value, is_open, sign in (
        ("lo", spec.lo, spec.lo_open, -1),
        ("hi", spec.hi, spec.hi_open, 1),
    ):
        step = max(abs(value), 1.0) * 1e-6
        yield f"{end}-at", _fmt(value), "error" if is_open else "any"
        if is_open and not (end == "lo" and spec.floor is not None):
            # the documented bound is open: the value just inside it (a floor has its own case)
            yield f"{end}-inside", _fmt(value - sign * step), "any"
        yield f"{end}-beyond", _fmt(value + sign * step), "error"
        yield f"{end}-far", _fmt(sign * 1e300), "error"
    if spec.floor is not None:
        yield "floor-at", _fmt(spec.floor), "any"
        yield "floor-below", _fmt(spec.floor / 10), "error"


def _range_token(spec: FieldSpec, low: str, high: str) -> str:
    return f"[{low}, {high}]"


def field_cases(rng: random.Random) -> Iterator[Case]:
    """Wrong types, bounds and beyond, non-finite and huge numbers at every key."""
    for spec in scenario_fields():
        key = spec.dotted
        for token in rng.sample(_wrong_tokens(spec), 2):
            yield Case("wrong_type", f"{key}={token}", {"s.yaml": _doc(spec, token)}, names=(key,))
        if not spec.numeric:
            continue
        assert spec.lo is not None and spec.hi is not None
        mid = _fmt(spec.floor if spec.floor is not None else (spec.lo + spec.hi) / 2)
        for what, token, expect in _bound_cases(spec):
            if spec.kind == "range":
                pair = (
                    _range_token(spec, token, mid)
                    if what.startswith("lo")
                    else _range_token(spec, mid, token)
                )
                if what.startswith("floor"):
                    pair = _range_token(spec, token, mid if expect == "error" else token)
                token = pair
            names = (key,) if expect == "error" else ()
            steps = 12 if expect == "error" else BOUND_STEPS
            yield Case(
                "out_of_range",
                f"{key} {what}",
                {"s.yaml": _doc(spec, token)},
                expect,
                names,
                steps=steps,
            )
        if spec.kind == "range":
            reversed_ = _range_token(
                spec, _fmt(spec.hi if not spec.hi_open else spec.hi * 0.9), mid
            )
            yield Case(
                "out_of_range", f"{key} reversed", {"s.yaml": _doc(spec, reversed_)}, names=(key,)
            )
        for token in rng.sample([".inf", "-.inf", ".nan", ".NaN", "1e400", "-1e400", "+.INF"], 3):
            if spec.kind == "range":
                token = f"[{token}, {mid}]"
            yield Case("nonfinite", f"{key}={token}", {"s.yaml": _doc(spec, token)}, names=(key,))
    numeric = [s for s in scenario_fields() if s.kind in ("number", "optional")]
    for spec in rng.sample(numeric, 8):
        digits = "9" * 400
        yield Case(
            "huge_int",
            f"{spec.dotted} 400 digits",
            {"s.yaml": _doc(spec, digits)},
            names=(spec.dotted,),
        )
    for spec in rng.sample(numeric, 4):
        digits = "-" + "7" * 5000
        yield Case(
            "huge_int",
            f"{spec.dotted} 5000 digits",
            {"s.yaml": _doc(spec, digits)},
            names=(spec.key,),
        )


def yaml11_cases() -> Iterator[Case]:
    """YAML 1.1 forms: read by YAML 1.2 rules (010 is 10), or refused, never silently other."""
    ok = {
        "010": 10.0,
        "+12": 12.0,
        ".5": 0.5,
        "12.": 12.0,
        "1e1": 10.0,
        "010.5": 10.5,
        '"010"': 10.0,
        "!!float 010": 10.0,
        "!!int 010": 10.0,
        "-0": 0.0,
        "0010e0": 10.0,
    }
    for token, deg in ok.items():
        yield Case(
            "yaml11",
            f"heading {token}",
            {"s.yaml": _ext(f"vehicle:\n  heading_deg: {token}\n")},
            "ok",
            probe=("vehicle.heading_rad", deg * DEG),
        )
    for token in (
        "0o12",
        "0x1A",
        "1:30",
        "1:30:00",
        "1_000",
        "0b101",
        "2001-12-14",
        "~",
        "''",
        "!!float 1:30",
        "!!int 0x1A",
        "012_3",
        "10h",
    ):
        yield Case(
            "yaml11",
            f"heading {token}",
            {"s.yaml": _ext(f"vehicle:\n  heading_deg: {token}\n")},
            names=("heading_deg",),
        )
    for token in ("yes", "no", "on", "off", "y", "n", "Yes", "!!bool yes"):
        yield Case(
            "yaml11",
            f"bool {token}",
            {"s.yaml": _ext(f"mismatch:\n  vehicle_acceleration_sensed: {token}\n")},
            names=("vehicle_acceleration_sensed",),
        )
    for token in ("True", "TRUE", "false"):
        yield Case(
            "yaml11",
            f"bool {token}",
            {"s.yaml": _ext(f"mismatch:\n  vehicle_acceleration_sensed: {token}\n")},
            "ok",
        )
    yield Case(
        "yaml11", "merge key", {"s.yaml": _ext("vehicle:\n  <<: {speed_mps: 5}\n")}, names=("<<",)
    )
    yield Case(
        "yaml11",
        "timestamp tag",
        {"s.yaml": _ext("vehicle:\n  speed_mps: !!timestamp 2001-12-14\n")},
        names=("speed_mps",),
    )


def duplicate_cases() -> Iterator[Case]:
    texts = {
        "section": (
            _ext("vehicle:\n  speed_mps: 5\nvehicle:\n  speed_mps: 6\n"),
            "vehicle",
            "line 4",
        ),
        "key": (
            _ext("vehicle:\n  speed_mps: 5\n  heading_deg: 3\n  speed_mps: 6\n"),
            "speed_mps",
            "line 5",
        ),
        "nested": (
            _ext("instrument:\n  gyro_x:\n    systematic_dph: 1\n    systematic_dph: 2\n"),
            "systematic_dph",
            "line 5",
        ),
        "leg": (
            _ext("trajectory:\n  legs:\n    - {kind: straight, duration_s: 3, kind: turn}\n"),
            "kind",
            "line 4",
        ),
        "extends": ("extends: paper\nextends: urban\n", "extends", "line 2"),
        "flow": (_ext("episode: {dt_s: 1, dt_s: 2}\n"), "dt_s", "line 2"),
        "numeric-keys": (_ext("vehicle:\n  1: a\n  1.0: b\n"), "1.0", "line 4"),
        "name": ("name: a\nextends: paper\nname: b\n", "name", "line 3"),
    }
    for name, (text, key, line) in texts.items():
        yield Case("duplicate", name, {"s.yaml": text}, names=(key, line, "duplicate key"))


def nesting_cases() -> Iterator[Case]:
    for depth in (MAX_YAML_DEPTH + 1, 1000, 20_000):
        flow = "[" * depth + "]" * depth
        yield Case(
            "deep_nesting",
            f"flow list {depth}",
            {"s.yaml": _ext(f"vehicle:\n  speed_mps: {flow}\n")},
            names=("speed_mps",),
        )
    mapping = "{a: " * 200 + "1" + "}" * 200
    yield Case(
        "deep_nesting",
        "flow mapping 200",
        {"s.yaml": _ext(f"vehicle:\n  speed_mps: {mapping}\n")},
        names=("nested deeper",),
    )
    block = "".join(" " * (2 * i) + f"k{i}:\n" for i in range(60)) + " " * 120 + "x: 1\n"
    yield Case(
        "deep_nesting",
        "block mapping 60",
        {"s.yaml": _ext("vehicle:\n  speed_mps:\n" + _indent(block, 4))},
    )
    yield Case("deep_nesting", "top level", {"s.yaml": "[" * 5000 + "]" * 5000 + "\n"})
    nested_list = "- " * 100 + "1\n"
    yield Case(
        "deep_nesting",
        "block list 100",
        {"s.yaml": _ext("gnss:\n  outages:\n" + _indent(nested_list, 4))},
        names=("outages",),
    )


def _indent(text: str, n: int) -> str:
    return "".join(" " * n + line + "\n" for line in text.splitlines())


def alias_cases() -> Iterator[Case]:
    laughs = "".join(
        f"  l{i}: &l{i} [" + ", ".join([f"*l{i - 1}"] * 9) + "]\n" for i in range(1, 10)
    )
    yield Case(
        "billion_laughs",
        "laughs as speed_mps",
        {
            "s.yaml": _ext(
                "vehicle:\n  speed_mps: &l0 [lol]\n"
                + "reward:\n"
                + laughs.replace("  l9:", "  tilt_weight:")
            )
        },
        names=("alias",),
    )
    chain = (
        "vehicle:\n  heading_deg: &a [x, x, x, x, x, x, x, x, x, x]\n"
        "  speed_mps: [*a, *a, *a, *a, *a, *a, *a, *a]\n"
    )
    yield Case(
        "billion_laughs", "alias in checked key", {"s.yaml": _ext(chain)}, names=("speed_mps",)
    )
    yield Case(
        "billion_laughs",
        "reused section",
        {"s.yaml": _ext("instrument:\n  gyro_x: &g {systematic_dph: 1}\n  gyro_z: *g\n")},
        names=("gyro_z",),
    )
    yield Case(
        "billion_laughs",
        "undefined alias",
        {"s.yaml": _ext("vehicle:\n  speed_mps: *nowhere\n")},
        names=("speed_mps",),
    )
    top = (
        "a: &a ["
        + ",".join(["x"] * 10)
        + "]\n"
        + "".join(
            f"{c}: &{c} [" + ",".join([f"*{p}"] * 10) + "]\n"
            for p, c in zip("abcdefgh", "bcdefghi", strict=True)
        )
    )
    yield Case("billion_laughs", "top-level laughs", {"s.yaml": top})


def huge_cases() -> Iterator[Case]:
    small = "[" + ", ".join(["0"] * 5000) + "]"
    yield Case(
        "huge_list",
        "5000 items as speed_mps",
        {"s.yaml": _ext(f"vehicle:\n  speed_mps: {small}\n")},
        names=("vehicle.speed_mps", "5000 items"),
    )
    yield Case(
        "huge_list",
        "5000 items as a range",
        {"s.yaml": _ext(f"randomize:\n  speed_mps: {small}\n")},
        names=("randomize.speed_mps",),
    )
    yield Case(
        "huge_list",
        "5000 items as a literal",
        {"s.yaml": _ext(f"instrument:\n  gyro_x:\n    systematic_truth: {small}\n")},
        names=("systematic_truth",),
    )
    yield Case(
        "huge_list",
        "5000 items as a bool",
        {"s.yaml": _ext(f"mismatch:\n  vehicle_acceleration_sensed: {small}\n")},
        names=("vehicle_acceleration_sensed",),
    )
    big = "[" + ",".join(["0"] * 30_000) + "]"
    yield Case(
        "huge_list",
        "30000 items",
        {"s.yaml": _ext(f"vehicle:\n  speed_mps: {big}\n")},
        names=("speed_mps",),
    )
    yield Case(
        "huge_list",
        "40 MB list",
        {"s.yaml": _ext("vehicle:\n  speed_mps: [" + "0," * 20_000_000 + "0]\n")},
    )
    legs = "".join("    - {kind: straight, duration_s: 1}\n" for _ in range(3000))
    yield Case("huge_list", "3000 legs", {"s.yaml": _ext("trajectory:\n  legs:\n" + legs)})
    legs = "".join("    - {kind: straight, duration_s: 1}\n" for _ in range(1200))
    yield Case("huge_list", "1200 legs", {"s.yaml": _ext("trajectory:\n  legs:\n" + legs)}, "any")
    yield Case(
        "huge_list",
        "60 KB string",
        {"s.yaml": _ext("vehicle:\n  speed_mps: " + "x" * 60_000 + "\n")},
        names=("speed_mps",),
    )
    yield Case("huge_list", "60 KB key", {"s.yaml": _ext("vehicle:\n  " + "k" * 60_000 + ": 1\n")})
    outages = "".join(f"    - {{start_s: {i}, duration_s: 0.5}}\n" for i in range(2000))
    yield Case(
        "huge_list", "2000 outages", {"s.yaml": _ext("gnss:\n  outages:\n" + outages)}, "any"
    )


def encoding_cases(rng: random.Random) -> Iterator[Case]:
    text = PAPER.read_text()
    blobs: dict[str, bytes] = {
        "binary": bytes(rng.randrange(256) for _ in range(2048)),
        "utf16-le-bom": text.encode("utf-16"),
        "utf16-be-bom": b"\xfe\xff" + text.encode("utf-16-be"),
        "utf16-no-bom": text.encode("utf-16-le"),
        "utf32": text.encode("utf-32"),
        "invalid-byte": text.encode()[:300] + b"\xff" + text.encode()[300:],
        "overlong": b"vehicle:\n  speed_mps: \xc0\xaf\n",
        "surrogate": b"extends: paper\n# \xed\xa0\x80\n",
        "latin1": "extends: paper\n# caf\u00e9\n".encode("latin-1"),
        "nul": b"extends: paper\nvehicle:\n  speed_mps: 5\x00\n",
        "bell": b"extends: paper\nvehicle:\n  speed_mps: \x07\n",
        "gzip": b"\x1f\x8b\x08\x00" + bytes(rng.randrange(256) for _ in range(500)),
    }
    for name, blob in blobs.items():
        yield Case("encoding", name, {"s.yaml": blob})
    yield Case("encoding", "utf8-bom", {"s.yaml": b"\xef\xbb\xbf" + b"extends: paper\n"}, "ok")
    yield Case("encoding", "empty file", {"s.yaml": b""}, names=("instrument",))
    yield Case("encoding", "only comments", {"s.yaml": b"# nothing\n"}, names=("instrument",))


def size_cases() -> Iterator[Case]:
    yield Case(
        "oversize",
        "70 KB of comments",
        {"s.yaml": _ext("#" + "x" * 70_000 + "\n")},
        names=("larger than",),
    )
    yield Case(
        "oversize",
        "10 MB",
        {"s.yaml": _ext("vehicle:\n  speed_mps: 5\n" + "#" * 10_000_000 + "\n")},
        names=("larger than",),
    )
    pad = MAX_YAML_BYTES - len(_ext("")) - 2
    yield Case("oversize", "exactly the cap", {"s.yaml": _ext("#" + "x" * pad + "\n")}, "ok")
    yield Case(
        "oversize",
        "one byte over",
        {"s.yaml": _ext("#" + "x" * (pad + 1) + "\n")},
        names=("larger than",),
    )
    pad = "#" + "x" * (MAX_YAML_BYTES - 100) + "\n"
    files = {
        "s.yaml": "extends: b.yaml\n" + pad,
        "b.yaml": "extends: c.yaml\n" + pad,
        "c.yaml": "extends: paper\n" + pad,
    }
    yield Case("oversize", "chain over the budget", files, names=("c.yaml", "left"))
    yield Case("oversize", "blank lines", {"s.yaml": _ext("\n" * (MAX_YAML_BYTES - 40))}, "ok")
    yield Case(
        "oversize",
        "many small keys",
        {"s.yaml": _ext("".join(f"k{i}: 1\n" for i in range(MAX_YAML_NODES)))},
    )
    many = "vehicle: {speed_mps: [" + ",".join(["0"] * (MAX_YAML_NODES - 10)) + "]}\n"
    yield Case(
        "oversize",
        "nodes over the chain budget",
        {
            "s.yaml": "extends: b.yaml\n" + many,
            "b.yaml": "extends: c.yaml\n" + many,
            "c.yaml": "extends: paper\n" + many,
        },
        names=("c.yaml",),
    )


def extends_cases() -> Iterator[Case]:
    def chain(n: int) -> dict[str, str | bytes]:
        files: dict[str, str | bytes] = {"s.yaml": "extends: c1.yaml\n"}
        for i in range(1, n):
            files[f"c{i}.yaml"] = f"extends: c{i + 1}.yaml\n"
        files[f"c{n}.yaml"] = "extends: paper\n"
        return files

    yield Case("extends_chain", "10 bases", chain(10), "ok")
    yield Case(
        "extends_chain", f"{MAX_EXTENDS_DEPTH - 1} bases", chain(MAX_EXTENDS_DEPTH - 1), "ok"
    )
    yield Case(
        "extends_chain",
        f"{MAX_EXTENDS_DEPTH + 8} bases",
        chain(MAX_EXTENDS_DEPTH + 8),
        names=("extends",),
    )
    yield Case("extends_chain", "1200 bases", chain(1200), names=("extends",))
    yield Case("extends_chain", "self", {"s.yaml": "extends: s.yaml\n"}, names=("circular",))
    yield Case(
        "extends_chain",
        "cycle of 2",
        {"s.yaml": "extends: a.yaml\n", "a.yaml": "extends: s.yaml\n"},
        names=("circular",),
    )
    yield Case(
        "extends_chain",
        "cycle of 3",
        {"s.yaml": "extends: a\n", "a.yaml": "extends: b\n", "b.yaml": "extends: a.yaml\n"},
        names=("circular",),
    )
    yield Case(
        "extends_chain", "missing", {"s.yaml": "extends: nowhere.yaml\n"}, names=("nowhere",)
    )
    for token in ("[paper]", "3", "{a: b}", "''", "true", '"a\\0b"', '"a\\tb"', "x" * 2000):
        yield Case(
            "extends_chain",
            f"extends {token[:20]}",
            {"s.yaml": f"extends: {token}\n"},
            names=("extends",),
        )
    yield Case(
        "extends_chain",
        "directory",
        {"s.yaml": "extends: d\n", "d/x.yaml": "extends: paper\n"},
        names=("extends",),
    )
    yield Case(
        "extends_chain",
        "not yaml",
        {"s.yaml": "extends: b.txt\n", "b.txt": "extends: paper\n"},
        names=("not a .yaml",),
    )
    yield Case(
        "extends_chain",
        "parent folder",
        {"sub/s.yaml": "extends: ../b.yaml\n", "b.yaml": "extends: paper\n"},
        "ok",
        entry="sub/s.yaml",
    )
    # relative to the file, never the current directory
    yield Case(
        "extends_chain",
        "only in cwd",
        {"s.yaml": "extends: b.yaml\n", "cwd/b.yaml": "extends: paper\n"},
        names=("b.yaml",),
        cwd="cwd",
    )
    yield Case(
        "extends_chain",
        "beside and in cwd",
        {
            "s.yaml": "extends: b.yaml\n",
            "b.yaml": "extends: paper\nvehicle:\n  speed_mps: 7\n",
            "cwd/b.yaml": "extends: paper\nvehicle:\n  speed_mps: 9\n",
        },
        "ok",
        probe=("vehicle.speed_mps", 7.0),
        cwd="cwd",
    )
    yield Case(
        "extends_chain",
        "base malformed",
        {"s.yaml": "extends: b.yaml\n", "b.yaml": "vehicle: [1, 2\n"},
        names=("b.yaml",),
    )
    yield Case(
        "extends_chain",
        "base list",
        {"s.yaml": "extends: b.yaml\n", "b.yaml": "- 1\n"},
        names=("b.yaml",),
    )


def secret_cases() -> Iterator[Case]:
    tails = (
        "",
        "\n  bad: [\n",
        "\n: x\n",
        "\nvehicle: {speed_mps: 5}\n",
        "\n\tkey: 1\n",
        "\n0,1,2\n400,1,2\n",
    )
    for i, line in enumerate(SECRET_LINES):
        tail = tails[i % len(tails)]
        content = line + tail
        for target, text in (
            ("b.yaml", "extends: b.yaml\n"),
            ("b.txt", "extends: b.txt\n"),
            ("b", "extends: b\n"),
            ("t.csv", _ext("trajectory:\n  csv: t.csv\n")),
            ("t.txt", _ext("trajectory:\n  csv: t.txt\n")),
        ):
            yield Case(
                "secret",
                f"{target} <- {line[:16]}",
                {"s.yaml": text, target: content},
                "any" if target == "b" else "error",
                secret=True,
                file=("s.yaml", target),
            )
    for real in (Path("/etc/passwd"), Path("/etc/hostname"), Path("/proc/self/environ")):
        if not real.is_file():
            continue
        try:
            lines = tuple(x for x in real.read_text(errors="replace").splitlines() if len(x) > 6)
        except OSError:
            continue
        lines = tuple(s for line in lines for s in line.split("\x00") if len(s) > 6)
        for key, text in (
            ("extends", f"extends: {real}\n"),
            ("csv", _ext(f"trajectory:\n  csv: {real}\n")),
        ):
            yield Case(
                "secret", f"{key} {real}", {"s.yaml": text}, secret=True, extra_secret_lines=lines
            )


def name_cases() -> Iterator[Case]:
    for token in (
        "../../x",
        "a/b",
        '"a\\\\b"',
        "..",
        "''",
        '" x"',
        '"x "',
        '"a\\0b"',
        '"\\t"',
        "a" * 200,
        "12",
        "[a]",
        "{a: b}",
        "~",
        "a..b",
        '"/abs"',
    ):
        yield Case(
            "bad_name",
            f"name {token[:20]}",
            {"s.yaml": f"name: {token}\nextends: paper\n"},
            names=("name",),
        )
    yield Case("bad_name", "a good name", {"s.yaml": "name: my-run_2.b\nextends: paper\n"}, "ok")
    yield Case(
        "bad_name",
        "description too long",
        {"s.yaml": f"description: {'d' * 11_000}\nextends: paper\n"},
        names=("description",),
    )
    yield Case(
        "bad_name",
        "description list",
        {"s.yaml": "description: [a]\nextends: paper\n"},
        names=("description",),
    )


def unknown_key_cases() -> Iterator[Case]:
    sections = sorted({s.section for s in scenario_fields()})
    for section in [(), *sections]:
        where = ".".join(section) if section else ""
        for key, names in (
            ("bogus_key", ("bogus_key",)),
            ("k" * 500, ("k" * 20,)),
            ("1", (where,) if where else ("not a string",)),
            ("~", (where,) if where else ("not a string",)),
            ("true", ("not a string",)),
        ):
            text = (
                emit(tree_with(FieldSpec(section, key, "number"), "1"))
                if section
                else f"{key}: 1\n"
            )
            yield Case(
                "unknown_key", f"{where or 'top'}.{key[:12]}", {"s.yaml": _ext(text)}, names=names
            )


def csv_cases(rng: random.Random) -> Iterator[Case]:
    scenario = _ext("trajectory:\n  csv: t.csv\n")
    good = "time_s,heading_deg,speed_mps\n0,10,20\n150,20,20\n300,30,20\n"
    tables: dict[str, tuple[str | bytes, str, tuple[str, ...]]] = {
        "binary": (bytes(rng.randrange(256) for _ in range(1024)), "error", ()),
        "utf16": (good.encode("utf-16"), "error", ()),
        "nul": (good.replace("150", "15\x000"), "error", ()),
        "huge field": ("time_s,heading_deg,speed_mps\n0,1," + "9" * 200_000 + "\n", "error", ()),
        "over 1 MiB": (good + "#" * MAX_CSV_BYTES, "error", ("larger than",)),
        "too many rows": (
            "time_s,heading_deg,speed_mps\n" + "0,0,0\n" * 100_002,
            "error",
            ("rows",),
        ),
        "inf": (good.replace("20\n150", "inf\n150"), "error", ("speed_mps",)),
        "nan": (good.replace("0,10", "0,nan"), "error", ("heading_deg",)),
        "1e400": (good.replace("0,10", "0,1e400"), "error", ("heading_deg",)),
        "underscore": (good.replace("150,", "1_50,"), "error", ("time_s",)),
        "heading jump": (
            "time_s,heading_deg,speed_mps\n0,0,20\n0.001,90,20\n300,90,20\n",
            "error",
            ("heading_deg",),
        ),
        "speed jump": (
            "time_s,heading_deg,speed_mps\n0,0,0\n0.01,0,300\n300,0,300\n",
            "error",
            ("speed_mps",),
        ),
        "speed too high": (
            "time_s,heading_deg,speed_mps\n0,0,301\n300,0,301\n",
            "error",
            ("speed_mps",),
        ),
        "time too late": ("time_s,heading_deg,speed_mps\n0,0,1\n2e6,0,1\n", "error", ("time_s",)),
        "heading too big": (
            "time_s,heading_deg,speed_mps\n0,1e9,1\n300,1e9,1\n",
            "error",
            ("heading_deg",),
        ),
        "latitude pole": (
            "time_s,heading_deg,speed_mps,latitude_deg\n0,0,1,89\n300,0,1,0\n",
            "error",
            ("latitude_deg",),
        ),
        "quoted newline": ('time_s,heading_deg,speed_mps\n0,"1\n2",3\n300,1,2\n', "error", ()),
        "header only": ("time_s,heading_deg,speed_mps\n", "error", ()),
        "good": (good, "ok", ()),
    }
    for name, (content, expect, names) in tables.items():
        files = ("t.csv",) if expect == "error" else ()
        yield Case("csv", name, {"s.yaml": scenario, "t.csv": content}, expect, names, files)
    yield Case("csv", "missing", {"s.yaml": scenario}, names=("trajectory.csv",))
    yield Case("csv", "directory", {"s.yaml": scenario, "t.csv/x": "0"}, names=("t.csv",))
    yield Case(
        "csv", "only in cwd", {"s.yaml": scenario, "cwd/t.csv": good}, names=("t.csv",), cwd="cwd"
    )
    yield Case(
        "csv",
        "beside and in cwd",
        {"s.yaml": scenario, "t.csv": good, "cwd/t.csv": "x\n"},
        "ok",
        cwd="cwd",
    )
    yield Case(
        "csv", "sub folder", {"sub/s.yaml": scenario, "sub/t.csv": good}, "ok", entry="sub/s.yaml"
    )
    yield Case(
        "csv",
        "from a base",
        {"s.yaml": "extends: sub/b.yaml\n", "sub/b.yaml": scenario, "sub/t.csv": good},
        "ok",
    )
    for token in ('"a\\0b.csv"', "x" * 2000, "[t.csv]"):
        yield Case(
            "csv",
            f"csv {token[:12]}",
            {"s.yaml": _ext(f"trajectory:\n  csv: {token}\n")},
            names=("csv",),
        )


def episode_cases() -> Iterator[Case]:
    cases = {
        "dt 1000": (_ext("episode:\n  dt_s: 1000\n"), ("episode.dt_s",)),
        "duration 1e6": (
            _ext("episode:\n  duration_s: 1e6\n"),
            ("episode.duration_s", "episode.dt_s"),
        ),
        "duration 5": (_ext("episode:\n  duration_s: 5\n"), ("episode.duration_s", "steps")),
        "1e6 steps": (
            _ext("episode:\n  dt_s: 0.001\n  duration_s: 1000\n"),
            ("episode.duration_s",),
        ),
        "memory": (
            _ext(
                "mismatch:\n  drift_factor: 2\ntrajectory:\n  legs:\n"
                "    - {kind: straight, duration_s: 1}\nepisode:\n  duration_s: 60000\n"
            ),
            ("episode.duration_s", "MiB"),
        ),
        "mu h": (
            _ext(
                "instrument:\n  gyro_z:\n    random_mu_per_s: 1\n"
                "episode:\n  dt_s: 15\n  duration_s: 1500\n"
            ),
            ("random_mu_per_s", "dt_s"),
        ),
        "pole by legs": (
            _ext(
                "vehicle:\n  heading_deg: 0\n  latitude_deg: 80\n  speed_mps: 300\n"
                "trajectory:\n  legs:\n    - {kind: straight, duration_s: 10}\n"
                "episode:\n  dt_s: 10\n  duration_s: 5000\n"
            ),
            ("trajectory.legs", "latitude"),
        ),
        "leg acceleration": (
            _ext("trajectory:\n  legs:\n    - {kind: speed, duration_s: 0.001, speed_mps: 300}\n"),
            ("legs[0]", "m/s"),
        ),
        "leg turn tiny": (
            _ext(
                "trajectory:\n  legs:\n    - {kind: turn, duration_s: 3, turn_rate_dps: 1e-300}\n"
            ),
            ("legs[0]", "turn_rate_dps"),
        ),
        "gate 2.5": (
            _ext("filter:\n  gate_probability: 0.9\n  gate_max_consecutive: 2.5\n"),
            ("gate_max_consecutive",),
        ),
    }
    for name, (text, names) in cases.items():
        yield Case("episode", name, {"s.yaml": text}, names=names)


def tag_cases() -> Iterator[Case]:
    tokens = (
        "!!python/object/apply:os.system [echo hi]",
        "!!python/name:os.system",
        "!!binary aGVsbG8=",
        "!!set {a, b}",
        "!!omap [a: 1]",
        "!foo 3",
        "!!timestamp 2001-12-14",
        "!<tag:x> 1",
    )
    for token in tokens:
        yield Case(
            "tags",
            token[:20],
            {"s.yaml": _ext(f"vehicle:\n  speed_mps: {token}\n")},
            names=("speed_mps",),
        )
    yield Case(
        "tags",
        "!!str number",
        {"s.yaml": _ext("vehicle:\n  speed_mps: !!str 5\n")},
        "ok",
        probe=("vehicle.speed_mps", 5.0),
    )
    yield Case("tags", "two documents", {"s.yaml": _ext("---\nvehicle: {}\n")})
    yield Case(
        "tags",
        "YAML 1.1 directive",
        {"s.yaml": "%YAML 1.1\n---\nextends: paper\nvehicle:\n  heading_deg: 010\n"},
        "ok",
        probe=("vehicle.heading_rad", 10 * DEG),
    )
    yield Case(
        "tags",
        "tag directive",
        {"s.yaml": "%TAG !e! tag:example.com,2000:\n---\nextends: paper\nvehicle: !e!x {}\n"},
        names=("vehicle",),
    )


def mutation_cases(rng: random.Random, n: int = 40) -> Iterator[Case]:
    sources = sorted(PAPER.parent.glob("*.yaml"))
    chars = list(":[]{}-&*!%\t'\"\\#\n |>?@`0e.,~")
    for i in range(n):
        src = rng.choice(sources)
        text = src.read_text()
        for _ in range(rng.randint(1, 3)):
            op = rng.choice(("delete", "insert", "duplicate", "swap", "indent"))
            lines = text.splitlines(keepends=True)
            pos = rng.randrange(max(len(text), 1))
            if op == "delete":
                text = text[:pos] + text[pos + 1 :]
            elif op == "insert":
                text = text[:pos] + rng.choice(chars) + text[pos:]
            elif op == "duplicate" and lines:
                j = rng.randrange(len(lines))
                lines.insert(j, lines[j])
                text = "".join(lines)
            elif op == "swap" and len(lines) > 1:
                a, b = rng.sample(range(len(lines)), 2)
                lines[a], lines[b] = lines[b], lines[a]
                text = "".join(lines)
            elif lines:
                j = rng.randrange(len(lines))
                lines[j] = " " * rng.choice((1, 2, 3, 5)) + lines[j]
                text = "".join(lines)
        yield Case("mutation", f"{src.stem} #{i}", {"s.yaml": text}, "any")


def all_cases(seed: int = SEED) -> list[Case]:
    """Every case, generated from ``seed``."""
    rng = random.Random(seed)
    makers: list[Callable[[], Iterator[Case]]] = [
        lambda: field_cases(rng),
        yaml11_cases,
        duplicate_cases,
        nesting_cases,
        alias_cases,
        huge_cases,
        lambda: encoding_cases(rng),
        size_cases,
        extends_cases,
        secret_cases,
        name_cases,
        unknown_key_cases,
        lambda: csv_cases(rng),
        episode_cases,
        tag_cases,
        lambda: mutation_cases(rng),
    ]
    return [case for make in makers for case in make()]


# ------------------------------------------------------------------------------- running


def _status(field_name: str) -> int | None:
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith(field_name + ":"):
                return int(line.split()[1]) * 1024
    except OSError:
        return None
    return None


def _attr(obj: Any, dotted: str) -> float:
    for part in dotted.split("."):
        obj = getattr(obj, part)
    return float(obj)


def _env_check(scenario: Any, steps: int = 12) -> str:
    # v1's observations (the limit columns too), or the weave env's where the scenario weaves
    from dg_env.envs.vector import DirectionalGyroVectorEnv
    from dg_env.envs.weave import WeaveVectorEnv

    env: Any
    if scenario.weave.is_set:
        env = WeaveVectorEnv(num_envs=2, scenario=scenario)
    else:
        env = DirectionalGyroVectorEnv(num_envs=2, scenario=scenario, observe_limits=True)
    space = env.single_observation_space
    obs, _ = env.reset(seed=0)
    corners = [np.full(env.action_space.shape, s, np.float32) for s in (-1.0, 1.0)]
    for k in range(steps):
        if not (np.all(np.isfinite(obs)) and all(space.contains(o) for o in obs)):
            return f"observation outside the Box at step {k}"
        obs, reward, *_ = env.step(corners[k % 2])
        if not np.all(np.isfinite(reward)):
            return f"reward not finite at step {k}"
    env.close()
    return "ok"


def _child(case: Case, root: Path, out: int) -> None:
    # in the forked child: limits, the load, the report; never returns
    code = 0
    try:
        vm = _status("VmSize") or 0
        soft = vm + MEMORY_LIMIT_BYTES
        resource.setrlimit(resource.RLIMIT_AS, (soft, resource.getrlimit(resource.RLIMIT_AS)[1]))
        if case.cwd is not None:
            os.chdir(root / case.cwd)
        try:
            Path("/proc/self/clear_refs").write_text("5")  # reset the peak RSS to the current
        except OSError:
            pass
        rss0 = _status("VmRSS")
        report: dict[str, Any] = {}
        start = time.perf_counter()
        try:
            scenario = load_scenario(str(root / case.entry))
            report["outcome"] = "ok"
        except ScenarioError as exc:
            report.update(outcome="error", message=str(exc))
            scenario = None
        except BaseException:  # everything else is a raw traceback: the finding
            report.update(outcome="raw", message=traceback.format_exc()[-3000:])
            scenario = None
        report["load_s"] = time.perf_counter() - start
        peak = _status("VmHWM")
        report["peak_bytes"] = None if peak is None or rss0 is None else max(peak - rss0, 0)
        os.write(out, (json.dumps(report) + "\n").encode())
        if scenario is not None:
            env = {"probe": _attr(scenario, case.probe[0]) if case.probe else None}
            try:
                env["env"] = _env_check(scenario, case.steps)
            except BaseException:
                env["env"] = "raw: " + traceback.format_exc()[-2000:]
            os.write(out, (json.dumps(env) + "\n").encode())
    except BaseException:
        code = 1
    finally:
        os._exit(code)


def _read_line(fd: int, buf: bytearray, deadline: float) -> str | None:
    while b"\n" not in buf:
        left = deadline - time.monotonic()
        if left <= 0:
            return None
        ready, _, _ = select.select([fd], [], [], left)
        if ready:
            chunk = os.read(fd, 65536)
            if not chunk:
                return None
            buf += chunk
    line, _, rest = bytes(buf).partition(b"\n")
    buf[:] = rest
    return line.decode()


def run_case(case: Case, root: Path) -> Result:
    """Load ``case`` (written under ``root``) in a forked child, within the limits."""
    for rel, content in case.files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(content.encode() if isinstance(content, str) else content)
    if case.cwd is not None:
        (root / case.cwd).mkdir(parents=True, exist_ok=True)
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:
        os.close(r)
        _child(case, root, w)
    os.close(w)
    buf = bytearray()
    try:
        line = _read_line(r, buf, time.monotonic() + TIME_LIMIT_S + 1.0)
        if line is None:
            return Result("hang")
        head = json.loads(line)
        result = Result(
            head["outcome"], head.get("message", ""), head["load_s"], head["peak_bytes"]
        )
        if result.outcome == "ok":
            line = _read_line(r, buf, time.monotonic() + ENV_TIME_LIMIT_S)
            tail = json.loads(line) if line else {"env": "env check did not finish"}
            result.env, result.probe = tail.get("env", ""), tail.get("probe")
        return result
    finally:
        os.close(r)
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        os.waitpid(pid, 0)


def check(case: Case, result: Result, root: Path) -> list[str]:
    """What is wrong with ``result`` for ``case`` (empty: nothing)."""
    bad: list[str] = []
    if result.outcome in ("raw", "hang"):
        return [f"{result.outcome}: {result.message[-600:]}"]
    if result.load_s > TIME_LIMIT_S:
        bad.append(f"load took {result.load_s:.2f} s")
    if case.expect == "error" and result.outcome != "error":
        bad.append("loaded, expected a ScenarioError")
    if case.expect == "ok" and result.outcome != "ok":
        bad.append(f"expected to load: {result.message}")
    if result.outcome == "ok":
        if result.env != "ok":
            bad.append(f"env: {result.env}")
        if case.probe is not None and not (
            result.probe is not None
            and abs(result.probe - case.probe[1]) <= 1e-12 * max(1.0, abs(case.probe[1]))
        ):
            bad.append(f"{case.probe[0]} = {result.probe}, expected {case.probe[1]}")
        return bad
    msg = result.message
    named = [str(root / f) for f in case.file or (case.entry,)]
    if not any(n in msg for n in named):
        bad.append(f"message does not name {named[0]}")
    for text in case.names:
        if text not in msg:
            bad.append(f"message does not contain {text!r}")
    if len(msg) > MAX_MESSAGE_CHARS:
        bad.append(f"message of {len(msg)} characters")
    secrets = [*SECRET_TOKENS, *(line for line in SECRET_LINES), *case.extra_secret_lines]
    leaked = [s for s in secrets if s in msg]
    if leaked:
        bad.append(f"message quotes {leaked[0][:40]!r}")
    if "Traceback" in msg:
        bad.append("message holds a traceback")
    return bad


CASES = all_cases()
"""Every case, generated at collection from :data:`SEED` (the same cases on every worker)."""
FAST_PER_CLASS = 3
"""Cases of each class outside the ``slow`` marker: the first ones, a deterministic sample."""


def _params(cases: list[Case]) -> list[Any]:
    """One parameter per case, ``<class>-<index in its class>``; all but the first
    :data:`FAST_PER_CLASS` of each class marked ``slow``."""
    seen: Counter[str] = Counter()
    params = []
    for case in cases:
        k = seen[case.cls]
        seen[case.cls] += 1
        marks = [pytest.mark.slow] if k >= FAST_PER_CLASS else []
        params.append(pytest.param(len(params), case, id=f"{case.cls}-{k}", marks=marks))
    return params


@pytest.fixture(scope="module")
def cases() -> list[Case]:
    return CASES


def test_there_are_enough_cases_of_every_class(cases: list[Case]) -> None:
    counts = Counter(c.cls for c in cases)
    assert len(cases) >= MIN_CASES, counts
    expected = {
        "wrong_type",
        "out_of_range",
        "nonfinite",
        "huge_int",
        "yaml11",
        "duplicate",
        "deep_nesting",
        "billion_laughs",
        "huge_list",
        "encoding",
        "oversize",
        "extends_chain",
        "secret",
        "bad_name",
        "unknown_key",
        "csv",
        "episode",
        "tags",
        "mutation",
    }
    assert set(counts) == expected and min(counts.values()) >= 3, counts
    # generated from the seed: the same cases every run
    assert [c.name for c in all_cases()] == [c.name for c in cases]


@pytest.fixture(scope="module")
def case_dir() -> Iterator[Path]:
    """The folder of this module's cases (one subfolder each), and at its teardown the summary
    of the cases this process ran (printed: run with ``-s``; written as JSON to
    ``$DG_FUZZ_REPORT`` where set, with the pytest-xdist worker's name before the suffix)."""
    with tempfile.TemporaryDirectory(prefix="dgfz") as tmp:
        yield Path(os.path.realpath(tmp))
    if STATS:
        _print_summary(STATS)
    report = os.environ.get("DG_FUZZ_REPORT")
    if report:
        path = Path(report)
        worker = os.environ.get("PYTEST_XDIST_WORKER")
        if worker:
            path = path.with_name(f"{path.stem}-{worker}{path.suffix}")
        path.write_text(json.dumps({"stats": STATS, "problems": PROBLEMS}, indent=1))


STATS: dict[str, dict[str, Any]] = {}
"""Per class: the cases run in this process, their outcomes, the longest load and the largest
peak."""
PROBLEMS: list[str] = []


class CaseServer:
    """:func:`run_case` in a lean interpreter (this module and ``dg_env``, not the torch, SB3
    and Ray a pytest worker has imported by then), so that each case forks a process of about
    200 MB instead of the worker's 1 GB (fork and exit: about 20 ms against 80 ms here). The
    case, its limits and its checks are the same; the server regenerates the cases from the
    seed and answers each request (a case's index and repr) with its :class:`Result`; a case
    that differs there (the few that copy a file of this process, ``/proc/self/environ``) runs
    here, as before."""

    def __init__(self) -> None:
        here = Path(__file__).resolve().parent
        code = f"import sys; sys.path[:0] = {[str(here.parent), str(here)]!r}\n"
        code += "import test_fuzz_scenarios as m; m.serve()"
        env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
        self.proc = subprocess.Popen(
            [sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env
        )
        assert self.proc.stdout is not None
        if self.proc.stdout.readline().strip() != b"ready":
            raise RuntimeError("the fuzz case server did not start")

    def run(self, index: int, case: Case, root: Path) -> Result:
        assert self.proc.stdin is not None and self.proc.stdout is not None
        request = {"index": index, "case": repr(case), "root": str(root)}
        self.proc.stdin.write((json.dumps(request) + "\n").encode())
        self.proc.stdin.flush()
        answer = json.loads(self.proc.stdout.readline())  # the server keeps each case's limits
        if "error" in answer:  # a case generated from this process's own state (its environ)
            return run_case(case, root)
        return Result(**answer)

    def close(self) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.close()
        self.proc.wait(timeout=30)


def serve() -> None:
    """The loop of :class:`CaseServer`'s interpreter (stdin: requests; stdout: results)."""
    assert _env_check(load_scenario("paper")) == "ok"  # the kernels loaded before the forks
    out = sys.stdout
    print("ready", file=out, flush=True)
    for line in sys.stdin:
        request = json.loads(line)
        case = CASES[request["index"]]
        if repr(case) != request["case"]:  # generated from other code than the worker's
            answer: dict[str, Any] = {"error": f"case {request['index']} is not the worker's"}
        else:
            answer = dataclasses.asdict(run_case(case, Path(request["root"])))
        print(json.dumps(answer), file=out, flush=True)


@pytest.fixture(scope="module")
def case_server() -> Iterator[CaseServer]:
    server = CaseServer()
    yield server
    server.close()


@pytest.mark.parametrize(("index", "case"), _params(CASES))
def test_the_case_ends_in_a_scenario_error_within_the_limits(
    index: int, case: Case, case_dir: Path, case_server: CaseServer
) -> None:
    root = case_dir / f"c{index}"
    root.mkdir()
    result = case_server.run(index, case, root)
    bad = check(case, result, root)
    s = STATS.setdefault(
        case.cls, {"cases": 0, "raw": 0, "hang": 0, "ok": 0, "max_s": 0.0, "max_mb": 0.0}
    )
    s["cases"] += 1
    s["raw"] += result.outcome == "raw"
    s["hang"] += result.outcome == "hang"
    s["ok"] += result.outcome == "ok"
    s["max_s"] = max(s["max_s"], result.load_s)
    s["max_mb"] = max(s["max_mb"], (result.peak_bytes or 0) / 2**20)
    problems = [f"[{case.cls}] {case.name!r}: {b}" for b in bad]
    PROBLEMS.extend(problems)
    assert not problems, "\n".join(problems)


def _print_summary(stats: dict[str, dict[str, Any]]) -> None:
    head = ("class", "cases", "loaded", "raw", "hang", "max s", "max MiB")
    print("\n{:16} {:>5} {:>6} {:>4} {:>4} {:>7} {:>8}".format(*head))
    for cls, s in stats.items():
        row = (cls, s["cases"], s["ok"], s["raw"], s["hang"], s["max_s"], s["max_mb"])
        print("{:16} {:5d} {:6d} {:4d} {:4d} {:7.3f} {:8.1f}".format(*row))
    total = sum(s["cases"] for s in stats.values())
    limit = f"{TIME_LIMIT_S} s and {MEMORY_LIMIT_BYTES / 2**20:.0f} MiB"
    print(f"{'total':16} {total:5d}, limits {limit} a case")
