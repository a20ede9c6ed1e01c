"""Train RLlib's PPO on the env with N env runners, then evaluate it paired against the
paper's gains and the LQG optimum on held-out seeds.

``python train/rllib_ppo.py --env-runners 2 --iterations 50`` builds RLlib's PPO
(:func:`dg_env.distributed.rllib.ppo_config`: the project's PPO recipe where RLlib has the
knob) on ``--scenario``, trains ``--iterations`` iterations of ``--train-batch`` env steps
collected by ``--env-runners`` Ray actors (each stepping ``--envs-per-runner`` envs), saves the
algorithm, then runs the project's paired evaluation (``dg_env.analysis.evaluation.evaluate``) of
the
policy (``rllib:<checkpoint>``, :class:`dg_env.agents.rllib_agent.RLlibAgent`) against
``fixed-gain`` and ``lqg`` on ``--eval-episodes`` held-out episodes of ``--eval-scenarios``.

Writes to ``--out-dir`` (default ``runs/rllib/<time>/``): ``checkpoint/`` (``algo.save``),
``progress.json`` (each iteration's mean episode return and env steps), ``placement.json``
(the Ray node of the driver and of each env runner), ``evaluation.json`` and
``evaluation.md``. Local Ray on this machine's cores, or ``--address`` for a cluster
(docs/ray.md). Needs the ``sweep`` extra.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dg_env.cli import (
    mark_complete,
    output_folder,
    parse_args,
    run_script,
    scenario_argument,
    scenario_arguments,
)
from dg_env.distributed import require_ray
from dg_env.files.atomic import atomic_write_text
from dg_env.files.generated import write_json

RESULTS_SEED = 4_000_000
"""First seed of the held-out evaluation (the training runners draw from RLlib's seeds)."""


@dataclass
class Args:
    """Train RLlib's PPO on the env with N env runners; evaluate against fixed-gain and lqg."""

    scenario: str = "nominal"
    """scenario to train on: a bundled name or a YAML path"""
    env_runners: int = field(default=2, metadata={"lo": 0, "hi": 4096})
    """RLlib env runners (Ray actors of one CPU each; 0: sample in this process)"""
    envs_per_runner: int = field(default=4, metadata={"lo": 1, "hi": 4096})
    """envs each runner steps (gymnasium's SyncVectorEnv of single envs)"""
    iterations: int = field(default=50, metadata={"lo": 1})
    """training iterations (algo.train() calls)"""
    train_batch: int = field(default=8000, metadata={"lo": 2})
    """env steps per iteration"""
    minibatch: int = field(default=1000, metadata={"lo": 1})
    """SGD minibatch (env steps)"""
    epochs: int = field(default=10, metadata={"lo": 1, "hi": 1000})
    """SGD epochs per iteration"""
    seed: int = field(default=0, metadata={"lo": 0})
    """RLlib's seed"""
    eval_scenarios: str = "nominal,paper"
    """comma-separated scenarios of the paired evaluation"""
    eval_episodes: int = field(default=200, metadata={"lo": 2, "hi": 100_000})
    """held-out paired episodes per scenario"""
    address: str = ""
    """Ray cluster ("": a local Ray on this machine's cores; "auto" or host:port of a head)"""
    out_dir: Path = Path("runs/rllib/{time}")
    """folder for the checkpoint, progress.json and the evaluation"""


def main(args: Args) -> None:
    scenario_argument(args.scenario)
    scenarios = scenario_arguments(args.eval_scenarios, "--eval-scenarios")
    if args.minibatch > args.train_batch:
        raise SystemExit(f"--minibatch: must not exceed --train-batch ({args.train_batch})")
    require_ray("RLlib training")
    import ray

    from dg_env.agents import make_agent
    from dg_env.analysis.evaluation import evaluate
    from dg_env.analysis.report import markdown_table
    from dg_env.distributed import init_ray
    from dg_env.distributed.grid import node_id
    from dg_env.distributed.rllib import export_policy_net, ppo_config
    from dg_env.params import Scenario
    from dg_env.training import summary_lines

    out_dir = output_folder(args.out_dir)
    init_ray(args.address, 1)
    config = ppo_config(
        args.scenario,
        args.env_runners,
        args.envs_per_runner,
        args.train_batch,
        args.minibatch,
        args.epochs,
        args.seed,
    )
    algo = config.build_algo()
    # where the driver (with its learner) and each env runner run: the cluster's nodes used
    runner_nodes = algo.env_runner_group.foreach_env_runner(
        lambda _runner: node_id(), local_env_runner=False
    )
    placement = {"driver": node_id(), "env_runners": [str(n) for n in runner_nodes]}
    write_json(out_dir / "placement.json", placement)
    used = len({placement["driver"], *placement["env_runners"]})
    print(
        f"{len(runner_nodes)} env runners and the driver on {used} Ray node{'s' * (used != 1)}",
        flush=True,
    )
    progress: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    for i in range(args.iterations):
        result = algo.train()
        runners = result.get("env_runners", {})
        point = {
            "iteration": i + 1,
            "env_steps": int(result.get("num_env_steps_sampled_lifetime", 0)),
            "episode_return_mean": runners.get("episode_return_mean"),
            "wall_s": time.perf_counter() - t0,
        }
        progress.append(point)
        ret = point["episode_return_mean"]
        shown = "—" if ret is None else f"{ret:.1f}"
        print(
            f"iteration {i + 1}/{args.iterations}: {point['env_steps']} env steps, "
            f"mean episode return {shown}, {point['wall_s']:.0f} s",
            flush=True,
        )
    checkpoint = out_dir / "checkpoint"
    algo.save(str(checkpoint.resolve()))
    # the policy in a form that loads without unpickling the checkpoint
    export_policy_net(algo.get_module(), checkpoint)
    algo.stop()
    ray.shutdown()
    write_json(out_dir / "progress.json", progress)
    name = "rllib-ppo"
    policy = f"rllib:{checkpoint}"

    def factory(agent: str, scenario: Scenario) -> Any:
        made = make_agent(policy if agent == name else agent, scenario)
        made.name = agent
        return made

    results = evaluate(factory, [name], scenarios, args.eval_episodes, RESULTS_SEED)
    write_json(out_dir / "evaluation.json", results)
    atomic_write_text(out_dir / "evaluation.md", markdown_table(results))
    mark_complete(out_dir)
    print("\n".join(summary_lines(results, name)))
    print(f"saved {checkpoint} (evaluate with: eval/evaluate.py --agents {policy},fixed-gain,lqg)")


if __name__ == "__main__":
    run_script(lambda: main(parse_args(Args)))
