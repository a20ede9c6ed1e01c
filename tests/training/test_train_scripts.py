"""train/ppo.py, train/sac.py, train/td3.py and dg_env.training's run folders: clear errors for
bad input, a smoke run of each script, Ctrl-C followed by ``--resume``, SIGKILLs followed by
``--resume``, and the run folder's lock.

Order as in STYLE.md: API (bad input, the scripts run in this process, and once in a
subprocess for what a user sees) → smoke (the real scripts in a subprocess on a tiny budget,
then what they saved is loaded and evaluated). Nothing here asserts on wall-clock time; the
subprocess timeouts only stop a hung script. The hyperparameter loader is
``tests/training/test_hyperparameters.py``'s.
"""

from __future__ import annotations

import json
import os
import random
import re
import runpy
import shutil
import signal
import socket
import subprocess
import sys
import time
import zipfile
from collections.abc import Callable
from itertools import pairwise
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import stable_baselines3
import torch
import warm_python
import yaml
from stable_baselines3 import PPO, SAC, TD3
from train_configs import GENERALIST_MLP_YAML, GENERALIST_YAML, PPO_YAML, SAC_YAML, TD3_YAML

from dg_env.agents import make_agent
from dg_env.agents.vecnormalize_stats import read_vecnormalize_json
from dg_env.analysis.rollout import rollout
from dg_env.scenarios import load_scenario
from dg_env.training import (
    EVAL_SEED,
    FINAL_EVAL_SEED,
    TRAIN_SEED_STRIDE,
)
from dg_env.training.files import RunLock

ROOT = Path(__file__).resolve().parents[2]
Process = warm_python.WarmProcess | subprocess.Popen[bytes]
torch.set_num_threads(1)

ENV = {**os.environ, "MPLBACKEND": "Agg", "PYTHONUNBUFFERED": "1", "OMP_NUM_THREADS": "1"}
TINY = [
    "--n-envs",
    "4",
    "--eval-freq",
    "512",
    "--eval-episodes",
    "4",
    "--final-episodes",
    "4",
    "--checkpoint-freq",
    "512",
]
"""A tiny budget for every script run here (the total steps are given per test)."""
RUN_FILES = (
    "scenario.yaml",
    "hyperparameters.yaml",
    "run.json",
    "model.zip",
    "vecnormalize.json",
    "policy.json",
    "learning_curve.json",
    "evaluation.json",
    "evaluation.md",
)


def script(*argv: str, timeout: float = 180) -> subprocess.CompletedProcess[str]:
    """Run ``python argv…`` in the repository root, capturing its output (a warm start:
    ``tests/warm_python.py``)."""
    return warm_python.run(list(argv), cwd=ROOT, env=ENV, timeout=timeout)


def only_run(runs_dir: Path) -> Path:
    """The single run folder under ``runs_dir``."""
    found = [p for p in runs_dir.iterdir() if p.is_dir()]
    assert len(found) == 1, found
    return found[0]


def write(path: Path, data: dict[str, Any]) -> Path:
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


# --------------------------------------------------------------------------- API: bad input


def _unknown_key(tmp: Path) -> tuple[list[str], list[str]]:
    path = tmp / "typo.yaml"
    path.write_text(PPO_YAML.read_text() + "learning_rat: 3e-4\n")
    return ["train/ppo.py", "--hyperparameters", str(path)], [
        str(path),
        "'learning_rat'",
        "valid keys",
        "learning_rate",
    ]


def _unknown_activation(tmp: Path) -> tuple[list[str], list[str]]:
    path = tmp / "act.yaml"
    path.write_text(SAC_YAML.read_text().replace("activation_fn: relu", "activation_fn: swish"))
    return ["train/sac.py", "--hyperparameters", str(path)], [str(path), "'swish'", "tanh"]


def _resume_missing(tmp: Path) -> tuple[list[str], list[str]]:
    return ["train/ppo.py", "--resume", str(tmp / "nope")], [str(tmp / "nope"), "does not exist"]


def _resume_without_run_json(tmp: Path) -> tuple[list[str], list[str]]:
    (tmp / "run" / "checkpoints").mkdir(parents=True)
    return ["train/ppo.py", "--resume", str(tmp / "run")], [str(tmp / "run"), "no run.json"]


def _resume_without_checkpoint(tmp: Path) -> tuple[list[str], list[str]]:
    (tmp / "run" / "checkpoints").mkdir(parents=True)
    (tmp / "run" / "run.json").write_text(json.dumps({"algo": "ppo", "args": {}}))
    return ["train/ppo.py", "--resume", str(tmp / "run")], [str(tmp / "run"), "no checkpoint"]


def _resume_corrupt_checkpoint(tmp: Path) -> tuple[list[str], list[str]]:
    (tmp / "run" / "checkpoints").mkdir(parents=True)
    args = {
        "hyperparameters": "configs/train/ppo.yaml",
        "n_envs": 4,
        "total_timesteps": 4096,
    }
    (tmp / "run" / "run.json").write_text(json.dumps({"algo": "ppo", "args": args}))
    ckpt = tmp / "run" / "checkpoints" / "model_2048_steps.zip"
    ckpt.write_bytes(b"PK\x03\x04 this is not a zip file")
    return ["train/ppo.py", "--resume", str(tmp / "run")], [str(ckpt), "unreadable"]


BAD_INPUT: dict[str, Callable[[Path], tuple[list[str], list[str]]]] = {
    "unknown-hyperparameter": _unknown_key,
    "unknown-activation": _unknown_activation,
    "resume-missing-folder": _resume_missing,
    "resume-no-run-json": _resume_without_run_json,
    "resume-no-checkpoint": _resume_without_checkpoint,
    "resume-corrupt-checkpoint": _resume_corrupt_checkpoint,
}
"""Each case: the script's command line, and what its error message must name (the bounds of
single arguments, e.g. ``--seed 100``, are tests/scripts/test_fuzz_cli.py's)."""


def exit_message(argv: list[str], monkeypatch: pytest.MonkeyPatch) -> str:
    """Run the script ``argv[0]`` in this process as ``__main__`` (its own main block, with
    ``argv[1:]``, in the repository root) and return the message it exits with."""
    monkeypatch.chdir(ROOT)
    monkeypatch.setattr(sys, "argv", list(argv))
    with pytest.raises(SystemExit) as info:
        runpy.run_path(str(ROOT / argv[0]), run_name="__main__")
    return str(info.value.code)


@pytest.mark.parametrize("case", list(BAD_INPUT))
def test_bad_input_exits_with_an_error_naming_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, case: str
) -> None:
    argv, needles = BAD_INPUT[case](tmp_path)
    message = exit_message(argv, monkeypatch)
    assert message.startswith("error: "), message
    for needle in needles:
        assert needle in message, message
    # nothing written by a run that could not start
    assert not [p for p in tmp_path.iterdir() if "__" in p.name]


@pytest.mark.slow
def test_bad_input_prints_error_without_traceback(tmp_path: Path) -> None:
    # what a user sees, once for all the cases above: the real script in a subprocess
    argv, needles = _unknown_key(tmp_path)
    proc = script(*argv)
    assert proc.returncode == 1, proc.stdout
    assert "Traceback" not in proc.stderr, proc.stderr
    assert proc.stderr.startswith("error: "), proc.stderr
    for needle in needles:
        assert needle in proc.stderr, proc.stderr


# --------------------------------------------------------------------------- smoke: the scripts


_SMOKE_RUNS: dict[str, Path] = {}


def smoke_run(algo: str, factory: pytest.TempPathFactory) -> Path:
    """A run folder of train/<algo>.py on 1024 steps of nominal with 4 envs (made once)."""
    if algo in _SMOKE_RUNS:
        return _SMOKE_RUNS[algo]
    tmp = factory.mktemp(f"smoke_{algo}")
    if algo in ("sac", "td3"):
        # the bundled file's learning_starts may exceed the budget: start learning at 256
        # so the smoke run takes gradient steps; a 10 000-step buffer keeps it small
        raw = yaml.safe_load((SAC_YAML if algo == "sac" else TD3_YAML).read_text())
        raw.update(learning_starts=256, buffer_size=10_000)
        hyper = write(tmp / f"{algo}.yaml", raw)
    else:
        hyper = PPO_YAML
    run, proc = tiny_training(f"train/{algo}.py", hyper, tmp / "runs")
    assert f"saved {run / 'model.zip'}" in proc.stdout
    _SMOKE_RUNS[algo] = run
    return run


def tiny_training(
    path: str, hyper: Path, runs_dir: Path, *extra: str
) -> tuple[Path, subprocess.CompletedProcess[str]]:
    """A training script's run of 1024 steps with the :data:`TINY` sizes: its run folder and
    its process (which must have exited 0)."""
    proc = script(
        path,
        "--hyperparameters",
        str(hyper),
        "--total-timesteps",
        "1024",
        *TINY,
        *extra,
        "--runs-dir",
        str(runs_dir),
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return only_run(runs_dir), proc


def _smoke_group(algo: str) -> pytest.MarkDecorator:
    """The xdist group of the tests on ``algo``'s smoke run: one worker trains it once (a
    module-scoped fixture is set up in every worker that runs one of its tests)."""
    return pytest.mark.xdist_group(f"smoke-{algo}")


@pytest.fixture(
    scope="module",
    params=[pytest.param(a, marks=_smoke_group(a)) for a in ("ppo", "sac", "td3")],
)
def trained(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return smoke_run(request.param, tmp_path_factory)


@pytest.fixture(scope="module")
def ppo_trained(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return smoke_run("ppo", tmp_path_factory)


@pytest.mark.slow
def test_smoke_run_folder(trained: Path) -> None:
    algo = trained.name.split("__")[1]
    assert trained.name.startswith(f"nominal__{algo}__0__")
    for name in RUN_FILES:
        assert (trained / name).is_file(), name
    ckpts = sorted((trained / "checkpoints").glob("model_*_steps.zip"))
    assert ckpts, "no periodic checkpoint"
    for ckpt in ckpts:
        stats = ckpt.with_name(ckpt.name.replace("model_", "model_vecnormalize_"))
        assert stats.with_suffix(".json").is_file(), stats
    assert not list(trained.rglob("*.pkl"))  # no pickle-based file
    # the resolved scenario and the hyperparameters as written
    assert yaml.safe_load((trained / "scenario.yaml").read_text())["name"] == "nominal"
    saved = yaml.safe_load((trained / "hyperparameters.yaml").read_text())
    source = yaml.safe_load(
        Path(json.loads((trained / "run.json").read_text())["args"]["hyperparameters"]).read_text()
    )
    for key in set(source) | set(saved):
        if key not in ("n_envs", "n_timesteps"):
            assert saved.get(key) == source.get(key), key


@pytest.mark.slow
def test_smoke_hyperparameters_yaml_is_resolved(trained: Path) -> None:
    saved = yaml.safe_load((trained / "hyperparameters.yaml").read_text())
    assert (saved["n_envs"], int(float(saved["n_timesteps"]))) == (4, 1024)


@pytest.mark.slow
def test_smoke_run_json(trained: Path) -> None:
    meta = json.loads((trained / "run.json").read_text())
    algo = meta["algo"]
    assert trained.name.split("__")[1] == algo
    assert meta["seeds"] == {
        "train_env_seeds": [0, 3],  # seed 0 · 10 000 + (0 … n_envs − 1)
        "algorithm_seed": 0,
        "eval_seed": EVAL_SEED,
        "final_eval_seed": FINAL_EVAL_SEED,
    }
    assert TRAIN_SEED_STRIDE == 10_000
    versions = meta["versions"]
    assert versions["stable_baselines3"] == stable_baselines3.__version__
    assert versions["torch"] == torch.__version__
    assert versions["numpy"] == np.__version__
    assert versions["gymnasium"] == gym.__version__
    assert {"python", "scipy", "filterpy", "dg_env"} <= set(versions)
    assert meta["args"]["total_timesteps"] == 1024 and meta["args"]["n_envs"] == 4
    model = {"ppo": PPO, "sac": SAC, "td3": TD3}[algo]
    assert meta["training"]["timesteps"] == model.load(trained / "model.zip").num_timesteps
    assert meta["training"]["timesteps"] >= 1024


@pytest.mark.slow
def test_smoke_learning_curve(trained: Path) -> None:
    curve = json.loads((trained / "learning_curve.json").read_text())
    assert (curve["scenario"], curve["episodes"], curve["seed"]) == ("nominal", 4, EVAL_SEED)
    points = curve["points"]
    assert len(points) >= 2  # at the start, every 512 steps, and at the end
    steps = [p["timesteps"] for p in points]
    assert steps == sorted(steps)
    for p in points:
        assert all(np.isfinite(v) for v in p.values()), p
        # the gap's paired 95 % interval holds the gap (4 episodes: wide, but around it)
        assert p["gap_to_lqg_ci_low"] <= p["gap_to_lqg"] <= p["gap_to_lqg_ci_high"], p
    # the run's wall time at each evaluation, from its training's start
    walls = [p["wall_s"] for p in points]
    assert walls[0] >= 0 and all(b > a for a, b in pairwise(walls)), walls
    # the baselines are evaluated once, on the same held-out seeds each time
    assert len({p["fixed_gain_return"] for p in points}) == 1
    assert len({p["lqg_return"] for p in points}) == 1


@pytest.mark.slow
def test_smoke_evaluation_and_reload(trained: Path) -> None:
    algo = trained.name.split("__")[1]
    results = json.loads((trained / "evaluation.json").read_text())
    assert (results["episodes"], results["seed"]) == (4, FINAL_EVAL_SEED)
    assert results["model"] == str(trained / "model.zip")
    assert set(results["scenarios"]) == {"nominal", "paper"}
    for sc in results["scenarios"].values():
        assert set(sc["agents"]) == {algo, "fixed-gain", "lqg"}
        for row in sc["agents"].values():
            assert np.isfinite(row["return"]["value"])
    # the saved model (and the vecnormalize.json beside it) as an agent: its rollout on the same
    # held-out seeds reproduces the script's own final evaluation
    agent = make_agent(f"sb3:{trained / 'model.zip'}", "nominal")
    assert getattr(agent, "normalizer", None) is not None
    returns = rollout(agent, load_scenario("nominal"), 4, FINAL_EVAL_SEED).rewards.sum(axis=1)
    assert returns.shape == (4,) and np.all(np.isfinite(returns))
    recorded = results["scenarios"]["nominal"]["agents"][algo]["return"]["value"]
    np.testing.assert_allclose(returns.mean(), recorded, rtol=1e-9)


@pytest.mark.xdist_group("smoke-ppo")
@pytest.mark.slow
def test_resume_of_a_finished_run_evaluates_without_training(
    ppo_trained: Path, tmp_path: Path
) -> None:
    run = Path(shutil.copytree(ppo_trained, tmp_path / ppo_trained.name))
    steps = json.loads((run / "run.json").read_text())["training"]["timesteps"]
    (run / "model.zip").unlink()
    proc = script(
        "train/ppo.py",
        "--resume",
        str(run),
        "--final-episodes",
        "4",
        "--final-scenarios",
        "nominal",
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert PPO.load(run / "model.zip").num_timesteps == steps


# --------------------------------------------------------------------------- smoke: Ctrl-C, resume


@pytest.fixture(scope="module")
def interrupted(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """train/ppo.py on a budget it cannot finish, sent SIGINT once it has saved a checkpoint."""
    tmp = tmp_path_factory.mktemp("interrupt")
    runs, log = tmp / "runs", tmp / "log.txt"
    argv = ["train/ppo.py", "--total-timesteps", "200000", "--n-envs", "8"]
    argv += ["--checkpoint-freq", "2048", "--eval-freq", "100000"]
    argv += ["--eval-episodes", "4", "--final-episodes", "4", "--runs-dir", str(runs)]
    proc = start(argv, log)
    try:
        # the statistics are written after the model zip: the checkpoint is complete
        deadline = time.monotonic() + 240  # only stops a hung script; nothing timed
        while not list(runs.glob("*/checkpoints/model_vecnormalize_*_steps.json")):
            assert proc.poll() is None, log.read_text()[-3000:]
            assert time.monotonic() < deadline, "no checkpoint: " + log.read_text()[-3000:]
            time.sleep(0.2)
        proc.send_signal(signal.SIGINT)
        returncode = proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return {"run": only_run(runs), "returncode": returncode, "output": log.read_text()}


def interrupted_checkpoint(run: Path) -> tuple[Path, int]:
    (ckpt,) = (run / "checkpoints").glob("model_interrupted_*_steps.zip")
    return ckpt, int(ckpt.name.split("_")[2])


@pytest.mark.xdist_group("interrupted")
@pytest.mark.slow
def test_sigint_saves_a_checkpoint_and_exits_130(interrupted: dict[str, Any]) -> None:
    run, output = interrupted["run"], interrupted["output"]
    assert interrupted["returncode"] == 130, output[-3000:]
    ckpt, steps = interrupted_checkpoint(run)
    stats = ckpt.with_name(f"model_vecnormalize_interrupted_{steps}_steps.json")
    assert stats.is_file()
    periodic = [int(p.name.split("_")[1]) for p in (run / "checkpoints").glob("model_[0-9]*.zip")]
    assert periodic and steps >= max(periodic)
    assert PPO.load(ckpt).num_timesteps == steps
    assert f"interrupted at {steps} steps; checkpoint {ckpt}" in output
    # the interpreter that ran it (the .venv's), relative to the directory it ran from
    python = os.path.relpath(sys.executable, ROOT)
    assert f"resume with: {python} train/ppo.py --resume {run}" in output
    assert not (run / "model.zip").exists()  # no final model for an interrupted run


@pytest.fixture(scope="module")
def resumed(
    interrupted: dict[str, Any], tmp_path_factory: pytest.TempPathFactory
) -> dict[str, Any]:
    """The interrupted run, copied, resumed with run.json's budget lowered to steps + 2048
    (resuming with the saved 200 000 would train for minutes). That ``--total-timesteps`` on
    the command line also lowers it is tested separately below."""
    src = interrupted["run"]
    run = Path(shutil.copytree(src, tmp_path_factory.mktemp("resume") / src.name))
    _, steps = interrupted_checkpoint(run)
    meta = json.loads((run / "run.json").read_text())
    meta["args"]["total_timesteps"] = steps + 2048
    (run / "run.json").write_text(json.dumps(meta))
    curve_before = len(json.loads((run / "learning_curve.json").read_text())["points"])
    proc = script(
        "train/ppo.py",
        "--resume",
        str(run),
        "--total-timesteps",
        str(steps + 4096),
        "--final-episodes",
        "4",
        "--final-scenarios",
        "nominal",
    )
    return {"run": run, "steps": steps, "proc": proc, "curve_before": curve_before}


@pytest.mark.xdist_group("interrupted")
@pytest.mark.slow
def test_resume_continues_from_the_interrupted_checkpoint(resumed: dict[str, Any]) -> None:
    run, steps, proc = resumed["run"], resumed["steps"], resumed["proc"]
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert f"resuming {run} from model_interrupted_{steps}_steps.zip ({steps} steps)" in proc.stdout
    model = PPO.load(run / "model.zip")
    assert model.num_timesteps >= steps + 2048  # at least run.json's budget
    assert (run / "vecnormalize.json").is_file()
    meta = json.loads((run / "run.json").read_text())
    assert meta["training"]["timesteps"] == model.num_timesteps
    curve = json.loads((run / "learning_curve.json").read_text())["points"]
    assert len(curve) > resumed["curve_before"]  # appended to, not restarted
    # the resumed run's clock goes on from its last point before the interruption
    walls = [p["wall_s"] for p in curve]
    assert all(b > a for a, b in pairwise(walls)), walls
    assert curve[-1]["timesteps"] == model.num_timesteps
    evaluation = json.loads((run / "evaluation.json").read_text())
    assert set(evaluation["scenarios"]) == {"nominal"}


@pytest.mark.xdist_group("interrupted")
@pytest.mark.slow
def test_resume_honours_total_timesteps_on_the_command_line(resumed: dict[str, Any]) -> None:
    assert resumed["proc"].returncode == 0
    model = PPO.load(resumed["run"] / "model.zip")
    assert model.num_timesteps >= resumed["steps"] + 4096


# --------------------------------------------------------------------------- smoke: SIGKILL, lock

FAST = ["--n-envs", "4", "--checkpoint-freq", "1024", "--eval-freq", "100000"]
FAST += ["--eval-episodes", "2", "--final-episodes", "2", "--final-scenarios", "nominal"]
"""The smallest budget of a run that is killed and resumed."""
N_KILLS = 10
"""SIGKILLs of one run, at seeded random points."""


def start(argv: list[str], log: Path) -> Process:
    """``python argv…`` in the repository root, its output to ``log`` (a warm start)."""
    return warm_python.popen(argv, cwd=ROOT, env=ENV, stdout=log)


def wait_for(found: Callable[[], Any], proc: Process, log: Path) -> Any:
    """Poll ``found()`` until it is truthy (the process must stay alive meanwhile)."""
    deadline = time.monotonic() + 240  # only stops a hung script; nothing timed
    while not (value := found()):
        assert proc.poll() is None, log.read_text()[-3000:]
        assert time.monotonic() < deadline, log.read_text()[-3000:]
        time.sleep(0.05)
    return value


def newest_complete_pair(run: Path) -> Path | None:
    """The newest model zip whose statistics JSON exists and parses, and which is a readable
    zip (computed here, independently of dg_env.training.checkpoints)."""
    zips = sorted(
        (run / "checkpoints").glob("model_*_steps.zip"),
        key=lambda p: (int(p.name.split("_")[-2]), p.stat().st_mtime),
        reverse=True,
    )
    for model in zips:
        stats = model.with_name(model.name.replace("model_", "model_vecnormalize_"))
        try:
            json.loads(stats.with_suffix(".json").read_text())
            with zipfile.ZipFile(model) as archive:
                if archive.testzip() is None:
                    return model
        except (OSError, ValueError, zipfile.BadZipFile):
            continue
    return None


def resuming_line(run: Path, log: Path) -> re.Match[str] | None:
    pattern = rf"resuming {re.escape(str(run))} from (\S+) \((\d+) steps\)\n"
    return re.search(pattern, log.read_text())


@pytest.mark.slow
def test_sigkill_at_random_points_then_resume(tmp_path: Path) -> None:
    """A run SIGKILLed 10 times at seeded random points (the first once a checkpoint is
    complete, each next one 0–3 s after its resume started training), each time resumed:
    every resume starts from the newest complete pair, and the last one finishes a valid run."""
    rng = random.Random(20261216)
    runs = tmp_path / "runs"
    log = tmp_path / "log-0.txt"
    argv = ["train/ppo.py", "--total-timesteps", "8192", *FAST, "--runs-dir", str(runs)]
    proc = start(argv, log)
    kills, resumed_from, notes = 0, [], 0
    try:
        wait_for(
            lambda: list(runs.glob("*/checkpoints/model_vecnormalize_*_steps.json")), proc, log
        )
        time.sleep(rng.uniform(0, 1.0))
        proc.kill()
        proc.wait()
        kills += 1
        run = only_run(runs)
        for i in range(1, 100):
            expected = newest_complete_pair(run)
            assert expected is not None, (
                i,
                sorted(p.name for p in (run / "checkpoints").iterdir()),
            )
            log = tmp_path / f"log-{i}.txt"
            proc = start(["train/ppo.py", "--resume", str(run)], log)
            m = wait_for(lambda: resuming_line(run, log), proc, log)  # noqa: B023
            assert m.group(1) == expected.name, (i, m.group(0), expected)  # i: the resume
            resumed_from.append(int(m.group(2)))
            if kills >= N_KILLS:
                break
            # mostly within training (1024 steps between checkpoints take ~0.4 s), at times
            # later: the final evaluation and save
            time.sleep(rng.uniform(0, 0.8) if rng.random() < 0.7 else rng.uniform(0.8, 3.0))
            if proc.poll() is None:
                proc.kill()
                kills += 1
            assert proc.wait() in (0, -signal.SIGKILL), f"resume {i}: " + log.read_text()[-3000:]
            notes += log.read_text().count("note: ")
        assert proc.wait(timeout=240) == 0, log.read_text()[-3000:]
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    output = log.read_text()
    assert f"saved {run / 'model.zip'}" in output
    print(f"\n{kills} SIGKILLs, {len(resumed_from)} resumes from {resumed_from}, {notes} notes")
    # the final folder is valid: the model and its statistics load, every file parses
    agent = make_agent(f"sb3:{run / 'model.zip'}", "nominal")
    assert getattr(agent, "normalizer", None) is not None
    read_vecnormalize_json(run / "vecnormalize.json", (25,))
    meta = json.loads((run / "run.json").read_text())
    assert meta["training"]["timesteps"] == agent.model.num_timesteps >= 8192  # type: ignore[attr-defined]
    assert json.loads((run / "evaluation.json").read_text())["model"] == str(run / "model.zip")
    steps = [
        p["timesteps"] for p in json.loads((run / "learning_curve.json").read_text())["points"]
    ]
    assert steps == sorted(steps)
    assert not list(run.rglob("*.tmp-*"))  # no partial write left
    for model in (run / "checkpoints").glob("*.zip"):  # every file whole: atomic writes
        with zipfile.ZipFile(model) as archive:
            assert archive.testzip() is None, model
    for stats in (run / "checkpoints").glob("*.json"):
        read_vecnormalize_json(stats, (25,))
    RunLock(run).release()  # and the lock is free


def _long_resume(src: Path, tmp_path: Path) -> Path:
    """A copy of a run folder whose run.json budget keeps a resume training for minutes."""
    run = Path(shutil.copytree(src, tmp_path / src.name))
    meta = json.loads((run / "run.json").read_text())
    meta["args"].update(total_timesteps=1_000_000, eval_freq=1_000_000)
    (run / "run.json").write_text(json.dumps(meta))
    return run


@pytest.mark.xdist_group("smoke-ppo")
@pytest.mark.slow
def test_a_second_resume_of_a_folder_in_use_refuses_naming_the_holder(
    ppo_trained: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    run = _long_resume(ppo_trained, tmp_path)
    log = tmp_path / "first.txt"
    first = start(["train/ppo.py", "--resume", str(run)], log)
    try:
        wait_for(lambda: resuming_line(run, log), first, log)
        # training (Ctrl-C checkpoints only there): the first checkpoint of this session
        stats = run / "checkpoints" / "model_vecnormalize_1536_steps.json"
        wait_for(stats.is_file, first, log)
        t0 = time.monotonic()
        message = exit_message(["train/ppo.py", "--resume", str(run)], monkeypatch)
        print(f"\nthe second --resume refused in {time.monotonic() - t0:.2f} s: {message}")
        assert message.startswith(f"error: --resume: {run} is in use by "), message
        assert f"pid {first.pid} on host {socket.gethostname()}" in message, message
        assert first.poll() is None  # the first one trains on
        first.send_signal(signal.SIGINT)
        assert first.wait(timeout=120) == 130, log.read_text()[-3000:]
    finally:
        if first.poll() is None:
            first.kill()
            first.wait()
    # the folder is valid: its newest pair is the first one's interrupted checkpoint
    newest = newest_complete_pair(run)
    assert newest is not None and newest.name.startswith("model_interrupted_"), newest
    assert PPO.load(newest).num_timesteps == int(newest.name.split("_")[2])
    assert not list(run.rglob("*.tmp-*"))
    RunLock(run).release()


@pytest.mark.xdist_group("smoke-ppo")
@pytest.mark.slow
def test_resume_skips_incomplete_and_unreadable_checkpoints(
    ppo_trained: Path,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    run = Path(shutil.copytree(ppo_trained, tmp_path / ppo_trained.name))
    ckpts = run / "checkpoints"
    # the newest: a model without its statistics (killed between the two renames) …
    incomplete = ckpts / "model_interrupted_1024_steps.zip"
    shutil.copy(ckpts / "model_1024_steps.zip", incomplete)
    # … the next: a truncated zip (what a non-atomic write killed midway leaves) …
    truncated = ckpts / "model_1024_steps.zip"
    truncated.write_bytes(truncated.read_bytes()[:5000])
    # … and a partial write of a killed process
    (ckpts / ".model_512_steps.zip.tmp-99999-0000abcd").write_bytes(b"PK")
    monkeypatch.chdir(ROOT)
    argv = ["train/ppo.py", "--resume", str(run), "--final-scenarios", "nominal"]
    monkeypatch.setattr(sys, "argv", argv)
    runpy.run_path(str(ROOT / "train/ppo.py"), run_name="__main__")
    out = capsys.readouterr().out
    assert f"note: removed {ckpts / '.model_512_steps.zip.tmp-99999-0000abcd'}" in out
    assert f"note: skipped {incomplete} has no statistics" in out, out
    assert f"note: skipped {truncated} is unreadable" in out, out
    assert f"resuming {run} from model_512_steps.zip (512 steps)" in out, out
    assert "note: dropped" in out  # the curve's points after 512 steps
    steps = [
        p["timesteps"] for p in json.loads((run / "learning_curve.json").read_text())["points"]
    ]
    assert steps == sorted(steps) and steps[-1] == PPO.load(run / "model.zip").num_timesteps


@pytest.mark.slow
@pytest.mark.parametrize("path", [GENERALIST_YAML, GENERALIST_MLP_YAML], ids=["gain", "mlp"])
def test_the_generalist_recipe_trains_on_v1_and_evaluates(tmp_path: Path, path: Path) -> None:
    # randomized-wide with the limits observed: the model takes (28,), its final evaluation
    # (v1 rollouts, the baselines beside it) completes, and sb3:PATH loads it
    extra = ("--scenario", "randomized-wide", "--env-version", "1")
    run, _ = tiny_training("train/ppo.py", path, tmp_path / "runs", *extra)
    assert run.name.startswith("randomized-wide__ppo__0__")
    assert json.loads((run / "run.json").read_text())["args"]["env_version"] == 1
    assert (run / "evaluation.json").is_file()
    from dg_env.agents import make_agent

    agent = make_agent(f"sb3:{run / 'model.zip'}", "nominal")
    assert agent.observation_dim == 28
