"""Policy classes a hyperparameter file may name beside SB3's (``policy: GainScheduledPolicy``).

:class:`GainScheduledPolicy` is an actor-critic whose mean action is linear in the filter's
estimate, with gains a network sets from the rest of the observation (gain scheduling):

    μ(o) = K(c) ȳ,  ȳ = b tanh(y / b),  y = x̂ ⊘ s,
    K(c) = K_lo + (K_hi − K_lo) ⊙ σ(MLP_π(c) + z_0) ∈ ℝ^{3×9},

with c the observation's entries from 9 on (velocities scaled by
:data:`CONTEXT_VELOCITY_SCALE`), s = :data:`ESTIMATE_UNITS`, b = :data:`ESTIMATE_BOUND`, and z_0
the offset that makes a network output of 0 the paper's gains K_0 (:func:`base_gains`). Only
the gains of :func:`learned_gains` are set, each in its box; the others stay K_0's. The critic
is an MLP of (y clipped to ±:data:`ESTIMATE_CLIP`, c). The observation must not be normalized
(``normalize: {norm_obs: false, ...}``). Why this class, its boxes and its bound:
``docs/agents.md``, "The gain-scheduled policy (GainScheduledPolicy)".

The safe model loader (:mod:`dg_env.agents.sb3_zip`) knows these classes by name.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.type_aliases import Schedule
from torch import nn

from dg_env.params import DEG, DEG_PER_S, ControlLimits
from dg_env.physics.model import N_STATES, StateIndex
from dg_env.task.spaces import ACTION_DIM, OBS_ESTIMATE, OBS_MOTION, OBS_STATE_SCALE

ESTIMATE_UNITS = np.array(
    [DEG, DEG, 0.1] + [DEG_PER_S] * 4 + [0.1, 0.1]
)  # β, γ [rad]; δV_N [m/s]; ω_x^s, ω_x^r, ω_z^s, ω_z^r [rad/s]; δa^s, δa^r [m/s²]
"""s: the estimate's units [SI] in which a gain of −1 is the correction of the default limits'
size that cancels the error in one second (angles, δV_N) or at once (drifts, δa)."""
CONTEXT_VELOCITY_SCALE = 0.1
"""The context's V_N, V_E (observed in units of 10 m/s) are scaled by this: units of 100 m/s."""
ESTIMATE_CLIP = 10.0
"""The critic sees y clipped to ±this."""
ESTIMATE_BOUND = 3.0
"""b of the actor's ȳ = b tanh(y / b): 3 deg, 0.3 m/s, 0.3 m/s² (the drifts, 3 deg/s, never
reach it)."""
GAIN_INIT_SCALE = 0.01
"""Orthogonal-init gain of the last layer of the gains' network: the first z is ~0.01."""
INTEGRATOR_ROW = 2
"""The action entry of the integrator correction (a_v; 0 and 1 are the torquer rates)."""
OWN_ERROR = (StateIndex.BETA, StateIndex.GAMMA, StateIndex.DV_N)
"""The error each correction (tilt torquer, azimuth torquer, integrator) acts on directly."""
OWN_DRIFTS = (
    (StateIndex.OMEGA_X_S, StateIndex.OMEGA_X_R),
    (StateIndex.OMEGA_Z_S, StateIndex.OMEGA_Z_R),
)
"""The drifts of each torquer's axis (the integrator has none)."""
OWN_ERROR_GAIN = (-1.9, 0.0)
"""Bounds of a correction's gain on its own error: (1 + K) per second in (−0.9, 1)."""
DRIFT_GAIN = (-2.0, 2.0)
"""Bounds of a torquer's gains on its own axis' drifts (−1 cancels the drift)."""


def base_gains() -> np.ndarray:
    """K_0 (3, 9), the paper's gains in action units (the default limits') per unit of y: the
    paper's law a = −G x̂ (:class:`dg_env.agents.fixed_gain.FixedGainAgent` under the default
    limits) is K_0 = −G diag(s).

    >>> base_gains()[[0, 1, 2], [0, 1, 2]].round(6).tolist()  # k1, k2, k3 × 1 s
    [-0.2, -0.2, -0.1]
    """
    from dg_env.agents.fixed_gain import FixedGainAgent  # the agents package imports this one

    gains = FixedGainAgent(ControlLimits()).linear_gains(1)[0]  # G of a = −G x̂
    return -gains * ESTIMATE_UNITS


def learned_gains(
    learn_integrator: bool = False,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(rows, cols, K_lo, K_hi) of the gains the network sets, each (n,): each torquer's on its
    own error (box :data:`OWN_ERROR_GAIN`) and drifts (:data:`DRIFT_GAIN`), and the integrator's
    on δV̂_N if ``learn_integrator``; the paper's gains are inside their boxes.

    >>> rows, cols, low, high = learned_gains()
    >>> paper = base_gains()[rows, cols]
    >>> len(rows), bool(np.all((low < paper) & (paper < high)))
    (6, True)
    """
    entries = []
    for row, error in enumerate(OWN_ERROR[: INTEGRATOR_ROW + int(learn_integrator)]):
        entries.append((row, int(error), *OWN_ERROR_GAIN))
        for drift in OWN_DRIFTS[row] if row < len(OWN_DRIFTS) else ():
            entries.append((row, int(drift), *DRIFT_GAIN))
    rows, cols, low, high = zip(*entries, strict=True)
    return np.array(rows), np.array(cols), np.array(low), np.array(high)


assert len(ESTIMATE_UNITS) == N_STATES and StateIndex.DA_R == N_STATES - 1


def _mlp(n_in: int, widths: list[int], activation: type[nn.Module]) -> tuple[nn.Sequential, int]:
    layers: list[nn.Module] = []
    for width in widths:
        layers += [nn.Linear(n_in, width), activation()]
        n_in = width
    return nn.Sequential(*layers), n_in


class GainScheduledExtractor(nn.Module):
    """The two heads of :class:`GainScheduledPolicy`: ``forward_actor`` gives μ = K(c) y (the
    mean action itself: the policy's action net is the identity), ``forward_critic`` the
    critic's last hidden layer."""

    estimate_factor: torch.Tensor
    context_scale: torch.Tensor
    base: torch.Tensor
    gain_rows: torch.Tensor
    gain_cols: torch.Tensor
    gain_low: torch.Tensor
    gain_range: torch.Tensor
    gain_offset: torch.Tensor

    def __init__(
        self,
        obs_dim: int,
        pi: list[int],
        vf: list[int],
        activation: type[nn.Module],
        learn_integrator: bool = False,
    ) -> None:
        super().__init__()
        # the gains the network sets: each torquer's on its own error and drifts (and the
        # integrator's on δV̂_N if asked), each in its box; the others are K_0's
        base = base_gains()
        rows, cols, low, high = learned_gains(learn_integrator)
        self.register_buffer("base", torch.as_tensor(base, dtype=torch.float32))
        self.register_buffer("gain_rows", torch.as_tensor(rows))
        self.register_buffer("gain_cols", torch.as_tensor(cols))
        self.register_buffer("gain_low", torch.as_tensor(low, dtype=torch.float32))
        self.register_buffer("gain_range", torch.as_tensor(high - low, dtype=torch.float32))
        # z_0 = logit((K_0 − K_lo) / (K_hi − K_lo)): z = 0 gives K_0
        fraction = (base[rows, cols] - low) / (high - low)
        offset = np.log(fraction / (1.0 - fraction))
        self.register_buffer("gain_offset", torch.as_tensor(offset, dtype=torch.float32))
        # x̂ in observation units → y: x̂_SI = x̂_obs / OBS_STATE_SCALE, y = x̂_SI / s
        self.register_buffer(
            "estimate_factor",
            torch.as_tensor(1.0 / (OBS_STATE_SCALE * ESTIMATE_UNITS), dtype=torch.float32),
        )
        context_scale = np.ones(obs_dim - N_STATES)
        velocities = slice(OBS_MOTION.start - N_STATES, OBS_MOTION.start - N_STATES + 2)
        context_scale[velocities] = CONTEXT_VELOCITY_SCALE
        self.register_buffer("context_scale", torch.as_tensor(context_scale, dtype=torch.float32))
        n_context = obs_dim - N_STATES
        self.gain_body, width = _mlp(n_context, pi, activation)
        self.gain_head = nn.Linear(width, len(rows))
        self.value_body, self.latent_dim_vf = _mlp(N_STATES + n_context, vf, activation)
        self.latent_dim_pi = ACTION_DIM

    def _split(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        y = obs[..., OBS_ESTIMATE] * self.estimate_factor
        return y, obs[..., N_STATES:] * self.context_scale

    def forward(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.forward_actor(features), self.forward_critic(features)

    def gains(self, features: torch.Tensor) -> torch.Tensor:
        """K(c) (N, 3, 9) in action units per unit of y: K_lo + (K_hi − K_lo) σ(z + z_0) on
        the learned entries, K_0 on the others."""
        _, c = self._split(features)
        z = self.gain_head(self.gain_body(c))
        gains = self.base.expand(z.shape[0], ACTION_DIM, N_STATES).clone()
        gains[:, self.gain_rows, self.gain_cols] = self.gain_low + self.gain_range * torch.sigmoid(
            z + self.gain_offset
        )
        return gains

    def forward_actor(self, features: torch.Tensor) -> torch.Tensor:
        y, _ = self._split(features)
        # μ = K(c) ȳ, ȳ = b tanh(y / b): linear in small estimates, no offset
        bounded = ESTIMATE_BOUND * torch.tanh(y / ESTIMATE_BOUND)
        return torch.einsum("nij,nj->ni", self.gains(features), bounded)

    def forward_critic(self, features: torch.Tensor) -> torch.Tensor:
        y, c = self._split(features)
        return self.value_body(torch.cat([y.clamp(-ESTIMATE_CLIP, ESTIMATE_CLIP), c], dim=-1))


class GainScheduledPolicy(ActorCriticPolicy):
    """SB3's actor-critic with the mean action μ = K(c) ȳ (see the module's docstring); its
    ``net_arch`` ``{pi: [...], vf: [...]}`` are the hidden widths of the gains' network and of
    the critic, ``learn_integrator`` whether the integrator row is learned (default: no,
    the paper's), its Gaussian exploration SB3's (``log_std_init``).

    Raises
    ------
    ValueError
        If the observation space is not flat with more than 9 entries, or the action space
        is not (3,).
    """

    def __init__(
        self,
        observation_space: gym.spaces.Space[Any],
        action_space: gym.spaces.Space[Any],
        lr_schedule: Schedule,
        *args: Any,
        learn_integrator: bool = False,
        **kwargs: Any,
    ) -> None:
        self.learn_integrator = bool(learn_integrator)
        shape = observation_space.shape or ()
        if len(shape) != 1 or shape[0] <= N_STATES:
            raise ValueError(f"GainScheduledPolicy needs a flat observation, got shape {shape}")
        if action_space.shape != (ACTION_DIM,):
            raise ValueError(
                f"GainScheduledPolicy sets the {ACTION_DIM} corrections, got an action space "
                f"of shape {action_space.shape}"
            )
        super().__init__(observation_space, action_space, lr_schedule, *args, **kwargs)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        own = {"learn_integrator": self.learn_integrator}
        return {**super()._get_constructor_parameters(), **own}

    def _build_mlp_extractor(self) -> None:
        arch = self.net_arch
        pi, vf = (
            (arch.get("pi", []), arch.get("vf", [])) if isinstance(arch, dict) else (arch, arch)
        )
        # SB3 types it as its MlpExtractor; this one has the same interface (latent_dim_pi,
        # latent_dim_vf, forward_actor, forward_critic)
        self.mlp_extractor = GainScheduledExtractor(  # type: ignore[assignment]
            int(self.features_dim),
            list(pi),
            list(vf),
            self.activation_fn,
            self.learn_integrator,
        )

    def _build(self, lr_schedule: Schedule) -> None:
        super()._build(lr_schedule)
        # the mean action is the extractor's K(c) y itself (a Linear would add an offset)
        self.action_net = nn.Identity()
        extractor = self.mlp_extractor
        assert isinstance(extractor, GainScheduledExtractor)
        nn.init.orthogonal_(extractor.gain_head.weight, gain=GAIN_INIT_SCALE)
        nn.init.zeros_(extractor.gain_head.bias)
        self.optimizer = self.optimizer_class(  # type: ignore[call-arg]
            self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs
        )


POLICIES: dict[str, type[ActorCriticPolicy]] = {"GainScheduledPolicy": GainScheduledPolicy}
"""Values of ``policy`` in a hyperparameter file beyond SB3's own, by name."""
