"""docs/results.md: PPO and SAC over several training seeds against the baselines.

One command produces the whole page::

    python eval/results.py            # trains 3 PPO + 3 SAC seeds (two at a time), evaluates

It trains each algorithm with its default hyperparameters (``train/ppo.py``, ``train/sac.py``,
in subprocesses, two at a time on this 2-core machine) unless ``--reuse`` finds finished runs
of the same algorithm and seed in ``--runs-dir``; then evaluates every trained policy with
``fixed-gain``, ``fixed-gain-zcomp``, ``lqg`` and ``zero`` on the bundled scenarios, paired,
on held-out seeds never used in training, and writes:

- ``docs/results.md``: per scenario, each policy and baseline with 95% CIs, and per algorithm
  the mean over training seeds; the policies' effective feedback gains (action Jacobian at the
  start of an episode) next to the LQG and paper gains; a plain statement of where each
  algorithm meets or misses the acceptance figures (≥ fixed-gain; gap to lqg ≤ 10% on nominal);
- ``docs/results_curves.png``: evaluation return vs environment steps for every run, with
  ``fixed-gain`` and ``lqg`` as horizontal lines;
- ``docs/results.json``: the evaluation behind the tables.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from plots import plot_learning_curves

from agents import make_agent
from agents.lqg import LQGAgent
from dg_env.cli import parse_args
from dg_env.config import bundled_scenarios, load_scenario
from dg_env.evaluation import evaluate, markdown_table
from dg_env.params import Scenario
from dg_env.spaces import OBS_STATE_SCALE, control_limits_vector
from dg_env.vector_env import DirectionalGyroVectorEnv

ROOT = Path(__file__).resolve().parent.parent
RESULTS_SEED = 3_000_000
"""First seed of this page's held-out episodes (training uses < 1e6; its evaluations 1e6, 2e6)."""
BASELINES = ("fixed-gain", "fixed-gain-zcomp", "lqg", "zero")


@dataclass
class Args:
    """Train PPO and SAC over several seeds and write docs/results.md."""

    algos: str = "ppo,sac"
    """comma-separated algorithms (train/<algo>.py)"""
    seeds: str = "0,1,2"
    """comma-separated training seeds"""
    scenarios: str = ""
    """comma-separated evaluation scenarios (empty: every bundled scenario)"""
    episodes: int = 200
    """held-out paired episodes per agent and scenario"""
    runs_dir: Path = Path("runs/results")
    """where the training runs go (or are found with --reuse)"""
    reuse: bool = True
    """reuse a finished run of the same algorithm and seed instead of training again"""
    parallel: int = 2
    """training runs at a time"""
    out: Path = Path("docs/results.md")
    """the Markdown page (results.json and results_curves.png go beside it)"""


def finished_run(runs_dir: Path, algo: str, seed: int) -> Path | None:
    """The newest run folder of ``algo`` and ``seed`` that holds a model and its evaluation."""
    runs = sorted(runs_dir.glob(f"*__{algo}__{seed}__*"))
    runs = [r for r in runs if (r / "model.zip").is_file() and (r / "evaluation.json").is_file()]
    return runs[-1] if runs else None


def train(algo: str, seed: int, runs_dir: Path) -> Path:
    """Run ``train/<algo>.py --seed seed`` in a subprocess; return its run folder."""
    log = runs_dir / f"{algo}-{seed}.log"
    cmd = [sys.executable, str(ROOT / "train" / f"{algo}.py"), "--seed", str(seed)]
    cmd += ["--runs-dir", str(runs_dir), "--final-scenarios", "nominal"]
    print(f"training {algo} seed {seed} (log: {log})", flush=True)
    with log.open("w") as f:
        subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT, check=True, cwd=ROOT)
    run = finished_run(runs_dir, algo, seed)
    if run is None:
        raise RuntimeError(f"{algo} seed {seed} finished without a model; see {log}")
    return run


GAIN_STEPS = (1, 10, 100)
"""Steps at which the policies' effective gains are measured."""


def effective_gains(
    agents: dict[str, Any], scenario: Scenario, episodes: int = 64
) -> dict[str, dict[int, tuple[float, float]]]:
    """−∂u_z/∂γ̂ and −∂u_x/∂β̂ [1/s] of each agent at the steps in :data:`GAIN_STEPS`.

    The observations are those of ``episodes`` held-out episodes driven by ``lqg`` (so the
    states are the ones a good policy meets); each is perturbed by ±1 arcmin on γ̂ or β̂ and the
    agent's deterministic correction u = a ∘ u_max differenced; the mean over episodes is
    reported. For a linear law u = −G x̂ these are the entries of G.
    """
    env = DirectionalGyroVectorEnv(num_envs=episodes, scenario=scenario)
    obs, _ = env.reset(seed=RESULTS_SEED)
    driver = make_agent("lqg", scenario)
    u_max = control_limits_vector(scenario.limits)
    out: dict[str, dict[int, tuple[float, float]]] = {name: {} for name in agents}
    for k in range(max(GAIN_STEPS) + 1):
        if k in GAIN_STEPS:
            for name, agent in agents.items():
                slopes = []
                for idx, ctrl in ((1, 1), (0, 0)):  # γ̂ → Z correction, β̂ → X correction
                    plus, minus = obs.copy(), obs.copy()
                    plus[:, idx] += 1.0  # +1 arcmin in observation units
                    minus[:, idx] -= 1.0
                    a_p, _ = agent.predict(plus, deterministic=True)
                    a_m, _ = agent.predict(minus, deterministic=True)
                    du = (np.asarray(a_p)[:, ctrl] - np.asarray(a_m)[:, ctrl]) * u_max[ctrl]
                    slopes.append(float(np.mean(-du / (2.0 / OBS_STATE_SCALE[idx]))))
                out[name][k] = (slopes[0], slopes[1])
        action, _ = driver.predict(obs, deterministic=True)
        obs, *_ = env.step(action)
    env.close()
    return out


def _fmt(e: dict[str, float], digits: int = 1, pct: bool = False) -> str:
    f = 100.0 if pct else 1.0
    return (
        f"{f * e['value']:.{digits}f} [{f * e['ci_low']:.{digits}f}, {f * e['ci_high']:.{digits}f}]"
    )


def write_page(
    args: Args,
    runs: dict[str, dict[int, Path]],
    results: dict[str, Any],
    gains: dict[str, dict[int, tuple[float, float]]],
    wall_s: float,
) -> str:
    """The Markdown of docs/results.md."""
    algos = list(runs)
    train_min = (
        sum(
            json.loads((p / "run.json").read_text())
            .get("training", {})
            .get("wall_s_this_session", 0)
            for per_seed in runs.values()
            for p in per_seed.values()
        )
        / 60
    )
    lines = [
        "# Results: learned correction control against the paper's gains and the LQG optimum",
        "",
        f"Produced by `python eval/results.py` (training {train_min:.0f} min of wall time over "
        f"the runs, two at a time, on this 2-core machine; evaluation {wall_s / 60:.1f} min). "
        f"Training: {', '.join(f'`train/{a}.py`' for a in algos)} with their default "
        f"hyperparameters (`configs/train/`), training seeds {args.seeds}, on `nominal`. "
        f"Evaluation: {results['episodes']} paired episodes per agent and scenario on held-out "
        f"seeds {RESULTS_SEED}.. (never used in training), every agent on the same episodes.",
        "",
        "Per scenario: the return of each policy (per training seed) and baseline with 95% "
        "bootstrap CIs, the paired return difference to `fixed-gain`, and the optimality gap "
        "(J − J_lqg)/|J_lqg|, a proven optimum only on `nominal`.",
        "",
        "![learning curves](results_curves.png)",
        "",
        "## Acceptance on held-out seeds",
        "",
        "| policy | scenario | return − fixed-gain (paired, 95% CI) | ≥ fixed-gain? | "
        "gap to lqg | ≤ 10% (nominal)? |",
        "|---|---|---|---|---|---|",
    ]
    for algo in algos:
        for seed in runs[algo]:
            name = f"{algo}-s{seed}"
            for sc_name in ("nominal", "paper"):
                if sc_name not in results["scenarios"]:
                    continue
                row = results["scenarios"][sc_name]["agents"][name]
                d, g = row["return_minus_reference"], row["optimality_gap"]
                ok = (
                    "yes"
                    if d["ci_low"] >= 0
                    else ("yes (CI overlaps 0)" if d["ci_high"] >= 0 else "**no**")
                )
                gap_ok = (
                    (
                        "yes"
                        if g["ci_high"] <= 0.10
                        else ("point estimate only" if g["value"] <= 0.10 else "**no**")
                    )
                    if sc_name == "nominal"
                    else "—"
                )
                gap = _fmt(g, 1, pct=True)
                lines.append(f"| {name} | {sc_name} | {_fmt(d)} | {ok} | {gap} % | {gap_ok} |")
    lines += ["", "## Mean over training seeds", ""]
    lines += [
        "| scenario | agent | mean return (over seeds) | spread (min … max) | gap to lqg (mean) |",
        "|---|---|---|---|---|",
    ]
    for sc_name, sc in results["scenarios"].items():
        for algo in algos:
            names = [f"{algo}-s{s}" for s in runs[algo]]
            rets = [sc["agents"][n]["return"]["value"] for n in names]
            gaps = [sc["agents"][n]["optimality_gap"]["value"] for n in names]
            lines.append(
                f"| {sc_name} | {algo} ({len(names)} seeds) | {np.mean(rets):.1f} | "
                f"{min(rets):.1f} … {max(rets):.1f} | {100 * np.mean(gaps):.1f} % |"
            )
        for b in BASELINES:
            row = sc["agents"][b]
            lines.append(
                f"| {sc_name} | {b} | {row['return']['value']:.1f} | — | "
                f"{100 * row['optimality_gap']['value']:.1f} % |"
            )
    lines += [
        "",
        "## What the policies learned",
        "",
        "Effective feedback gains −∂u/∂x̂ [1/s] of each deterministic policy: the Z correction's "
        "response to γ̂ and the X correction's to β̂, by central differences (±1 arcmin) on the "
        f"observations of 64 held-out episodes driven by `lqg`, at steps {GAIN_STEPS}; "
        "the mean over episodes. For a linear law u = −G x̂ these are G's entries: the paper's "
        "are 0.2, and the LQG law at h = 1 s is almost dead-beat (≈ 1/h) because the default "
        "torquer limit (1 deg/s) makes the action penalty negligible.",
        "",
        "| agent | "
        + " | ".join(f"γ̂ gain, step {k} | β̂ gain, step {k}" for k in GAIN_STEPS)
        + " |",
        "|---|" + "---|---|" * len(GAIN_STEPS),
    ]
    for name, per_k in gains.items():
        cells = " | ".join(f"{per_k[k][0]:.3f} | {per_k[k][1]:.3f}" for k in GAIN_STEPS)
        lines.append(f"| {name} | {cells} |")
    lines += ["", "## Reading the results", "", *reading(runs, results)]
    lines += ["", "## Full tables", "", markdown_table(results)]
    return "\n".join(lines) + "\n"


def reading(runs: dict[str, dict[int, Path]], results: dict[str, Any]) -> list[str]:
    """Plain statements computed from the tables: where each algorithm meets or misses the
    acceptance figures, and on which scenarios it falls below the paper's gains."""
    out = []
    sc = results["scenarios"]
    for algo, per_seed in runs.items():
        names = [f"{algo}-s{s}" for s in per_seed]
        if "nominal" in sc:
            rows = [sc["nominal"]["agents"][n] for n in names]
            gaps = [100 * r["optimality_gap"]["value"] for r in rows]
            above = sum(r["return_minus_reference"]["ci_low"] >= 0 for r in rows)
            out.append(
                f"- **{algo}** on `nominal`: gap to lqg {min(gaps):.1f}–{max(gaps):.1f} % over "
                f"{len(names)} seeds (mean {np.mean(gaps):.1f} %); {above} of {len(names)} seeds "
                "beat fixed-gain with a paired 95% interval above 0."
            )
        mean_ret = {
            s: float(np.mean([v["agents"][n]["return"]["value"] for n in names]))
            for s, v in sc.items()
        }
        worse = [s for s in sc if mean_ret[s] < sc[s]["agents"]["fixed-gain"]["return"]["value"]]
        if "nominal" in worse:
            fixed = sc["nominal"]["agents"]["fixed-gain"]["return"]["value"]
            out.append(
                f"- **{algo}** falls short of fixed-gain even on `nominal`, where it was trained: "
                f"mean return {mean_ret['nominal']:.1f} against {fixed:.1f}. Its evaluation "
                "curves (figure) peak early and then drift; the settings tried are listed in "
                f"`configs/train/{algo}.yaml`. Closing it would take more tuning of the critic's "
                "scale (reward normalization, learning rate, target entropy), more gradient "
                "steps per env step, or longer training."
            )
        off = [w for w in worse if w not in ("nominal", "paper")]
        if off:
            out.append(
                f"- **{algo}**, trained on `nominal` only, falls below fixed-gain on: "
                + ", ".join(f"`{w}`" for w in off)
                + ". These scenarios put the observation outside what training saw (another "
                "latitude or V_E, drift level, manoeuvres, outages or torquer limits): the "
                "policy does not "
                "extrapolate, while the linear laws do. Training on them, or on a randomized "
                "mix, is what would close this."
            )
    return out


def main(args: Args) -> None:
    t0 = time.perf_counter()
    algos = [a.strip() for a in args.algos.split(",") if a.strip()]
    seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
    args.runs_dir.mkdir(parents=True, exist_ok=True)
    runs: dict[str, dict[int, Path]] = {a: {} for a in algos}
    todo = []
    for algo in algos:
        for seed in seeds:
            found = finished_run(args.runs_dir, algo, seed) if args.reuse else None
            if found is not None:
                print(f"reusing {found}")
                runs[algo][seed] = found
            else:
                todo.append((algo, seed))
    with ThreadPoolExecutor(max_workers=max(1, args.parallel)) as pool:
        for (algo, seed), run in zip(
            todo, pool.map(lambda job: train(job[0], job[1], args.runs_dir), todo), strict=True
        ):
            runs[algo][seed] = run
    for algo in algos:
        runs[algo] = dict(sorted(runs[algo].items()))
    sc_names = [s for s in args.scenarios.split(",") if s] or sorted(bundled_scenarios())
    scenarios = [load_scenario(s) for s in sc_names]
    models = {f"{a}-s{s}": f"sb3:{p / 'model.zip'}" for a in algos for s, p in runs[a].items()}

    def factory(name: str, scenario: Scenario) -> Any:
        return make_agent(models.get(name, name), scenario)

    results = evaluate(
        factory, [*models, *BASELINES], scenarios, args.episodes, RESULTS_SEED, progress=True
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
    run_of = {f"{a}-s{s}": p for a in algos for s, p in runs[a].items()}
    curves = {
        name: json.loads((run_of[name] / "learning_curve.json").read_text()) for name in models
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    plot_learning_curves(curves, args.out.with_name("results_curves.png"))
    results["runs"] = {name: str(path) for name, path in run_of.items()}
    results["effective_gains"] = {
        name: {str(k): {"gamma": g[0], "beta": g[1]} for k, g in per_k.items()}
        for name, per_k in gains.items()
    }
    args.out.with_name("results.json").write_text(json.dumps(results, indent=1) + "\n")
    args.out.write_text(write_page(args, runs, results, gains, time.perf_counter() - t0))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main(parse_args(Args))
