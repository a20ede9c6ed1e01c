"""VecNormalize's statistics as JSON files (:data:`STATS_FORMAT`: ``obs_rms`` and ``ret_rms``
with ``mean``, ``var``, ``count``; ``clip_obs``, ``clip_reward``, ``gamma``, ``epsilon``,
``norm_obs``, ``norm_reward``), since VecNormalize's own pickle runs code when loaded; and
:class:`ObsNormalizer`, an agent's observations normalized with them."""

from __future__ import annotations

import json
import math
import pickle
import re
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from dg_env.agents.base import Array
from dg_env.agents.model_files import UnsafeModelFileError, is_number, pickle_refusal
from dg_env.files.strict_json import read_json_object
from dg_env.task.spaces import OBS_DIM

STATS_FORMAT = "dg-env/vecnormalize/v1"
"""The ``format`` of a statistics JSON (:func:`vecnormalize_state`)."""
VECNORMALIZE_FILE = "vecnormalize.json"
"""Name of the statistics file looked for beside the model (JSON: runs no code)."""
VECNORMALIZE_PICKLE = "vecnormalize.pkl"
"""Name of a VecNormalize pickle beside the model (read only with ``allow_pickle=True``)."""
_CHECKPOINT_MODEL = re.compile(r"model_((?:interrupted_)?\d+_steps)\.zip")


def stats_files(model: Path) -> tuple[Path, Path]:
    """The statistics JSON and the VecNormalize pickle that go with the model zip ``model``:
    ``vecnormalize.{json,pkl}`` beside it, or for a checkpoint ``model_<n>_steps.zip`` its
    ``model_vecnormalize_<n>_steps.{json,pkl}``."""
    m = _CHECKPOINT_MODEL.fullmatch(model.name)
    stem = f"model_vecnormalize_{m.group(1)}" if m else Path(VECNORMALIZE_FILE).stem
    return model.with_name(stem + ".json"), model.with_name(stem + ".pkl")


def _rms_state(rms: RunningMeanStd) -> dict[str, Any]:
    return {
        "mean": np.asarray(rms.mean, dtype=np.float64).tolist(),
        "var": np.asarray(rms.var, dtype=np.float64).tolist(),
        "count": float(rms.count),
    }


def vecnormalize_state(vecnorm: VecNormalize) -> dict[str, Any]:
    """VecNormalize's statistics and settings as JSON-able values (floats exact: JSON writes a
    float's shortest round-tripping form); a ValueError for per-key (Dict-space) statistics."""
    # without norm_obs, VecNormalize keeps no obs_rms: the file holds the identity's (mean 0,
    # var 1), which the readers ignore, so that every statistics file has the same fields
    obs_rms = (
        vecnorm.obs_rms
        if vecnorm.norm_obs
        else RunningMeanStd(shape=tuple(vecnorm.observation_space.shape or ()))
    )
    if isinstance(obs_rms, dict):
        raise ValueError("per-key (Dict observation) statistics are not supported")
    return {
        "format": STATS_FORMAT,
        "obs_rms": _rms_state(obs_rms),
        "ret_rms": _rms_state(vecnorm.ret_rms),
        "clip_obs": float(vecnorm.clip_obs),
        "clip_reward": float(vecnorm.clip_reward),
        "gamma": float(vecnorm.gamma),
        "epsilon": float(vecnorm.epsilon),
        "norm_obs": bool(vecnorm.norm_obs),
        "norm_reward": bool(vecnorm.norm_reward),
    }


def vecnormalize_json(vecnorm: VecNormalize) -> str:
    """:func:`vecnormalize_state` as the text of a statistics file."""
    return json.dumps(vecnormalize_state(vecnorm), indent=1) + "\n"


STATS_KEYS: tuple[str, ...] = ("format", "obs_rms", "ret_rms", "clip_obs", "clip_reward")
STATS_KEYS += ("gamma", "epsilon", "norm_obs", "norm_reward")
"""The keys of a statistics file, each required, no other."""


def _numbers(value: Any) -> bool:
    # a number, or a (nested) list of numbers; never a boolean or a string
    if isinstance(value, list):
        return all(_numbers(v) for v in value)
    return is_number(value)


def _check_rms(doc: dict[str, Any], key: str, shape: tuple[int, ...] | None, where: str) -> None:
    rms = doc.get(key)
    if not isinstance(rms, dict) or set(rms) != {"mean", "var", "count"}:
        raise ValueError(f"{where}: {key} must hold mean, var and count, and nothing else")
    for part in ("mean", "var"):
        if not _numbers(rms[part]):
            raise ValueError(f"{where}: {key}.{part} must be numbers, got {rms[part]!r:.60}")
    mean, var = np.asarray(rms["mean"], dtype=float), np.asarray(rms["var"], dtype=float)
    if mean.shape != var.shape or (shape is not None and mean.shape != shape):
        raise ValueError(
            f"{where}: {key} mean and var have shapes {mean.shape}, {var.shape}"
            + (f"; expected {shape}" if shape is not None else "")
        )
    if not (np.all(np.isfinite(mean)) and np.all(np.isfinite(var)) and np.all(var >= 0)):
        raise ValueError(f"{where}: {key} must be finite with var >= 0")
    if not is_number(rms["count"]) or not math.isfinite(rms["count"]) or rms["count"] <= 0:
        raise ValueError(f"{where}: {key}.count must be a positive number")


def read_vecnormalize_json(path: Path, obs_shape: tuple[int, ...] | None = None) -> dict[str, Any]:
    """A statistics file, checked (``obs_shape``: the shape ``obs_rms`` must have); a ValueError
    naming the file and what is wrong (unreadable, truncated, a missing or bad field)."""
    doc = read_json_object(path, "statistics file")
    if doc.get("format") != STATS_FORMAT:
        raise ValueError(f"{path}: not a statistics file (format must be {STATS_FORMAT!r})")
    unknown = sorted(set(doc) - set(STATS_KEYS))
    if unknown:
        raise ValueError(f"{path}: unknown keys {unknown}; a statistics file holds {STATS_KEYS}")
    _check_rms(doc, "obs_rms", obs_shape, str(path))
    _check_rms(doc, "ret_rms", (), str(path))
    # the clips must let something through, γ is a discount, ε >= 0
    bounds = {"clip_obs": (0, False), "clip_reward": (0, False), "epsilon": (0, True)}
    for key, (low, closed) in bounds.items():
        value = doc.get(key)
        if (
            not is_number(value)
            or not math.isfinite(value)
            or not (value >= low if closed else value > low)
        ):
            sign = ">=" if closed else ">"
            raise ValueError(f"{path}: {key} must be a finite number {sign} {low}, got {value!r}")
    if not is_number(doc.get("gamma")) or not 0 <= doc["gamma"] <= 1:
        raise ValueError(f"{path}: gamma must be a number in [0, 1], got {doc.get('gamma')!r}")
    for key in ("norm_obs", "norm_reward"):
        if not isinstance(doc.get(key), bool):
            raise ValueError(f"{path}: {key} must be true or false, got {doc.get(key)!r}")
    # õ = (o − μ) / √(σ² + ε): a zero denominator is a NaN for o = μ
    if np.any(np.asarray(doc["obs_rms"]["var"], float) + doc["epsilon"] <= 0):
        raise ValueError(f"{path}: obs_rms.var + epsilon must be > 0 (it divides)")
    return doc


def _set_rms(rms: RunningMeanStd, state: dict[str, Any]) -> None:
    rms.mean = np.asarray(state["mean"], dtype=np.float64).reshape(np.shape(rms.mean))
    rms.var = np.asarray(state["var"], dtype=np.float64).reshape(np.shape(rms.var))
    rms.count = float(state["count"])


def vecnormalize_from_state(state: dict[str, Any], venv: VecEnv) -> VecNormalize:
    """A VecNormalize around ``venv`` (training mode) with the statistics ``state`` (as
    :func:`read_vecnormalize_json` returns it)."""
    vecnorm = VecNormalize(
        venv,
        training=True,
        norm_obs=state["norm_obs"],
        norm_reward=state["norm_reward"],
        clip_obs=state["clip_obs"],
        clip_reward=state["clip_reward"],
        gamma=state["gamma"],
        epsilon=state["epsilon"],
    )
    if vecnorm.norm_obs:
        assert isinstance(vecnorm.obs_rms, RunningMeanStd)
        _set_rms(vecnorm.obs_rms, state["obs_rms"])
    _set_rms(vecnorm.ret_rms, state["ret_rms"])
    return vecnorm


class ObsNormalizer:
    """VecNormalize's ``normalize_obs`` in eval mode (statistics frozen):
    õ = clip((o − μ) / √(σ² + ε), −c, c) in float32.

    Parameters
    ----------
    mean, var : ndarray, shape (D,)
        μ and σ², ``obs_rms.mean`` and ``obs_rms.var`` (D = 25 for v0, 28 for v1).
    epsilon, clip_obs : float
        ε and c.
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
        (``.pkl``: runs the file's code, only for files you trust); None if it does not normalize
        observations.

        Raises
        ------
        UnsafeModelFileError
            For a pickle without ``allow_pickle`` (naming the file and the opt-in).
        ValueError
            If the file is not a readable statistics file or VecNormalize pickle, or its
            statistics are not (``dim``,).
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
        """From checked statistics (:func:`read_vecnormalize_json`); None if they do not
        normalize observations."""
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
        """The current statistics of ``vecnorm`` (a live one, or one unpickled), frozen; None if it
        does not normalize observations; a ValueError naming ``where`` if they are not
        (``dim``,)."""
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
