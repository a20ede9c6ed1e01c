"""The generated files stay small and stable: :mod:`dg_env.files.generated`.

Exact: the writer's rule (series rounded to 6 significant digits, every other number kept,
compact, a newline at the end, the code's key order), idempotent; the thinned curves; a
normalized zip's bytes. API: a shipped agent exported twice, in two processes, is the same
bytes. The committed files: every generated JSON file of ``docs/`` and ``dg_env/data/`` is in
the format already, and every shipped model zip normalized (a regeneration with the same
numbers rewrites none of them).
"""

from __future__ import annotations

import io
import json
import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path
from typing import Any

import pytest

from dg_env.files.generated import (
    curve_indices,
    dumps_generated,
    normalized_zip,
    stored,
    thin_curve,
    thin_curves,
    write_json,
)
from dg_env.files.package_data import TRAINED_AGENT_DIR

ROOT = Path(__file__).resolve().parents[2]

# --------------------------------------------------------------------------- exact


def test_series_are_rounded_and_every_other_number_kept() -> None:
    doc = {
        "seed": 3_000_000,
        "lower_bound": 226.84543831073998,  # printed 226.85: its 6-digit 226.845 prints 226.84
        "ok": True,
        "none": None,
        "name": "σ_γ",
        "rms": [8.902176908016077, 0.0003, 22.5, 1 / 3, 12345678.9],
        "ci": (1.0000004, 2),
        "grid": [{"cost": 4055.94246967647, "period_s": 15.0}],
    }
    text = dumps_generated(doc)
    assert text == (
        '{"seed":3000000,"lower_bound":226.84543831073998,"ok":true,"none":null,'
        '"name":"\\u03c3_\\u03b3","rms":[8.90218,0.0003,22.5,0.333333,12345700.0],'
        '"ci":[1.0,2],"grid":[{"cost":4055.94246967647,"period_s":15.0}]}\n'
    )
    assert text.count("\n") == 1 and text.isascii()
    # the code's key order, never sorted
    assert list(json.loads(dumps_generated({"b": 1, "a": 2}))) == ["b", "a"]
    # idempotent: the file read back and written again is the same text
    assert dumps_generated(json.loads(text)) == text
    assert stored(doc) == json.loads(text)


def test_non_finite_numbers_are_written_as_json_writes_them() -> None:
    text = dumps_generated({"x": float("nan"), "y": [float("inf"), -float("inf")]})
    assert text == '{"x":NaN,"y":[Infinity,-Infinity]}\n'


def test_a_curve_keeps_its_transient_then_every_fifth_step() -> None:
    t = [float(k) for k in range(1, 301)]
    keep = curve_indices(t)
    assert [t[i] for i in keep] == [*range(1, 11), *range(15, 301, 5)]
    curve = {"t_s": t, "rms": [2.0 * x for x in t], "note": "kept"}
    thin = thin_curve(curve)
    assert thin["rms"] == [2.0 * x for x in thin["t_s"]] and thin["note"] == "kept"
    assert thin_curve(thin) == thin  # thinning a thinned curve keeps it whole
    # a dt of 0.1 s: the same steps, found from the times
    tenth = [0.1 * k for k in range(1, 301)]
    assert curve_indices(tenth) == keep
    assert curve_indices([1.0, 2.0, 3.0]) == [0, 1, 2] and curve_indices([]) == []


def test_an_evaluation_is_thinned_scenario_by_scenario_and_left_unchanged() -> None:
    curve = {"t_s": [float(k) for k in range(1, 301)], "rms": [1.0] * 300}
    results: dict[str, Any] = {
        "seed": 1,
        "scenarios": {"a": {"episodes": 5, "curves": {"lqg": curve}}, "b": {}},
    }
    thin = thin_curves(results)
    assert len(thin["scenarios"]["a"]["curves"]["lqg"]["t_s"]) == 68
    assert thin["scenarios"]["b"] == {} and thin["seed"] == 1
    assert len(results["scenarios"]["a"]["curves"]["lqg"]["t_s"]) == 300


def _zip(members: list[tuple[str, bytes]], date: tuple[int, ...]) -> bytes:
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as z:
        for name, data in members:
            z.writestr(zipfile.ZipInfo(name, date_time=date), data)  # type: ignore[arg-type]
    return out.getvalue()


def test_a_normalized_zip_is_the_same_bytes_whatever_its_dates_and_order() -> None:
    members = [("data", b'{"a": 1}'), ("policy.pth", bytes(range(256)) * 4), ("b.txt", b"x")]
    one = _zip(members, (2026, 12, 23, 19, 0, 0))
    other = _zip(members[::-1], (2027, 1, 2, 3, 4, 6))
    assert one != other and normalized_zip(one) == normalized_zip(other)
    normal = normalized_zip(one)
    assert normalized_zip(normal) == normal
    with zipfile.ZipFile(io.BytesIO(normal)) as z:
        assert z.namelist() == sorted(name for name, _ in members)
        assert all(z.read(name) == data for name, data in members)
        assert {i.date_time for i in z.infolist()} == {(1980, 1, 1, 0, 0, 0)}
        assert {i.compress_type for i in z.infolist()} == {zipfile.ZIP_STORED}


# --------------------------------------------------------------------------- API


def test_write_json_writes_the_text_atomically(tmp_path: Path) -> None:
    path = write_json(tmp_path / "x.json", {"rms": [1 / 3]})
    assert path.read_text() == '{"rms":[0.333333]}\n'
    assert [p.name for p in tmp_path.iterdir()] == ["x.json"]  # no temporary left


EXPORT = """
import sys
from pathlib import Path
from dg_env.training.export import export_agent
export_agent(Path(sys.argv[1]), Path(sys.argv[2]), "again", "python train/ppo.py --seed 0")
"""


@pytest.mark.slow
def test_a_model_exported_twice_in_two_processes_is_the_same_bytes(tmp_path: Path) -> None:
    from dg_env.agents.sb3_agent import SB3Agent
    from dg_env.training.export import export_agent, model_zip

    run = tmp_path / "nominal__ppo__0__x"
    run.mkdir()
    for name in ("model.zip", "vecnormalize.json", "policy.json"):
        shutil.copy(TRAINED_AGENT_DIR / "ppo-nominal" / name, run / name)
    (run / "run.json").write_text('{"args": {"seed": 0}, "training": {"wall_s": 1.5}}')
    evaluation = {"seed": 2, "scenarios": {"nominal": {"episodes": 4, "agents": {"ppo": {}}}}}
    (run / "evaluation.json").write_text(json.dumps(evaluation))
    first = export_agent(run, tmp_path / "first", "again", "python train/ppo.py --seed 0")
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    subprocess.run(
        [sys.executable, "-c", EXPORT, str(run), str(tmp_path / "second")],
        cwd=ROOT,
        env=env,
        check=True,
    )
    for name in ("model.zip", "agent.json", "vecnormalize.json", "policy.json"):
        assert (first / name).read_bytes() == (tmp_path / "second" / name).read_bytes(), name
    # the memory addresses in the readable copy of SB3's data entry are zeroed
    with zipfile.ZipFile(first / "model.zip") as z:
        data = z.read("data")
    assert set(re.findall(rb" at (0x[0-9a-f]+)>", data)) == {b"0x0"}
    assert model_zip(SB3Agent(first / "model.zip").model) == (first / "model.zip").read_bytes()


# --------------------------------------------------------------------------- the committed files


def _committed_json() -> list[Path]:
    # the generated JSON files of docs/ and the package's data (the agents' own statistics and
    # policy files are written by dg_env.agents, in its format)
    found = [*(ROOT / "docs").rglob("*.json"), *(ROOT / "dg_env" / "data").rglob("*.json")]
    return sorted(p for p in found if p.name not in ("vecnormalize.json", "policy.json"))


@pytest.mark.parametrize("path", _committed_json(), ids=lambda p: str(p.relative_to(ROOT)))
def test_the_committed_json_files_are_in_the_format(path: Path) -> None:
    text = path.read_text()
    doc = json.loads(text)
    if isinstance(doc, dict) and isinstance(doc.get("scenarios"), dict):
        doc = thin_curves(doc)  # an evaluation's curves, as its script writes them
    assert dumps_generated(doc) == text


@pytest.mark.parametrize("name", sorted(p.name for p in TRAINED_AGENT_DIR.iterdir()))
def test_the_shipped_model_zips_are_normalized(name: str) -> None:
    data = (TRAINED_AGENT_DIR / name / "model.zip").read_bytes()
    assert normalized_zip(data) == data


def test_the_generated_docs_stay_small() -> None:
    total = sum(p.stat().st_size for p in (ROOT / "docs").rglob("*") if p.is_file())
    assert total < 3_000_000, total
