"""``DirectionalGyroWeave-v0``: the correction env with a fourth action, a heading rate off the
route (active sensing, :mod:`dg_env.sim.weave_route`).

Each step splits the action, lets :func:`dg_env.sim.weave_route.steer` write the step's model
off the route, runs the three-action step and adds the route's cost and observation entries.
With the fourth action at zero, the first 28 observation entries, the reward and the true
states are ``DirectionalGyro-v1``'s bit for bit.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from dg_env.envs.single import DirectionalGyroEnv, observation_space
from dg_env.envs.transition import check_action
from dg_env.envs.vector import DirectionalGyroVectorEnv
from dg_env.params import Scenario
from dg_env.sim import weave_route as weave
from dg_env.task.spaces import ACTION_DIM

WEAVE_ACTION_DIM = ACTION_DIM + 1
"""The three corrections, then the heading rate (action ±1 ↦ ±``weave.heading_rate_limit_dps``)."""
WEAVE_OBS_DIM = 28 + weave.OBS_DIM
"""v1's 28 entries, then δψ [rad], e [km], log10(r_max ÷ 1 deg/s)."""
_WEAVE_BOUND = np.array([np.pi, weave.CROSS_TRACK_OBS_BOUND, 2.0])


def weave_observation_space() -> spaces.Box:
    """Box (31,) float32: v1's 28 entries and bounds, then the weave's three."""
    v1 = observation_space(limits=True)
    low = np.concatenate([v1.low, -_WEAVE_BOUND]).astype(np.float32)
    high = np.concatenate([v1.high, _WEAVE_BOUND]).astype(np.float32)
    return spaces.Box(low, high, dtype=np.float32)


def weave_action_space() -> spaces.Box:
    """Box(−1, 1, (4,), float32)."""
    return spaces.Box(-1.0, 1.0, shape=(WEAVE_ACTION_DIM,), dtype=np.float32)


def _split(scenario: Scenario, a: NDArray[np.float64]) -> tuple[Any, Any, Any]:
    # the corrections (clipped by the three-action step), the heading rate [rad/s], its clips
    r_max = scenario.weave.heading_rate_limit_rad
    assert r_max is not None
    raw = a[:, ACTION_DIM]
    r = np.minimum(np.maximum(raw, -1.0), 1.0)
    return a[:, :ACTION_DIM], r * r_max, (r != raw).astype(np.int64)


def _with_weave(
    scenario: Scenario, ws: weave.WeaveState, obs: NDArray[np.float32]
) -> NDArray[np.float32]:
    # v1's observations (N, 28), then the weave's entries of the same envs
    return np.concatenate([obs, weave.observation_columns(scenario, ws)], axis=1)


class WeaveEnv(DirectionalGyroEnv):
    """Correction control with a heading-rate action: weave off the route to observe γ.

    ## Description

    :class:`dg_env.envs.single.DirectionalGyroEnv` (v1: limits observed) on a scenario with a
    ``weave`` section: the vehicle may turn off its route to create the east velocity that
    makes the heading error observable.

    ## Action Space

    ``Box(-1, 1, (4,), float32)``: v1's three corrections, then the heading rate relative to
    the route, a · ``weave.heading_rate_limit_dps`` (clipped and counted like the others).

    ## Observation Space

    ``Box((31,), float32)``: v1's 28 entries (the motion entries 18–22 follow the actual
    heading), then 28: δψ, the heading off the route [rad, in [−π, π)]; 29: the cross-track
    distance e [km]; 30: log10(heading-rate limit ÷ 1 deg/s).

    ## Rewards

    v1's reward minus ``weave.route_weight`` (e/``weave.route_ref_m``)² (``info["cost_route"]``).

    ## Starting State

    v1's, on the route (δψ = e = 0).

    ## Episode End

    v1's.

    ## Arguments

    ``scenario``: one with a ``weave`` section (``weave-heading-1deg``, ``weave-heading-179deg``,
    ``weave-randomized``, or a file; another raises ``ValueError``); ``render_mode`` as v1's.

    ## Version History

    - v0: the fourth action (no slew limit), the cross-track cost, the three observation
      entries; with the fourth action at zero, ``DirectionalGyro-v1``'s trajectories.
    """

    def __init__(
        self, scenario: str | Path | Scenario = "weave-heading-1deg", render_mode: str | None = None
    ) -> None:
        super().__init__(scenario, render_mode=render_mode, observe_limits=True)
        weave.check_scenario(self.scenario)
        self.observation_space = weave_observation_space()
        self.action_space = weave_action_space()
        self._weave = weave.new_state(self.scenario, 1)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        obs, info = super().reset(seed=seed, options=options)
        assert self._state is not None
        weave.reset_rows(self._compiled, self._state, self._weave, np.array([0]))
        info.update(cross_track_m=0.0, heading_offset_rad=0.0)
        return _with_weave(self.scenario, self._weave, obs[None])[0], info

    def step(self, action: Any) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        a = check_action(action, (WEAVE_ACTION_DIM,))
        if self._state is None or int(self._state.k[0]) >= self._compiled.n_steps:
            return super().step(a[0, :ACTION_DIM])  # raises as v1 does
        if self._terminated:
            return super().step(a[0, :ACTION_DIM])
        corrections, rate, clipped = _split(self.scenario, a)
        weave.steer(self._compiled, self._state, self._weave, rate)
        obs, reward, terminated, truncated, info = super().step(corrections[0])
        route = float(weave.route_cost(self.scenario, self._weave)[0])
        info.update(
            cost_route=route,
            cross_track_m=float(self._weave.cross_track[0]),
            heading_offset_rad=float(self._weave.heading_offset[0]),
        )
        info["n_clipped"] += int(clipped[0])
        self._clipped_total += int(clipped[0])
        info["n_clipped_total"] = self._clipped_total
        obs = _with_weave(self.scenario, self._weave, obs[None])[0]
        return obs, reward - route, terminated, truncated, info


class WeaveVectorEnv(DirectionalGyroVectorEnv):
    """N weave envs stepped as one batch (:class:`WeaveEnv`'s spaces, reward and info, the
    native vector env's ``SAME_STEP`` autoreset)."""

    def __init__(
        self,
        num_envs: int = 1,
        scenario: str | Path | Scenario = "weave-heading-1deg",
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.SAME_STEP,
    ) -> None:
        if autoreset_mode not in (AutoresetMode.SAME_STEP, AutoresetMode.SAME_STEP.value):
            raise ValueError(
                f"autoreset_mode: the weave env resets SAME_STEP only, got {autoreset_mode!r} "
                "(the three-action env, DirectionalGyroVectorEnv, has NEXT_STEP too)"
            )
        super().__init__(num_envs, scenario, max_episode_steps, render_mode, observe_limits=True)
        weave.check_scenario(self.scenario)
        self.single_observation_space = weave_observation_space()
        self.single_action_space = weave_action_space()
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._weave = weave.new_state(self.scenario, self.num_envs)

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        obs, info = super().reset(seed=seed, options=options)
        assert self._state is not None
        weave.reset_rows(self._compiled, self._state, self._weave, np.arange(self.num_envs))
        info.update(
            cross_track_m=self._weave.cross_track.copy(),
            heading_offset_rad=self._weave.heading_offset.copy(),
        )
        return _with_weave(self.scenario, self._weave, obs), info

    def step(
        self, actions: Any
    ) -> tuple[
        NDArray[np.float32], NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_], dict
    ]:
        a = check_action(actions, (self.num_envs, WEAVE_ACTION_DIM))
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        corrections, rate, clipped = _split(self.scenario, a)
        weave.steer(self._compiled, self._state, self._weave, rate)
        route = weave.route_cost(self.scenario, self._weave)
        ended = {
            "cost_route": route,
            "cross_track_m": self._weave.cross_track.copy(),
            "heading_offset_rad": self._weave.heading_offset.copy(),
        }
        columns = weave.observation_columns(self.scenario, self._weave)
        obs, reward, terminated, truncated, info = super().step(corrections)
        done = terminated | truncated
        # the parent's totals: this episode's (an ended one's before its reset) in info
        self._clipped_total += clipped
        self._clipped_total[done] = 0
        info["n_clipped"] = info["n_clipped"] + clipped
        info["n_clipped_total"] = info["n_clipped_total"] + clipped
        if done.any():
            final = info["final_info"]
            final.update(ended)
            final["n_clipped"] = info["n_clipped"]
            final["n_clipped_total"] = info["n_clipped_total"]
            info["final_obs"] = np.concatenate([info["final_obs"], columns], axis=1)
            rows = np.flatnonzero(done)
            weave.reset_rows(self._compiled, self._state, self._weave, rows)
            columns = columns.copy()
            columns[rows] = weave.observation_columns(self.scenario, self._weave)[rows]
        info.update(
            cost_route=route,
            cross_track_m=self._weave.cross_track.copy(),
            heading_offset_rad=self._weave.heading_offset.copy(),
        )
        return np.concatenate([obs, columns], axis=1), reward - route, terminated, truncated, info
