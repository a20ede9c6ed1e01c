"""Closed-loop returns of an agent on a batch of seeded episodes, through the batched core.

Every agent runs the same episodes when given the same seeds (each episode's initial state
and noise come from its own generator, :func:`dg_env.simulator.reset_batch`), so the returns
of two agents are paired and their difference has a small standard error.

Run ``python -m agents.rollout --scenario nominal --episodes 200`` to print the mean return of
every agent with paired 95 % intervals against ``lqg`` and ``fixed-gain``.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from agents.base import Agent, Array
from dg_env.params import Scenario
from dg_env.simulator import diverged, observe, reset_batch, reward_terms, scenario_core, step_batch
from dg_env.spaces import action_to_control


class Rollout(NamedTuple):
    """Outcome of N episodes."""

    returns: Array
    """(N,) undiscounted return Σ r_k until the episode ends (T steps, or divergence)."""
    saturated_fraction: float
    """Fraction of the action entries taken that sit at the limit ±1 (after clipping)."""
    terminated: Array
    """(N,) True where the true |γ| or |β| passed the divergence limit."""


def rollout(agent: Agent, scenario: Scenario, seeds: Sequence[int]) -> Rollout:
    """Run one episode per seed with ``agent`` (all batched) and return the returns.

    The loop is the env's: observe, predict (deterministic), clip to [−1, 1], map to the
    correction u, step the truth and the filter, and score the true state after the step.
    """
    core = scenario_core(scenario)
    rngs = [np.random.default_rng(seed) for seed in seeds]
    state = reset_batch(core, rngs)
    n = len(rngs)
    alive = np.ones(n, dtype=bool)
    returns = np.zeros(n)
    saturated = 0
    taken = 0
    policy_state = None
    for k in range(core.n_steps):
        starts = np.full(n, k == 0)
        action32, policy_state = agent.predict(
            observe(core, state), policy_state, starts, deterministic=True
        )
        action = np.clip(action32.astype(np.float64), -1.0, 1.0)
        state, _ = step_batch(core, state, action_to_control(action, scenario.limits))
        reward = reward_terms(core, state.x, action).reward
        returns += np.where(alive, reward, 0.0)
        saturated += int(np.count_nonzero(np.abs(action[alive]) >= 1.0))
        taken += 3 * int(np.count_nonzero(alive))
        alive &= ~diverged(core, state.x)
    return Rollout(returns=returns, saturated_fraction=saturated / taken, terminated=~alive)


class PairedDifference(NamedTuple):
    """Mean and standard error of the paired difference a − b of two return samples."""

    mean: float
    se: float


def paired_difference(a: Array, b: Array) -> PairedDifference:
    """Mean of a − b and its standard error s / √N (sample standard deviation s, ddof 1)."""
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    return PairedDifference(float(d.mean()), float(d.std(ddof=1) / np.sqrt(len(d))))


def _main() -> None:
    from agents import AGENT_NAMES, make_agent
    from dg_env.config import load_scenario

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenario", default="nominal", help="bundled name or YAML path")
    parser.add_argument("--episodes", type=int, default=200, help="number of seeded episodes")
    parser.add_argument("--seed", type=int, default=0, help="first seed (seeds are consecutive)")
    args = parser.parse_args()
    scenario = load_scenario(args.scenario)
    seeds = range(args.seed, args.seed + args.episodes)
    names = [name for name in AGENT_NAMES if not name.startswith("sb3:")]
    results = {name: rollout(make_agent(name, scenario), scenario, seeds) for name in names}
    lqg, fixed = results["lqg"].returns, results["fixed-gain"].returns
    print(f"scenario {scenario.name}, {args.episodes} paired episodes, seeds {seeds.start}..")
    print("mean return ± 1.96 SE; paired differences ± 1.96 SE; saturated action entries")
    for name, res in results.items():
        r = res.returns
        se = r.std(ddof=1) / np.sqrt(len(r))
        vs_lqg, vs_fixed = paired_difference(r, lqg), paired_difference(r, fixed)
        print(
            f"{name:17s} {r.mean():11.3f} ± {1.96 * se:8.3f}"
            f"  vs lqg {vs_lqg.mean:11.3f} ± {1.96 * vs_lqg.se:8.3f}"
            f"  vs fixed-gain {vs_fixed.mean:11.3f} ± {1.96 * vs_fixed.se:8.3f}"
            f"  saturated {res.saturated_fraction:.5f}  diverged {int(res.terminated.sum())}"
        )


if __name__ == "__main__":
    _main()
