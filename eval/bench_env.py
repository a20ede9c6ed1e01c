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
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
from filterpy.kalman import KalmanFilter
from gymnasium.utils import seeding
from numpy.typing import NDArray

import dg_env
from dg_env import ENV_ID
from dg_env.analysis.rollout import rollout_bytes
from dg_env.cli import given_path, output_folder, parse_args, require_memory, scenario_argument
from dg_env.envs.vector import DirectionalGyroVectorEnv
from dg_env.envs.weave import WEAVE_ACTION_DIM, WeaveVectorEnv
from dg_env.files.package_data import TRAIN_CONFIG_DIR
from dg_env.filter import filterpy_oracle as filterpy_reference
from dg_env.physics import truth
from dg_env.scenarios.loader import load_scenario
from dg_env.sim.plan import CompiledScenario, compile_scenario
from dg_env.task.cost import diverged, reward_terms
from dg_env.task.spaces import ESTIMATE_BOUND, OBS_STATE_SCALE, action_to_control

Array = NDArray[np.float64]
RANDOMIZED_PREFIX = "native vector env, scenario randomized"
"""Name of the run on ``randomized``: per-env matrices drawn and discretized at every reset."""
WIDE_PREFIX = "native vector env, scenario randomized-wide (v1)"
"""Name of the run on the generalist's training distribution: legs, outages and limits drawn
per episode, the matrices rewritten every step."""
WEAVE_PREFIX = "native weave env, scenario weave-randomized"
"""Name of the run of the weave env (a fourth action, the heading rate, moving every env off
its route: the per-step matrices written online)."""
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


class Figure(NamedTuple):
    """One measured configuration."""

    name: str
    steps_per_s: float
    env_steps: int
    """env-steps per timed run"""


def best_rate(run: Callable[[], int], repeats: int) -> tuple[float, int]:
    """Best env-steps/s of ``repeats`` timed calls of ``run`` (which returns its env-steps)."""
    run()  # warm-up: caches, allocation, first-touch of the noise buffers
    best = 0.0
    n = 0
    for _ in range(repeats):
        start = time.perf_counter()
        n = run()
        elapsed = time.perf_counter() - start
        best = max(best, n / elapsed)
    return best, n


# ------------------------------------------------------------------ the envs under test


def single_env_run(
    scenario: str, seed: int, actions: NDArray[np.float32], unwrapped: bool = False
) -> Callable[[], int]:
    """Steps the gym.make env (or the env under its wrappers) through ``actions`` (steps, 3),
    resetting when an episode ends."""
    made = gym.make(ENV_ID, scenario=scenario)
    env = made.unwrapped if unwrapped else made

    def run() -> int:
        env.reset(seed=seed)
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()
        return len(actions)

    return run


def sync_vector_run(scenario: str, seed: int, actions: NDArray[np.float32]) -> Callable[[], int]:
    """Steps a SyncVectorEnv of single envs through ``actions`` (steps, N, 3)."""
    n_envs = actions.shape[1]
    envs = gym.vector.SyncVectorEnv(
        [lambda: gym.make(ENV_ID, scenario=scenario) for _ in range(n_envs)]
    )

    def run() -> int:
        envs.reset(seed=seed)
        for a in actions:
            envs.step(a)
        return actions.shape[0] * n_envs

    return run


def native_vector_run(
    scenario: str, seed: int, actions: NDArray[np.float32], observe_limits: bool = False
) -> Callable[[], int]:
    """Steps the native vector env through ``actions`` (steps, N, 3), its reset included; the
    weave env (:class:`dg_env.envs.weave.WeaveVectorEnv`) for actions (steps, N, 4)."""
    venv: DirectionalGyroVectorEnv
    if actions.shape[2] == WEAVE_ACTION_DIM:
        venv = WeaveVectorEnv(num_envs=actions.shape[1], scenario=scenario)
    else:
        venv = DirectionalGyroVectorEnv(
            num_envs=actions.shape[1], scenario=scenario, observe_limits=observe_limits
        )

    def run() -> int:
        venv.reset(seed=seed)
        for a in actions:
            venv.step(a)
        return actions.shape[0] * actions.shape[1]

    return run


# ------------------------------------------------------------------ the filterpy reference


class ReferenceEnv:
    """One env stepped the textbook way: truth with Φ, Γ, L, H; a filterpy KalmanFilter.

    Draws its episodes exactly as the env does, on a generator seeded like
    ``env.reset(seed=...)``: the initial state (:func:`dg_env.physics.truth.draw_initial`), then the
    noise in blocks of ``compiled.noise_block`` steps as the episode reaches them
    (:func:`dg_env.physics.truth.draw_noise`), so it is comparable step for step.
    """

    def __init__(self, compiled: CompiledScenario, seed: int) -> None:
        self.compiled = compiled
        self.rng = seeding.np_random(seed)[0]
        self.noise = np.empty((compiled.noise_block, truth.NOISE_PER_STEP))
        self.reset()

    def reset(self) -> None:
        compiled, m = self.compiled, self.compiled.model
        self.x = truth.draw_initial(self.rng, compiled.law)
        truth.draw_noise(self.rng, self.noise)
        self.k = 0
        self.kf: KalmanFilter = filterpy_reference.make_filterpy(
            compiled.law.x0_filter, compiled.law.P0, m.Phi[0], m.Gamma[0], m.Qd[0], m.H[0], m.R
        )

    def step(self, action: Array) -> tuple[Array, float, bool]:
        """Observation estimates (9,), reward and episode end for a raw action (3,)."""
        compiled, m, k = self.compiled, self.compiled.model, self.k
        a = np.clip(action, -1.0, 1.0)
        u = action_to_control(a, compiled.u_max)
        if k > 0 and k % compiled.noise_block == 0:
            truth.draw_noise(self.rng, self.noise)
        z, e = self.noise[k % compiled.noise_block, :9], self.noise[k % compiled.noise_block, 9:]
        # x⁺ = Φ x + Γ u + L z;  y = H x⁺ + σ_y ∘ e
        self.x = m.Phi[k] @ self.x + m.Gamma[k] @ u + m.L[k] @ z
        y = m.H[k] @ self.x + m.R_sqrt * e
        self.kf.F, self.kf.B, self.kf.Q, self.kf.H = m.Phi[k], m.Gamma[k], m.Qd[k], m.H[k]
        filterpy_reference.filterpy_step(self.kf, u, y)
        self.k += 1
        est = np.clip(self.kf.x[:, 0] * OBS_STATE_SCALE, -ESTIMATE_BOUND, ESTIMATE_BOUND)
        reward = float(reward_terms(compiled.cost, self.x[None], a[None]).reward[0])
        done = (
            bool(diverged(compiled.divergence_limit, self.x[None])[0]) or self.k >= compiled.n_steps
        )
        if done:
            self.reset()
        return est, reward, done


def reference_run(compiled: CompiledScenario, seed: int, actions: Array) -> Callable[[], int]:
    """Steps ``N`` reference envs through ``actions`` (steps, N, 3), env by env per step."""
    n_envs = actions.shape[1]

    def run() -> int:
        envs = [ReferenceEnv(compiled, seed + i) for i in range(n_envs)]
        for a in actions:
            for i, env in enumerate(envs):
                env.step(a[i])
        return actions.shape[0] * n_envs

    return run


def check_reference(
    compiled: CompiledScenario, scenario: str, seed: int, actions: NDArray[np.float32]
) -> float:
    """Largest relative difference between the reference and the native env's estimates and
    rewards over ``actions`` (steps, N, 3), both seeded seed + i; raises if they disagree."""
    n_envs = actions.shape[1]
    refs = [ReferenceEnv(compiled, seed + i) for i in range(n_envs)]
    venv = DirectionalGyroVectorEnv(num_envs=n_envs, scenario=scenario)
    venv.reset(seed=seed)
    worst = 0.0
    for a in actions:
        obs, reward, terminated, truncated, info = venv.step(a)
        if "final_obs" in info:  # an episode ended: compare its last obs, not the new first
            done = terminated | truncated
            obs = np.where(done[:, None], info["final_obs"], obs)
        for i, ref in enumerate(refs):
            est, r, _ = ref.step(a[i].astype(np.float64))
            scale_est = np.abs(obs[i, :9]).max() + 1e-6
            worst = max(worst, float(np.abs(est - obs[i, :9]).max() / scale_est))
            worst = max(worst, abs(r - reward[i]) / (abs(reward[i]) + 1e-12))
    if worst > 1e-4:
        raise RuntimeError(f"the filterpy reference disagrees with the env: rel. diff {worst:.2e}")
    return worst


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


def table(figures: list[Figure], reference: float) -> str:
    """Markdown table of the figures with their ratio to the reference."""
    lines = [
        "| configuration | env-steps/s | × reference | env-steps per timed run |",
        "|---|---:|---:|---:|",
    ]
    for f in figures:
        lines.append(
            f"| {f.name} | {f.steps_per_s:,.0f} | {f.steps_per_s / reference:,.1f} "
            f"| {f.env_steps:,} |"
        )
    return "\n".join(lines)


def targets(figures: dict[str, Figure]) -> list[str]:
    """The issue's targets, met or not, against each measured figure they apply to."""
    goals = (
        ("single env, gym.make", "single env ≥ 20 000 steps/s", 20_000),
        ("native vector env, N = 4096", "native vector env at N = 4096 ≥ 1 500 000", 1_500_000),
        (f"{RANDOMIZED_PREFIX}, N = 4096", "randomized scenario at N = 4096 ≥ 300 000", 300_000),
        (
            f"{WIDE_PREFIX}, N = 4096",
            "training distribution (legs and outages drawn) at N = 4096 ≥ 300 000",
            300_000,
        ),
        (
            f"{WEAVE_PREFIX}, N = 4096",
            "weave env (every env weaving) at N = 4096 ≥ 300 000",
            300_000,
        ),
    )
    out = []
    for prefix, goal, threshold in goals:
        for name, fig in figures.items():
            if name.startswith(prefix):
                verdict = "met" if fig.steps_per_s >= threshold else "NOT met"
                out.append(f"- {goal}: {fig.steps_per_s:,.0f} ({name}) — {verdict}")
    return out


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


def render_single_run(scenario: str, seed: int, actions: NDArray[np.float32]) -> Callable[[], int]:
    """A fresh ``gym.make`` env with ``render_mode="rgb_array"``: a step and a frame for each of
    ``actions`` (frames, 3), reset when an episode ends; returns the frames drawn."""

    def run() -> int:
        env = gym.make(ENV_ID, scenario=scenario, render_mode="rgb_array")
        env.reset(seed=seed)
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            env.render()
            if terminated or truncated:
                env.reset()
        env.close()
        return len(actions)

    return run


def render_vector_run(scenario: str, seed: int, actions: NDArray[np.float32]) -> Callable[[], int]:
    """A fresh native vector env (``gym.make_vec``, ``render_mode="rgb_array"``): a step and N
    frames for each of ``actions`` (steps, N, 3); returns the frames drawn."""
    n_envs = actions.shape[1]

    def run() -> int:
        envs = gym.make_vec(
            ENV_ID,
            num_envs=n_envs,
            vectorization_mode="vector_entry_point",
            scenario=scenario,
            render_mode="rgb_array",
        )
        envs.reset(seed=seed)
        for a in actions:
            envs.step(a)
            frames: tuple[Any, ...] | None = envs.render()
            assert frames is not None and len(frames) == n_envs
        envs.close()
        return actions.shape[0] * n_envs

    return run


def rendering(args: Args, draw: Callable[..., NDArray[np.float32]]) -> list[str]:
    """Table of rgb_array frames/s, single env and native vector env, best of --repeats."""
    steps = max(1, args.render_frames // args.render_envs)
    runs = {
        "single env, gym.make": render_single_run(
            args.scenario, args.seed, draw(args.render_frames, 3)
        ),
        f"native vector env, N = {args.render_envs} (each env's frame counted)": (
            render_vector_run(args.scenario, args.seed, draw(steps, args.render_envs, 3))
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
            single_env_run(args.scenario, args.seed, draw(args.single_steps, 3)),
        ),
        (
            "single env, unwrapped (no TimeLimit/OrderEnforcing/checker)",
            single_env_run(args.scenario, args.seed, draw(args.single_steps, 3), unwrapped=True),
        ),
        (
            f"SyncVectorEnv of {args.sync_envs} gym.make envs",
            sync_vector_run(args.scenario, args.seed, draw(horizon, args.sync_envs, 3)),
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
    args.output = output_folder(args.output.parent, "--output") / args.output.name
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
    main(parse_args(Args))
