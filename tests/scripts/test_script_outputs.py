"""Smoke: every script in ``train/``, ``eval/`` and ``tools/`` runs from any directory with its
default output arguments at tiny sizes, writes under ``runs/`` of the current directory, and
leaves the repository's ``git status`` as it found it."""

from __future__ import annotations

from pathlib import Path

import pytest
from clean_runs import run_cleanly

ROOT = Path(__file__).resolve().parents[2]
TINY_TRAIN = ["--total-timesteps", "2048", "--n-envs", "4", "--eval-freq", "1024"]
TINY_TRAIN += ["--eval-episodes", "5", "--final-episodes", "5", "--final-scenarios", "paper"]

SCRIPTS: dict[str, list[str]] = {
    "train/ppo.py": TINY_TRAIN,
    "train/sac.py": [*TINY_TRAIN, "--checkpoint-freq", "1024"],
    "train/td3.py": [*TINY_TRAIN, "--checkpoint-freq", "1024"],
    "eval/evaluate.py": ["--agents", "fixed-gain,zero", "--scenarios", "paper", "--episodes", "5"],
    "eval/dual_bound.py": ["--episodes", "10", "--scenarios", "nominal,nominal-urban"],
    "eval/reference_costs.py": ["--scenarios", "paper", "--episodes", "10", "--max-episodes", "10"],
    "eval/reproduce_paper.py": ["--runs", "8"],
    "eval/sweep.py": ["--episodes", "2", "--heading-step-deg", "180", "--latitudes-deg", "0", "60"],
    "eval/bench_env.py": [
        *("--repeats", "1", "--single-steps", "20", "--sync-envs", "2", "--native-envs", "8"),
        *("--min-env-steps", "50", "--reference-envs", "2", "--randomized-envs", "0"),
        *("--train-steps", "0"),
    ],
    "eval/bench_randomized.py": ["--num-envs", "8", "--episodes", "1", "--repeats", "1"],
    "eval/time_to_target.py": [
        *("--recipes", "ppo", "--seeds", "0", "--total-timesteps", "2048", "--eval-freq", "1024"),
        *("--target", "10"),
    ],
    "eval/bench_grid.py": [
        *("--seeds", "0", "--parallel", "1", "--total-timesteps", "1024", "--n-envs", "4"),
    ],
    "train/ppo_weave.py": ["--total-timesteps", "2048", "--episodes", "4"],
    "train/td3_weave.py": ["--total-timesteps", "1200", "--episodes", "4"],
    "train/bc_weave.py": ["--teacher-episodes", "2", "--epochs", "2", "--episodes", "4"],
    "eval/evaluate_weave.py": [
        *("--amplitudes-deg", "10", "--periods-s", "30", "--thresholds-arcmin", "5"),
        *("--grid-episodes", "4", "--episodes", "4", "--scenarios", "weave-heading-1deg"),
    ],
    "eval/plan_weave.py": [
        *("--scenarios", "weave-heading-1deg", "--max-iterations", "1", "--spacing", "60"),
        *("--episodes", "4"),
    ],
    "tools/regenerate_docs.py": [],
    "tools/check_size.py": [],
    "tools/compile_kernels.py": [],
}
"""Each script with tiny sizes; none is given an output argument."""


def test_every_script_is_covered() -> None:
    scripts = {
        str(p.relative_to(ROOT))
        for folder in ("train", "eval", "tools")
        for p in (ROOT / folder).glob("*.py")
    }
    assert scripts == set(SCRIPTS) | ELSEWHERE


ELSEWHERE = {"train/search.py", "train/rllib_ppo.py", "eval/results.py", "eval/bench_memory.py"}
"""Scripts whose acceptance runs elsewhere do this check there (through
:func:`clean_runs.run_cleanly`), on the same run: tests/distributed/test_distributed.py, and
tests/envs/test_vector_env.py for eval/bench_memory.py."""


ON_RAY = {"eval/bench_grid.py"}
"""Scripts that start a local Ray: they run on one pytest-xdist worker, one at a time (with the
Ray tests of tests/distributed/test_distributed.py)."""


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
