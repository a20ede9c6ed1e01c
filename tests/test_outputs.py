"""Smoke: every script in ``train/``, ``eval/`` and ``tools/`` runs from any directory with its
default output arguments at tiny sizes, writes under ``runs/`` of the current directory, and
leaves the repository's ``git status`` as it found it."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TINY_TRAIN = ["--total-timesteps", "2048", "--n-envs", "4", "--eval-freq", "1024"]
TINY_TRAIN += ["--eval-episodes", "5", "--final-episodes", "5", "--final-scenarios", "paper"]

SCRIPTS: dict[str, list[str]] = {
    "train/ppo.py": TINY_TRAIN,
    "train/sac.py": [*TINY_TRAIN, "--checkpoint-freq", "1024"],
    "train/td3.py": [*TINY_TRAIN, "--checkpoint-freq", "1024"],
    "eval/evaluate.py": ["--agents", "fixed-gain,zero", "--scenarios", "paper", "--episodes", "5"],
    "eval/reference_costs.py": ["--scenarios", "paper", "--episodes", "10", "--max-episodes", "10"],
    "eval/reproduce_paper.py": ["--runs", "8"],
    "eval/sweep.py": ["--episodes", "2", "--heading-step-deg", "180", "--latitudes-deg", "0", "60"],
    "eval/bench_env.py": [
        *("--repeats", "1", "--single-steps", "20", "--sync-envs", "2", "--native-envs", "8"),
        *("--min-env-steps", "50", "--reference-envs", "2", "--randomized-envs", "0"),
        *("--train-steps", "0"),
    ],
    "eval/bench_randomized.py": ["--num-envs", "8", "--episodes", "1", "--repeats", "1"],
    "eval/results.py": [
        *("--algos", "ppo", "--seeds", "0", "--scenarios", "paper", "--episodes", "5"),
        *("--total-timesteps", "1024", "--parallel", "1"),
    ],
    "eval/bench_grid.py": [
        *("--seeds", "0", "--parallel", "1", "--total-timesteps", "1024", "--n-envs", "4"),
    ],
    "train/ppo_weave.py": ["--total-timesteps", "2048", "--episodes", "4"],
    "train/td3_weave.py": ["--total-timesteps", "1200", "--episodes", "4"],
    "eval/evaluate_weave.py": [
        *("--amplitudes-deg", "10", "--periods-s", "30", "--thresholds-arcmin", "5"),
        *("--grid-episodes", "4", "--episodes", "4", "--scenarios", "weave-heading-1deg"),
    ],
    "tools/regenerate_docs.py": [],
}
"""Each script with tiny sizes; none is given an output argument."""


def _git_status() -> str:
    done = subprocess.run(
        ["git", "status", "--porcelain", "--untracked-files=all"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    )
    return done.stdout


def test_every_script_is_covered() -> None:
    scripts = {
        str(p.relative_to(ROOT))
        for folder in ("train", "eval", "tools")
        for p in (ROOT / folder).glob("*.py")
    }
    assert scripts == set(SCRIPTS) | ELSEWHERE


ELSEWHERE = {"train/search.py", "train/rllib_ppo.py"}
"""Scripts whose acceptance runs in tests/test_distributed.py do this check there (through
:func:`run_cleanly`), on the same run."""


def run_cleanly(script: str, args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    """Run ``script`` from ``cwd`` (not the repository: scripts work from any directory) and
    assert that it exits 0, leaves the repository's git status as it was and writes only under
    ``cwd/runs`` (nothing at all for the scripts that only print)."""
    before = _git_status()
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    done = subprocess.run(
        [sys.executable, str(ROOT / script), *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert done.returncode == 0, f"{script}:\n{done.stdout[-2000:]}\n{done.stderr[-4000:]}"
    assert _git_status() == before, f"{script} changed the repository's files"
    written = [p for p in cwd.rglob("*") if p.is_file()]
    if script != "tools/regenerate_docs.py" and not script.endswith("bench_randomized.py"):
        assert written and all(p.relative_to(cwd).parts[0] == "runs" for p in written), (
            script,
            [str(p.relative_to(cwd)) for p in written][:10],
        )
    else:  # these only print
        assert not written, [str(p) for p in written]
    return done


ON_RAY = {"eval/results.py", "eval/bench_grid.py"}
"""Scripts that start a local Ray: they run on one pytest-xdist worker, one at a time."""


@pytest.mark.slow
@pytest.mark.parametrize(
    "script",
    [
        pytest.param(s, marks=pytest.mark.xdist_group("ray")) if s in ON_RAY else s
        for s in sorted(SCRIPTS)
    ],
)
def test_script_default_outputs_leave_the_repository_clean(script: str, tmp_path: Path) -> None:
    run_cleanly(script, SCRIPTS[script], tmp_path)
