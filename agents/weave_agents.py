"""Agents of the weave env (:mod:`dg_env.envs.weave`), on SB3's ``predict``: three corrections
and a heading rate. :class:`WeaveAgent` pairs a correction agent (on v1's 28 entries) with a
:class:`Steering` law (:class:`NoWeave`, :class:`PeriodicWeave`, :class:`SigmaWeave`), which
commands the rate (δψ*(t_{k+1}) − δψ_k)/h to its target offset δψ*, clipped to the limit;
:class:`PlannedWeave` is the optimized heading plan with time-varying LQG along it;
:class:`WeavePolicy` is a trained four-action SB3 policy. ``docs/agents.md``, "Agents of the
weave env"."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from dg_env.agents.base import Agent, Array
from dg_env.agents.lqg import elapsed_steps
from dg_env.params import Scenario
from dg_env.physics.model import N_STATES
from dg_env.sim.weave_route import CROSS_TRACK_OBS_SCALE
from dg_env.task.spaces import (
    ACTION_DIM,
    OBS_DIM_V1,
    OBS_ELAPSED,
    OBS_LOG_SIGMA,
    OBS_MOTION,
    estimate_from_observation,
)

WEAVE_OBS_DIM = OBS_DIM_V1 + 3
HEADING_OFFSET = OBS_DIM_V1
"""Observation index of δψ [rad]."""
CROSS_TRACK = OBS_DIM_V1 + 1
"""Observation index of e [km]."""
SIGMA_GAMMA = OBS_LOG_SIGMA.start + 1
"""Observation index of log10 σ_γ [arcmin]."""
RETURN_TIME_S = 20.0
""":class:`SigmaWeave` steers back with the heading offset that closes e in about this time."""


def weave_batch(observation: ArrayLike) -> tuple[Array, tuple[int, ...]]:
    """Weave observations as a float64 (N, 31) batch, and the leading shape to restore; a
    ValueError unless finite and (31,) or (N, 31)."""
    obs = np.asarray(observation, dtype=np.float64)
    if obs.ndim not in (1, 2) or obs.shape[-1] != WEAVE_OBS_DIM:
        raise ValueError(
            f"observation must have shape ({WEAVE_OBS_DIM},) or (N, {WEAVE_OBS_DIM}) (the weave "
            f"env's), got {obs.shape}"
        )
    if not np.all(np.isfinite(obs)):
        raise ValueError("observation has non-finite entries (NaN or inf)")
    return obs.reshape(-1, WEAVE_OBS_DIM), obs.shape[:-1]


class Steering:
    """A law for the fourth action; :meth:`target` is its heading offset δψ* at t_{k+1}. A
    ValueError for a scenario with no weave section."""

    name = "no-weave"

    def __init__(self, scenario: Scenario) -> None:
        limit = scenario.weave.heading_rate_limit_rad
        if limit is None:
            raise ValueError(f"scenario {scenario.name!r} has no weave section")
        self.rate_limit = limit
        self.dt = scenario.episode.dt_s
        self.n_steps = scenario.n_steps

    def target(self, obs: Array) -> Array:
        """(N,) δψ* at each env's next step's end [rad]: the route (0)."""
        return np.zeros(len(obs))

    def rate_action(self, obs: Array) -> Array:
        """(N,) the fourth action: the rate that reaches δψ* at the step's end, ÷ the limit."""
        rate = (self.target(obs) - obs[:, HEADING_OFFSET]) / self.dt
        return np.clip(rate / self.rate_limit, -1.0, 1.0)

    def next_time(self, obs: Array) -> Array:
        """(N,) t_{k+1} [s] from the elapsed fraction k/T."""
        k = np.rint(obs[:, OBS_ELAPSED] * self.n_steps)
        return (k + 1.0) * self.dt


class NoWeave(Steering):
    """Follow the route."""


class PeriodicWeave(Steering):
    """δψ*(t) = A sin(2π t / P); a ValueError unless A ≥ 0 [rad] and P > 0 [s]."""

    name = "periodic-weave"

    def __init__(self, scenario: Scenario, amplitude_rad: float, period_s: float) -> None:
        super().__init__(scenario)
        if not (amplitude_rad >= 0.0 and period_s > 0.0):
            raise ValueError(
                f"amplitude must be >= 0 and period > 0, got {amplitude_rad}, {period_s}"
            )
        self.amplitude = float(amplitude_rad)
        self.period = float(period_s)

    def target(self, obs: Array) -> Array:
        result: Array = self.amplitude * np.sin(2.0 * np.pi * self.next_time(obs) / self.period)
        return result


class SigmaWeave(PeriodicWeave):
    """The periodic weave while σ_γ > ``threshold_arcmin``; then back onto the route, with the
    offset −e / (V · RETURN_TIME_S) (at most the amplitude) that closes the cross-track
    distance e."""

    name = "sigma-weave"

    def __init__(
        self, scenario: Scenario, amplitude_rad: float, period_s: float, threshold_arcmin: float
    ) -> None:
        super().__init__(scenario, amplitude_rad, period_s)
        self.threshold = float(threshold_arcmin)

    def target(self, obs: Array) -> Array:
        sigma_gamma = 10.0 ** obs[:, SIGMA_GAMMA]
        v = np.hypot(obs[:, OBS_MOTION.start], obs[:, OBS_MOTION.start + 1]) * 10.0
        e = obs[:, CROSS_TRACK] / CROSS_TRACK_OBS_SCALE
        back = -e / np.maximum(v, 1.0) / RETURN_TIME_S
        back = np.clip(back, -self.amplitude, self.amplitude)
        return np.where(sigma_gamma > self.threshold, super().target(obs), back)


class WeavePredictor:
    """SB3's ``predict`` on weave observations (31,) or (N, 31): subclasses give :meth:`act`."""

    name = "weave-agent"

    def act(self, obs: Array) -> Array:
        """Actions (N, 4) for float64 observations (N, 31)."""
        raise NotImplementedError

    def predict(
        self,
        observation: ArrayLike,
        state: Any = None,
        episode_start: ArrayLike | None = None,
        deterministic: bool = False,
    ) -> tuple[NDArray[np.float32], Any]:
        """Action (4,) for an observation (31,), or (N, 4) for (N, 31), in [−1, 1]."""
        obs, lead = weave_batch(observation)
        action = np.clip(self.act(obs), -1.0, 1.0).astype(np.float32)
        return action.reshape((*lead, ACTION_DIM + 1)), state

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r})"


class WeaveAgent(WeavePredictor):
    """A correction agent with a steering law: the four actions of the weave env."""

    def __init__(self, corrections: Agent, steering: Steering) -> None:
        self.corrections = corrections
        self.steering = steering
        self.name = f"{corrections.name}+{steering.name}"

    def act(self, obs: Array) -> Array:
        """The corrections' action on v1's 28 entries, then the steering law's rate."""
        a, _ = self.corrections.predict(obs[:, :OBS_DIM_V1])
        return np.concatenate([a, self.steering.rate_action(obs)[:, None]], axis=1)


class PlannedWeave(WeavePredictor):
    """The planned weave: a heading-rate plan (the fourth action of each step) and time-varying
    LQG along it, a_k = −G_k x̂_k (:mod:`dg_env.analysis.weave_plan`); the step k is read from
    the observation's elapsed fraction.

    Parameters
    ----------
    scenario : Scenario
        A weave scenario.
    actions : array (T,), optional
        The plan; by default the scenario's planned weave from the committed table
        (:func:`dg_env.analysis.weave_plan.shipped_plan`: a KeyError for a scenario without one,
        such as ``weave-randomized``, whose routes are drawn).
    gains : array (T, 3, 9), optional
        The torque law; by default time-varying LQG along the plan
        (:func:`dg_env.analysis.weave_plan.plan_gains`).
    track : bool
        Steer toward the plan's heading offsets instead of replaying its rates: the rate
        (δψ*_{k+1} − δψ_k)/h, clipped, with δψ* the offsets the plan flies (the rule of
        :class:`Steering`). On the plan's own path the two agree to the float32 rounding of
        the observation; off it (a perturbed heading) tracking returns to the plan's offsets,
        which makes it the teacher of ``train/bc_weave.py``.
    """

    name = "planned-weave"

    def __init__(
        self,
        scenario: Scenario,
        actions: ArrayLike | None = None,
        gains: ArrayLike | None = None,
        track: bool = False,
    ) -> None:
        from dg_env.analysis import weave_plan

        self.steering = Steering(scenario)  # a ValueError for a scenario with no weave section
        self.n_steps = scenario.n_steps
        if actions is None:
            self.plan = weave_plan.shipped_plan(scenario)
        else:
            self.plan = weave_plan.plan_actions(scenario, actions)
        pl = weave_plan.plan_loop(scenario, self.plan)
        self.offsets = pl.heading_offset
        self.track = bool(track)
        if track:
            self.name = "planned-weave-tracking"
        if gains is None:
            self.gains = weave_plan.plan_gains(scenario, pl)
        else:
            self.gains = np.asarray(gains, dtype=float)
            if self.gains.shape != (self.n_steps, ACTION_DIM, N_STATES):
                raise ValueError(
                    f"gains must have shape ({self.n_steps}, {ACTION_DIM}, {N_STATES}), "
                    f"got {self.gains.shape}"
                )

    def act(self, obs: Array) -> Array:
        """a = −G_k x̂_k and the plan's rate of step k, or with ``track`` the rate toward its
        offset δψ*_{k+1} (at k = T, step T − 1's)."""
        k = np.minimum(elapsed_steps(obs, self.n_steps), self.n_steps - 1)
        x_hat = estimate_from_observation(obs[:, :OBS_DIM_V1])
        corrections = -np.einsum("nij,nj->ni", self.gains[k], x_hat)
        if self.track:
            s = self.steering
            rate = (self.offsets[k + 1] - obs[:, HEADING_OFFSET]) / s.dt
            steer = np.clip(rate / s.rate_limit, -1.0, 1.0)
        else:
            steer = self.plan[k].astype(np.float64)
        return np.concatenate([corrections, steer[:, None]], axis=1)


class WeavePolicy(WeavePredictor):
    """A trained four-action SB3 policy (``model.zip`` with ``vecnormalize.json`` beside it),
    deterministic, loaded without unpickling; raises as :func:`dg_env.agents.sb3_model.load_model`
    and :meth:`~dg_env.agents.vecnormalize_stats.ObsNormalizer.load` do."""

    def __init__(self, path: str | Path) -> None:
        import torch

        from dg_env.agents.agent_file import agent_document
        from dg_env.agents.sb3_model import load_model, resolve_model_path
        from dg_env.agents.vecnormalize_stats import ObsNormalizer, stats_files
        from dg_env.envs.weave import weave_action_space, weave_observation_space

        torch.set_num_threads(1)
        self.path = resolve_model_path(path)
        spaces = (weave_observation_space(), weave_action_space())
        agent_document(self.path)  # its files as exported, if it was (a ValueError naming one)
        self.model, self.algorithm = load_model(self.path, env_spaces=spaces)
        stats = stats_files(self.path)[0]
        self.normalizer = ObsNormalizer.load(stats, dim=WEAVE_OBS_DIM) if stats.is_file() else None
        self.name = f"weave-sb3:{self.path}"

    def act(self, obs: Array) -> Array:
        """The policy's deterministic action on the (normalized) observations."""
        model_obs = obs.astype(np.float32) if self.normalizer is None else self.normalizer(obs)
        action, _ = self.model.predict(model_obs, deterministic=True)
        return np.asarray(action, dtype=np.float64)
