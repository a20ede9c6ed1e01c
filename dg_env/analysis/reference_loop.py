"""The textbook reference loop of the env benchmark (``eval/bench_env.py``): one env at a time,
the truth propagated with Φ, Γ, L, H of :func:`dg_env.physics.discretize.model_sequence` and a
``filterpy`` ``KalmanFilter`` per env (:func:`dg_env.filter.filterpy_oracle.make_filterpy`), on
the episode noise of :mod:`dg_env.physics.truth`; and the check that it reproduces the native
vector env's observations and rewards for the same seeds and actions (to rounding).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from filterpy.kalman import KalmanFilter
from gymnasium.utils import seeding
from numpy.typing import NDArray

from dg_env.envs.vector import DirectionalGyroVectorEnv
from dg_env.filter import filterpy_oracle as filterpy_reference
from dg_env.physics import truth
from dg_env.sim.state import CompiledScenario
from dg_env.task.cost import diverged, reward_terms
from dg_env.task.spaces import ESTIMATE_BOUND, OBS_STATE_SCALE, action_to_control

Array = NDArray[np.float64]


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
