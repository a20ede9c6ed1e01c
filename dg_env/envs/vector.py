"""Native batched vector env: N episodes of one scenario stepped as one numpy computation."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import logger
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from dg_env.envs.memory import MEASURED_BATCHES, env_bytes
from dg_env.envs.render import RenderModes, check_render_mode
from dg_env.envs.single import action_space, observation_space
from dg_env.envs.transition import batch_info, check_action, check_flag, check_options, transition
from dg_env.params import DEG_PER_H, Scenario
from dg_env.scenarios import load_scenario
from dg_env.sim.memory import check_memory
from dg_env.sim.plan import compile_scenario
from dg_env.sim.state import BatchState
from dg_env.sim.step import observe, reset_batch, restore_rows, save_rows
from dg_env.task.cost import diverged, reward_terms
from dg_env.task.spaces import ACTION_DIM


class DirectionalGyroVectorEnv(VectorEnv):
    """N copies of :class:`dg_env.envs.single.DirectionalGyroEnv` stepped together.

    Same dynamics, observations, rewards and info keys as the single env (which is this
    computation with N = 1), as arrays with a leading axis N. Sub-env i is seeded seed + i, so
    ``reset(seed=s)`` reproduces N single envs reset with seeds s, …, s + N − 1 bit for bit.

    Autoreset (``metadata["autoreset_mode"]``, chosen at construction):

    - ``SAME_STEP`` (the default): an env whose episode ends is reset within the same ``step``;
      the returned observation starts its new episode, and ``info["final_obs"]`` /
      ``info["final_info"]`` (masked by ``info["_final_obs"]``) hold the last observation and
      info of the episode that ended.
    - ``NEXT_STEP`` (Gymnasium 1.x's default, what ``SyncVectorEnv`` does unless told
      otherwise): the step where an episode ends returns its last observation; the next
      ``step`` resets that env instead of stepping it (its action is ignored) and returns its
      first observation with reward 0, ``terminated`` and ``truncated`` False, its reset info,
      and 0 in the info entries only a step has (``control``, ``cost_*``, ``nis``, …). Bit for
      bit ``SyncVectorEnv(..., autoreset_mode=NEXT_STEP)`` of single envs.

    Parameters
    ----------
    num_envs : int
        Number of envs N ≥ 1.
    scenario : str, Path or Scenario
        As for the single env.
    max_episode_steps : int, optional
        Passed by ``gym.make_vec``; must not exceed the scenario's episode length, which
        truncates episodes.
    render_mode : {None, "rgb_array"}
        ``"rgb_array"``: :meth:`render` returns a tuple of N frames, sub-env i's episode so far
        as the single env draws it (``gym.make_vec(..., render_mode="rgb_array")`` passes it).
    autoreset_mode : AutoresetMode or str
        ``SAME_STEP`` (default) or ``NEXT_STEP`` (``gym.make_vec(..., autoreset_mode=...)``
        passes it); ``DISABLED`` is refused.

    Examples
    --------
    >>> import gymnasium as gym
    >>> import dg_env
    >>> envs = gym.make_vec("DirectionalGyro-v1", num_envs=4)
    >>> obs, info = envs.reset(seed=0)
    >>> obs.shape
    (4, 28)
    """

    metadata = {
        "autoreset_mode": AutoresetMode.SAME_STEP,
        "render_modes": RenderModes(["rgb_array"]),
        "render_fps": 30,
    }

    def __init__(
        self,
        num_envs: int = 1,
        scenario: str | Path | Scenario = "paper",
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
        observe_limits: bool = False,
        autoreset_mode: AutoresetMode | str = AutoresetMode.SAME_STEP,
    ) -> None:
        self.autoreset_mode = _autoreset_mode(autoreset_mode)
        self.metadata = {**type(self).metadata, "autoreset_mode": self.autoreset_mode}
        if (
            not isinstance(num_envs, (int, np.integer))
            or isinstance(num_envs, bool)
            or num_envs < 1
        ):
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        check_render_mode(render_mode, self.metadata["render_modes"])
        self.observe_limits = check_flag(observe_limits, "observe_limits")
        self.scenario = load_scenario(scenario)
        self._compiled = compile_scenario(self.scenario)
        self.horizon = self._compiled.n_steps
        if max_episode_steps is not None:
            if not isinstance(max_episode_steps, (int, np.integer)) or isinstance(
                max_episode_steps, bool
            ):
                raise ValueError(f"max_episode_steps must be an integer, got {max_episode_steps!r}")
            if not 1 <= max_episode_steps <= self._compiled.n_steps:
                raise ValueError(
                    f"max_episode_steps must be in [1, {self._compiled.n_steps}] for scenario "
                    f"{self.scenario.name!r}, got {max_episode_steps}"
                )
            self.horizon = int(max_episode_steps)
        self.num_envs = int(num_envs)
        if self.num_envs > MEASURED_BATCHES[-1]:  # the measurement's own batches pass
            planned = env_bytes(type(self), self.scenario, render_mode).planned(self.num_envs)
            check_memory(planned, f"num_envs={num_envs}")
        self.single_observation_space = observation_space(self.observe_limits)
        self.single_action_space = action_space()
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = render_mode
        # with a render_mode: each env's episode so far, row k its step k, columns _TRACED
        self._trace: NDArray[np.float64] | None = None
        self._renderer: Any = None  # dg_env.envs.render.EpisodeRenderer, shared, at the first frame
        self._rngs: list[np.random.Generator] = []
        self._state: BatchState | None = None
        self._clipped_total = np.zeros(self.num_envs, dtype=np.int64)
        self._ended = np.zeros(self.num_envs, dtype=bool)  # NEXT_STEP: reset at the next step

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        check_options(options)
        # the single env's rules (gymnasium.utils.seeding): None or a Python int >= 0, per env
        if isinstance(seed, (list, tuple)):
            if len(seed) != self.num_envs:
                raise ValueError(f"seed list must have {self.num_envs} entries, got {len(seed)}")
            seeds: list[int | None] = list(seed)
        elif seed is None:
            seeds = [None] * self.num_envs
        else:
            seeding.np_random(seed)  # raises gymnasium.error.Error for a float, a bool, < 0
            seeds = [seed + i for i in range(self.num_envs)]
        if seed is not None or not self._rngs:
            self._rngs = [seeding.np_random(s)[0] for s in seeds]
        self._state = reset_batch(self._compiled, self._rngs, self._state)
        self._clipped_total[:] = 0
        self._ended[:] = False
        info = batch_info(self._compiled, self._state)
        if self.render_mode is not None:
            if self._trace is None:
                self._trace = np.zeros((self.horizon + 1, self.num_envs, len(_TRACED) + 2))
            self._record(info)
        return observe(self._compiled, self._state, limits=self.observe_limits), info

    def step(
        self, actions: Any
    ) -> tuple[
        NDArray[np.float32], NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_], dict
    ]:
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        a = check_action(actions, (self.num_envs, ACTION_DIM))
        if self.autoreset_mode is AutoresetMode.NEXT_STEP:
            out = self._step_next(a)
        else:
            out = self._step_same(a)
        if self.render_mode is not None:
            self._record(out[4])
        return out

    def _advance(self, a: NDArray[np.float64]) -> _StepOut:
        # every env one step, no autoreset: observation, reward, terminated, truncated, info
        compiled, state = self._compiled, self._state
        assert state is not None
        tr = transition(compiled, state, a, self.observe_limits)
        terms = reward_terms(compiled.cost, state.x, tr.action)
        terminated = diverged(compiled.divergence_limit, state.x)
        truncated = (state.k >= self.horizon) & ~terminated
        self._clipped_total += tr.n_clipped
        info = batch_info(compiled, state, tr, terms)
        info["n_clipped_total"] = self._clipped_total.copy()
        return tr.obs, terms.reward, terminated, truncated, info

    def _step_same(self, a: NDArray[np.float64]) -> _StepOut:
        state = self._state
        assert state is not None
        obs, reward, terminated, truncated, info = self._advance(a)
        done = terminated | truncated
        if done.any():
            # the step's arrays are fresh and are replaced below, never written into, so the
            # final observation and info can keep them as they are
            info["final_info"] = dict(info)
            info["_final_info"] = done
            info["final_obs"] = obs
            info["_final_obs"] = done
            rows = self._reset_rows(done)
            obs = obs.copy()
            obs[rows] = observe(self._compiled, state, rows, self.observe_limits)
            fresh = batch_info(self._compiled, state)
            for key, value in fresh.items():
                info[key] = np.where(_column(done, value), value, info[key])
        return obs, reward, terminated, truncated, info

    def _step_next(self, a: NDArray[np.float64]) -> _StepOut:
        # the envs that ended at the last step are reset and sit this step out: the batch steps
        # them too (one computation), then their reset state is put back
        state, ended = self._state, self._ended.copy()
        assert state is not None
        rows = self._reset_rows(ended) if ended.any() else None
        saved = None if rows is None else save_rows(state, rows)
        obs, reward, terminated, truncated, info = self._advance(a)
        if rows is not None and saved is not None:
            restore_rows(state, rows, saved)
            self._clipped_total[rows] = 0
            obs[rows] = observe(self._compiled, state, rows, self.observe_limits)
            reward[rows] = 0.0
            terminated[rows] = truncated[rows] = False
            fresh = batch_info(self._compiled, state)
            for key, value in info.items():
                value[rows] = fresh[key][rows] if key in fresh else 0
        self._ended = terminated | truncated
        return obs, reward, terminated, truncated, info

    def _reset_rows(self, which: NDArray[np.bool_]) -> NDArray[np.int64]:
        # new episodes where ``which``; returns their rows
        reset_batch(self._compiled, self._rngs, self._state, which=which)
        self._clipped_total[which] = 0
        return np.flatnonzero(which)

    def _record(self, info: dict[str, Any]) -> None:
        # row info["step"] of each env's trace: its γ, β, σ and (after a step) corrections
        assert self._trace is not None
        at = (info["step"], np.arange(self.num_envs))
        self._trace[(*at, slice(None, len(_TRACED)))] = np.stack([info[k] for k in _TRACED], 1)
        if "control" in info:
            self._trace[(*at, slice(len(_TRACED), None))] = info["control"][:, :2] / DEG_PER_H

    def render(self) -> tuple[Any, ...] | None:  # uint8 frames (gymnasium types them loosely)
        """One (H, W, 3) uint8 frame per sub-env of its episode so far (as the single env's
        ``render``), drawn on one figure that all sub-envs share; ``None`` (with a warning)
        without a render_mode."""
        if self.render_mode is None:
            logger.warn("render() called with render_mode=None; pass render_mode to make_vec")
            return None
        if self._state is None or self._trace is None:
            raise RuntimeError("call reset() before render()")
        from dg_env.envs import render

        if self._renderer is None:
            self._renderer = render.renderer_for(self.scenario)
        dt_s = self.scenario.episode.dt_s
        frames = []
        for i, k in enumerate(self._state.k.tolist()):
            trace = self._trace[: k + 1, i]
            frames.append(
                self._renderer.frame(
                    np.arange(k + 1) * dt_s, *trace[:, : len(_TRACED)].T, trace[1:, len(_TRACED) :]
                )
            )
        return tuple(frames)

    def close_extras(self, **kwargs: Any) -> None:
        self._state = None
        self._trace = None
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


_StepOut = tuple[
    NDArray[np.float32], NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_], dict[str, Any]
]


def _autoreset_mode(mode: Any) -> AutoresetMode:
    # SAME_STEP or NEXT_STEP, as the enum or its value ("SameStep", "NextStep")
    try:
        chosen = mode if isinstance(mode, AutoresetMode) else AutoresetMode(mode)
    except ValueError:
        chosen = None
    if chosen not in (AutoresetMode.SAME_STEP, AutoresetMode.NEXT_STEP):
        raise ValueError(
            "autoreset_mode must be AutoresetMode.SAME_STEP or AutoresetMode.NEXT_STEP (or "
            f"{AutoresetMode.SAME_STEP.value!r}, {AutoresetMode.NEXT_STEP.value!r}), got {mode!r}"
        )
    return chosen


_TRACED = ("gamma_arcmin", "sigma_gamma_arcmin", "beta_arcmin", "sigma_beta_arcmin")
# the info entries a render_mode keeps per step (then the corrections ω_x^k, ω_z^k [deg/h])


def _column(mask: NDArray[np.bool_], like: NDArray[Any]) -> NDArray[np.bool_]:
    # broadcast an (N,) mask against an (N, …) array
    return mask.reshape(mask.shape + (1,) * (np.ndim(like) - 1))
