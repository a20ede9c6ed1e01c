"""Benchmark: the memory ``gym.make_vec`` plans for N envs against the peak it then takes.

For each env class and scenario (v0 on ``paper``; v1 on every bundled scenario; the weave env on
every weave scenario), a fresh interpreter builds the native vector env of ``--num-envs`` envs,
resets it and steps it ``--steps`` times with zero actions, and reports its peak resident
memory (``VmHWM``, reset just before) above what it held before the large env was made, beside
the plan the constructor checked (:func:`dg_env.envs.memory.env_bytes`). The ratio is
plan ÷ peak.

Usage: ``python eval/bench_memory.py [--num-envs 20000] [--steps 3] [--scenarios all]``.
Prints one row per env and scenario and the ratios' range.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym

from dg_env import ENV_ID, ENV_ID_V1, ENV_ID_WEAVE
from dg_env.cli import parse_args, require, require_memory, run_script
from dg_env.envs.memory import env_bytes
from dg_env.progress import track
from dg_env.scenarios import bundled_scenarios, weave_scenarios


@dataclass
class Args:
    """Compare the vector env's planned memory with its measured peak."""

    num_envs: int = field(default=20000, metadata={"lo": 100, "hi": 1 << 20})
    """envs N of each vector env (above the measurement's own batches, so the plan is checked)"""
    steps: int = field(default=3, metadata={"lo": 1, "hi": 10000})
    """steps after the reset"""
    scenarios: str = "all"
    """comma-separated bundled or weave scenario names, or all"""


CHILD = """
import json, sys
import numpy as np, gymnasium as gym, dg_env
env_id, scenario, n, steps = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
def status(key):
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) * 1024 for line in f if line.startswith(key))
def make(n):
    return gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point",
                        scenario=scenario)
small = make(100)  # compiles the scenario, measures the plan (cached), warms numba
small.reset(seed=0)
small.step(np.zeros(small.action_space.shape, np.float32))
small.close()
del small
# the peak so far (a kernel compiled at the warm-up, say) reset to the current resident memory
with open("/proc/self/clear_refs", "w") as f:
    f.write("5")
base = status("VmRSS")
envs = make(n)
envs.reset(seed=0)
actions = np.zeros(envs.action_space.shape, np.float32)
for _ in range(steps):
    envs.step(actions)
print(json.dumps({"peak": status("VmHWM") - base}))
"""
"""The measurement, run in a fresh interpreter (argv: env id, scenario, N, steps) so that its
peak resident memory (``VmHWM``, reset before the large env is made) is this env's alone."""


def cases(text: str) -> list[tuple[str, str]]:
    """(env id, scenario) pairs for ``--scenarios`` (``all``: module docstring)."""
    bundled, weave = list(bundled_scenarios()), list(weave_scenarios())
    if text == "all":
        return (
            [(ENV_ID, "paper")]
            + [(ENV_ID_V1, s) for s in bundled]
            + [(ENV_ID_WEAVE, s) for s in weave]
        )
    names = [s.strip() for s in text.split(",")]
    unknown = [s for s in names if s not in bundled and s not in weave]
    require(not unknown and bool(names), "--scenarios", f"unknown scenarios {unknown}")
    return [(ENV_ID_WEAVE if s in weave else ENV_ID_V1, s) for s in names]


def plan(env_id: str, scenario: str, num_envs: int) -> float:
    """The bytes the vector env's constructor plans for ``num_envs`` envs (module docstring)."""
    small = gym.make_vec(
        env_id, num_envs=1, vectorization_mode="vector_entry_point", scenario=scenario
    )
    try:
        unwrapped: Any = small.unwrapped
        return env_bytes(type(unwrapped), unwrapped.scenario).planned(num_envs)
    finally:
        small.close()


def peak(env_id: str, scenario: str, num_envs: int, steps: int) -> float:
    """Peak resident bytes of ``num_envs`` envs of ``env_id`` on ``scenario`` (:data:`CHILD`)."""
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    done = subprocess.run(
        [sys.executable, "-c", CHILD, env_id, scenario, str(num_envs), str(steps)],
        capture_output=True,
        text=True,
        env=env,
    )
    if done.returncode != 0:
        raise SystemExit(f"{env_id} on {scenario}: the measurement failed: {done.stderr[-2000:]}")
    return float(json.loads(done.stdout.strip().splitlines()[-1])["peak"])


def main() -> None:
    args = parse_args(Args)
    pairs = cases(args.scenarios)
    plans = [plan(env_id, scenario, args.num_envs) for env_id, scenario in pairs]
    for (env_id, scenario), planned in zip(pairs, plans, strict=True):
        require_memory(planned, "--num-envs", f"{args.num_envs} envs of {env_id} on {scenario}")
    peaks = [peak(*pair, args.num_envs, args.steps) for pair in track(pairs, "memory", "env")]
    print(f"N = {args.num_envs} envs, reset and {args.steps} steps; MiB")
    print(f"{'env':<26} {'scenario':<24} {'plan':>8} {'peak':>8} {'plan/peak':>9}")
    for (env_id, scenario), planned, measured in zip(pairs, plans, peaks, strict=True):
        mib = f"{planned / 2**20:8.0f} {measured / 2**20:8.0f}"
        print(f"{env_id:<26} {scenario:<24} {mib} {planned / measured:9.2f}")
    ratios = [p / m for p, m in zip(plans, peaks, strict=True)]
    print(f"plan/peak from {min(ratios):.2f} to {max(ratios):.2f} over {len(pairs)} envs")


if __name__ == "__main__":
    run_script(main)
