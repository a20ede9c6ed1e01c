"""The results page: PPO, the generalist and SAC over several training seeds against the
baselines.

One command produces the whole page (``tools/regenerate_docs.py`` runs it into ``docs/``)::

    python eval/results.py            # trains 3 seeds of each recipe on Ray, evaluates

It trains each recipe (``RECIPES``: ``train/ppo.py``, ``train/sac.py``, … with their default
hyperparameters) for every seed as one Ray Tune trial (:mod:`dg_env.distributed.grid`: local
Ray on this machine's cores, one CPU per trial, or ``--address`` for a cluster; an interrupted
grid is restored by the same command, completed trials kept), unless ``--reuse`` finds
finished runs of the same recipe and seed in ``--runs-dir`` (then Ray is not needed); then
evaluates every trained policy with ``fixed-gain``, ``fixed-gain-zcomp``, ``lqg`` and
``zero`` on the bundled scenarios, paired, on held-out seeds never used in training, and
writes into ``--out-dir`` (default ``runs/results/<time>/``):

- ``results.json``: the evaluation, the runs, the policies' effective feedback gains
  (action Jacobian at the start of an episode) and the wall times (a generated file,
  :mod:`dg_env.files.generated`: the RMS curves thinned);
- ``results.md``: tables of numbers rendered from that JSON alone
  (:mod:`dg_env.analysis.results_page`): acceptance per policy
  (≥ fixed-gain; gap to lqg ≤ 10 % on nominal), the mean over training seeds, the effective
  gains beside the LQG and paper gains, a per-algorithm summary and the full evaluation tables.
  ``--render-only`` re-renders it from an existing ``results.json`` without training or
  evaluating. What the numbers mean is written by hand in ``docs/results_notes.md``;
- ``results_curves.png``: evaluation return vs environment steps for every run, with
  ``fixed-gain`` and ``lqg`` as horizontal lines.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dg_env.agents import make_agent
from dg_env.agents.lqg import LQGAgent
from dg_env.analysis.evaluation import evaluate
from dg_env.analysis.plots import plot_learning_curves
from dg_env.analysis.results_page import BASELINES, GAIN_STEPS, RECIPES, Recipe, write_page
from dg_env.cli import (
    mark_complete,
    output_folder,
    parse_args,
    require,
    run_script,
    scenario_arguments,
)
from dg_env.distributed import require_ray
from dg_env.envs.vector import DirectionalGyroVectorEnv
from dg_env.files.atomic import atomic_write_text
from dg_env.files.generated import thin_curves, write_json
from dg_env.files.yaml_mapping import read_yaml_mapping
from dg_env.params import Scenario
from dg_env.scenarios import load_scenario
from dg_env.task.spaces import OBS_DIM, OBS_STATE_SCALE, action_to_control, control_limits_vector
from dg_env.training.run_folder import is_finished

ROOT = Path(__file__).resolve().parent.parent
RESULTS_SEED = 3_000_000
"""First seed of this page's held-out episodes (training uses < 1e6; its evaluations 1e6, 2e6)."""


@dataclass
class Args:
    """Train PPO and SAC over several seeds and write the results page."""

    algos: str = "ppo,ppo-generalist,sac"
    """comma-separated recipes (RECIPES: ppo, sac, td3 on nominal; ppo-generalist on
    randomized-wide)"""
    seeds: str = "0,1,2"
    """comma-separated training seeds"""
    scenarios: str = ""
    """comma-separated evaluation scenarios (empty: every bundled scenario)"""
    episodes: int = field(default=0, metadata={"lo": 0})
    """held-out paired episodes per agent and scenario; 0: sized per scenario for a 1-point
    half-width of the fixed-gain gap (dg_env.analysis.evaluation.episodes_needed)"""
    runs_dir: Path = Path("runs/results")
    """where the training runs go (or are found with --reuse)"""
    reuse: bool = True
    """reuse a finished run of the same algorithm and seed instead of training again"""
    parallel: int = field(default=0, metadata={"lo": 0, "hi": 4096})
    """at most this many training runs at a time (0: as many as Ray's CPUs allow, each run
    taking --cpus-per-trial)"""
    cpus_per_trial: int = field(default=1, metadata={"lo": 1, "hi": 256})
    """CPUs each training run declares to Ray (its torch and BLAS threads)"""
    address: str = ""
    """Ray cluster to run the training on ("": a local Ray on this machine's cores; "auto" or
    host:port of a running head: see docs/ray.md)"""
    total_timesteps: int = field(default=0, metadata={"lo": 0})
    """override every run's training steps (0: the hyperparameter files'; a tiny value is a
    smoke test, not results)"""
    n_envs: int = field(default=0, metadata={"lo": 0, "hi": 65_536})
    """override every run's number of envs (0: the hyperparameter files')"""
    out_dir: Path = Path("runs/results/{time}")
    """folder for results.md, results.json and results_curves.png"""
    ship: bool = False
    """also write the seed-0 policies of ppo and ppo-generalist into dg_env/data/agents/ as the
    shipped named agents ppo-nominal and ppo-generalist"""
    render_only: bool = False
    """only re-render results.md from the results.json in --out-dir (no training, no
    evaluation)"""


def finished_run(
    runs_dir: Path, algo: str, seed: int, total_timesteps: int = 0, n_envs: int = 0
) -> Path | None:
    """The newest run folder of recipe ``algo`` and ``seed`` that holds a model and its
    evaluation, trained with the recipe's scenario and arguments and the same
    ``--total-timesteps`` and ``--n-envs`` overrides."""
    recipe = RECIPES[algo]
    runs = sorted(runs_dir.glob(f"{recipe.scenario}__{recipe.script}__{seed}__*"))
    runs = [
        r
        for r in runs
        if is_finished(r)
        and _run_args(r).get("total_timesteps", 0) == total_timesteps
        and _run_args(r).get("n_envs", 0) == n_envs
        and _matches(recipe, r)
    ]
    return runs[-1] if runs else None


def _matches(recipe: Recipe, run: Path) -> bool:
    # the run's env version is the recipe's, and its hyperparameters the recipe's file's (by
    # content: the resolved copy in the run folder, budget aside)
    args = _run_args(run)
    given = dict(zip(recipe.args[::2], recipe.args[1::2], strict=True))
    if int(args.get("env_version", 0)) != int(given.get("--env-version", 0)):
        return False
    # the recipe's file is named from the repository root (as its scripts are run)
    default = ROOT / "dg_env" / "configs" / "train" / f"{recipe.script}.yaml"
    wanted = _hyperparameters(ROOT / given.get("--hyperparameters", default))
    return wanted is not None and wanted == _hyperparameters(run / "hyperparameters.yaml")


def _hyperparameters(path: Path) -> dict[str, Any] | None:
    # a hyperparameter file's keys, the budget (n_timesteps, n_envs) aside; None if unreadable
    try:
        raw = read_yaml_mapping(path, ValueError, "")
    except (OSError, ValueError):
        return None
    return {k: v for k, v in raw.items() if k not in ("n_timesteps", "n_envs")}


def _run_args(run: Path) -> dict[str, Any]:
    try:
        args = json.loads((run / "run.json").read_text()).get("args", {})
    except (OSError, ValueError):
        return {}
    return args if isinstance(args, dict) else {}


def trial_config(algo: str, seed: int, args: Args, reuse: Path | None) -> dict[str, Any]:
    """The Tune trial of recipe ``algo`` and ``seed`` (:func:`dg_env.distributed.grid.train_trial`):
    ``train/<script>.py --seed seed`` with the recipe's arguments, or the finished ``reuse``."""
    recipe = RECIPES[algo]
    argv = ["--seed", str(seed), "--scenario", recipe.scenario, *recipe.args]
    argv += ["--runs-dir", str(args.runs_dir.resolve()), "--final-scenarios", "nominal"]
    argv += ["--total-timesteps", str(args.total_timesteps), "--n-envs", str(args.n_envs)]
    argv += ["--threads", str(args.cpus_per_trial)]
    return {
        "algo": recipe.script,
        "script": str(ROOT / "train" / f"{recipe.script}.py"),
        "argv": argv,
        "log": str(args.runs_dir.resolve() / f"{algo}-{seed}.log"),
        "reuse": "" if reuse is None else str(reuse.resolve()),
        "cwd": str(ROOT),  # the recipes name their files from the repository root
    }


def effective_gains(
    agents: dict[str, Any], scenario: Scenario, episodes: int = 64
) -> dict[str, dict[int, tuple[float, float]]]:
    """−∂u_z/∂γ̂ and −∂u_x/∂β̂ [1/s] of each agent at the steps in :data:`GAIN_STEPS`.

    The observations are those of ``episodes`` held-out episodes driven by ``lqg`` (so the
    states are the ones a good policy meets); each is perturbed by ±1 arcmin on γ̂ or β̂ and the
    agent's deterministic correction u = a ∘ u_max differenced; the mean over episodes is
    reported. For a linear law u = −G x̂ these are the entries of G.
    """
    # v1 observations (v0's and the limits): each agent is given the entries it takes
    env = DirectionalGyroVectorEnv(num_envs=episodes, scenario=scenario, observe_limits=True)
    obs, _ = env.reset(seed=RESULTS_SEED)
    driver = make_agent("lqg", scenario)
    out: dict[str, dict[int, tuple[float, float]]] = {name: {} for name in agents}
    for k in range(max(GAIN_STEPS) + 1):
        if k in GAIN_STEPS:
            for name, agent in agents.items():
                width = getattr(agent, "observation_dim", OBS_DIM)
                slopes = []
                for idx, ctrl in ((1, 1), (0, 0)):  # γ̂ → Z correction, β̂ → X correction
                    plus, minus = obs.copy(), obs.copy()
                    plus[:, idx] += 1.0  # +1 arcmin in observation units
                    minus[:, idx] -= 1.0
                    a_p, _ = agent.predict(plus[:, :width], deterministic=True)
                    a_m, _ = agent.predict(minus[:, :width], deterministic=True)
                    # u = a ∘ u_max is linear: Δu = Δa ∘ u_max
                    da = np.asarray(a_p) - np.asarray(a_m)
                    du = action_to_control(da, control_limits_vector(scenario.limits))[:, ctrl]
                    slopes.append(float(np.mean(-du / (2.0 / OBS_STATE_SCALE[idx]))))
                out[name][k] = (slopes[0], slopes[1])
        action, _ = driver.predict(obs[:, :OBS_DIM], deterministic=True)
        obs, *_ = env.step(action)
    env.close()
    return out


def training_seeds(text: str) -> list[int]:
    """The comma-separated training seeds (each in the training scripts' [0, 100))."""
    try:
        seeds = [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise SystemExit(f"--seeds: expected comma-separated integers, got {text!r:.80}") from None
    require(bool(seeds), "--seeds", "give at least one seed")
    bad = [s for s in seeds if not 0 <= s < 100]
    require(not bad, "--seeds", f"each must be in [0, 100) (the training scripts'), got {bad}")
    return seeds


def collect_runs(args: Args) -> dict[str, dict[int, Path]]:
    """Each algorithm's run folder per training seed: one Tune trial per (recipe, seed), which
    trains it or, with ``--reuse``, reports the finished run found in ``--runs-dir``."""
    algos = [a.strip() for a in args.algos.split(",") if a.strip()]
    seeds = training_seeds(args.seeds)
    args.runs_dir.mkdir(parents=True, exist_ok=True)
    jobs = [(algo, seed) for algo in algos for seed in seeds]
    found = {
        (a, s): finished_run(args.runs_dir, a, s, args.total_timesteps, args.n_envs)
        if args.reuse
        else None
        for a, s in jobs
    }
    for run in found.values():
        if run is not None:
            print(f"reusing {run}")
    todo = [job for job in jobs if found[job] is None]
    if not todo:  # nothing to train: no Ray needed
        return _by_recipe({job: run for job, run in found.items() if run is not None})
    require_ray("training the results grid")
    from dg_env.distributed import init_ray
    from dg_env.distributed.grid import PLACEMENT, GridInterruptedError, grid_name, run_grid

    resources = init_ray(args.address, args.cpus_per_trial)
    spec = {"jobs": jobs, "reuse": args.reuse, "total_timesteps": args.total_timesteps}
    spec["n_envs"] = args.n_envs
    name = grid_name(spec)
    experiment = args.runs_dir / "tune" / name
    print(
        f"training {len(todo)} of {len(jobs)} runs as Ray Tune trials ({args.cpus_per_trial} "
        f"CPU each, {resources.get('CPU', 0):.0f} CPUs; experiment {experiment}; "
        f"logs: {args.runs_dir}/<recipe>-<seed>.log)",
        flush=True,
    )
    trials = [trial_config(a, s, args, found[(a, s)]) for a, s in jobs]
    try:
        runs = run_grid(trials, args.runs_dir / "tune", name, args.cpus_per_trial, args.parallel)
    except GridInterruptedError as exc:
        print(f"interrupted: {exc}", file=sys.stderr)
        raise SystemExit(130) from None
    except RuntimeError as exc:
        raise SystemExit(f"error: {exc}") from None
    placement = experiment / PLACEMENT
    nodes = json.loads(placement.read_text())["nodes"]
    used = len(set(nodes.values()))
    print(f"{len(nodes)} trials ran on {used} Ray node{'s' * (used != 1)} ({placement})")
    return _by_recipe(dict(zip(jobs, runs, strict=True)))


def _by_recipe(runs: dict[tuple[str, int], Path]) -> dict[str, dict[int, Path]]:
    out: dict[str, dict[int, Path]] = {}
    for (algo, seed), run in runs.items():
        out.setdefault(algo, {})[seed] = run
    return {algo: dict(sorted(per_seed.items())) for algo, per_seed in out.items()}


def training_minutes(runs: dict[str, dict[int, Path]]) -> float:
    """Training wall time summed over the runs [min], from each run's run.json."""
    total_s = sum(
        json.loads((p / "run.json").read_text()).get("training", {}).get("wall_s_this_session", 0)
        for per_seed in runs.values()
        for p in per_seed.values()
    )
    return float(total_s) / 60


def main(args: Args) -> None:
    t0 = time.perf_counter()
    if args.render_only:
        json_path = args.out_dir / "results.json"
        if not json_path.is_file():
            raise SystemExit(f"--render-only: {json_path} does not exist (give --out-dir)")
        (args.out_dir / "results.md").write_text(write_page(json.loads(json_path.read_text())))
        print(f"wrote {args.out_dir / 'results.md'} from {json_path}")
        return
    # every argument checked before any training
    training_seeds(args.seeds)
    for algo in [a.strip() for a in args.algos.split(",") if a.strip()]:
        require(algo in RECIPES, "--algos", f"unknown recipe {algo!r}; valid: {', '.join(RECIPES)}")
    scenarios = scenario_arguments(args.scenarios)
    out_dir = output_folder(args.out_dir)
    runs = collect_runs(args)
    run_of = {f"{a}-s{s}": p for a, per_seed in runs.items() for s, p in per_seed.items()}
    models = {name: f"sb3:{p / 'model.zip'}" for name, p in run_of.items()}

    def factory(name: str, scenario: Scenario) -> Any:
        return make_agent(models.get(name, name), scenario)

    episodes = args.episodes if args.episodes > 0 else None
    results = evaluate(
        factory, [*models, *BASELINES], scenarios, episodes, RESULTS_SEED, progress=True
    )
    nominal = load_scenario("nominal")
    gains = effective_gains(
        {name: factory(name, nominal) for name in [*models, "fixed-gain", "lqg"]}, nominal
    )
    lqg = LQGAgent(nominal)
    gains["lqg (Riccati gains)"] = {
        k: (float(lqg.control_gains_si(k)[1, 1]), float(lqg.control_gains_si(k)[0, 0]))
        for k in GAIN_STEPS
    }
    curves = {
        name: json.loads((run_of[name] / "learning_curve.json").read_text()) for name in models
    }
    plot_learning_curves(curves, out_dir / "results_curves.png")
    results["runs"] = {name: str(path) for name, path in run_of.items()}
    results["effective_gains"] = {
        name: {str(k): {"gamma": g[0], "beta": g[1]} for k, g in per_k.items()}
        for name, per_k in gains.items()
    }
    results["training_wall_min"] = training_minutes(runs)
    results["wall_s"] = time.perf_counter() - t0
    write_json(out_dir / "results.json", thin_curves(results))
    atomic_write_text(out_dir / "results.md", write_page(results))
    print(f"wrote {out_dir / 'results.md'}")
    mark_complete(out_dir)
    if args.ship:
        ship_agents(runs, [sc.name for sc in scenarios])


SHIPPED = {"ppo": "ppo-nominal", "ppo-generalist": "ppo-generalist"}
"""Recipe → the named agent its seed-0 policy ships as (``--ship``)."""


def ship_agents(runs: dict[str, dict[int, Path]], validated_on: list[str]) -> None:
    """Export each :data:`SHIPPED` recipe's seed-0 run into ``dg_env/data/agents/<name>/``, the
    page's scenarios (``validated_on``) in its domain."""
    from dg_env.files.package_data import TRAINED_AGENT_DIR
    from dg_env.training.export import export_agent

    for recipe, name in SHIPPED.items():
        run = runs.get(recipe, {}).get(0)
        if run is None:
            print(f"note: no seed-0 run of {recipe}: {name} not shipped")
            continue
        r = RECIPES[recipe]
        command = " ".join(
            ["python", f"train/{r.script}.py", "--scenario", r.scenario, *r.args, "--seed", "0"]
        )
        folder = export_agent(run, TRAINED_AGENT_DIR / name, name, command, validated_on)
        print(f"shipped {folder} from {run}")


if __name__ == "__main__":
    run_script(lambda: main(parse_args(Args)))
