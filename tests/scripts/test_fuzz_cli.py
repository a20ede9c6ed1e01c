"""Command-line abuse: every script refuses a bad argument before any work, with an exit
message that names the argument at fault (no raw traceback, no run that starts and then fails).

The scripts run in-process (``runpy``) from a temporary directory, so nothing lands in the
repository and each case costs milliseconds."""

from __future__ import annotations

import contextlib
import io
import runpy
import sys
from collections import Counter
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[2]

CASES: list[tuple[str, str, str]] = [
    # (script, arguments, the flag the message must name)
    ("eval/evaluate.py", "--seed -1", "--seed"),
    ("eval/evaluate.py", "--n-boot 0", "--n-boot"),
    ("eval/evaluate.py", "--n-boot 1000000000", "--n-boot"),
    ("eval/evaluate.py", "--episodes 3", "--episodes"),
    ("eval/evaluate.py", "--episodes -1", "--episodes"),
    ("eval/evaluate.py", "--episodes 10000000", "--episodes"),
    ("eval/evaluate.py", "--episodes abc", "--episodes"),
    ("eval/evaluate.py", "--agents ,", "--agents"),
    ("eval/evaluate.py", "--agents nope", "--agents"),
    ("eval/evaluate.py", "--agents sb3:/nonexistent/model.zip", "--agents"),
    ("eval/evaluate.py", "--scenarios nope", "--scenarios"),
    ("eval/evaluate.py", "--out-dir /proc/dg-env/x", "--out-dir"),
    ("eval/reproduce_paper.py", "--runs 1", "--runs"),
    ("eval/reproduce_paper.py", "--runs 1000000000", "--runs"),
    ("eval/reproduce_paper.py", "--seed -1", "--seed"),
    ("eval/reproduce_paper.py", "--gains 1 2", "--gains"),
    ("eval/reproduce_paper.py", "--gains nan 1 1", "--gains"),
    ("eval/reproduce_paper.py", "--paper-values /nonexistent.yaml", "--paper-values"),
    ("eval/reproduce_paper.py", "--out-dir /proc/dg-env/x", "--out-dir"),
    ("eval/sweep.py", "--episodes 1", "--episodes"),
    ("eval/sweep.py", "--heading-step-deg 0", "--heading-step-deg"),
    ("eval/sweep.py", "--heading-step-deg nan", "--heading-step-deg"),
    ("eval/sweep.py", "--latitudes-deg 0 95", "--latitudes-deg"),
    ("eval/sweep.py", "--agent nope", "--agent"),
    ("eval/sweep.py", "--scenario nope", "--scenario"),
    ("eval/sweep.py", "--seed -2", "--seed"),
    ("eval/dual_bound.py", "--episodes 5", "--episodes"),
    ("eval/dual_bound.py", "--episodes 100000000", "--episodes"),
    ("eval/dual_bound.py", "--scenarios nope", "--scenarios"),
    ("eval/dual_bound.py", "--scenarios paper", "--scenarios"),
    ("eval/dual_bound.py", "--seed -3", "--seed"),
    ("eval/dual_bound.py", "--out-dir /proc/dg-env/x", "--out-dir"),
    ("eval/reference_costs.py", "--episodes 5", "--episodes"),
    ("eval/reference_costs.py", "--episodes 100 --max-episodes 50", "--max-episodes"),
    ("eval/reference_costs.py", "--max-episodes 100000000", "--max-episodes"),
    ("eval/reference_costs.py", "--scenarios nope", "--scenarios"),
    ("eval/reference_costs.py", "--seed -3", "--seed"),
    ("eval/reference_costs.py", "--scenarios paper --table /proc/dg-env/t.json", "--table"),
    ("eval/results.py", "--seeds x", "--seeds"),
    ("eval/results.py", "--seeds 100", "--seeds"),
    ("eval/results.py", "--seeds ,", "--seeds"),
    ("eval/results.py", "--parallel -1", "--parallel"),
    ("eval/results.py", "--cpus-per-trial 0", "--cpus-per-trial"),
    ("eval/bench_grid.py", "--algos nope", "--algos"),
    ("eval/bench_grid.py", "--seeds 100", "--seeds"),
    ("eval/bench_grid.py", "--parallel 0", "--parallel"),
    ("train/search.py", "--algo nope", "--algo"),
    ("train/search.py", "--trials 0", "--trials"),
    ("train/search.py", "--budget 5 --grace 10", "--grace"),
    ("train/search.py", "--scenario nope", "--scenario"),
    ("train/search.py", "--hyperparameters /nonexistent.yaml", "--hyperparameters"),
    ("train/search.py", "--out-dir /proc/dg-env/x", "--out-dir"),
    ("train/search.py", "--save-as searched.txt", "--save-as"),
    ("train/search.py", "--save-as /nonexistent/s.yaml", "--save-as"),
    ("train/rllib_ppo.py", "--env-runners -1", "--env-runners"),
    ("train/rllib_ppo.py", "--train-batch 5 --minibatch 10", "--minibatch"),
    ("train/rllib_ppo.py", "--scenario nope", "--scenario"),
    ("train/rllib_ppo.py", "--eval-scenarios nope", "--eval-scenarios"),
    ("eval/results.py", "--algos nope --seeds 0", "--algos"),
    ("eval/results.py", "--scenarios nope", "--scenarios"),
    ("eval/results.py", "--render-only --out-dir /nonexistent", "--render-only"),
    ("eval/bench_env.py", "--native-envs 0", "--native-envs"),
    ("eval/bench_env.py", "--repeats 0", "--repeats"),
    ("eval/bench_env.py", "--action-scale inf", "--action-scale"),
    ("eval/bench_env.py", "--scenario nope", "--scenario"),
    ("eval/bench_env.py", "--native-envs 1 --output /proc/dg-env/p.md", "--output"),
    ("eval/bench_randomized.py", "--num-envs 0", "--num-envs"),
    ("eval/bench_randomized.py", "--num-envs 1000000000", "--num-envs"),
    ("eval/bench_randomized.py", "--scenario nope", "--scenario"),
    ("eval/time_to_target.py", "--target 0", "--target"),
    ("eval/time_to_target.py", "--recipes nope", "--recipes"),
    ("eval/time_to_target.py", "--seeds 100", "--seeds"),
    ("eval/time_to_target.py", "--runs /nonexistent/run", "--runs"),
    ("eval/time_to_target.py", "--out-dir /proc/dg-env/x", "--out-dir"),
    ("eval/bench_memory.py", "--num-envs 99", "--num-envs"),
    ("eval/bench_memory.py", "--steps 0", "--steps"),
    ("eval/bench_memory.py", "--scenarios nope", "--scenarios"),
    ("eval/bench_memory.py", "--scenarios weave-randomized --num-envs 1048576", "--num-envs"),
    ("train/ppo.py", "--seed 100", "--seed"),
    ("train/ppo.py", "--seed -1", "--seed"),
    ("train/ppo.py", "--eval-episodes 1", "--eval-episodes"),
    ("train/ppo.py", "--total-timesteps -5", "--total-timesteps"),
    ("train/ppo.py", "--n-envs -1", "--n-envs"),
    ("train/ppo.py", "--eval-freq 0", "--eval-freq"),
    ("train/ppo.py", "--checkpoint-freq 0", "--checkpoint-freq"),
    ("train/ppo.py", "--threads 0", "--threads"),
    ("train/ppo.py", "--final-episodes 0", "--final-episodes"),
    ("train/ppo.py", "--final-scenarios nope", "--final-scenarios"),
    ("train/ppo.py", "--scenario nope", "--scenario"),
    ("train/ppo.py", "--runs-dir /proc/dg-env/x", "--runs-dir"),
    ("train/ppo.py", "--resume /nonexistent", "--resume"),
    ("train/ppo.py", "--hyperparameters /nonexistent.yaml", "/nonexistent.yaml"),
    ("train/ppo.py", "--env-version 2", "--env-version"),
    ("train/sac.py", "--seed 100", "--seed"),
    ("train/td3.py", "--n-envs -1", "--n-envs"),
    ("tools/regenerate_docs.py", "--only nope", "--only"),
    ("tools/check_size.py", "--json=x", "--json"),
    ("tools/check_size.py", "--colour", "--colour"),
    ("tools/compile_kernels.py", "--scenario nominal", "--scenario"),
    ("train/ppo_weave.py", "--seed -1", "--seed"),
    ("train/ppo_weave.py", "--episodes 1", "--episodes"),
    ("train/ppo_weave.py", "--scenario paper", "--scenario"),
    ("train/ppo_weave.py", "--scenario nope", "--scenario"),
    ("train/td3_weave.py", "--seed 100", "--seed"),
    ("train/bc_weave.py", "--seed 100", "--seed"),
    ("train/bc_weave.py", "--action-noise 2", "--action-noise"),
    ("train/bc_weave.py", "--epochs 0", "--epochs"),
    ("train/bc_weave.py", "--runs-dir /proc/dg-env/x", "--runs-dir"),
    ("train/bc_weave.py", "--hyperparameters /nonexistent.yaml", "/nonexistent.yaml"),
    ("train/td3_weave.py", "--scenario paper", "--scenario"),
    ("train/td3_weave.py", "--hyperparameters /nonexistent.yaml", "/nonexistent.yaml"),
    ("eval/evaluate_weave.py", "--episodes 1", "--episodes"),
    ("eval/plan_weave.py", "--scenarios weave-randomized", "--scenarios"),
    ("eval/plan_weave.py", "--scenarios paper", "--scenarios"),
    ("eval/plan_weave.py", "--spacing 0", "--spacing"),
    ("eval/plan_weave.py", "--amplitude-deg 100", "--amplitude-deg"),
    ("eval/plan_weave.py", "--episodes 1", "--episodes"),
    ("eval/plan_weave.py", "--table /proc/dg-env/t.json", "--table"),
    ("eval/plan_weave.py", "--out-dir /proc/dg-env/x", "--out-dir"),
    ("eval/evaluate_weave.py", "--td3-seeds x", "--td3-seeds"),
    ("eval/evaluate_weave.py", "--amplitudes-deg x", "--amplitudes-deg"),
    ("eval/evaluate_weave.py", "--periods-s -3", "--periods-s"),
    ("eval/evaluate_weave.py", "--scenarios paper", "--scenarios"),
    ("eval/evaluate_weave.py", "--policies /nonexistent/run", "--policies"),
]


def test_every_script_has_cases() -> None:
    scripts = {f"{f}/{p.name}" for f in ("train", "eval", "tools") for p in (ROOT / f).glob("*.py")}
    assert scripts == {script for script, _, _ in CASES}


FAST_PER_SCRIPT = 3
"""Cases of each script outside the ``slow`` marker (its first ones: the fast tier's sample)."""


def _params() -> list[Any]:
    """The cases, all but the first :data:`FAST_PER_SCRIPT` of each script marked ``slow``."""
    seen: Counter[str] = Counter()
    params = []
    for script, arguments, flag in CASES:
        marks = [pytest.mark.slow] if seen[script] >= FAST_PER_SCRIPT else []
        seen[script] += 1
        params.append(pytest.param(script, arguments, flag, marks=marks))
    return params


@pytest.mark.parametrize(("script", "arguments", "flag"), _params())
@pytest.mark.usefixtures("bounded")
def test_bad_argument_exits_naming_it(
    script: str,
    arguments: str,
    flag: str,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "argv", [script, *arguments.split()])
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        with pytest.raises(SystemExit) as stop:
            runpy.run_path(str(ROOT / script), run_name="__main__")
    code = stop.value.code
    message = code if isinstance(code, str) else err.getvalue()
    assert code not in (0, None), f"{script} {arguments}: exited 0"
    assert flag in message, f"{script} {arguments}: {message!r}"
    assert "Traceback" not in err.getvalue()
    assert not [p for p in tmp_path.rglob("*") if p.is_file()], "wrote files before refusing"
