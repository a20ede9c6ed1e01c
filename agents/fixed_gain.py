"""The paper's correction law (its eq. (2)): proportional feedback on the Kalman estimates,
u = [k1 β̂, k2 γ̂ − c ω̂_z^s, k3 δV̂_N], a = clip(u / u_max, −1, 1), k = (−0.2, −0.2, −0.1) 1/s
(Fig. 4); c = 1 feeds the estimated systematic Z drift forward (the paper's B_γ,3 = −1).
``docs/model.md``, "Correction inputs", "Vector-matrix form" and "Parameters of the paper
scenario"."""

from __future__ import annotations

import numpy as np

from dg_env.agents.base import Agent, Array
from dg_env.params import ControlLimits
from dg_env.physics.model import N_STATES, StateIndex
from dg_env.task.spaces import (
    ACTION_DIM,
    control_limits_vector,
    control_to_action,
    estimate_from_observation,
)

PAPER_GAINS_PER_S = (-0.2, -0.2, -0.1)
"""k1, k2, k3 of the paper's Fig. 4 [1/s]."""


class FixedGainAgent(Agent):
    """u = [k1 β̂, k2 γ̂ − c ω̂_z^s, k3 δV̂_N], scaled by the control limits and clipped.

    Parameters
    ----------
    limits : ControlLimits
        The scenario's control limits u_max (action ±1).
    gains_per_s : (float, float, float)
        k1, k2, k3 [1/s]; the paper's (−0.2, −0.2, −0.1) by default (else a ValueError unless
        3 finite numbers).
    z_compensation : bool
        Feed the estimated systematic Z drift forward (c = 1): ``fixed-gain-zcomp``.

    >>> import numpy as np
    >>> obs = np.zeros(25, dtype=np.float32)
    >>> obs[1] = 60.0  # γ̂ = 60 arcmin = 1 deg
    >>> action, _ = FixedGainAgent(ControlLimits()).predict(obs)
    >>> round(float(action[1]), 6)  # a_z = −0.2 1/s · 1 deg / (1 deg/s)
    -0.2
    """

    def __init__(
        self,
        limits: ControlLimits,
        gains_per_s: tuple[float, float, float] = PAPER_GAINS_PER_S,
        z_compensation: bool = False,
    ) -> None:
        gains = np.asarray(gains_per_s, dtype=float)
        if gains.shape != (3,) or not np.all(np.isfinite(gains)):
            raise ValueError(f"gains_per_s must be 3 finite numbers [1/s], got {gains_per_s!r}")
        self.limits = limits
        self.limits_vector = control_limits_vector(limits)
        self.gains_per_s = gains
        self.z_compensation = bool(z_compensation)
        self.name = "fixed-gain-zcomp" if z_compensation else "fixed-gain"

    def control(self, x_hat: Array) -> Array:
        """Physical correction u (N, 3) [rad/s, rad/s, m/s²] for estimates x̂ (N, 9) [SI]."""
        k1, k2, k3 = self.gains_per_s
        u = np.empty((len(x_hat), 3))
        # ω_x^k = k1 β̂
        u[:, 0] = k1 * x_hat[:, StateIndex.BETA]
        # ω_z^k = k2 γ̂ − c ω̂_z^s  (c = 1: the paper's B[γ, 3] = −1)
        u[:, 1] = k2 * x_hat[:, StateIndex.GAMMA]
        if self.z_compensation:
            u[:, 1] -= x_hat[:, StateIndex.OMEGA_Z_S]
        # integrator correction = k3 δV̂_N
        u[:, 2] = k3 * x_hat[:, StateIndex.DV_N]
        return u

    def linear_gains(self, n_steps: int) -> Array:
        """G_k (T, 3, 9) of a = −G x̂ = u / u_max: the same G at every step.

        >>> from dg_env.params import DEG
        >>> G = FixedGainAgent(ControlLimits()).linear_gains(2)
        >>> round(float(G[0, 1, StateIndex.GAMMA] * DEG), 6)  # −k2 / ω_z,max, per rad
        0.2
        """
        u_max = control_limits_vector(self.limits)
        k1, k2, k3 = self.gains_per_s
        G = np.zeros((ACTION_DIM, N_STATES))
        # a = u / u_max with u = [k1 β̂, k2 γ̂ − c ω̂_z^s, k3 δV̂_N], a = −G x̂
        G[0, StateIndex.BETA] = -k1 / u_max[0]
        G[1, StateIndex.GAMMA] = -k2 / u_max[1]
        if self.z_compensation:
            G[1, StateIndex.OMEGA_Z_S] = 1.0 / u_max[1]
        G[2, StateIndex.DV_N] = -k3 / u_max[2]
        return np.broadcast_to(G, (n_steps, ACTION_DIM, N_STATES)).copy()

    def act(self, obs: Array) -> Array:
        """a = u / u_max (unclipped) from the estimates in the observations."""
        # a = u / u_max
        return control_to_action(self.control(estimate_from_observation(obs)), self.limits)
