"""The agent protocol shared by every controller: Stable-Baselines3's ``predict``, from the
env's observation (:mod:`dg_env.task.spaces`: the estimate, its σ, the context, k/T; never the
truth) to an action in [−1, 1]³, for one observation or a batch.

>>> import numpy as np
>>> action, state = ZeroAgent().predict(np.zeros((4, 25), dtype=np.float32))
>>> action.shape, action.dtype, state
((4, 3), dtype('float32'), None)
>>> ZeroAgent().predict(np.zeros(25, dtype=np.float32))[0].shape
(3,)
"""

from __future__ import annotations

import abc
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from dg_env.physics.model import N_STATES
from dg_env.task.spaces import ACTION_DIM, OBS_DIM, OBS_DIM_V1, action_for_limits

Array = NDArray[np.float64]
Starts = NDArray[np.bool_] | None
"""Per-env episode-start flags (N,), or None."""


def batch_observation(observation: ArrayLike) -> tuple[Array, tuple[int, ...]]:
    """Observations as a float64 (N, 25) or (N, 28) batch (v0 or v1), and the leading shape to
    restore (() or (N,)); a ValueError unless real, finite and (25,), (28,), (N, 25) or (N, 28)."""
    raw = np.asarray(observation)
    if raw.dtype.kind not in "biuf":
        raise ValueError(f"observation must be a real numeric array, got dtype {raw.dtype}")
    obs = raw.astype(np.float64)
    if obs.ndim not in (1, 2) or obs.shape[-1] not in (OBS_DIM, OBS_DIM_V1):
        raise ValueError(
            f"observation must have shape (D,) or (N, D) with D = {OBS_DIM} (v0) or "
            f"{OBS_DIM_V1} (v1), got {obs.shape}"
        )
    if not np.all(np.isfinite(obs)):
        raise ValueError("observation has non-finite entries (NaN or inf)")
    return obs.reshape(-1, obs.shape[-1]), obs.shape[:-1]


class Agent(abc.ABC):
    """A controller on SB3's ``predict`` protocol, for one observation or a batch.

    Stateless subclasses implement :meth:`act` on a float64 (N, 25) batch; a recurrent one
    overrides :meth:`step`. :meth:`predict` handles the shapes, clips to the action limits
    [−1, 1] and returns float32.
    """

    name: str = "agent"
    """Registry name (``fixed-gain``, ``lqg``, …)."""
    observation_dim: int = OBS_DIM
    """Entries of the observation the agent acts on: 25 (v0) or 28 (v1); a wider observation
    is cut to it (v1 begins with v0's 25), a narrower one refused."""
    limits_vector: NDArray[np.float64] | None = None
    """The correction limits u_max [SI] the agent's actions are scaled by, for a law in
    physical units (the model-based agents). Given a v1 observation, :meth:`predict` rescales
    its action to each row's own limits, a ← a · u_max,agent ÷ u_max,row: the same correction
    u in SI (to the float32 rounding of the observed limits). None: no rescaling."""

    @abc.abstractmethod
    def act(self, obs: Array) -> Array:
        """Unclipped actions (N, 3) for observations (N, 25)."""

    def step(self, obs: Array, state: Any, episode_start: Starts) -> tuple[Array, Any]:
        """Unclipped actions and the next recurrent state (stateless: :meth:`act`, state kept)."""
        return self.act(obs), state

    def counters(self) -> dict[str, int]:
        """What the agent counted while acting (solver calls, fallbacks); the evaluation JSON
        records it per agent. None here."""
        return {}

    def linear_gains(self, n_steps: int) -> Array | None:
        """(T, 3, 9) G_k of a linear law a_k = −G_k x̂_k (before clipping), in action units per
        SI state; None for a law that is not linear. Exact expected costs and the evaluation's
        control variates use it (:mod:`dg_env.analysis.moments`)."""
        return None

    def predict(
        self,
        observation: ArrayLike,
        state: Any = None,
        episode_start: ArrayLike | None = None,
        deterministic: bool = False,
    ) -> tuple[NDArray[np.float32], Any]:
        """Action (3,) for an observation (D,), or (N, 3) for (N, D), D = 25 (v0) or 28 (v1).

        Parameters
        ----------
        observation : array_like, shape (D,) or (N, D)
        state : the recurrent state (None for the stateless agents)
        episode_start : array_like of bool, shape (N,), optional
            True where an episode begins (recurrent policies only).
        deterministic : bool
            Accepted for SB3 compatibility; the agents here are deterministic.

        Returns
        -------
        action : ndarray of float32, shape (3,) or (N, 3), in [−1, 1]
        state : the next recurrent state

        Raises
        ------
        ValueError
            For a bad observation (:func:`batch_observation`) or one narrower than
            :attr:`observation_dim`.
        """
        obs, lead = batch_observation(observation)
        width = obs.shape[-1]
        if width < self.observation_dim:
            raise ValueError(
                f"{self.name}: acts on observations of {self.observation_dim} entries (v1: "
                f"make the env with observe_limits=True), got {width}"
            )
        starts = None if episode_start is None else np.asarray(episode_start, dtype=bool)
        action, next_state = self.step(obs[:, : self.observation_dim], state, starts)
        action = np.asarray(action, dtype=np.float64).reshape(len(obs), ACTION_DIM)
        if width == OBS_DIM_V1 and self.limits_vector is not None:
            # the same correction u under each row's own limits: a = u / u_max,row
            action = action_for_limits(action, self.limits_vector, obs)
        # the env clips to the action limits; so does every agent, so the reward sees a = what
        # the agent returned
        clipped = np.clip(action, -1.0, 1.0).astype(np.float32)
        return clipped.reshape((*lead, ACTION_DIM)), next_state

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r})"


class ZeroAgent(Agent):
    """No feedback: the action is always zero (the uncorrected gyro)."""

    name = "zero"

    def act(self, obs: Array) -> Array:
        """Zeros (N, 3)."""
        return np.zeros((len(obs), ACTION_DIM))

    def linear_gains(self, n_steps: int) -> Array:
        """G_k = 0: the zero law is linear."""
        return np.zeros((n_steps, ACTION_DIM, N_STATES))
