"""Benchmark: env-steps per second of the native vector env on the ``randomized`` scenario.

Every env has its own matrices (drawn and discretized at its reset, batched over the envs
reset together) and its own covariance P stepped online, so this is the per-env path of
:mod:`dg_env.sim.step`, not the shared fast one. The timed window starts with the
``reset`` of all N envs and runs whole episodes (autoresets included), so the cost of
drawing and discretizing every episode is counted; actions are small (uniform in ±0.05,
drawn beforehand from a seeded Generator), so episodes run to their 300-step time-out.

Usage: ``python eval/bench_randomized.py [--num-envs 4096] [--episodes 2] [--repeats 3]``.
Prints env-steps/s (the best of ``--repeats`` timed runs after one warm-up) and the load
average of the machine.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field

import numpy as np

from dg_env.analysis.rollout import rollout_bytes
from dg_env.cli import parse_args, require_memory, run_script, scenario_argument
from dg_env.envs.vector import DirectionalGyroVectorEnv


@dataclass
class Args:
    """Benchmark the native vector env with per-env randomized matrices."""

    num_envs: int = field(default=4096, metadata={"lo": 1, "hi": 1 << 20})
    """envs N of the vector env"""
    episodes: int = field(default=2, metadata={"lo": 1})
    """episode lengths (300 steps each) per timed run"""
    repeats: int = field(default=3, metadata={"lo": 1})
    """timed runs (the best is reported), after one untimed warm-up"""
    scenario: str = "randomized"
    """scenario (bundled name or YAML path)"""


def bench_randomized(num_envs: int, steps: int, scenario: str = "randomized") -> float:
    """Env-steps/s of ``steps`` steps of ``num_envs`` envs, the initial reset included.

    Parameters
    ----------
    num_envs : int
        Envs N.
    steps : int
        Steps of the whole batch (N · steps env-steps are timed).
    scenario : str
        The scenario; ``randomized`` by default.
    """
    envs = DirectionalGyroVectorEnv(num_envs, scenario)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.05, 0.05, (steps, num_envs, 3)).astype(np.float32)
    start = time.perf_counter()
    envs.reset(seed=0)
    for a in actions:
        envs.step(a)
    elapsed = time.perf_counter() - start
    envs.close()
    return num_envs * steps / elapsed


def main() -> None:
    args = parse_args(Args)
    scenario = scenario_argument(args.scenario)
    env_bytes = rollout_bytes(scenario, args.num_envs, agents=0)
    require_memory(env_bytes, "--num-envs", f"{args.num_envs} envs")
    steps = 300 * args.episodes
    bench_randomized(min(args.num_envs, 256), 300, args.scenario)  # warm-up
    rates = [bench_randomized(args.num_envs, steps, args.scenario) for _ in range(args.repeats)]
    load = os.getloadavg()
    print(
        f"{args.scenario}: N = {args.num_envs}, {steps} steps a run: best "
        f"{max(rates):,.0f} env-steps/s (runs: {', '.join(f'{r:,.0f}' for r in rates)}); "
        f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} CPUs"
    )


if __name__ == "__main__":
    run_script(main)
