"""Features extractors a hyperparameter file may name (``policy_kwargs.features_extractor_class``).

- ``observation_subset`` (:class:`ObservationSubset`): the observation entries ``indices``, as
  they are (after VecNormalize). With ``indices: [0, …, 8]`` a policy sees the filter's
  estimate only: a linear actor (``net_arch: {pi: []}``) on it is the class of the fixed-gain
  and steady-state LQG laws, without the σ and k/T entries whose prior values at an
  episode's first step lie far from the rest.

The safe model loader (:mod:`dg_env.agents.sb3_zip`) knows these classes by name.
"""

from __future__ import annotations

import gymnasium as gym
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor


class ObservationSubset(BaseFeaturesExtractor):
    """The observation's entries ``indices`` (a flat Box observation), in that order."""

    def __init__(self, observation_space: gym.spaces.Box, indices: list[int]) -> None:
        n = int(observation_space.shape[0])  # type: ignore[index]
        if not indices or any(not isinstance(i, int) or not 0 <= i < n for i in indices):
            raise ValueError(f"indices must be observation entries in [0, {n}), got {indices!r}")
        super().__init__(observation_space, features_dim=len(indices))
        self.register_buffer("indices", torch.tensor(indices, dtype=torch.long))

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return observations.index_select(-1, self.indices)  # type: ignore[arg-type]


FEATURES_EXTRACTORS: dict[str, type[BaseFeaturesExtractor]] = {
    "observation_subset": ObservationSubset,
}
"""Values of ``policy_kwargs.features_extractor_class`` in a hyperparameter file, by name."""
