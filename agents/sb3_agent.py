"""A saved Stable-Baselines3 model as an agent (``sb3:PATH``), deterministic (the policy's mode),
with its statistics (:mod:`dg_env.agents.vecnormalize_stats`) and ``policy.json``
(:mod:`dg_env.agents.policy_file`); pickles only with ``allow_pickle=True``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecNormalize

from dg_env.agents.agent_file import AgentRecord, domain_warning, read_agent_file
from dg_env.agents.base import Agent, Array, Starts
from dg_env.agents.model_files import UnsafeModelFileError, pickle_refusal
from dg_env.agents.policy_file import (
    POLICY_FILE,
    check_action_limits,
    check_action_mapping,
    read_policy_file,
)
from dg_env.agents.sb3_model import check_spaces, load_model, observation_dim, resolve_model_path
from dg_env.agents.vecnormalize_stats import ObsNormalizer, stats_files
from dg_env.files.yaml_mapping import read_yaml_mapping
from dg_env.params import Scenario
from dg_env.task.spaces import ACTION_MAPPINGS, OBS_DIM_V1, REFERENCE_LIMITS, map_action

RUN_HYPERPARAMETERS = "hyperparameters.yaml"
"""The resolved hyperparameters a training run writes in its folder (``normalize`` among them)."""


def _run_normalized(model: Path) -> bool:
    # whether the training run whose folder holds the model (or its checkpoints/ folder)
    # normalized the observations; False where no run says so
    for folder in (model.parent, model.parent.parent):
        path = folder / RUN_HYPERPARAMETERS
        if path.is_file():
            try:
                normalize = read_yaml_mapping(path, ValueError, "hyperparameters").get(
                    "normalize", False
                )
            except ValueError:
                return False
            if isinstance(normalize, dict):
                return bool(normalize.get("norm_obs", True))
            return bool(normalize)
    return False


class SB3Agent(Agent):
    """A saved SB3 model, deterministic, with VecNormalize observation statistics if present.

    Parameters
    ----------
    path : str or Path
        The model zip (``.zip`` may be left out). The statistics beside it
        (:func:`~dg_env.agents.vecnormalize_stats.stats_files`) normalize its observations, its
        ``policy.json`` (if any) says what its actions mean.
    allow_pickle : bool
        Also read pickles: the zip's pickled entries, and a ``vecnormalize.pkl`` where no
        JSON is. Model files from others are code: only for files you trust.

    Raises
    ------
    FileNotFoundError
        If the model file does not exist.
    UnsafeModelFileError
        Without ``allow_pickle``: for a statistics pickle (and no JSON) beside the model, or
        a zip entry only unpickling could rebuild (naming the file and the opt-in).
    ValueError
        If the file is not a loadable SB3 model, its spaces do not fit the env's, the
        statistics or policy file is unreadable, or ``reference`` actions are asked of a v0 model;
        if a file its ``agent.json`` lists is missing or changed, or a metadata file beside it is
        not listed (:func:`~dg_env.agents.agent_file.agent_document`); if the statistics are
        missing where its run normalized the observations.
    """

    path: Path | None
    """The model zip (None for a model in memory, see :meth:`from_model`)."""
    record: AgentRecord | None
    """What its ``agent.json`` says of it (None: no record beside it)."""
    action_limits: str = "episode"
    """The units of the policy's actions (:data:`~dg_env.agents.policy_file.ACTION_LIMITS`),
    from ``policy.json``."""
    action_mapping: str = ACTION_MAPPINGS[0]
    """How the policy's output becomes its action (:func:`dg_env.task.spaces.map_action`), from
    ``policy.json``."""

    def __init__(self, path: str | Path, allow_pickle: bool = False) -> None:
        import torch

        torch.set_num_threads(1)
        self.path = resolve_model_path(path)
        # its exported files checked first: a missing or swapped one is an error naming it
        self.record = read_agent_file(self.path)
        stats_json, stats_pickle = stats_files(self.path)
        if not (stats_json.is_file() or stats_pickle.is_file()) and _run_normalized(self.path):
            raise ValueError(
                f"{stats_json}: missing; the run that trained {self.path} normalized its "
                "observations (hyperparameters.yaml: normalize), so the model needs these "
                "statistics: copy them beside it"
            )
        if not stats_json.is_file() and stats_pickle.is_file() and not allow_pickle:
            # refused before the model is read: nothing of this folder is run
            raise UnsafeModelFileError(pickle_refusal(f"{stats_pickle} (VecNormalize statistics)"))
        self.model, self.algorithm = load_model(self.path, allow_pickle)
        check_spaces(self.path, self.model)
        self.observation_dim = observation_dim(self.model)
        stats = stats_json if stats_json.is_file() else stats_pickle
        self.normalizer = (
            ObsNormalizer.load(stats, allow_pickle, self.observation_dim)
            if stats.is_file()
            else None
        )
        self.name = f"sb3:{self.path}"
        policy_file = self.path.with_name(POLICY_FILE)
        if policy_file.is_file():
            self._set_actions(*read_policy_file(policy_file), str(policy_file))

    def warn_outside_domain(self, scenario: Scenario) -> None:
        """Warn once if ``scenario`` is outside the scenarios this agent's ``agent.json`` says it
        was trained and validated on (nothing for a model without one)."""
        if self.record is not None:
            domain_warning(self.name, self.record, scenario)

    def _set_actions(self, action_limits: str, action_mapping: str, where: str) -> None:
        # reference units: the base class rescales each action to the row's observed limits
        check_action_limits(action_limits, where)
        self.action_mapping = check_action_mapping(action_mapping, where)
        if action_limits == "reference":
            if self.observation_dim != OBS_DIM_V1:
                raise ValueError(
                    f"{where}: action_limits reference needs a v1 model (the limits observed), "
                    f"this one takes {self.observation_dim} entries"
                )
            self.limits_vector = REFERENCE_LIMITS
        self.action_limits = action_limits

    @classmethod
    def from_model(
        cls,
        model: BaseAlgorithm,
        vecnorm: VecNormalize | None,
        name: str = "sb3:in-memory",
        action_limits: str = "episode",
        action_mapping: str = ACTION_MAPPINGS[0],
    ) -> SB3Agent:
        """A model in memory (one being trained) as an agent, its observations normalized with the
        current statistics of ``vecnorm`` (None: not normalized), its actions in ``action_limits``
        after ``action_mapping``; a ValueError naming ``name`` as :class:`SB3Agent` raises one."""
        agent = cls.__new__(cls)
        agent.path, agent.record = None, None
        agent.model, agent.algorithm = model, type(model).__name__
        check_spaces(Path(name), model)
        agent.observation_dim = observation_dim(model)
        agent.normalizer = (
            None
            if vecnorm is None
            else ObsNormalizer.from_vecnormalize(vecnorm, name, agent.observation_dim)
        )
        agent.name = name
        agent._set_actions(action_limits, action_mapping, name)
        return agent

    def act(self, obs: Array) -> Array:
        """The policy's deterministic action for (normalized) observations, no recurrent state."""
        return self.step(obs, None, None)[0]

    def step(self, obs: Array, state: Any, episode_start: Starts) -> tuple[Array, Any]:
        """The policy's deterministic action and next state (recurrent policies use both)."""
        model_obs = obs.astype(np.float32) if self.normalizer is None else self.normalizer(obs)
        action, next_state = self.model.predict(
            model_obs, state=state, episode_start=episode_start, deterministic=True
        )
        # predict clips the output to [−1, 1], as the training env's wrapper gets it
        return map_action(action, self.action_mapping), next_state
