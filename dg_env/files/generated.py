"""The one format of the generated files: small, and the same bytes for the same numbers.

Every JSON file the project generates (the tables and records of ``docs/``, a run folder's
``evaluation.json`` and ``learning_curve.json``, a shipped agent's ``agent.json``, the
reference-cost table) is written by :func:`write_json`; :func:`dumps_generated` is its text.
The rule:

- a float in a series (an element of a list: a curve, a history, a per-episode array) is
  rounded to :data:`SIGNIFICANT_DIGITS` (6) significant digits, written as Python's shortest
  repr of the rounded value (``float(f"{x:.6g}")``: 8.902176908016077 is written 8.90218, and
  a value of at most 6 significant digits, 0.0003 or 22.5, stays as it is);
- every other float (a mapping's value: the figures the pages print, to up to 8 significant
  digits, the gains and costs the code reads back) is kept exact, as Python's ``json`` writes
  it: rounding a printed figure at any fixed number of digits could move the digit a page
  prints (226.8454 is printed 226.85, its 6-digit 226.845 would print 226.84);
- integers (seeds, counts), booleans, strings and ``null`` are untouched, NaN and infinities
  written as Python's ``json`` writes them;
- no indentation and no spaces (separators ``,`` and ``:``), ASCII (anything else escaped);
- keys in the order the code built them, never sorted (that order is fixed by the code, and
  the pages rendered from a file list its scenarios and agents in it);
- one line, ending in a newline, written atomically (:mod:`dg_env.files.atomic`).

The rounding is idempotent, so rewriting a generated file with this writer leaves its bytes as
they are. A page's per-step curves are thinned (:func:`thin_curves`), and a model zip shipped
with the package is written byte-stable (:func:`normalized_zip`).

Examples
--------
>>> dumps_generated({"seed": 3_000_000, "cost": 226.84543831073998, "rms": [0.0003, 1 / 3]})
'{"seed":3000000,"cost":226.84543831073998,"rms":[0.0003,0.333333]}\\n'
"""

from __future__ import annotations

import io
import json
import zipfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from dg_env.files.atomic import atomic_write_bytes, atomic_write_text

SIGNIFICANT_DIGITS = 6
"""Significant digits a generated file keeps of each float of a series."""


def rounded(obj: Any, digits: int | None = SIGNIFICANT_DIGITS, in_series: bool = False) -> Any:
    """``obj`` with every float of a series (an element of a list or tuple) rounded to
    ``digits`` significant digits (``None``: none rounded), every other float as is; mappings
    keep their keys and order, tuples become lists (as in JSON)."""
    if isinstance(obj, float):
        return float(f"{obj:.{digits}g}") if in_series and digits is not None else obj
    if isinstance(obj, Mapping):
        return {k: rounded(v, digits) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [rounded(v, digits, in_series=True) for v in obj]
    return obj


def dumps_generated(obj: Any) -> str:
    """The text of a generated JSON file holding ``obj`` (the module's rule)."""
    return json.dumps(rounded(obj), separators=(",", ":")) + "\n"


def stored(obj: Any) -> Any:
    """What reading back the generated file of ``obj`` gives (floats rounded, tuples as lists,
    keys as strings): render pages and figures from this, and they are the ones the file's
    own numbers render."""
    return json.loads(dumps_generated(obj))


def write_json(path: Path, obj: Any) -> Path:
    """Write ``obj`` to ``path`` as a generated JSON file (atomically); returns ``path``."""
    atomic_write_text(path, dumps_generated(obj))
    return path


# ------------------------------------------------------------------------ per-step curves

CURVE_DENSE_STEPS = 10
"""A thinned curve keeps every one of its first steps up to this one (the fast transient)."""
CURVE_POINTS = 60
"""Beyond them, every ``ceil(n / CURVE_POINTS)``-th step of an ``n``-step curve."""


def curve_indices(t_s: Sequence[float]) -> list[int]:
    """The points a thinned curve keeps of one sampled at ``t_s`` = dt, 2 dt, …, n dt: steps
    1 to :data:`CURVE_DENSE_STEPS`, then every ``ceil(n / CURVE_POINTS)``-th step, and the last
    point (68 of a 300-step episode's 300). Thinning a thinned curve keeps it whole.

    >>> len(curve_indices([float(k) for k in range(1, 301)]))
    68
    """
    if not t_s or not t_s[0] > 0:
        return list(range(len(t_s)))
    dt = t_s[0]
    stride = max(1, -(-round(t_s[-1] / dt) // CURVE_POINTS))
    last = len(t_s) - 1
    return [
        i
        for i, t in enumerate(t_s)
        if round(t / dt) <= CURVE_DENSE_STEPS or round(t / dt) % stride == 0 or i == last
    ]


def thin_curve(curve: Mapping[str, Any]) -> dict[str, Any]:
    """``curve`` (equal-length series, one of them ``t_s``) at :func:`curve_indices` only."""
    keep = curve_indices(curve["t_s"])
    return {k: [v[i] for i in keep] if isinstance(v, list) else v for k, v in curve.items()}


def thin_curves(results: Mapping[str, Any]) -> dict[str, Any]:
    """An evaluation's results (:func:`dg_env.analysis.evaluation.evaluate`) with each
    scenario's per-step RMS curves thinned (:func:`thin_curve`); ``results`` is not changed."""
    scenarios = {
        name: {**sc, "curves": {a: thin_curve(c) for a, c in sc["curves"].items()}}
        if "curves" in sc
        else sc
        for name, sc in results["scenarios"].items()
    }
    return {**results, "scenarios": scenarios}


# ----------------------------------------------------------------------------- model zips

ZIP_DATE = (1980, 1, 1, 0, 0, 0)
"""The date and time of every member of a normalized zip (the earliest a zip can hold)."""
ZIP_MODE = 0o100644
"""Its members' file mode: a regular file, rw-r--r--."""


def normalized_zip(data: bytes, edit: Callable[[str, bytes], bytes] | None = None) -> bytes:
    """The zip archive ``data`` rewritten byte-stable: its members in name order, each dated
    :data:`ZIP_DATE` with mode :data:`ZIP_MODE`, made on Unix, compressed as before (SB3
    stores them), no extra fields or comment; each member's bytes unchanged, or as
    ``edit(name, content)`` returns them. The same members give the same bytes, whenever and
    wherever written.
    """
    out = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(data)) as src, zipfile.ZipFile(out, "w") as dst:
        for info in sorted(src.infolist(), key=lambda i: i.filename):
            member = zipfile.ZipInfo(info.filename, date_time=ZIP_DATE)
            member.compress_type = info.compress_type
            member.create_system = 3  # Unix
            member.external_attr = ZIP_MODE << 16
            content = src.read(info)
            dst.writestr(member, content if edit is None else edit(info.filename, content))
    return out.getvalue()


def normalize_zip_file(path: Path) -> bool:
    """Rewrite the zip at ``path`` normalized (:func:`normalized_zip`, atomically) if it is
    not; returns whether it changed."""
    data = path.read_bytes()
    normal = normalized_zip(data)
    if normal == data:
        return False
    atomic_write_bytes(path, normal)
    return True
