"""Hyperparameter files in the rl-zoo3 layout, read strictly: every key an argument of the SB3
algorithm, one of rl-zoo3's (``n_envs``, ``n_timesteps``, ``policy``, ``normalize``, the action
noise) or this project's ``action_limits``, ``action_mapping`` and
``freeze_normalization_after``.
"""

from __future__ import annotations

import inspect
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.utils import LinearSchedule
from stable_baselines3.common.vec_env import VecNormalize

from dg_env.agents.features import FEATURES_EXTRACTORS
from dg_env.agents.policies import POLICIES, GainScheduledPolicy
from dg_env.agents.policy_file import ACTION_LIMITS, check_action_limits, check_action_mapping
from dg_env.files.yaml_mapping import read_yaml_mapping
from dg_env.task.spaces import ACTION_DIM, ACTION_MAPPINGS
from dg_env.training.errors import TrainingError

ZOO_KEYS = ("n_envs", "n_timesteps", "policy", "normalize", "noise_type", "noise_std")
"""rl-zoo3's keys that are not algorithm keyword arguments (``noise_type: normal`` with
``noise_std``: Gaussian exploration noise of that σ on every action entry, SB3's
``NormalActionNoise``, for the off-policy algorithms)."""
OWN_KEYS = ("action_limits", "action_mapping", "freeze_normalization_after")
"""This project's keys, beside rl-zoo3's: ``action_limits``, the units of the policy's action
(:data:`dg_env.agents.policy_file.ACTION_LIMITS`); ``action_mapping``, how its output becomes
the action (:func:`dg_env.task.spaces.map_action`; absent: ``linear``);
``freeze_normalization_after``, the env steps
after which VecNormalize's statistics stop updating
(:class:`dg_env.training.callbacks.FreezeNormalization`; absent: never)."""
NOISE_TYPES = ("normal",)
"""Values of ``noise_type``."""
NOT_FROM_FILE = ("self", "env", "policy", "seed", "device", "tensorboard_log", "verbose")
"""Algorithm arguments the script sets itself."""
ACTIVATIONS: dict[str, type[torch.nn.Module]] = {
    "tanh": torch.nn.Tanh,
    "relu": torch.nn.ReLU,
    "elu": torch.nn.ELU,
    "leaky_relu": torch.nn.LeakyReLU,
    "gelu": torch.nn.GELU,
    "silu": torch.nn.SiLU,
}
"""Values of ``policy_kwargs.activation_fn``, by name."""


@dataclass(frozen=True)
class Hyperparameters:
    """A hyperparameter file, resolved."""

    n_envs: int
    n_timesteps: int
    policy: str | type[BasePolicy]
    """SB3's policy name, or a class of :data:`dg_env.agents.policies.POLICIES`."""
    normalize: dict[str, Any] | None
    """VecNormalize keyword arguments, or None for no normalization."""
    action_limits: str
    """The units of the policy's action (``episode`` or ``reference``: :data:`ACTION_LIMITS`)."""
    action_mapping: str
    """How the policy's output becomes its action (:data:`dg_env.task.spaces.ACTION_MAPPINGS`)."""
    freeze_normalization_after: int | None
    """Env steps after which VecNormalize's statistics are frozen (None: never)."""
    algo_kwargs: dict[str, Any]
    """Keyword arguments of the algorithm (policy_kwargs' activation_fn as a class)."""
    raw: dict[str, Any]
    """The file's content, as written."""


LINEAR_PREFIX = "lin_"
"""rl-zoo3's notation of a linear schedule: ``lin_3e-4`` goes from 3e-4 to 0 over training."""
SCHEDULED = ("learning_rate", "clip_range")
"""The keys that may be a linear schedule."""


def _linear_schedule(value: str, where: str) -> LinearSchedule:
    """SB3's ``LinearSchedule(start, 0, 1)`` from ``lin_<start>`` (start a positive number)."""
    try:
        start = float(value[len(LINEAR_PREFIX) :])
    except ValueError:
        raise TrainingError(f"{where}: expected lin_<number>, got {value!r}") from None
    if not (math.isfinite(start) and start > 0.0):
        raise TrainingError(f"{where}: a linear schedule must start > 0, got {value!r}")
    # from start at the beginning of training to 0 at its end (progress 1 → 0)
    return LinearSchedule(start, 0.0, 1.0)


def _coerce(value: Any, default: Any, where: str) -> Any:
    # PyYAML reads 3e-4 and 1e5 as strings: numbers where the algorithm's default is one,
    # integers where it is an integer (buffer_size: 1e5 must reach SB3 as 100000)
    if isinstance(default, bool) or not isinstance(default, (int, float)):
        return value
    if isinstance(value, str):
        try:
            value = float(value)
        except ValueError:
            return value
    if isinstance(default, int) and isinstance(value, float):
        if not value.is_integer():
            raise TrainingError(f"{where}: expected an integer, got {value}")
        return int(value)
    return value


CLASSES_BY_NAME: dict[str, dict[str, Any]] = {
    "activation_fn": ACTIVATIONS,
    "features_extractor_class": FEATURES_EXTRACTORS,
}
"""The ``policy_kwargs`` entries a file gives by name, and the classes each name stands for."""


def _policy_kwargs(policy_kwargs: dict[str, Any] | None, path: Path) -> dict[str, Any]:
    """``policy_kwargs`` with ``activation_fn`` and ``features_extractor_class`` turned from
    names into their classes."""
    pk = dict(policy_kwargs or {})
    for key, classes in CLASSES_BY_NAME.items():
        if key in pk:
            name = pk[key]
            if name not in classes:
                raise TrainingError(
                    f"{path}: policy_kwargs.{key} {name!r} unknown; valid: {', '.join(classes)}"
                )
            pk[key] = classes[name]
    return pk


def _freeze_after(value: Any, normalize: dict[str, Any] | None, path: Path) -> int | None:
    """``freeze_normalization_after``: None, or a positive whole number of env steps (1e4 as
    YAML writes it included), with ``normalize`` on."""
    if value is None:
        return None
    where = f"{path}: freeze_normalization_after"
    try:
        steps = float(value) if not isinstance(value, bool) else math.nan
    except (TypeError, ValueError):
        steps = math.nan
    if not (math.isfinite(steps) and steps.is_integer() and steps >= 1):
        raise TrainingError(f"{where} must be a positive whole number of env steps, got {value!r}")
    if normalize is None:
        raise TrainingError(f"{where} needs normalize (there are no statistics to freeze)")
    return int(steps)


def _normalize_kwargs(normalize: Any, path: Path) -> dict[str, Any] | None:
    """VecNormalize's keyword arguments from ``normalize`` (true, false, null or a mapping)."""
    if normalize is True:
        return {}
    if normalize is False or normalize is None:
        return None
    if not isinstance(normalize, dict):
        raise TrainingError(f"{path}: normalize must be true, false or a mapping")
    vn_params = set(inspect.signature(VecNormalize.__init__).parameters) - {"self", "venv"}
    for key in normalize:
        if key not in vn_params:
            raise TrainingError(
                f"{path}: normalize.{key} is not a VecNormalize argument; valid: "
                f"{', '.join(sorted(vn_params))}"
            )
    return normalize


def _action_noise(
    raw: dict[str, Any], path: Path, accepted: bool, action_dim: int
) -> NormalActionNoise:
    """``NormalActionNoise`` from ``noise_type``/``noise_std`` (both required together)."""
    if not accepted:
        raise TrainingError(f"{path}: noise_type/noise_std: this algorithm takes no action noise")
    kind, std = raw.get("noise_type"), raw.get("noise_std")
    if kind not in NOISE_TYPES:
        raise TrainingError(f"{path}: noise_type must be one of {list(NOISE_TYPES)}, got {kind!r}")
    try:
        sigma = float(std)  # type: ignore[arg-type]  # None and the rest are refused below
    except (TypeError, ValueError):
        raise TrainingError(f"{path}: noise_std must be a number, got {std!r}") from None
    if not (math.isfinite(sigma) and sigma > 0.0):
        raise TrainingError(f"{path}: noise_std must be finite and > 0, got {std!r}")
    return NormalActionNoise(mean=np.zeros(action_dim), sigma=np.full(action_dim, sigma))


def _read_mapping(path: Path) -> dict[str, Any]:
    """The YAML mapping in ``path``."""
    return read_yaml_mapping(path, TrainingError, "hyperparameter")


def load_hyperparameters(
    path: Path, algo: type[BaseAlgorithm], action_dim: int = ACTION_DIM
) -> Hyperparameters:
    """Read ``path`` strictly: every key an argument of ``algo``, one of rl-zoo3's or one of
    :data:`OWN_KEYS` (the action noise, if any, on ``action_dim`` entries: 4 for the weave
    env).

    Raises
    ------
    TrainingError
        Naming the file and the key for a missing file, malformed YAML, an unknown key, an
        unknown activation or VecNormalize argument, or a wrong type.
    """
    raw = _read_mapping(path)
    params = inspect.signature(algo.__init__).parameters
    valid = sorted(set(params) - set(NOT_FROM_FILE) - {"_init_setup_model"})
    kwargs: dict[str, Any] = {}
    for key, value in raw.items():
        if key in ZOO_KEYS or key in OWN_KEYS:
            continue
        if key not in valid:
            raise TrainingError(
                f"{path}: unknown hyperparameter {key!r} for {algo.__name__}; valid keys: "
                f"{', '.join([*ZOO_KEYS, *OWN_KEYS, *valid])}"
            )
        if key in SCHEDULED and isinstance(value, str) and value.startswith(LINEAR_PREFIX):
            kwargs[key] = _linear_schedule(value, f"{path}: {key}")
            continue
        kwargs[key] = _coerce(value, params[key].default, f"{path}: {key}")
    if "policy_kwargs" in kwargs:
        kwargs["policy_kwargs"] = _policy_kwargs(kwargs["policy_kwargs"], path)
    if "noise_type" in raw or "noise_std" in raw:
        kwargs["action_noise"] = _action_noise(raw, path, "action_noise" in params, action_dim)
    normalize = _normalize_kwargs(raw.get("normalize", False), path)
    try:
        action_limits = check_action_limits(raw.get("action_limits", ACTION_LIMITS[0]), str(path))
        action_mapping = check_action_mapping(
            raw.get("action_mapping", ACTION_MAPPINGS[0]), str(path)
        )
    except ValueError as exc:
        raise TrainingError(str(exc)) from None
    freeze = _freeze_after(raw.get("freeze_normalization_after"), normalize, path)
    policy = POLICIES.get(str(raw.get("policy", "MlpPolicy")), str(raw.get("policy", "MlpPolicy")))
    if policy is GainScheduledPolicy and normalize is not None and normalize.get("norm_obs", True):
        raise TrainingError(
            f"{path}: policy GainScheduledPolicy scales the observation itself: give it "
            "normalize: {norm_obs: false, ...} (VecNormalize's centring would offset its law)"
        )
    try:
        n_envs = int(raw.get("n_envs", 16))
        n_timesteps = int(float(raw.get("n_timesteps", 1e6)))
    except (TypeError, ValueError) as exc:
        raise TrainingError(f"{path}: n_envs and n_timesteps must be numbers ({exc})") from exc
    return Hyperparameters(
        n_envs=n_envs,
        n_timesteps=n_timesteps,
        policy=policy,
        normalize=normalize,
        action_limits=action_limits,
        action_mapping=action_mapping,
        freeze_normalization_after=freeze,
        algo_kwargs=kwargs,
        raw=raw,
    )
