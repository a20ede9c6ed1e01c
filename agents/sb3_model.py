"""A saved SB3 model found, its algorithm detected (:func:`detect_algorithm`), loaded without
unpickling (:func:`load_model`) and its spaces checked (:func:`check_spaces`)."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3 import A2C, DDPG, DQN, PPO, SAC, TD3
from stable_baselines3.common.base_class import BaseAlgorithm

from dg_env.agents.model_files import UnsafeModelFileError
from dg_env.agents.sb3_zip import load_sb3, read_zip, stored_space
from dg_env.envs.single import action_space, observation_space
from dg_env.task.spaces import ACTION_DIM, OBS_DIM, OBS_DIM_V1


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
    """The model file: ``path`` itself, or ``path`` + ``.zip`` as SB3 saves it; a
    FileNotFoundError naming both, or saying that ``path`` is a folder (and naming the
    ``model.zip`` inside it, if there is one)."""
    p = Path(path)
    if p.is_file():
        return p
    zipped = p.with_name(p.name + ".zip")
    if zipped.is_file():
        return zipped
    if p.is_dir():
        inside = p / "model.zip"
        hint = f"; give the model file inside it: {inside}" if inside.is_file() else ""
        raise FileNotFoundError(f"SB3 model {p} is a folder, not a model file{hint}")
    raise FileNotFoundError(f"SB3 model {p} not found (nor {zipped})")


def detect_algorithm(path: Path) -> list[str]:
    """Every name of :data:`KNOWN_ALGORITHMS`, the most likely for the zip at ``path`` first (from
    the policy class's module and the saved hyperparameters); a ValueError if the file is not an
    SB3 zip (corrupt, or no ``data`` entry)."""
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
    """A saved SB3 model loaded on the CPU, and its algorithm's name.

    Without ``allow_pickle`` nothing of the zip is unpickled
    (:func:`dg_env.agents.sb3_zip.load_sb3`) and the spaces are ``env_spaces`` (observation,
    action; None: the three-action env's, v0 or v1 as the zip says), once the stored ones are
    checked against them. ``allow_pickle``: SB3's own load, which runs the file's pickles (only
    for files you trust).

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    ValueError
        If it is not an SB3 zip, its spaces do not fit, or no known algorithm class loads it.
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


def check_spaces(path: Path, model: BaseAlgorithm) -> None:
    """The model must take Box (25,) (v0) or (28,) (v1) float32 observations and give Box (3,)
    actions; else a ValueError naming the path and both shapes."""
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
