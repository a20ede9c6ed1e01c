"""Benchmark: env-steps per second of DirectionalGyro-v0, single, vectorized and native.

Measured in one run, on random actions drawn beforehand from a seeded Generator (drawing is not
timed), each figure the best of ``--repeats`` timed runs after one untimed warm-up:

- the single env through ``gym.make`` (with the wrappers it adds: TimeLimit, OrderEnforcing,
  PassiveEnvChecker), reset by hand when an episode ends, and the same env unwrapped;
- Gymnasium's ``SyncVectorEnv`` of ``--sync-envs`` such single envs;
- the native vector env :class:`dg_env.envs.vector.DirectionalGyroVectorEnv` at each of
  ``--native-envs`` (one episode length of steps per timed run, autoresets included);
- a reference loop stepping the same model env by env with one ``filterpy`` ``KalmanFilter``
  each (:func:`dg_env.filter.filterpy_oracle.make_filterpy`), the truth propagated with Φ, Γ, L, H
  of
  :func:`dg_env.physics.discretize.model_sequence` and the episode noise of
  :mod:`dg_env.physics.truth`.
  Before timing, the script checks that this reference reproduces the native env's
  observations and rewards for the same seeds and actions (to rounding).

Then, from the same run, training throughput: PPO with ``configs/train/ppo.yaml``'s
hyperparameters (``--train-steps`` env steps) on the native batched env through its SB3
adapter, and on SB3's ``DummyVecEnv`` of as many single ``gym.make`` envs; each reported as
PPO fps (env steps per second of ``learn``, updates included) beside the env-only steps/s of
the same vectorization.

The ``randomized`` scenario (``--randomized-envs`` envs, each with its own matrices drawn and
discretized at its reset, actions ±0.05, two episode lengths a run, resets included) is timed
as one more native configuration; ``eval/bench_randomized.py`` measures it alone. So is
``randomized-wide``, the generalist's training distribution, with the same N and actions: its
legs rewrite every env's matrices at every step, its outages and limits are drawn per episode,
and it gives v1 observations.

Rendering: frames/s of ``render_mode="rgb_array"`` (``--render-frames`` frames a run, each
after a step; 0 skips it), for the single env through ``gym.make`` and for the native vector
env of ``--render-envs`` envs through ``gym.make_vec`` (its ``render()`` draws one frame per
env, each counted), every run on a freshly made env (its figure made within the run).

Prints the tables (env-steps/s and the ratio to the reference) and writes them, with the
targets met or not and the machine (CPU, cores, numpy and its BLAS, date), to ``--output``
(default ``runs/bench/<time>/performance.md``; ``docs/performance.md`` through
``tools/regenerate_docs.py``) under a one-line header naming the settings; what the
figures mean is written by hand in ``docs/performance_notes.md``.

The timed runs and the tables are :mod:`dg_env.analysis.env_benchmark`'s, the reference loop
and its check :mod:`dg_env.analysis.reference_loop`'s.

Usage: ``python eval/bench_env.py`` (``--help`` for all options).
"""

from __future__ import annotations

import datetime
import os
import platform
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

import dg_env
from dg_env import ENV_ID
from dg_env.analysis.env_benchmark import (
    RANDOMIZED_PREFIX,
    WEAVE_PREFIX,
    WIDE_PREFIX,
    Figure,
    best_rate,
    native_vector_run,
    render_single_run,
    render_vector_run,
    single_env_run,
    sync_vector_run,
    table,
    targets,
)
from dg_env.analysis.reference_loop import check_reference, reference_run
from dg_env.analysis.rollout import rollout_bytes
from dg_env.cli import (
    given_path,
    output_folder,
    parse_args,
    require_memory,
    run_script,
    scenario_argument,
)
from dg_env.envs.weave import WEAVE_ACTION_DIM
from dg_env.files.package_data import TRAIN_CONFIG_DIR
from dg_env.scenarios import load_scenario
from dg_env.sim.plan import compile_scenario
from dg_env.sim.state import CompiledScenario

RANDOMIZED_ACTION_SCALE = 0.05
"""Its actions are this small, so its episodes run to the time-out (as eval/bench_randomized.py)."""


@dataclass
class Args:
    """Benchmark env-steps per second of the single, vectorized and native envs."""

    scenario: str = "paper"
    """scenario every env runs (bundled name or YAML path)"""
    seed: int = field(default=0, metadata={"lo": 0})
    """seed of the action Generator and of the envs"""
    action_scale: float = field(default=1.0, metadata={"lo": 0.0, "hi": 1e3})
    """actions are uniform in [−scale, scale]; at 1 many episodes diverge and end early"""
    repeats: int = field(default=5, metadata={"lo": 1})
    """timed runs per figure (the best is reported), after one untimed warm-up"""
    single_steps: int = field(default=3000, metadata={"lo": 1})
    """steps of the single env per timed run"""
    sync_envs: int = field(default=16, metadata={"lo": 1, "hi": 4096})
    """sub-envs of the SyncVectorEnv"""
    native_envs: tuple[int, ...] = field(
        default=(1, 64, 1024, 4096), metadata={"lo": 1, "hi": 1 << 20}
    )
    """batch sizes N of the native vector env"""
    min_env_steps: int = field(default=3000, metadata={"lo": 1})
    """a native run is as many whole episode lengths as make at least this many env-steps"""
    in_step_scale: float = field(default=0.01, metadata={"lo": 0.0, "hi": 1e3})
    """action scale of the extra N = max(native_envs) row whose envs never diverge, so the
    batch stays in step (every env at the same k, sharing that step's matrices)"""
    reference_envs: int = field(default=8, metadata={"lo": 1, "hi": 4096})
    """envs of the filterpy reference loop (stepped one after the other)"""
    randomized_envs: int = field(default=4096, metadata={"lo": 0, "hi": 1 << 20})
    """N of the randomized-scenario run (per-env matrices; 0 skips it)"""
    render_frames: int = field(default=200, metadata={"lo": 0})
    """rgb_array frames per timed rendering run, each after a step (0 skips the rendering
    section); the vector env's runs are render_frames / render_envs steps"""
    render_envs: int = field(default=8, metadata={"lo": 1, "hi": 4096})
    """N of the native vector env whose rendering is timed"""
    train_steps: int = field(default=65_536, metadata={"lo": 0})
    """env steps of each PPO training-throughput run (0 skips the training section)"""
    hyperparameters: Path = TRAIN_CONFIG_DIR / "ppo.yaml"
    """PPO hyperparameters of the training-throughput runs"""
    output: Path = Path("runs/bench/{time}/performance.md")
    """markdown file the table and the machine description are written to"""
    grid_table: Path = Path("")
    """a table written by eval/bench_grid.py (the results grid's training on Ray Tune against
    a subprocess pool), embedded as its own section ("": none)"""


# ------------------------------------------------------------------ report


def machine() -> dict[str, str]:
    """CPU, cores, Python, numpy and its BLAS, Gymnasium, date."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    blas: Any = np.show_config(mode="dicts")["Build Dependencies"]["blas"]
    return {
        "CPU": cpu,
        "cores (os.cpu_count)": str(os.cpu_count()),
        "usable cores (sched_getaffinity)": str(len(os.sched_getaffinity(0))),
        "Python": platform.python_version(),
        "numpy": f"{np.__version__} ({blas.get('name')} {blas.get('version')})",
        "gymnasium": gym.__version__,
        "dg_env": dg_env.__version__,
        "load average (1, 5, 15 min) at the end": ", ".join(f"{v:.2f}" for v in os.getloadavg()),
        "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
    }


def training_throughput(args: Args) -> list[str]:
    """Table of PPO fps and env-only steps/s, native batched env vs DummyVecEnv of single envs,
    with the ratio of the two PPO figures as its last row."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecMonitor, VecNormalize

    from dg_env.envs.sb3 import DirectionalGyroSB3VecEnv
    from dg_env.training import load_hyperparameters

    torch.set_num_threads(1)
    hyper = load_hyperparameters(args.hyperparameters, PPO)
    n = hyper.n_envs
    rng = np.random.default_rng(args.seed)
    kinds: dict[str, Callable[[], VecEnv]] = {
        f"native batched env ({n} envs, SB3 adapter)": lambda: DirectionalGyroSB3VecEnv(
            num_envs=n, scenario=args.scenario
        ),
        f"DummyVecEnv of {n} gym.make envs": lambda: DummyVecEnv(
            [lambda: gym.make(ENV_ID, scenario=args.scenario) for _ in range(n)]
        ),
    }
    rows = [
        "| vectorization | env-only steps/s | PPO fps (learn, updates included) |",
        "|---|---:|---:|",
    ]
    fps: dict[str, float] = {}
    for name, make in kinds.items():
        venv = make()
        venv.seed(args.seed)
        venv.reset()
        actions = rng.uniform(-0.01, 0.01, size=(600, n, 3)).astype(np.float32)
        t0 = time.perf_counter()
        for a in actions:
            venv.step(a)
        env_rate = len(actions) * n / (time.perf_counter() - t0)
        wrapped: VecEnv = VecMonitor(venv)
        if hyper.normalize is not None:
            wrapped = VecNormalize(wrapped, **hyper.normalize)
        policy: Any = hyper.policy  # SB3's name or a dg-env class (PPO takes either)
        model = PPO(policy, wrapped, seed=args.seed, device="cpu", **hyper.algo_kwargs)
        t0 = time.perf_counter()
        model.learn(args.train_steps)
        fps[name] = model.num_timesteps / (time.perf_counter() - t0)
        rows.append(f"| {name} | {env_rate:,.0f} | {fps[name]:,.0f} |")
        print(f"{name:<60s} env {env_rate:>12,.0f} steps/s   PPO {fps[name]:>10,.0f} fps")
    native, dummy = list(fps.values())
    rows.append(f"| ratio native / DummyVecEnv | — | {native / dummy:.1f}× |")
    return rows


def rendering(args: Args, draw: Callable[..., NDArray[np.float32]]) -> list[str]:
    """Table of rgb_array frames/s, single env and native vector env, best of --repeats."""
    steps = max(1, args.render_frames // args.render_envs)
    runs = {
        "single env, gym.make": render_single_run(
            ENV_ID, args.scenario, args.seed, draw(args.render_frames, 3)
        ),
        f"native vector env, N = {args.render_envs} (each env's frame counted)": (
            render_vector_run(ENV_ID, args.scenario, args.seed, draw(steps, args.render_envs, 3))
        ),
    }
    rows = [
        f'`render_mode="rgb_array"`, a frame after every step (actions uniform in '
        f"±{args.action_scale:g}), each run on a freshly made env; best of {args.repeats} runs "
        "after a warm-up.",
        "",
        "| configuration | frames/s | frames per timed run |",
        "|---|---:|---:|",
    ]
    for name, run in runs.items():
        rate, n_frames = best_rate(run, args.repeats)
        rows.append(f"| {name} | {rate:,.1f} | {n_frames:,} |")
        print(f"rendering, {name:<50s} {rate:>10,.1f} frames/s")
    return rows


def env_runs(
    args: Args, compiled: CompiledScenario, draw: Callable[..., NDArray[np.float32]]
) -> list[tuple[str, Callable[[], int]]]:
    """The configurations timed, by name, the filterpy reference first."""
    horizon = compiled.n_steps
    runs: list[tuple[str, Callable[[], int]]] = [
        (
            f"filterpy reference loop ({args.reference_envs} envs, one KalmanFilter each)",
            reference_run(
                compiled, args.seed, draw(horizon, args.reference_envs, 3).astype(np.float64)
            ),
        ),
        (
            "single env, gym.make",
            single_env_run(ENV_ID, args.scenario, args.seed, draw(args.single_steps, 3)),
        ),
        (
            "single env, unwrapped (no TimeLimit/OrderEnforcing/checker)",
            single_env_run(
                ENV_ID, args.scenario, args.seed, draw(args.single_steps, 3), unwrapped=True
            ),
        ),
        (
            f"SyncVectorEnv of {args.sync_envs} gym.make envs",
            sync_vector_run(ENV_ID, args.scenario, args.seed, draw(horizon, args.sync_envs, 3)),
        ),
    ]

    def native(n: int, scale: float) -> Callable[[], int]:
        episodes = max(1, -(-args.min_env_steps // (n * horizon)))
        actions = draw(episodes * horizon, n, 3, scale=scale)
        return native_vector_run(args.scenario, args.seed, actions)

    for n in args.native_envs:
        runs.append((f"native vector env, N = {n}", native(n, args.action_scale)))
    n_max = max(args.native_envs)
    runs.append(
        (
            f"native vector env, N = {n_max}, actions ±{args.in_step_scale:g} (envs in step)",
            native(n_max, args.in_step_scale),
        )
    )
    if args.randomized_envs > 0:
        # per-env matrices drawn and discretized at each reset: two episode lengths a run
        n = args.randomized_envs
        actions = draw(2 * horizon, n, 3, scale=RANDOMIZED_ACTION_SCALE)
        runs.append(
            (
                f"{RANDOMIZED_PREFIX}, N = {n}, actions ±{RANDOMIZED_ACTION_SCALE:g}",
                native_vector_run("randomized", args.seed, actions),
            )
        )
        # the generalist's training distribution: per-env and per-step matrices (legs),
        # per-env outages and limits, v1 observations
        runs.append(
            (
                f"{WIDE_PREFIX}, N = {n}, actions ±{RANDOMIZED_ACTION_SCALE:g}",
                native_vector_run("randomized-wide", args.seed, actions, observe_limits=True),
            )
        )
        # the weave env: every env off its route, its step's matrices written online
        weave = draw(2 * horizon, n, WEAVE_ACTION_DIM, scale=RANDOMIZED_ACTION_SCALE)
        runs.append(
            (
                f"{WEAVE_PREFIX}, N = {n}, actions ±{RANDOMIZED_ACTION_SCALE:g}",
                native_vector_run("weave-randomized", args.seed, weave),
            )
        )
    return runs


def report(args: Args, horizon: int, worst: float, body: list[str]) -> str:
    """docs/performance.md: a header line naming the command and its settings, then ``body``."""
    return "\n".join(
        [
            "# Performance",
            "",
            f"Generated by `python eval/bench_env.py` (scenario `{args.scenario}`, seed "
            f"{args.seed}, actions uniform in ±{args.action_scale:g}, best of {args.repeats} "
            f"timed runs after a warm-up; SyncVectorEnv runs of {horizon} steps, native runs of "
            f"≥ {args.min_env_steps} env-steps; filterpy reference ≡ native env to rel. "
            f"{worst:.1e}); notes: [performance_notes.md](performance_notes.md).",
            "",
            *body,
            "",
            "## Machine",
            "",
            *(f"- {k}: {v}" for k, v in machine().items()),
            "",
        ]
    )


def main(args: Args) -> None:
    # the benchmark times v0 ids on purpose: Gymnasium's notice that v1 exists is not news here
    warnings.filterwarnings("ignore", message=dg_env.V0_NOTICE, category=DeprecationWarning)
    sc = scenario_argument(args.scenario)
    biggest = max(args.native_envs)
    require_memory(rollout_bytes(sc, biggest, agents=0), "--native-envs", f"{biggest} envs")
    if args.randomized_envs:
        many = args.randomized_envs
        wide = load_scenario("randomized-wide")
        require_memory(rollout_bytes(wide, many, 0), "--randomized-envs", f"{many} envs")
    grid = given_path(args.grid_table) is not None
    if grid and not args.grid_table.is_file():
        raise SystemExit(f"--grid-table: {args.grid_table} does not exist (eval/bench_grid.py)")
    args.output = output_folder(args.output.parent, "--output", own=False) / args.output.name
    compiled = compile_scenario(sc)
    rng = np.random.default_rng(args.seed)

    def draw(*shape: int, scale: float = args.action_scale) -> NDArray[np.float32]:
        return (rng.uniform(-1.0, 1.0, size=shape) * scale).astype(np.float32)

    worst = check_reference(compiled, args.scenario, args.seed, draw(compiled.n_steps, 4, 3))
    print(f"reference check: filterpy loop ≡ native env to rel. {worst:.1e}")
    runs = env_runs(args, compiled, draw)
    figures: dict[str, Figure] = {}
    for name, run in runs:
        rate, n_steps = best_rate(run, args.repeats)
        figures[name] = Figure(name, rate, n_steps)
        print(f"{name:<60s} {rate:>14,.0f} env-steps/s")
    text = table(list(figures.values()), figures[runs[0][0]].steps_per_s)
    verdicts = targets(figures)
    print()
    print(text)
    print("\n".join(verdicts))
    body = [text, "", "## Targets", "", *verdicts]
    if args.render_frames > 0:
        body += ["", "## Rendering", "", *rendering(args, draw)]
    if args.train_steps > 0:
        body += ["", "## Training throughput", "", *training_throughput(args)]
    if grid:
        body += ["", "## The results grid on Ray Tune", "", args.grid_table.read_text().strip()]
    args.output.write_text(report(args, compiled.n_steps, worst, body))
    print(f"wrote {args.output}")


if __name__ == "__main__":
    run_script(lambda: main(parse_args(Args)))
