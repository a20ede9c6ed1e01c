"""Search hyperparameters with Optuna on Ray Tune, ASHA stopping the weak trials early.

``python train/search.py --algo ppo --scenario nominal --trials 16 --budget 1000000`` runs
``--trials`` training runs of ``train/<algo>.py`` (the base file ``--hyperparameters``, default
``configs/train/<algo>.yaml``, with each trial's values of
``dg_env.distributed.tune_search.SEARCH_SPACES``), each as a Ray Tune trial of ``--budget`` env
steps that reports its paired return − fixed-gain on held-out episodes every ``--eval-freq``
steps; ASHA stops the bottom half at each rung from ``--grace`` steps on, and Optuna's TPE
proposes the next trial's values from the finished ones. Local Ray on this machine's cores
by default, ``--address`` for a cluster (docs/ray.md).

Writes to ``--out-dir`` (default ``runs/search/<time>/``): ``<algo>-<scenario>.yaml``, the
base file with the best trial's values and the search's provenance (trials, budget, metric,
the best trial's held-out final evaluation) in comments, loadable by
``train/<algo>.py --hyperparameters`` (and copied to ``--save-as``, e.g. into
``configs/train/``); ``search.json``, every trial's values and results; the
Tune experiment (``tune/``) and each trial's files (``trials/<id>/``: its hyperparameter file,
training log and run folder).
"""

from __future__ import annotations

import datetime
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

from dg_env.cli import (
    given_path,
    mark_complete,
    output_folder,
    parse_args,
    python_command,
    require,
    run_script,
    scenario_argument,
)
from dg_env.distributed import require_ray
from dg_env.files.atomic import atomic_write_text
from dg_env.files.generated import write_json
from dg_env.files.package_data import TRAIN_CONFIG_DIR
from dg_env.params import Scenario

ROOT = Path(__file__).resolve().parent.parent
ALGOS = ("ppo", "sac", "td3")


@dataclass
class Args:
    """Search hyperparameters with Optuna on Ray Tune, ASHA stopping the weak trials early."""

    algo: str = "ppo"
    """algorithm: ppo, sac or td3 (train/<algo>.py)"""
    scenario: str = "nominal"
    """scenario trained and evaluated on: a bundled name or a YAML path"""
    hyperparameters: Path = Path("")
    """base hyperparameter YAML whose keys the search replaces (default:
    configs/train/<algo>.yaml)"""
    env_version: int = field(default=0, metadata={"lo": 0, "hi": 1})
    """0: DirectionalGyro-v0's observation; 1: v1's (with the correction limits)"""
    trials: int = field(default=16, metadata={"lo": 1, "hi": 10_000})
    """trials (Tune's num_samples)"""
    budget: int = field(default=1_000_000, metadata={"lo": 1})
    """env steps per trial (ASHA's max_t)"""
    grace: int = field(default=0, metadata={"lo": 0})
    """env steps before ASHA may stop a trial (0: a quarter of --budget)"""
    eval_freq: int = field(default=0, metadata={"lo": 0})
    """env steps between reported evaluations (0: an eighth of --budget)"""
    eval_episodes: int = field(default=100, metadata={"lo": 2, "hi": 100_000})
    """held-out episodes per reported evaluation (the same seeds for every trial)"""
    final_episodes: int = field(default=200, metadata={"lo": 2, "hi": 100_000})
    """held-out episodes of each finished trial's final evaluation (seeds the search never
    sees)"""
    n_envs: int = field(default=0, metadata={"lo": 0, "hi": 65_536})
    """override the base file's n_envs (0: the file's)"""
    seed: int = field(default=0, metadata={"lo": 0, "hi": 99})
    """training seed of every trial, and Optuna's sampler seed"""
    parallel: int = field(default=0, metadata={"lo": 0, "hi": 4096})
    """at most this many trials at a time (0: as many as Ray's CPUs allow)"""
    cpus_per_trial: int = field(default=1, metadata={"lo": 1, "hi": 256})
    """CPUs each trial declares to Ray (its torch and BLAS threads)"""
    address: str = ""
    """Ray cluster ("": a local Ray on this machine's cores; "auto" or host:port of a head)"""
    out_dir: Path = Path("runs/search/{time}")
    """folder for the searched YAML, search.json and the Tune experiment"""
    save_as: Path = Path("")
    """also write the searched YAML here, e.g. configs/train/ppo-searched.yaml to
    train with it by name ("": only in --out-dir)"""


class Plan(NamedTuple):
    """The checked arguments of a search, resolved."""

    scenario: Scenario
    base_file: Path
    """the base hyperparameter file (absolute)"""
    grace: int
    """env steps before ASHA may stop a trial"""
    eval_freq: int
    """env steps between reported evaluations"""
    save_as: Path | None


def check_arguments(args: Args) -> Plan:
    """The search's plan; exits naming the argument if one is wrong (before anything runs)."""
    require(args.algo in ALGOS, "--algo", f"must be one of {', '.join(ALGOS)}, got {args.algo!r}")
    scenario = scenario_argument(args.scenario)
    base = given_path(args.hyperparameters)
    base_file = (base or TRAIN_CONFIG_DIR / f"{args.algo}.yaml").resolve()
    require(base_file.is_file(), "--hyperparameters", f"{base_file} does not exist")
    grace = args.grace or max(1, args.budget // 4)
    eval_freq = args.eval_freq or max(1, args.budget // 8)
    require(grace <= args.budget, "--grace", f"must not exceed --budget ({args.budget})")
    save_as = given_path(args.save_as)
    if save_as is not None:
        require(
            save_as.suffix in (".yaml", ".yml"), "--save-as", f"must end in .yaml, got {save_as}"
        )
        require(save_as.parent.is_dir(), "--save-as", f"folder {save_as.parent} does not exist")
    return Plan(scenario, base_file, grace, eval_freq, save_as)


def trial_setup(args: Args, plan: Plan, out_dir: Path) -> dict[str, Any]:
    """What every trial runs (:func:`dg_env.distributed.tune_search.search_trial`'s setup):
    ``train/<algo>.py`` with the search's budget and evaluations, on the base file's values."""
    from dg_env.files.yaml_mapping import read_yaml_mapping

    argv = ["--scenario", args.scenario, "--env-version", str(args.env_version)]
    argv += ["--seed", str(args.seed), "--total-timesteps", str(args.budget)]
    argv += ["--n-envs", str(args.n_envs), "--eval-freq", str(plan.eval_freq)]
    argv += [
        "--eval-episodes",
        str(args.eval_episodes),
        "--final-episodes",
        str(args.final_episodes),
    ]
    argv += ["--final-scenarios", args.scenario, "--threads", str(args.cpus_per_trial)]
    argv += ["--checkpoint-freq", str(args.budget)]
    return {
        "base": read_yaml_mapping(plan.base_file, ValueError, "hyperparameter"),
        "algo": args.algo,
        "script": str(ROOT / "train" / f"{args.algo}.py"),
        "argv": argv,
        "cwd": str(Path.cwd()),
        "budget": args.budget,
        "out": str(out_dir.resolve() / "trials"),
    }


def run_trials(
    args: Args, plan: Plan, setup: dict[str, Any], out_dir: Path
) -> list[dict[str, Any]]:
    """Run the search on Ray Tune (Optuna's TPE, ASHA); each trial's values and results."""
    from ray import tune
    from ray.tune.schedulers import ASHAScheduler
    from ray.tune.search.optuna import OptunaSearch

    from dg_env.distributed.tune_search import METRIC, SEARCH_SPACES, search_trial, tune_space

    scheduler = ASHAScheduler(
        time_attr="timesteps", max_t=args.budget, grace_period=plan.grace, reduction_factor=2
    )
    searcher = OptunaSearch(seed=args.seed)
    tuner = tune.Tuner(
        tune.with_resources(
            tune.with_parameters(search_trial, setup=setup), {"cpu": args.cpus_per_trial}
        ),
        param_space=tune_space(args.algo),
        tune_config=tune.TuneConfig(
            metric=METRIC,
            mode="max",
            search_alg=searcher,
            scheduler=scheduler,
            num_samples=args.trials,
            max_concurrent_trials=args.parallel or None,
            trial_dirname_creator=lambda trial: f"trial-{trial.trial_id}",
        ),
        run_config=tune.RunConfig(name="tune", storage_path=str(out_dir.resolve()), verbose=0),
    )
    results = tuner.fit()
    trials = []
    for r in (results[i] for i in range(len(results))):
        m = r.metrics or {}
        trials.append(
            {
                "values": {k: r.config[k] for k in SEARCH_SPACES[args.algo]} if r.config else {},
                "timesteps": m.get("timesteps"),
                METRIC: m.get(METRIC),
                "final_minus_fixed_gain": m.get("final_minus_fixed_gain"),
                "final_gap_to_lqg": m.get("final_gap_to_lqg"),
                "stopped_early": m.get("timesteps", 0) < args.budget,
                "error": None if r.error is None else str(r.error),
            }
        )
    return trials


def provenance(
    args: Args, plan: Plan, trials: list[dict[str, Any]], best: dict[str, Any]
) -> list[str]:
    """The searched file's comment lines: the command, the search, the best trial's figures."""
    from dg_env.distributed.tune_search import METRIC, SEARCH_SPACES

    full = [t for t in trials if t["final_minus_fixed_gain"] is not None]
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    return [
        f"{args.algo.upper()} hyperparameters searched by train/search.py on {stamp}:",
        f"  {python_command(__file__, *sys.argv[1:])}",
        f"base file {plan.base_file.name}; searched keys: {', '.join(SEARCH_SPACES[args.algo])}",
        f"{len(trials)} trials (Optuna TPE, seed {args.seed}) of {args.budget} env steps each on "
        f"{plan.scenario.name!r}; ASHA (grace {plan.grace}, reduction factor 2) stopped "
        f"{sum(t['stopped_early'] for t in trials)}, {len(full)} reached the budget",
        f"metric: {METRIC} (paired return - fixed-gain) on {args.eval_episodes} held-out "
        f"episodes, every {plan.eval_freq} env steps; best trial's last point "
        f"{best[METRIC]:+.1f}",
        f"its final evaluation on {args.final_episodes} episodes the search never saw: "
        f"{best['final_minus_fixed_gain']:+.1f} vs fixed-gain, gap to lqg "
        f"{100 * best['final_gap_to_lqg']:.1f} %",
        "n_timesteps is the base file's, not the search budget"
        + (f"; n_envs is the search's (--n-envs {args.n_envs})" if args.n_envs else ""),
    ]


def main(args: Args) -> None:
    plan = check_arguments(args)
    out_dir = output_folder(args.out_dir)
    require_ray("the hyperparameter search")
    from stable_baselines3.common.base_class import BaseAlgorithm

    from dg_env.agents.sb3_model import KNOWN_ALGORITHMS
    from dg_env.distributed import init_ray
    from dg_env.distributed.tune_search import METRIC, write_searched
    from dg_env.training import TrainingError, load_hyperparameters

    algo_class: type[BaseAlgorithm] = KNOWN_ALGORITHMS[args.algo.upper()]
    try:
        load_hyperparameters(plan.base_file, algo_class)  # a bad base file fails before any trial
    except TrainingError as exc:
        raise SystemExit(f"--hyperparameters: {exc}") from None
    init_ray(args.address, args.cpus_per_trial)
    trials = run_trials(args, plan, trial_setup(args, plan, out_dir), out_dir)
    full = [t for t in trials if t["final_minus_fixed_gain"] is not None]
    if not full:
        raise SystemExit(
            f"no trial reached the budget of {args.budget} env steps; see {out_dir / 'tune'}"
        )
    best = max(full, key=lambda t: t[METRIC])
    out = out_dir / f"{args.algo}-{plan.scenario.name}.yaml"
    searched = {**best["values"], **({"n_envs": args.n_envs} if args.n_envs else {})}
    write_searched(out, plan.base_file, searched, provenance(args, plan, trials, best))
    try:
        load_hyperparameters(out, algo_class)
    except TrainingError as exc:  # the search space must only produce loadable values
        raise SystemExit(f"the searched file does not load: {exc}") from None
    write_json(
        out_dir / "search.json",
        {"args": {k: str(v) for k, v in vars(args).items()}, "trials": trials},
    )
    mark_complete(out_dir)
    if plan.save_as is not None:
        atomic_write_text(plan.save_as, out.read_text())
        print(f"wrote {plan.save_as}")
    print(
        f"best of {len(trials)} trials: {METRIC} {best[METRIC]:+.1f} (final, held out: "
        f"{best['final_minus_fixed_gain']:+.1f}); wrote {out}"
    )


if __name__ == "__main__":
    run_script(lambda: main(parse_args(Args)))
