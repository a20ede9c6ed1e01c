"""Ray (the sweep extra): the results grid on Tune, interrupted and restored; the Optuna +
ASHA search; RLlib's PPO and its agent; and every other feature without Ray.

The acceptance runs go through the scripts, from a temporary folder with their default output
folders (:func:`clean_runs.run_cleanly`: exit 0, the repository's git status unchanged,
files only under ``runs/``), at tiny sizes: they check the machinery, not the policies.
"""

from __future__ import annotations

import json
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from clean_runs import ROOT, git_status, run_cleanly
from policy_tampering import contents, generic_tamperings
from stable_baselines3 import PPO

from dg_env.distributed import INSTALL_HINT
from dg_env.distributed.grid import grid_name
from dg_env.distributed.tune_search import SEARCH_SPACES, apply, write_searched
from dg_env.files.package_data import TRAIN_CONFIG_DIR
from dg_env.training import load_hyperparameters

ON_RAY = pytest.mark.xdist_group("ray")
"""The mark of the tests that start a local Ray: one at a time, on one pytest-xdist worker (with
the scripts on Ray of tests/scripts/test_script_outputs.py); the others here need no group."""

ENV = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MPLBACKEND": "Agg"}

# --- exact: the pieces without Ray -------------------------------------------------------------


def test_apply_sets_dotted_keys_and_the_normalizing_gamma() -> None:
    base = yaml.safe_load((TRAIN_CONFIG_DIR / "ppo.yaml").read_text())
    out = apply(base, {"policy_kwargs.log_std_init": np.float64(-1.23456), "gamma": 0.8})
    assert out["policy_kwargs"]["log_std_init"] == -1.235  # 4 significant digits, a float
    assert type(out["policy_kwargs"]["log_std_init"]) is float
    assert out["gamma"] == 0.8 and out["normalize"]["gamma"] == 0.8
    assert out["policy_kwargs"]["net_arch"] == base["policy_kwargs"]["net_arch"]
    assert base["gamma"] == 0.6  # the base is not modified


def test_every_search_space_writes_a_loadable_file(tmp_path: Path) -> None:
    # the extreme values of every searched key, written over the bundled base file, load
    from dg_env.agents.sb3_model import KNOWN_ALGORITHMS

    for algo, space in SEARCH_SPACES.items():
        for end in (0, -1):
            values = {
                k: (b[0][end] if kind == "choice" else b[end] - (kind == "randint" and end == -1))
                for k, (kind, *b) in space.items()
            }
            out = tmp_path / f"{algo}{end}.yaml"
            write_searched(out, TRAIN_CONFIG_DIR / f"{algo}.yaml", values, ["provenance", "x"])
            assert out.read_text().startswith("# provenance\n# x\n")
            hyper = load_hyperparameters(out, KNOWN_ALGORITHMS[algo.upper()])
            assert hyper.raw["learning_rate"] == values["learning_rate"]


def test_grid_names_follow_the_definition() -> None:
    a = grid_name({"jobs": [["ppo", 0]], "total_timesteps": 0})
    assert a == grid_name({"total_timesteps": 0, "jobs": [["ppo", 0]]})
    assert a != grid_name({"jobs": [["ppo", 1]], "total_timesteps": 0})
    assert re.fullmatch(r"grid-[0-9a-f]{12}", a)


@pytest.mark.slow
def test_rllib_agent_names_its_missing_checkpoint(tmp_path: Path) -> None:
    from dg_env.agents import make_agent

    with pytest.raises(ValueError, match="after 'rllib:'"):
        make_agent("rllib:", "nominal")
    with pytest.raises(FileNotFoundError, match="no RLlib module"):
        make_agent(f"rllib:{tmp_path}", "nominal")


def test_rllib_env_creator_refuses_unknown_keys() -> None:
    from dg_env.distributed.rllib import make_env

    env = make_env({"scenario": "paper", "observe_limits": True})
    assert env.observation_space.shape == (28,)
    with pytest.raises(ValueError, match="unknown keys \\['senario'\\]"):
        make_env({"senario": "paper"})


# --- without Ray -------------------------------------------------------------------------------

BLOCK_RAY = """
import importlib.abc, sys
class _NoRay(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name == "ray" or name.startswith("ray."):
            raise ImportError(f"No module named {name!r} (hidden by the test)")
sys.meta_path.insert(0, _NoRay())
"""


@pytest.mark.slow
def test_without_ray_everything_else_works_and_the_entry_points_say_how_to_install(
    tmp_path: Path,
) -> None:
    (tmp_path / "sitecustomize.py").write_text(BLOCK_RAY)
    env = {**ENV, "PYTHONPATH": str(tmp_path)}

    def run(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [sys.executable, *args], cwd=tmp_path, env=env, capture_output=True, text=True
        )

    ok = run(
        "-c",
        "import dg_env, dg_env.agents, dg_env.training, dg_env.distributed, gymnasium as gym\n"
        "from dg_env.distributed import require_ray\n"
        "try:\n    import ray\nexcept ImportError:\n    print('no ray')\n"
        "env = gym.make('DirectionalGyro-v1'); env.reset(seed=0)\n"
        "env.step(env.action_space.sample())",
    )
    assert ok.returncode == 0 and "no ray" in ok.stdout, ok.stderr[-2000:]
    commands = [
        ["train/search.py", "--trials", "1", "--budget", "10"],
        ["train/rllib_ppo.py", "--iterations", "1"],
        ["eval/results.py", "--algos", "ppo", "--seeds", "0", "--scenarios", "paper"],
    ]
    # each entry point as its __main__, with --help and without, in one interpreter where Ray is
    # hidden (SystemExit's code and stderr as the interpreter would report them)
    runs = [[str(ROOT / c[0]), *c[1:], "--help"] for c in commands]
    runs += [[str(ROOT / c[0]), *c[1:]] for c in commands]
    done = run("-c", ENTRY_POINTS, json.dumps(runs))
    assert done.returncode == 0, done.stderr[-2000:]
    results = json.loads(done.stdout.splitlines()[-1])
    for argv, (code, err) in zip(runs, results, strict=True):
        if argv[-1] == "--help":
            assert code == 0, (argv, err[-2000:])  # the help needs no Ray
        else:
            assert code not in (0, None), argv
            assert INSTALL_HINT in err and "Traceback" not in err, (argv, err[-2000:])


ENTRY_POINTS = """
import contextlib, io, json, runpy, sys
results = []
for argv in json.loads(sys.argv[1]):
    sys.argv = argv
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            runpy.run_path(argv[0], run_name="__main__")
            code = 0
        except SystemExit as stop:
            code = stop.code
        except BaseException:
            import traceback
            traceback.print_exc(file=err)
            code = 1
    if isinstance(code, str):  # what the interpreter prints for SystemExit("message")
        err.write(code + "\\n")
        code = 1
    results.append([code, err.getvalue()])
print(json.dumps(results))
"""
"""Runs each argv of ``sys.argv[1]`` (JSON) as ``__main__`` in this interpreter and prints the
exit codes and stderr, as JSON."""


# --- the grid on Tune --------------------------------------------------------------------------

GRID = [
    *("--algos", "ppo,ppo-generalist", "--seeds", "0,1", "--scenarios", "nominal,paper"),
    *("--episodes", "5", "--total-timesteps", "1024", "--n-envs", "4", "--parallel", "1"),
]
"""2 seeds × 2 training scenarios (nominal for ppo, randomized-wide for the generalist),
evaluated on 2 scenarios; one trial at a time, so that the interruption falls between trials."""


def _finished(runs: Path) -> list[Path]:
    return sorted(r for r in runs.glob("*__*__*") if (r / "evaluation.json").is_file())


@ON_RAY
@pytest.mark.slow
def test_the_grid_interrupted_and_restored_does_not_rerun_completed_trials(
    tmp_path: Path,
) -> None:
    runs = tmp_path / "runs" / "results"  # eval/results.py's default --runs-dir
    # the run_cleanly check of eval/results.py (tests/scripts/test_script_outputs.py's): from
    # before the interrupted run (run_cleanly below checks from the restored run's start)
    status = git_status()
    first = subprocess.Popen(
        [sys.executable, str(ROOT / "eval" / "results.py"), *GRID],
        cwd=tmp_path,
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    t0 = time.monotonic()
    while not _finished(runs) and first.poll() is None and time.monotonic() - t0 < 240:
        time.sleep(0.2)
    assert first.poll() is None, "the grid ended before it could be interrupted"
    os.killpg(first.pid, signal.SIGINT)  # Ctrl-C
    out, _ = first.communicate(timeout=120)
    assert first.returncode == 130, out[-3000:]
    assert "the same command continues it" in out
    done = _finished(runs)
    assert 1 <= len(done) < 4, [d.name for d in done]
    stamps = {d: (d / "model.zip").stat().st_mtime_ns for d in done}
    logs = {p: p.stat().st_mtime_ns for p in runs.glob("*.log")}

    again = run_cleanly("eval/results.py", GRID, tmp_path)
    assert git_status() == status, "eval/results.py changed the repository's files"
    assert "restoring the interrupted grid" in again.stdout
    # the completed trials kept their runs: not trained again (one folder each, untouched)
    for d, stamp in stamps.items():
        _, algo, seed, _ = d.name.split("__")
        assert len(list(runs.glob(f"{d.name.split('__')[0]}__{algo}__{seed}__*"))) == 1
        assert (d / "model.zip").stat().st_mtime_ns == stamp
    for log, stamp in logs.items():
        if log.stem in {_recipe_seed(d) for d in done}:
            assert log.stat().st_mtime_ns == stamp, log
    assert len(_finished(runs)) == 4
    # where each trial ran: the local node of the run that finished it (each run of the
    # command starts its own local Ray, so the trials restored from the first run keep its node)
    (placement,) = runs.glob("tune/*/placement.json")
    nodes = json.loads(placement.read_text())["nodes"]
    assert sorted(nodes) == ["ppo-0", "ppo-1", "ppo-generalist-0", "ppo-generalist-1"]
    assert 1 <= len(set(nodes.values())) <= 2 and all(nodes.values()), nodes
    assert f"4 trials ran on {len(set(nodes.values()))} Ray node" in again.stdout
    # the page in today's layout: the committed page's sections, every policy of the grid
    page = next((tmp_path / "runs" / "results").glob("*/results.md")).read_text()
    committed = (ROOT / "docs" / "results.md").read_text()
    sections = [
        re.findall(r"^## .*$", text.split("## Full tables")[0], re.M) for text in (page, committed)
    ]
    assert sections[0] == sections[1] and len(sections[0]) >= 5
    for policy in ("ppo-s0", "ppo-s1", "ppo-generalist-s0", "ppo-generalist-s1"):
        assert f"| {policy} | nominal |" in page and f"| {policy} | paper |" in page
    results = json.loads(next((tmp_path / "runs" / "results").glob("*/results.json")).read_text())
    assert sorted(results["runs"]) == ["ppo-generalist-s0", "ppo-generalist-s1", "ppo-s0", "ppo-s1"]


def _recipe_seed(run: Path) -> str:
    scenario, _, seed, _ = run.name.split("__")
    return f"{'ppo-generalist' if scenario == 'randomized-wide' else 'ppo'}-{seed}"


# --- the search --------------------------------------------------------------------------------


@ON_RAY
@pytest.mark.slow
def test_a_tiny_search_with_asha_writes_a_loadable_file(tmp_path: Path) -> None:
    args = ["--trials", "3", "--budget", "4096", "--n-envs", "4", "--eval-episodes", "5"]
    (tmp_path / "runs").mkdir()
    args += ["--final-episodes", "5", "--save-as", "runs/ppo-searched.yaml"]
    done = run_cleanly("train/search.py", args, tmp_path)
    (out,) = (tmp_path / "runs" / "search").glob("*/ppo-nominal.yaml")
    hyper = load_hyperparameters(out, PPO)
    search = json.loads((out.parent / "search.json").read_text())
    trials = search["trials"]
    assert len(trials) == 3 and all(t["error"] is None for t in trials)
    full = [t for t in trials if t["final_minus_fixed_gain"] is not None]
    best = max(full, key=lambda t: t["minus_fixed_gain"])
    for key, value in best["values"].items():
        *parents, leaf = key.split(".")
        node = hyper.raw
        for p in parents:
            node = node[p]
        assert node[leaf] == pytest.approx(value, rel=1e-3), key
    assert hyper.raw["n_envs"] == 4  # as searched
    text = out.read_text()
    assert "3 trials (Optuna TPE, seed 0) of 4096 env steps" in text and "ASHA" in text
    assert f"{best['minus_fixed_gain']:+.1f}" in text and "wrote" in done.stdout
    assert (tmp_path / "runs" / "ppo-searched.yaml").read_text() == text


# --- RLlib -------------------------------------------------------------------------------------


@ON_RAY
@pytest.mark.slow
def test_rllib_two_iterations_on_two_runners_then_a_paired_evaluation(tmp_path: Path) -> None:
    args = ["--env-runners", "2", "--envs-per-runner", "2", "--iterations", "2"]
    args += ["--train-batch", "400", "--minibatch", "100", "--epochs", "2"]
    args += ["--eval-episodes", "10", "--eval-scenarios", "nominal"]
    done = run_cleanly("train/rllib_ppo.py", args, tmp_path)
    (out,) = (tmp_path / "runs" / "rllib").glob("*")
    progress = json.loads((out / "progress.json").read_text())
    assert [p["iteration"] for p in progress] == [1, 2]
    assert progress[-1]["env_steps"] >= 800
    results = json.loads((out / "evaluation.json").read_text())["scenarios"]["nominal"]
    assert results["episodes"] == 10
    d = results["agents"]["rllib-ppo"]["return_minus_reference"]
    assert np.isfinite([d["value"], d["ci_low"], d["ci_high"]]).all()
    assert "rllib-ppo − fixed-gain" in done.stdout
    # the checkpoint as an agent on the predict protocol: shapes, clipping, determinism
    from dg_env.agents import agent_factory, make_agent
    from dg_env.agents.model_files import UnsafeModelFileError
    from dg_env.agents.rllib_agent import POLICY_NET, POLICY_WEIGHTS

    agent = make_agent(f"rllib:{out / 'checkpoint'}", "nominal")
    obs = np.random.default_rng(0).normal(size=(7, 25)).astype(np.float32)
    a1, state = agent.predict(obs, deterministic=True)
    a2, _ = agent.predict(obs[0])
    assert a1.shape == (7, 3) and a1.dtype == np.float32 and state is None
    assert np.all(np.abs(a1) <= 1) and np.allclose(a1[0], a2, rtol=0, atol=1e-6)
    assert agent.layers is not None  # the readable copy of the policy: nothing unpickled
    # RLlib's own module (its pickles, with the opt-in) acts as the readable copy
    bare = tmp_path / "runs" / "bare"
    shutil.copytree(out / "checkpoint", bare)
    (bare / POLICY_NET).unlink()
    (bare / POLICY_WEIGHTS).unlink()
    with pytest.raises(UnsafeModelFileError, match=r"allow_pickle=True"):
        make_agent(f"rllib:{bare}", "nominal")
    module = agent_factory(allow_pickle=True)(f"rllib:{bare}", "nominal")
    assert np.allclose(module.predict(obs, deterministic=True)[0], a1, rtol=0, atol=1e-5)
    # the trained checkpoint's readable policy tampered (tests/policy_tampering.py): each copy
    # refused, naming it; none falls back to the pickles
    tamperings = generic_tamperings(random.Random(20261225))
    for i, tamper in enumerate(tamperings):
        copy = tmp_path / "runs" / f"tampered-{i}"
        shutil.copytree(out / "checkpoint", copy)
        before = contents(copy)
        tamper(copy)
        assert contents(copy) != before, f"tampering {i} changed nothing"
        with pytest.raises(ValueError, match=re.escape(str(copy))):
            make_agent(f"rllib:{copy}", "nominal")
            pytest.fail(f"tampering {i} was loaded")
        shutil.rmtree(copy)
    # and eval/evaluate.py takes the checkpoint as train/rllib_ppo.py says
    printed = (out / "checkpoint").relative_to(tmp_path)  # as the run was asked: relative
    assert f"eval/evaluate.py --agents rllib:{printed},fixed-gain,lqg" in done.stdout
    args = ["--agents", f"rllib:{out / 'checkpoint'},fixed-gain,lqg", "--scenarios", "nominal"]
    args += ["--episodes", "5", "--out-dir", "runs/evaluate"]
    run_cleanly("eval/evaluate.py", args, tmp_path)
    table = json.loads((tmp_path / "runs" / "evaluate" / "evaluation.json").read_text())
    assert f"rllib:{out / 'checkpoint'}" in table["scenarios"]["nominal"]["agents"]
