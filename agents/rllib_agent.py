"""A policy trained with RLlib (``train/rllib_ppo.py``) as an agent: the RLModule of an
algorithm checkpoint (Ray and torch imported only then), acting with the mean of its diagonal
Gaussian (the first half of ``action_dist_inputs``; RLlib trains here on the raw observation,
so the module alone is the policy), clipped to [−1, 1] by :meth:`RLlibAgent.predict` as RLlib
clips an action to the space."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from dg_env.agents.base import Agent, Array
from dg_env.task.spaces import ACTION_DIM, OBS_DIM, OBS_DIM_V1

MODULE_PATH = ("learner_group", "learner", "rl_module", "default_policy")
"""Where the policy's RLModule sits inside an RLlib algorithm checkpoint."""


def module_folder(path: str | Path) -> Path:
    """The RLModule folder of ``path``: an algorithm checkpoint, or the module folder itself; a
    FileNotFoundError naming both places if neither holds a saved module."""
    path = Path(path)
    for folder in (path / Path(*MODULE_PATH), path):
        if (folder / "module_state.pkl").is_file() or (folder / "module_state.pt").is_file():
            return folder
        if folder.is_dir() and any(folder.glob("module_state*")):
            return folder
    raise FileNotFoundError(
        f"{path}: no RLlib module here nor in {path / Path(*MODULE_PATH)} (give the folder "
        "algo.save() wrote)"
    )


class RLlibAgent(Agent):
    """The deterministic policy of an RLlib checkpoint.

    Parameters
    ----------
    path : str or Path
        The algorithm checkpoint (``algo.save(path)``) or its RLModule folder. RLlib's
        checkpoints are pickled: load only ones you trust.

    Raises
    ------
    FileNotFoundError
        If neither holds a saved module (:func:`module_folder`).
    ValueError
        If the module does not observe 25 (v0) or 28 (v1) entries.
    """

    name = "rllib"

    def __init__(self, path: str | Path) -> None:
        from ray.rllib.core.rl_module.rl_module import RLModule

        self.path = module_folder(path)
        self.module: Any = RLModule.from_checkpoint(str(self.path.resolve()))  # absolute: a URI
        space = self.module.observation_space
        width = int(np.prod(space.shape)) if space is not None and space.shape else 0
        if width not in (OBS_DIM, OBS_DIM_V1):
            raise ValueError(
                f"{path}: the module observes {width} entries, not {OBS_DIM} (v0) or "
                f"{OBS_DIM_V1} (v1)"
            )
        self.observation_dim = width

    def act(self, obs: Array) -> Array:
        """The Gaussian's mean for each observation row."""
        import torch

        with torch.no_grad():
            out = self.module.forward_inference({"obs": torch.as_tensor(obs, dtype=torch.float32)})
        inputs = out["action_dist_inputs"].cpu().numpy().astype(np.float64)
        return inputs[:, :ACTION_DIM]
