"""``DirectionalGyro-v0``: learned correction control of a GNSS-corrected directional gyro."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.envs.registration import EnvSpec
from numpy.typing import NDArray

from dg_env.envs.render import RenderModes, check_render_mode
from dg_env.envs.transition import check_action, check_flag, check_options, env_info, transition
from dg_env.params import Scenario
from dg_env.physics.model import StateIndex
from dg_env.scenarios import bundled_scenarios, load_scenario, resolve_scenario_path
from dg_env.sim.plan import compile_scenario
from dg_env.sim.state import BatchState
from dg_env.sim.step import observe, reset_batch
from dg_env.task.cost import beyond_limit, cost_terms
from dg_env.task.spaces import ACTION_DIM, OBS_HIGH, OBS_HIGH_V1, OBS_LOW, OBS_LOW_V1


def observation_space(limits: bool = False) -> spaces.Box:
    """Box (25,) float32 with finite bounds (v0), or (28,) with the limits (v1)."""
    low, high = (OBS_LOW_V1, OBS_HIGH_V1) if limits else (OBS_LOW, OBS_HIGH)
    return spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)


def action_space() -> spaces.Box:
    """Box(−1, 1, (3,), float32)."""
    return spaces.Box(-1.0, 1.0, shape=(ACTION_DIM,), dtype=np.float32)


class DirectionalGyroEnv(gym.Env[np.ndarray, np.ndarray]):
    """Correction control of a directional gyro whose heading error a Kalman filter estimates.

    ## Description

    A 9-state Kalman filter estimates the tilt β, the heading error γ, the velocity error δV_N
    and the gyro and accelerometer errors. Each step the agent sets the torquers' correction
    rates and the integrator correction; the truth propagates one step h, the accelerometer and
    the GNSS measure, and the filter predicts and updates. The agent sees the filter, never the
    truth. Model: ``docs/model.md``.

    ## Action Space

    ``Box(-1, 1, (3,), float32)``; values outside are clipped (and counted in ``info``), NaN or
    inf raise ``ValueError``. Mapped by :func:`dg_env.task.spaces.action_to_control`:

    | index | quantity                                           | scaling                      |
    |-------|----------------------------------------------------|------------------------------|
    | 0–2   | filter estimate of β, γ; δV_N                      | arcmin; m/s                  |
    | 3–8   | estimate of ω_x^s, ω_x^r, ω_z^s, ω_z^r; δa^s, δa^r | deg/h; mg                    |
    | 9–17  | filter σ of the same states                        | log10(σ in the units of 0–8) |
    | 18–19 | north and east velocity V_N, V_E                   | m/s ÷ 10                     |
    | 20    | latitude φ                                         | rad                          |
    | 21–22 | sin ψ, cos ψ of the heading                        | —                            |
    | 23    | GNSS available                                     | 1 or 0                       |
    | 24    | elapsed fraction of the episode                    | k / T                        |
    | 25–27 | v1 only: limits ω_x,max, ω_z,max, a_max            | log10(limit ÷ default)       |

    ``DirectionalGyro-v1`` (``observe_limits=True``): ``Box((28,), float32)``, v0's 25 entries
    bit for bit, then the episode's limits (drawn per episode by
    ``randomize.control_limit_scale``; defaults 1 deg/s, 1 deg/s, 0.1 m/s²).

    ## Rewards

    r = −[(γ/γ_ref)² + w_β (β/β_ref)² + w_u ‖a‖²] on the true γ, β after the step and the
    clipped action a; γ_ref = β_ref = 10 arcmin, w_β = 1, w_u = 0.01 by default (``reward``).

    ## Starting State

    β, γ, δV_N ~ N(0, σ²) (σ = 1 arcmin, 1 deg, 0.03 m/s by default); systematic errors fixed
    (``paper``) or drawn from the filter's prior (``nominal``); Gauss-Markov errors from their
    stationary law. The filter starts at x̂ = 0 with its prior P0.

    ## Episode End

    Truncated by the env itself after ``duration_s / dt_s`` steps (300 by default; the
    registrations add no ``TimeLimit``, a ``max_episode_steps=`` ends episodes earlier).
    Terminated when the true |γ| or |β| exceeds ``episode.divergence_limit_deg`` (10 deg). A
    step after either end raises ``RuntimeError``, as does one before ``reset``.

    ## Arguments

    - ``scenario``: a bundled name (``paper``, ``nominal``, …), a YAML path, or a
      :class:`dg_env.params.Scenario`.
    - ``render_mode``: ``None``, ``"rgb_array"`` (a figure of the episode so far) or ``"ansi"``
      (any other raises ``ValueError``).
    - ``observe_limits``: append the correction limits to the observation (the v1 ids set it).

    ``info``: the true errors (``true_state`` [SI], ``gamma_arcmin``, ``beta_arcmin``,
    ``dv_n_mps``), the filter's σ, ``nis``, ``innovation``, the applied ``control``,
    ``n_clipped`` (this step), ``n_clipped_total`` (this episode), ``cost_heading``,
    ``cost_tilt``, ``cost_action``; with a gate ``n_rejected`` (this episode) and ``rejected``
    (this step), with GNSS outliers ``gnss_outlier``, randomized ``randomized`` (the 11 drawn
    values, :data:`dg_env.sim.randomize.VALUE_NAMES`).

    ## Version History

    - v0: the paper's model, exact discretization, Kalman filter. Since then, with every
      bundled trajectory bit-identical: new scenario sections (trajectories, GNSS outages and
      faults, a gate, mismatch, randomization); one id per bundled scenario
      (``dg_env/<Name>-v0``); no ``TimeLimit`` (``spec.max_episode_steps`` is None); a step
      after termination raises; ``reset`` refuses options; non-numeric actions are refused.
    - v1: the observation ends with the three correction limits (28 entries, the first 25 v0's
      bit for bit); otherwise v0. Registered beside v0 (``DirectionalGyro-v1``,
      ``dg_env/<Name>-v1``), with the wide randomization (``randomized-wide``). The recommended
      id since the package's layer layout (0.2): the README, the examples and ``dg_env.make``
      use v1; v0 stays registered and unchanged, and making it prints Gymnasium's notice that
      v1 exists.

    ## Example

    >>> import gymnasium as gym
    >>> import dg_env
    >>> env = gym.make("DirectionalGyro-v1", scenario="paper")
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape, obs.dtype
    ((28,), dtype('float32'))
    >>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    >>> isinstance(reward, float), terminated, truncated
    (True, False, False)
    """

    metadata = {"render_modes": RenderModes(["rgb_array", "ansi"]), "render_fps": 30}
    _spec: EnvSpec | None = None  # an env made directly, not by gym.make, has no spec

    @property  # type: ignore[override]
    def spec(self) -> EnvSpec | None:
        return self._spec

    @spec.setter
    def spec(self, value: EnvSpec | None) -> None:
        # gym.make records the kwargs as given; a path becomes an absolute string so that
        # spec.to_json() works and the spec makes the same env from any directory
        scenario = None if value is None else value.kwargs.get("scenario")
        if (
            value is not None
            and isinstance(scenario, str | Path)
            and str(scenario) not in bundled_scenarios()
        ):
            path = str(resolve_scenario_path(scenario).resolve())
            value = dataclasses.replace(value, kwargs={**value.kwargs, "scenario": path})
        self._spec = value

    def __init__(
        self,
        scenario: str | Path | Scenario = "paper",
        render_mode: str | None = None,
        observe_limits: bool = False,
    ) -> None:
        check_render_mode(render_mode, self.metadata["render_modes"])
        self.observe_limits = check_flag(observe_limits, "observe_limits")
        self.scenario = load_scenario(scenario)
        self._compiled = compile_scenario(self.scenario)
        self.render_mode = render_mode
        self.observation_space = observation_space(self.observe_limits)
        self.action_space = action_space()
        self._state: BatchState | None = None
        self._clipped_total = 0
        self._history: list[dict[str, Any]] = []
        self._terminated = False
        self._renderer: Any = None  # dg_env.envs.render.EpisodeRenderer, made at the first frame

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        check_options(options)
        super().reset(seed=seed)
        # the single env is the batch of one; its buffers are reused across episodes
        self._state = reset_batch(self._compiled, [self.np_random], self._state)
        self._clipped_total = 0
        self._terminated = False
        info = env_info(self._compiled, self._state)
        self._history = [info] if self.render_mode is not None else []
        return observe(self._compiled, self._state, limits=self.observe_limits)[0], info

    def step(self, action: Any) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        compiled = self._compiled
        if int(self._state.k[0]) >= compiled.n_steps:
            raise RuntimeError(
                f"episode is over (its {compiled.n_steps} steps are done): call reset()"
            )
        if self._terminated:
            raise RuntimeError(
                f"episode is over (terminated at step {int(self._state.k[0])}: the true error "
                "passed the divergence limit): call reset()"
            )
        tr = transition(
            compiled, self._state, check_action(action, (ACTION_DIM,)), self.observe_limits
        )
        # the cost and the episode's end on Python numbers: the bits of a batch of one
        # (dg_env.task.cost), without numpy's cost per operation on one-element arrays
        x = self._state.x[0].tolist()
        beta, gamma = x[StateIndex.BETA], x[StateIndex.GAMMA]
        terms = cost_terms(compiled.cost, beta, gamma, *tr.action[0].tolist())
        terminated = beyond_limit(compiled.divergence_limit, beta, gamma)
        truncated = int(self._state.k[0]) >= compiled.n_steps and not terminated
        self._terminated = terminated
        self._clipped_total += tr.n_clipped.item()
        info = env_info(compiled, self._state, tr, terms)
        info["n_clipped_total"] = self._clipped_total
        if self.render_mode is not None:
            self._history.append(info)
        return tr.obs[0], terms.reward, terminated, truncated, info

    def render(self) -> Any:
        if self.render_mode is None:
            gym.logger.warn("render() called with render_mode=None; pass render_mode to make")
            return None
        if self._state is None:
            raise RuntimeError("call reset() before render()")
        from dg_env.envs import render

        if self.render_mode == "ansi":
            return render.status_line(self._history[-1], self._compiled.n_steps)
        if self._renderer is None:
            self._renderer = render.renderer_for(self.scenario)
        return self._renderer.history_frame(self._history, self.scenario.episode.dt_s)

    def close(self) -> None:
        """Releases the rendering figure (a later ``render`` makes a new one)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self._state = None  # a step after close needs a reset
        super().close()
