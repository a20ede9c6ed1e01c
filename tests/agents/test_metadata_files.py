"""The files beside a model cannot be silently wrong: a fuzz of tampered or missing metadata
beside copies of both shipped policies (every case an error naming the file, never an agent),
the strict reading of a statistics file, and the warning of an agent asked to act outside the
scenarios it was trained and validated on."""

from __future__ import annotations

import json
import random
import shutil
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from dg_env.agents import make_agent
from dg_env.agents.agent_file import AGENT_FILE
from dg_env.files.package_data import TRAINED_AGENT_DIR
from dg_env.files.strict_json import content_digest

SHIPPED = ("ppo-nominal", "ppo-generalist")
STATS = "vecnormalize.json"


def _copy(name: str, tmp_path: Path) -> Path:
    folder = tmp_path / name
    shutil.copytree(TRAINED_AGENT_DIR / name, folder)
    return folder


def _record(folder: Path) -> dict[str, Any]:
    return json.loads((folder / AGENT_FILE).read_text())


def _reseal(folder: Path, file: str) -> None:
    # a forger who updates agent.json's digest of the file they edited: only the strict
    # reading of that file remains to catch it
    doc = _record(folder)
    doc["files"][file] = content_digest((folder / file).read_bytes())
    (folder / AGENT_FILE).write_text(json.dumps(doc))


def _edit_stats(folder: Path, edit: Callable[[dict[str, Any]], None]) -> None:
    doc = json.loads((folder / STATS).read_text())
    edit(doc)
    (folder / STATS).write_text(json.dumps(doc))


Tamper = Callable[[random.Random, Path], None]


def _delete(rng: random.Random, folder: Path) -> None:
    (folder / rng.choice([STATS, "policy.json"])).unlink()


def _flip_byte(rng: random.Random, folder: Path) -> None:
    path = folder / rng.choice(["model.zip", STATS, "policy.json"])
    data = bytearray(path.read_bytes())
    at = rng.randrange(len(data))
    data[at] ^= 1 << rng.randrange(8)
    path.write_bytes(bytes(data))


def _swap(rng: random.Random, folder: Path) -> None:
    other = next(n for n in SHIPPED if n != folder.name)
    file = rng.choice([STATS, "policy.json", "model.zip"])
    shutil.copy(TRAINED_AGENT_DIR / other / file, folder / file)


def _extra_file(rng: random.Random, folder: Path) -> None:
    (folder / "vecnormalize.pkl").write_bytes(b"not listed")


def _record_broken(rng: random.Random, folder: Path) -> None:
    path = folder / AGENT_FILE
    doc = _record(folder)
    choice = rng.randrange(6)
    if choice == 0:
        del doc["files"]
    elif choice == 1:
        doc["files"][rng.choice(list(doc["files"]))] = "0" * 64
    elif choice == 2:
        doc["files"]["missing.json"] = "0" * 64
    elif choice == 3:
        doc["domain"] = rng.choice([None, {"trained_on": "nominal"}, {"trained_on": []}])
    elif choice == 4:
        path.write_text(path.read_text()[: rng.randrange(len(path.read_text()) - 1)])
        return
    else:  # a duplicate key
        text = json.dumps(doc)
        path.write_text(text.replace('"files":', '"files": {}, "files":', 1))
        return
    path.write_text(json.dumps(doc))


def _statistics(rng: random.Random, folder: Path) -> None:
    width = len(json.loads((folder / STATS).read_text())["obs_rms"]["mean"])
    edits: list[Callable[[dict[str, Any]], None]] = [
        lambda d: d.update(clip_obs=0.0),
        lambda d: d.update(clip_obs=-1.0),
        lambda d: d.update(epsilon=0.0) or d["obs_rms"].update(var=[0.0] * width),
        lambda d: d["obs_rms"].update(mean=[True] * width),
        lambda d: d["obs_rms"].update(mean=["0"] * width),
        lambda d: d.update(extra=1),
        lambda d: d["obs_rms"].update(extra=1),
        lambda d: d.update(gamma=2.0),
        lambda d: d.update(norm_obs="yes"),
        lambda d: d["obs_rms"].update(var=[-1.0] * width),
        lambda d: d["obs_rms"].update(mean=[0.0] * (width - 1)),
        lambda d: d["obs_rms"].update(count=0),
    ]
    _edit_stats(folder, rng.choice(edits))
    _reseal(folder, STATS)


def _statistics_text(rng: random.Random, folder: Path) -> None:
    text = (folder / STATS).read_text()
    choice = rng.randrange(3)
    if choice == 0:
        text = text.replace('"clip_obs"', '"clip_obs": 1.0, "clip_obs"', 1)
    elif choice == 1:
        text = text.replace('"epsilon": ', '"epsilon": NaN, "x": ', 1)
    else:
        text = text[: rng.randrange(len(text) - 1)]
    (folder / STATS).write_text(text)
    _reseal(folder, STATS)


CASES: dict[str, Tamper] = {
    "delete": _delete,
    "flip byte": _flip_byte,
    "swap": _swap,
    "extra file": _extra_file,
    "record broken": _record_broken,
    "statistics": _statistics,
    "statistics text": _statistics_text,
}
PER_CLASS = 6
SEED = 20261225


def _cases() -> list[Any]:
    rng = random.Random(SEED)
    return [
        pytest.param(kind, agent, rng.randrange(2**32), id=f"{kind.replace(' ', '-')}-{agent}-{i}")
        for kind in CASES
        for agent in SHIPPED
        for i in range(PER_CLASS)
    ]


@pytest.mark.parametrize(("kind", "agent", "seed"), _cases())
def test_tampered_metadata_beside_a_shipped_policy_is_refused_naming_the_file(
    tmp_path: Path, kind: str, agent: str, seed: int
) -> None:
    folder = _copy(agent, tmp_path)
    CASES[kind](random.Random(seed), folder)
    with pytest.raises((ValueError, FileNotFoundError)) as err:
        loaded = make_agent(f"sb3:{folder / 'model.zip'}", "nominal")
        pytest.fail(f"{kind}: loaded {loaded.name} from a tampered folder")
    assert str(folder) in str(err.value), err.value


def test_a_copy_without_its_statistics_names_the_missing_file(tmp_path: Path) -> None:
    folder = _copy("ppo-nominal", tmp_path)
    (folder / STATS).unlink()
    with pytest.raises(ValueError, match=rf"{folder / STATS}: missing; .*\(the model needs it\)"):
        make_agent(f"sb3:{folder / 'model.zip'}", "nominal")


def test_an_untouched_copy_acts_as_the_shipped_agent(tmp_path: Path) -> None:
    obs = np.random.default_rng(0).normal(size=(5, 28)).astype(np.float32)
    for name in SHIPPED:
        copy = make_agent(f"sb3:{_copy(name, tmp_path) / 'model.zip'}", "paper")
        shipped = make_agent(name, "paper")
        width = shipped.observation_dim
        assert np.array_equal(copy.predict(obs[:, :width])[0], shipped.predict(obs[:, :width])[0])


def test_a_run_folder_that_normalized_needs_its_statistics(tmp_path: Path) -> None:
    # a training run's folder (no agent.json): its hyperparameters say it normalized
    folder = _copy("ppo-nominal", tmp_path)
    for name in (AGENT_FILE, STATS):
        (folder / name).unlink()
    (folder / "hyperparameters.yaml").write_text("normalize:\n  norm_obs: true\n")
    with pytest.raises(ValueError, match=r"vecnormalize.json: missing; the run that trained"):
        make_agent(f"sb3:{folder / 'model.zip'}", "nominal")
    (folder / "hyperparameters.yaml").write_text("normalize: false\n")
    make_agent(f"sb3:{folder / 'model.zip'}", "nominal")  # it did not: the model alone


def test_a_shipped_specialist_outside_its_domain_warns_once_naming_both() -> None:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        make_agent("ppo-nominal", "nominal")
        assert not caught, [str(w.message) for w in caught]
        make_agent("ppo-nominal", "paper-heading-179deg")
        make_agent("ppo-nominal", "paper-heading-179deg")
    (warning,) = caught
    text = str(warning.message)
    assert "'ppo-nominal' was trained on nominal" in text
    assert "'paper-heading-179deg' is none of them" in text


def test_the_generalist_is_quiet_on_the_page_it_was_validated_on_and_warns_off_it() -> None:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for name in ("nominal", "paper", "urban", "randomized-wide"):
            make_agent("ppo-generalist", name)
        assert not caught, [str(w.message) for w in caught]
        make_agent("ppo-generalist", "nominal-aircraft")
    assert len(caught) == 1 and "'nominal-aircraft' is none of them" in str(caught[0].message)
