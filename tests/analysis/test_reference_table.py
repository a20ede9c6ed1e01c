"""The reference-cost table cannot be silently wrong: a fuzz of tampered tables, generated from a
seed, where every case ends in a clear error naming the file (never a score, never a raw
exception), and the untouched table scores as before."""

from __future__ import annotations

import dataclasses
import json
import math
import random
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

import dg_env
from dg_env.analysis.score import REFERENCE_COSTS, row_digest, score_reference
from dg_env.scenarios import load_scenario

TABLE = json.loads(REFERENCE_COSTS.read_text())
SCORED = sorted(name for name, row in TABLE["scenarios"].items() if row["scored"])
USED = ("fixed_gain.cost", "top.cost", "top.what", "scored", "fingerprint", "digest")
USED += ("score_range.value", "score_range.ci_low", "score_range.ci_high")
"""The fields the score reads."""


def _leaves(node: Any, prefix: tuple[str, ...] = ()) -> list[tuple[str, ...]]:
    if isinstance(node, dict):
        return [p for k, v in node.items() for p in _leaves(v, (*prefix, k))]
    return [prefix]


def _set(node: dict[str, Any], path: tuple[str, ...], value: Any) -> None:
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value


def _get(node: dict[str, Any], path: tuple[str, ...]) -> Any:
    for key in path:
        node = node[key]
    return node


def _del(node: dict[str, Any], path: tuple[str, ...]) -> None:
    for key in path[:-1]:
        node = node[key]
    del node[path[-1]]


def _reseal(doc: dict[str, Any], name: str) -> None:
    # a forger who recomputes the row's digest: only the checks of the numbers remain
    row = doc["scenarios"][name]
    row["digest"] = row_digest(row)


Case = Callable[[random.Random, dict[str, Any], str], str | dict[str, Any]]
"""A tampering: the table's document and the scored row's name in, the file's text (or the
document to write as JSON) out."""


def _number(rng: random.Random, doc: dict[str, Any], name: str) -> dict[str, Any]:
    row = doc["scenarios"][name]
    paths = [p for p in _leaves(row) if isinstance(_get(row, p), int | float)]
    path = rng.choice([p for p in paths if not isinstance(_get(row, p), bool)])
    _set(row, path, _get(row, path) * rng.choice([2.0, 0.5, -1.0]) + rng.choice([0.0, 1.0]))
    return doc


def _delete(rng: random.Random, doc: dict[str, Any], name: str) -> dict[str, Any]:
    _del(doc["scenarios"][name], rng.choice(_leaves(doc["scenarios"][name])))
    return doc


def _wrong_type(rng: random.Random, doc: dict[str, Any], name: str) -> dict[str, Any]:
    path = rng.choice([tuple(p.split(".")) for p in USED])
    _set(doc["scenarios"][name], path, rng.choice(["x", None, [], {}, True]))
    return doc


def _not_finite(rng: random.Random, doc: dict[str, Any], name: str) -> str:
    path = rng.choice([tuple(p.split(".")) for p in USED if "cost" in p or "range" in p])
    _set(doc["scenarios"][name], path, rng.choice([math.nan, math.inf, -math.inf]))
    return json.dumps(doc)  # Python's json writes NaN and Infinity


def _duplicate_key(rng: random.Random, doc: dict[str, Any], name: str) -> str:
    text = json.dumps(doc)
    key = rng.choice(["schema", "scenarios", name])
    at = text.index(f'"{key}"')
    return text[:at] + f'"{key}": {json.dumps(rng.choice(["x", 1]))}, ' + text[at:]


def _truncated(rng: random.Random, doc: dict[str, Any], name: str) -> str:
    text = json.dumps(doc)
    return text[: rng.randrange(len(text) - 1)]


def _schema(rng: random.Random, doc: dict[str, Any], name: str) -> dict[str, Any]:
    if rng.random() < 0.5:
        del doc["schema"]
    else:
        doc["schema"] = rng.choice(["dg-env/reference-costs/v3", "", 4, None])
    return doc


def _shape(rng: random.Random, doc: dict[str, Any], name: str) -> str | dict[str, Any]:
    choice = rng.randrange(4)
    if choice == 0:
        doc["scenarios"] = list(doc["scenarios"].values())
    elif choice == 1:
        doc["scenarios"][name] = "nominal"
    elif choice == 2:
        return json.dumps(list(doc.values()))
    else:
        return rng.choice(["", "\ufeff" + json.dumps(doc), "\x00\x01binary", "null"])
    return doc


def _forged(rng: random.Random, doc: dict[str, Any], name: str) -> dict[str, Any]:
    row = doc["scenarios"][name]
    choice = rng.randrange(6)
    if choice == 0:  # a field the score reads, missing
        _del(row, tuple(rng.choice([p for p in USED if p != "digest"]).split(".")))
    elif choice == 1:  # a cost as a string
        _set(row, tuple(rng.choice(USED[:2]).split(".")), "230.0")
    elif choice == 2:  # no span
        row["score_range"].update(value=0.0, ci_low=-1.0, ci_high=1.0)
        row["top"]["cost"] = row["fixed_gain"]["cost"]
    elif choice == 3:  # a span outside its own interval
        row["score_range"]["value"] = row["score_range"]["ci_high"] * 2 + 1
    elif choice == 4:  # the fixed-gain cost doubled: the two ends no longer agree
        row["fixed_gain"]["cost"] *= 2
    else:  # the row of another scenario
        row["fingerprint"] = TABLE["scenarios"][rng.choice(SCORED)]["fingerprint"][::-1]
    _reseal(doc, name)
    return doc


CASES: dict[str, Case] = {
    "number": _number,
    "delete": _delete,
    "wrong type": _wrong_type,
    "not finite": _not_finite,
    "duplicate key": _duplicate_key,
    "truncated": _truncated,
    "schema": _schema,
    "shape": _shape,
    "forged": _forged,
}
PER_CLASS = 16
SEED = 20261225


def _cases() -> list[Any]:
    rng = random.Random(SEED)
    return [
        pytest.param(kind, rng.randrange(2**32), id=f"{kind.replace(' ', '-')}-{i}")
        for kind in CASES
        for i in range(PER_CLASS)
    ]


@pytest.mark.parametrize(("kind", "seed"), _cases())
def test_a_tampered_table_is_refused_naming_the_file(tmp_path: Path, kind: str, seed: int) -> None:
    rng = random.Random(seed)
    name = rng.choice(SCORED)
    out = CASES[kind](rng, json.loads(json.dumps(TABLE)), name)
    path = tmp_path / "reference_costs.json"
    path.write_text(out if isinstance(out, str) else json.dumps(out))
    with pytest.raises((ValueError, KeyError)) as err:
        value = dg_env.score(name, -250.0, path=path)
        pytest.fail(f"{kind}: scored {value} from a tampered table")
    assert str(path) in str(err.value), err.value


def test_the_untouched_table_rewritten_scores_the_same(tmp_path: Path) -> None:
    path = tmp_path / "reference_costs.json"
    path.write_text(json.dumps(TABLE, indent=2))  # another layout, the same content
    for name in SCORED:
        assert dg_env.score(name, -250.0, path=path) == dg_env.score(name, -250.0)


def test_a_scenario_under_a_bundled_name_with_other_content_is_refused() -> None:
    nominal = load_scenario("nominal")
    noise = 2 * nominal.instrument.accel_noise_rms_mps2
    noisier = dataclasses.replace(
        nominal, instrument=dataclasses.replace(nominal.instrument, accel_noise_rms_mps2=noise)
    )
    assert noisier.name == "nominal"
    with pytest.raises(ValueError, match=r"scenarios\.nominal\.fingerprint: .* another scenario"):
        score_reference(noisier)
    assert score_reference(nominal).top == "dual bound"  # the bundled one is scored


def test_a_folder_or_a_missing_file_as_the_table_names_it(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"a folder, not a reference-cost table"):
        dg_env.score("nominal", -250.0, path=tmp_path)
    with pytest.raises(FileNotFoundError, match=r"no such reference-cost table"):
        dg_env.score("nominal", -250.0, path=tmp_path / "none.json")
