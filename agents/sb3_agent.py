"""A saved Stable-Baselines3 model as an agent (``sb3:PATH``), with its VecNormalize statistics.

The algorithm is read from the zip (the policy class's module and the saved hyperparameters),
falling back to trying each known class. The zip is loaded without unpickling anything from it
(:func:`dg_env.agents.model_files.load_sb3`). If a ``vecnormalize.json`` sits beside the model
(for a checkpoint ``model_<n>_steps.zip``: its ``model_vecnormalize_<n>_steps.json``),
observations are normalized with its statistics in eval mode, exactly as
``VecNormalize.normalize_obs`` does:

.. math::

    \\tilde o = \\operatorname{clip}\\left(\\frac{o - \\mu}{\\sqrt{\\sigma^2 + \\epsilon}},
    -c, c\\right) \\quad \\text{(float32)},

with μ, σ² its ``obs_rms``, ε its ``epsilon`` and c its ``clip_obs`` (only if ``norm_obs``).
Predictions are deterministic (the policy's mode).

Pickle-based model files (a ``vecnormalize.pkl``, the pickled entries of a zip) are code: they
are read only with ``allow_pickle=True`` (``eval/evaluate.py --allow-pickle``), and only for
files you trust; without it a ``.pkl`` is an error naming it and the flag.
"""

from __future__ import annotations

import json
import pickle
import re
import zipfile
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray
from stable_baselines3 import A2C, DDPG, DQN, PPO, SAC, TD3
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecNormalize

from dg_env.agents.base import Agent, Array, Starts
from dg_env.agents.model_files import (
    UnsafeModelFileError,
    load_sb3,
    pickle_refusal,
    read_vecnormalize_json,
    read_zip,
    stored_space,
)
from dg_env.envs.single import action_space, observation_space
from dg_env.task.spaces import (
    ACTION_DIM,
    ACTION_MAPPINGS,
    OBS_DIM,
    OBS_DIM_V1,
    REFERENCE_LIMITS,
    map_action,
)

if TYPE_CHECKING:
    from dg_env.params import Scenario

VECNORMALIZE_FILE = "vecnormalize.json"
"""Name of the statistics file looked for beside the model (JSON: runs no code)."""
VECNORMALIZE_PICKLE = "vecnormalize.pkl"
"""Name of a VecNormalize pickle beside the model (read only with ``allow_pickle=True``)."""
POLICY_FILE = "policy.json"
"""Name of the file beside the model that says what its actions mean: ``{"action_limits":
"episode"}`` or ``{"action_limits": "reference"}`` (:data:`ACTION_LIMITS`), and, for a mapping
other than ``linear``, ``"action_mapping"`` (:data:`dg_env.task.spaces.ACTION_MAPPINGS`); no file:
``episode``, ``linear``."""
POLICY_KEYS = ("action_limits", "action_mapping")
"""The keys of :data:`POLICY_FILE` (``action_mapping`` may be left out: ``linear``)."""
ACTION_LIMITS = ("episode", "reference")
"""The units a policy's action a ∈ [−1, 1]³ may be in: ``episode`` (the env's own mapping),
a ∘ u_max with each episode's limits; ``reference``, a ∘ u_ref with the default limits
(:data:`dg_env.task.spaces.REFERENCE_LIMITS`), the same correction whatever the episode's limits,
which clip it (a v1 policy only: it reads the limits from the observation). A law in physical
units, as the model-based agents are, is then the same function of the estimate under every
limit."""
_CHECKPOINT_MODEL = re.compile(r"model_((?:interrupted_)?\d+_steps)\.zip")


def stats_files(model: Path) -> tuple[Path, Path]:
    """The statistics JSON and the VecNormalize pickle that go with the model zip ``model``:
    ``vecnormalize.{json,pkl}`` beside it, or for a checkpoint ``model_<n>_steps.zip`` its
    ``model_vecnormalize_<n>_steps.{json,pkl}``."""
    m = _CHECKPOINT_MODEL.fullmatch(model.name)
    stem = f"model_vecnormalize_{m.group(1)}" if m else Path(VECNORMALIZE_FILE).stem
    return model.with_name(stem + ".json"), model.with_name(stem + ".pkl")


def _check_choice(key: str, value: Any, choices: tuple[str, ...], where: str) -> str:
    """``value`` if it is one of ``choices``.

    Raises
    ------
    ValueError
        Naming ``where``, ``key`` and the valid values.
    """
    if value not in choices:
        raise ValueError(f"{where}: {key} must be one of {list(choices)}, got {value!r}")
    return str(value)


def check_action_limits(value: Any, where: str) -> str:
    """``value`` if it is one of :data:`ACTION_LIMITS` (else a ValueError naming ``where``)."""
    return _check_choice("action_limits", value, ACTION_LIMITS, where)


def check_action_mapping(value: Any, where: str) -> str:
    """``value`` if it is one of :data:`dg_env.task.spaces.ACTION_MAPPINGS` (else a ValueError
    naming ``where``)."""
    return _check_choice("action_mapping", value, ACTION_MAPPINGS, where)


def policy_file_text(action_limits: str, action_mapping: str = ACTION_MAPPINGS[0]) -> str:
    """The content of :data:`POLICY_FILE` for a policy whose actions are in ``action_limits``
    after ``action_mapping`` (written only if not ``linear``)."""
    content = {"action_limits": check_action_limits(action_limits, POLICY_FILE)}
    if check_action_mapping(action_mapping, POLICY_FILE) != ACTION_MAPPINGS[0]:
        content["action_mapping"] = action_mapping
    return json.dumps(content) + "\n"


def read_policy_file(path: Path) -> tuple[str, str]:
    """The ``action_limits`` and ``action_mapping`` of the policy file ``path``
    (:data:`POLICY_FILE`; no ``action_mapping``: ``linear``).

    Raises
    ------
    ValueError
        Naming the file, if it is not a JSON object with ``action_limits`` (one of
        :data:`ACTION_LIMITS`), optionally ``action_mapping`` (one of
        :data:`dg_env.task.spaces.ACTION_MAPPINGS`), and no other key.
    """
    try:
        content = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: not a readable policy file ({exc})") from exc
    if (
        not isinstance(content, dict)
        or "action_limits" not in content
        or not set(content) <= set(POLICY_KEYS)
    ):
        raise ValueError(
            f'{path}: expected {{"action_limits": ...[, "action_mapping": ...]}}, '
            f"got {content!r:.80}"
        )
    return (
        check_action_limits(content["action_limits"], str(path)),
        check_action_mapping(content.get("action_mapping", ACTION_MAPPINGS[0]), str(path)),
    )


def _known_algorithms() -> dict[str, type[BaseAlgorithm]]:
    algos: dict[str, type[BaseAlgorithm]] = {
        "PPO": PPO,
        "SAC": SAC,
        "TD3": TD3,
        "A2C": A2C,
        "DDPG": DDPG,
        "DQN": DQN,
    }
    try:  # sb3-contrib is optional
        import sb3_contrib

        for name in ("TQC", "TRPO", "ARS", "RecurrentPPO", "CrossQ", "QRDQN"):
            if hasattr(sb3_contrib, name):
                algos[name] = getattr(sb3_contrib, name)
    except ImportError:  # pragma: no cover - depends on the environment
        pass
    return algos


KNOWN_ALGORITHMS = _known_algorithms()
"""Algorithm classes a saved model may be loaded with, by name."""


def resolve_model_path(path: str | Path) -> Path:
    """The model file: ``path`` itself, or ``path`` + ``.zip`` as SB3 saves it.

    Raises
    ------
    FileNotFoundError
        Naming both paths tried.
    """
    p = Path(path)
    if p.is_file():
        return p
    zipped = p.with_name(p.name + ".zip")
    if zipped.is_file():
        return zipped
    raise FileNotFoundError(f"SB3 model {p} not found (nor {zipped})")


def detect_algorithm(path: Path) -> list[str]:
    """Algorithm names to try for the zip at ``path``, the most likely first.

    Raises
    ------
    ValueError
        If the file is not an SB3 zip (corrupt, or no ``data`` entry).
    """
    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data"))
    except (zipfile.BadZipFile, KeyError, json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not a readable SB3 model zip ({exc})") from exc
    policy = data.get("policy_class", {})
    module = policy.get("__module__", "") if isinstance(policy, dict) else ""
    guess: list[str] = []
    for key, names in (
        (".sac.", ["SAC"]),
        (".td3.", ["DDPG", "TD3"] if data.get("policy_delay") == 1 else ["TD3", "DDPG"]),
        (".tqc.", ["TQC"]),
        (".crossq.", ["CrossQ"]),
        (".dqn.", ["DQN"]),
        (".qrdqn.", ["QRDQN"]),
        (".ppo_recurrent.", ["RecurrentPPO"]),
        (".ars.", ["ARS"]),
    ):
        if key in module:
            guess += names
    if not guess and module.endswith("common.policies"):
        # PPO, A2C and TRPO share ActorCriticPolicy; their saved hyperparameters differ
        if "clip_range" in data:
            guess = ["PPO"]
        elif "cg_max_steps" in data:
            guess = ["TRPO"]
        else:
            guess = ["A2C"]
    return [n for n in guess if n in KNOWN_ALGORITHMS] + [
        n for n in KNOWN_ALGORITHMS if n not in guess
    ]


def load_model(
    path: str | Path, allow_pickle: bool = False, env_spaces: tuple[Any, Any] | None = None
) -> tuple[BaseAlgorithm, str]:
    """Load a saved SB3 model on the CPU; returns it and the algorithm's name.

    ``env_spaces`` (observation, action) are the env's the model must fit; None: the
    three-action env's (v0 or v1, as the zip says).

    Nothing of the zip is unpickled (:func:`~dg_env.agents.model_files.load_sb3`; the
    spaces are the scenario's, once the stored ones are checked against them) unless
    ``allow_pickle`` (SB3's own load, which runs the file's pickles: only for files you trust).

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    ValueError
        If it is not an SB3 zip, its spaces do not fit the scenario's, or no known algorithm
        class can load it.
    UnsafeModelFileError
        Without ``allow_pickle``, for an entry only unpickling could rebuild (naming it).
    """
    p = resolve_model_path(path)
    names = detect_algorithm(p)
    obs_space, act_space = env_spaces or (observation_space(), action_space())
    if not allow_pickle:
        _, data = read_zip(p)
        stored = data.get("observation_space")
        if env_spaces is None and isinstance(stored, dict) and stored.get("_shape") == [OBS_DIM_V1]:
            obs_space = observation_space(limits=True)  # a v1 model
        for key, expected, which in (
            ("observation_space", obs_space, "observation"),
            ("action_space", act_space, "action"),
        ):
            if key in data and not isinstance(data[key], dict):
                raise ValueError(f"{p}: the model's {which} space is not a stored space")
            if isinstance(data.get(key), dict):
                stored_space(data[key], expected, which, str(p))  # a mismatch is one error, not 6
    errors: list[str] = []
    for name in names:
        algo = KNOWN_ALGORITHMS[name]
        try:
            if allow_pickle:
                return algo.load(p, device="cpu"), name
            return load_sb3(algo, p, obs_space, act_space, device="cpu"), name
        except UnsafeModelFileError:
            raise  # about the file, whatever the class
        except Exception as exc:  # any loader failure: try the next class
            errors.append(f"{name}: {type(exc).__name__}: {exc}")
    raise ValueError(f"{p}: no known SB3 algorithm could load it; " + "; ".join(errors[:3]))


class ObsNormalizer:
    """VecNormalize's observation normalization in eval mode (statistics frozen).

    Parameters
    ----------
    mean, var : ndarray, shape (25,)
        ``obs_rms.mean`` and ``obs_rms.var``.
    epsilon, clip_obs : float
    """

    def __init__(self, mean: Array, var: Array, epsilon: float, clip_obs: float) -> None:
        self.mean = np.asarray(mean, dtype=np.float64)
        self.var = np.asarray(var, dtype=np.float64)
        self.epsilon = float(epsilon)
        self.clip_obs = float(clip_obs)

    @classmethod
    def load(
        cls, path: Path, allow_pickle: bool = False, dim: int = OBS_DIM
    ) -> ObsNormalizer | None:
        """From a statistics JSON (``.json``) or, with ``allow_pickle``, a pickled VecNormalize
        (``.pkl``: runs the file's code, only for files you trust); None if it does not
        normalize observations.

        Raises
        ------
        UnsafeModelFileError
            For a pickle without ``allow_pickle`` (naming the file and the opt-in).
        ValueError
            If the file is not a readable statistics file or VecNormalize pickle, or its
            statistics are not (25,).
        """
        if path.suffix == ".json":
            return cls.from_state(read_vecnormalize_json(path, (dim,)))
        if not allow_pickle:
            raise UnsafeModelFileError(pickle_refusal(f"{path} (VecNormalize statistics)"))
        try:
            with path.open("rb") as f:
                vecnorm = pickle.load(f)
        except Exception as exc:  # pickle raises many types for a bad file
            raise ValueError(f"{path}: not a readable VecNormalize pickle ({exc})") from exc
        if not all(hasattr(vecnorm, a) for a in ("obs_rms", "epsilon", "clip_obs", "norm_obs")):
            raise ValueError(
                f"{path}: expected a pickled VecNormalize, got {type(vecnorm).__name__}"
            )
        return cls.from_vecnormalize(vecnorm, str(path), dim)

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> ObsNormalizer | None:
        """From checked statistics (:func:`~dg_env.agents.model_files.read_vecnormalize_json`);
        None if they do not normalize observations."""
        if not state["norm_obs"]:
            return None
        rms = state["obs_rms"]
        return cls(
            np.asarray(rms["mean"]), np.asarray(rms["var"]), state["epsilon"], state["clip_obs"]
        )

    @classmethod
    def from_vecnormalize(
        cls, vecnorm: VecNormalize, where: str = "VecNormalize", dim: int = OBS_DIM
    ) -> ObsNormalizer | None:
        """The current statistics of ``vecnorm`` (a live one, or one unpickled), frozen; None
        if it does not normalize observations.

        Raises
        ------
        ValueError
            If its statistics are not (25,), naming ``where``.
        """
        if not vecnorm.norm_obs:
            return None
        rms = vecnorm.obs_rms
        if isinstance(rms, dict) or np.shape(rms.mean) != (dim,):
            shape = "per key" if isinstance(rms, dict) else np.shape(rms.mean)
            raise ValueError(
                f"{where}: observation statistics have shape {shape}, "
                f"the model's observations ({dim},)"
            )
        return cls(rms.mean, rms.var, vecnorm.epsilon, vecnorm.clip_obs)

    def __call__(self, obs: Array) -> NDArray[np.float32]:
        """Normalized observations, float32, shape of ``obs``."""
        # õ = clip((o − μ) / √(σ² + ε), −c, c)
        scaled = (obs - self.mean) / np.sqrt(self.var + self.epsilon)
        return np.clip(scaled, -self.clip_obs, self.clip_obs).astype(np.float32)


def check_spaces(path: Path, model: BaseAlgorithm) -> None:
    """The model must take Box (25,) (v0) or (28,) (v1) float32 observations and give Box (3,)
    actions.

    Raises
    ------
    ValueError
        Naming the path and both shapes.
    """
    obs_space = model.observation_space
    if (
        not isinstance(obs_space, spaces.Box)
        or obs_space.shape not in ((OBS_DIM,), (OBS_DIM_V1,))
        or obs_space.dtype != np.float32
    ):
        got = f"{type(obs_space).__name__} shape {obs_space.shape} dtype {obs_space.dtype}"
        raise ValueError(
            f"{path}: the model's observation space is {got}; the env's is Box shape "
            f"({OBS_DIM},) (v0) or ({OBS_DIM_V1},) (v1) dtype float32"
        )
    act_space = model.action_space
    if not isinstance(act_space, spaces.Box) or act_space.shape != (ACTION_DIM,):
        raise ValueError(
            f"{path}: the model's action space is {type(act_space).__name__} shape "
            f"{act_space.shape}; the scenario's is Box shape ({ACTION_DIM},)"
        )


def observation_dim(model: BaseAlgorithm) -> int:
    """Entries of the observations ``model`` takes (25: v0, 28: v1; :func:`check_spaces`)."""
    shape = model.observation_space.shape
    assert shape is not None
    return int(shape[0])


class SB3Agent(Agent):
    """A saved SB3 model, deterministic, with VecNormalize observation statistics if present.

    Parameters
    ----------
    path : str or Path
        The model zip (``.zip`` may be left out). Its statistics file (:func:`stats_files`:
        ``vecnormalize.json`` in the same folder) is used for observation normalization, and
        its :data:`POLICY_FILE` (``policy.json`` in the same folder, if any) says what its
        actions mean.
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
        If the file is not a loadable SB3 model, its spaces do not fit the env's, or the
        statistics or policy file is unreadable.
    """

    path: Path | None
    """The model zip (None for a model in memory, see :meth:`from_model`)."""
    action_limits: str = "episode"
    """The units of the policy's actions (:data:`ACTION_LIMITS`), from :data:`POLICY_FILE`."""
    action_mapping: str = ACTION_MAPPINGS[0]
    """How the policy's output becomes its action (:func:`dg_env.task.spaces.map_action`), from
    :data:`POLICY_FILE`."""

    def __init__(self, path: str | Path, allow_pickle: bool = False) -> None:
        import torch

        torch.set_num_threads(1)
        self.path = resolve_model_path(path)
        stats_json, stats_pickle = stats_files(self.path)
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
        """A model in memory (one being trained) as an agent, its observations normalized
        with the current statistics of ``vecnorm`` (None: not normalized), its actions in
        ``action_limits`` (:data:`ACTION_LIMITS`) after ``action_mapping``."""
        agent = cls.__new__(cls)
        agent.path = None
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


class AgentFactory(Protocol):
    """What ``make_agent`` is: an agent from its name and scenario."""

    def __call__(self, name: str, scenario: str | Path | Scenario) -> Agent: ...


def agent_factory(allow_pickle: bool) -> AgentFactory:
    """``make_agent``, with ``sb3:PATH`` models loaded with ``allow_pickle`` (the factory of
    ``eval/evaluate.py --allow-pickle``)."""
    from dg_env.agents import SB3_PREFIX, make_agent

    def factory(name: str, scenario: str | Path | Scenario) -> Agent:
        path = name[len(SB3_PREFIX) :] if name.startswith(SB3_PREFIX) else ""
        if allow_pickle and path:
            return SB3Agent(path, allow_pickle=True)
        return make_agent(name, scenario)

    return factory
