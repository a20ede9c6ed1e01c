"""Behaviour cloning of the planned weave: a learned weave policy for the fixed-route weave
scenarios, compared on held-out seeds with the σ_γ heuristic and the planned weave.

``python train/bc_weave.py --seed 0`` runs the planned weave (its tracking form: time-varying
LQG's corrections, the rate back to the plan's heading offset) on ``weave-heading-1deg`` and
``weave-heading-179deg`` with noise on its executed actions, fits the PPO weave recipe's
network to its actions (:mod:`dg_env.training.weave_cloning`), saves ``model.zip``,
``vecnormalize.json`` and ``run.json`` in ``runs/weave__bc__<seed>__<time>/``, and prints the
paired comparison. ``--ship`` also exports the policy as ``dg_env/data/agents/bc-weave-seed<N>/``.
The full comparison is ``eval/evaluate_weave.py --policies <run folder>``.
"""

from __future__ import annotations

from dataclasses import dataclass

from dg_env.cli import parse_args, python_command, run_script
from dg_env.files.package_data import TRAINED_AGENT_DIR
from dg_env.training import TrainingError
from dg_env.training.export import export_weave_agent
from dg_env.training.weave_cloning import CloneArgs, clone_weave


@dataclass
class Args(CloneArgs):
    """Clone the planned weave into the PPO weave recipe's network; compare on held-out seeds."""

    ship: bool = False
    """export the policy as dg_env/data/agents/bc-weave-seed<N>/"""


def main() -> None:
    args = parse_args(Args)
    try:
        run = clone_weave(args, __file__)
    except TrainingError as exc:
        raise SystemExit(f"error: {exc}") from exc
    if args.ship:
        shipped = TRAINED_AGENT_DIR / f"bc-weave-seed{args.seed}"
        command = python_command("train/bc_weave.py", "--seed", str(args.seed))
        print(f"shipped {run} as {export_weave_agent(run, shipped, command)}")


if __name__ == "__main__":
    run_script(main)
