"""An SB3 model zip loaded without unpickling anything from it (:func:`load_sb3`): a safe value
for every pickled entry, through ``custom_objects``. Which value each entry gets:
``docs/agents.md``, "Model files read without running code"."""

from __future__ import annotations

import io
import json
import re
import zipfile
import zlib
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common import buffers, torch_layers
from stable_baselines3.common.base_class import BaseAlgorithm

from dg_env.agents import features
from dg_env.agents.model_files import UnsafeModelFileError, pickle_refusal
from dg_env.agents.policies import POLICIES
from dg_env.agents.serialized_entries import (
    SCHEDULE_TYPES,
    SERIALIZED,
    class_names,
    schedule,
    serialized_keys,
    train_freq,
)


def read_zip(path: Path) -> tuple[bytes, dict[str, Any]]:
    """The zip's bytes (read once: what is checked is what is loaded) and its ``data`` JSON.

    Raises
    ------
    ValueError
        If it is not a zip with a readable ``data`` JSON object.
    """
    raw = path.read_bytes()
    try:
        with zipfile.ZipFile(io.BytesIO(raw)) as archive:
            data = json.loads(archive.read("data"))
    except (
        zipfile.BadZipFile,  # not a zip, or truncated
        KeyError,  # no data entry
        ValueError,  # JSON, UTF-8
        OSError,
        EOFError,
        zlib.error,  # bad compressed data
        NotImplementedError,  # an unknown compression
    ) as exc:
        raise ValueError(f"{path}: not a readable SB3 model zip ({exc})") from exc
    if not isinstance(data, dict):
        raise ValueError(f"{path}: not a readable SB3 model zip (data is not a JSON object)")
    return raw, data


def _classes(*modules: Any, base: type) -> dict[str, type]:
    found: dict[str, type] = {}
    for module in modules:
        for value in vars(module).values():
            if isinstance(value, type) and issubclass(value, base) and value is not base:
                found[f"{value.__module__}.{value.__qualname__}"] = value
    return found


SAFE_CLASSES: dict[str, type] = {
    **_classes(torch.nn.modules.activation, base=torch.nn.Module),
    **_classes(torch.optim, base=torch.optim.Optimizer),
    **_classes(torch_layers, base=torch_layers.BaseFeaturesExtractor),
    **_classes(features, base=torch_layers.BaseFeaturesExtractor),
}
"""Classes a ``policy_kwargs`` entry may name (by qualified name): torch.nn's activations,
torch.optim's optimizers, SB3's features extractors and dg-env's
(:mod:`dg_env.agents.features`)."""
BUFFER_CLASSES: dict[str, type] = _classes(buffers, base=buffers.BaseBuffer)
"""SB3's rollout and replay buffers, by qualified name."""
_CLASS_REPR = re.compile(r"<class '([A-Za-z_][\w.]*)'>")
NEVER_SAVED = frozenset(
    {"env", "policy", "device", "replay_buffer", "rollout_buffer", "_vec_normalize_env"}
    | {"_logger", "_custom_logger"}
)
"""Entries SB3 excludes from ``data`` (``_excluded_save_params``), which ``load`` would still
set on the model from a crafted file."""
TRAINING_STATE = (
    "_last_obs",
    "_last_episode_starts",
    "_last_original_obs",
    "_last_lstm_states",
    "action_noise",
)
"""Entries only training continues from; dropped (SB3 resets the env when they are None; a
resumed run sets its exploration noise again from its hyperparameter file)."""


def _policy_kwargs(entry: dict[str, Any]) -> dict[str, Any]:
    """``policy_kwargs`` from the readable copy SB3 stores beside its pickle: JSON values as
    they are, ``<class '…'>`` strings mapped through :data:`SAFE_CLASSES`."""
    kwargs: dict[str, Any] = {}
    for key, value in entry.items():
        if key in (":type:", SERIALIZED):
            continue
        if isinstance(value, str) and (m := _CLASS_REPR.fullmatch(value)):
            if m.group(1) not in SAFE_CLASSES:
                raise UnsafeModelFileError(
                    f"policy_kwargs.{key} is the class {m.group(1)}, not one known to be safe "
                    f"(torch.nn activations, torch.optim optimizers, SB3 features extractors)"
                )
            kwargs[key] = SAFE_CLASSES[m.group(1)]
        elif isinstance(value, str) and value[:1] in "<{[(":
            raise UnsafeModelFileError(
                f"policy_kwargs.{key} is an object stored only as a pickle ({value[:60]!r})"
            )
        else:
            kwargs[key] = value
    return kwargs


def _parse_vector(text: Any, size: int) -> np.ndarray | None:
    """A 1-D array from numpy's printed form (``'[-1. -1. -1.]'``), or None."""
    if not isinstance(text, str) or "..." in text:
        return None
    try:
        values = np.array([float(t) for t in text.strip().strip("[]").split()])
    except ValueError:
        return None
    return values if values.shape == (size,) else None


def describe_space(entry: Any) -> str:
    """``Box shape (25,) dtype float32`` for a stored space (its readable copy)."""
    if not isinstance(entry, dict):
        return f"{type(entry).__name__} (not a space)"
    kind = str(entry.get(":type:", "?")).removeprefix("<class '").removesuffix("'>")
    shape = entry.get("_shape")
    shape_text = str(tuple(shape)) if isinstance(shape, list) else str(shape)
    return f"{kind.rsplit('.', 1)[-1]} shape {shape_text} dtype {entry.get('dtype')}"


def stored_space(
    entry: Any, expected: spaces.Space[Any], which: str, where: str
) -> spaces.Space[Any]:
    """The scenario's Box ``expected`` if the stored space (``which``: ``observation`` or
    ``action``) has its type, shape and dtype; for the actions, a Box with the stored bounds where
    they differ. A ValueError (naming ``where``) if not; an UnsafeModelFileError if the action
    bounds are stored only in the pickle."""
    box = isinstance(entry, dict) and entry.get(":type:") in (
        "<class 'gymnasium.spaces.box.Box'>",
        "<class 'gym.spaces.box.Box'>",
    )
    assert isinstance(expected, spaces.Box)
    if (
        not box
        or entry.get("_shape") != list(expected.shape)
        or entry.get("dtype") != str(expected.dtype)
    ):
        raise ValueError(
            f"{where}: the model's {which} space is {describe_space(entry)}; the scenario's is "
            f"Box shape {expected.shape} dtype {expected.dtype}"
        )
    if which == "observation":  # an MLP's prediction does not depend on the bounds
        return expected
    size = int(np.prod(expected.shape))
    low, high = (_parse_vector(entry.get(k), size) for k in ("low", "high"))
    if low is None or high is None:
        raise UnsafeModelFileError("the action bounds are stored only in the pickle")
    if np.allclose(low, expected.low, rtol=1e-6) and np.allclose(high, expected.high, rtol=1e-6):
        return expected
    dtype: Any = expected.dtype  # gymnasium 1.2 and 1.4 type Box.dtype differently
    return spaces.Box(low.astype(dtype), high.astype(dtype), dtype=dtype)


def safe_custom_objects(
    algo: type[BaseAlgorithm],
    data: dict[str, Any],
    observation_space: spaces.Space[Any],
    action_space: spaces.Space[Any],
    where: str,
) -> dict[str, Any]:
    """A value built here for every serialized entry of ``data``, for ``load(custom_objects=)``.

    Raises
    ------
    UnsafeModelFileError
        For an entry SB3 never saves, or one only unpickling could rebuild (naming it and the
        opt-in).
    ValueError
        If the stored spaces do not fit the scenario's, or the policy is not ``algo``'s.
    """
    if never := sorted(NEVER_SAVED & set(data)):
        raise UnsafeModelFileError(
            f"{where}: its entry {never[0]!r} is one SB3 never saves (a crafted file: "
            f"``load`` would use it, e.g. an env id that gym.make imports)"
        )
    objects: dict[str, Any] = {}
    for key in serialized_keys(data):
        entry = data[key]
        try:
            objects[key] = _rebuild(algo, key, entry, data, observation_space, action_space, where)
        except UnsafeModelFileError as exc:
            raise UnsafeModelFileError(
                f"{where}: " + pickle_refusal(f"its entry {key!r} ({exc})")
            ) from exc
    assert set(objects) == set(serialized_keys(data))  # every pickle is replaced
    return objects


def _rebuild(
    algo: type[BaseAlgorithm],
    key: str,
    entry: dict[str, Any],
    data: dict[str, Any],
    observation_space: spaces.Space[Any],
    action_space: spaces.Space[Any],
    where: str,
) -> Any:
    """The safe value of one serialized entry (see :func:`safe_custom_objects`)."""
    if key == "observation_space":
        return stored_space(entry, observation_space, "observation", where)
    if key == "action_space":
        return stored_space(entry, action_space, "action", where)
    if key == "policy_class":
        known = [*algo.policy_aliases.values(), *POLICIES.values()]
        aliases = {f"{c.__module__}.{c.__qualname__}": c for c in known}
        names = class_names(entry)
        for name in names:
            if name in aliases:
                return aliases[name]
        if not names:
            raise UnsafeModelFileError("no class name stored beside it")
        raise ValueError(f"{where}: policy class {names[0]} is not one of {algo.__name__}'s")
    if key in ("rollout_buffer_class", "replay_buffer_class"):
        for name in class_names(entry):
            if name in BUFFER_CLASSES:
                return BUFFER_CLASSES[name]
        raise UnsafeModelFileError(f"{(class_names(entry) or ['a class'])[0]} is not an SB3 buffer")
    if key == "policy_kwargs":
        if entry.get(":type:") != "<class 'dict'>":
            raise UnsafeModelFileError(f"type {entry.get(':type:')}")
        return _policy_kwargs(entry)
    if key in TRAINING_STATE:
        return None
    if key in ("ep_info_buffer", "ep_success_buffer"):
        window = data.get("_stats_window_size", 100)
        return deque(maxlen=window if isinstance(window, int) and window > 0 else 100)
    if key == "train_freq":
        freq = train_freq(entry)
        if freq is None:
            raise UnsafeModelFileError("not a plain TrainFreq")
        return freq
    if entry.get(":type:") in SCHEDULE_TYPES:
        rebuilt = schedule(entry)
        if rebuilt is None:
            kind = entry.get(":type:")
            raise UnsafeModelFileError(f"a schedule whose value is not stored ({kind})")
        return rebuilt
    raise UnsafeModelFileError(f"type {entry.get(':type:')}, not one dg-env rebuilds")


def load_sb3(
    algo: type[BaseAlgorithm],
    path: Path,
    observation_space: spaces.Space[Any],
    action_space: spaces.Space[Any],
    *,
    allow_pickle: bool = False,
    **kwargs: Any,
) -> BaseAlgorithm:
    """``algo.load`` of the zip at ``path`` with :func:`safe_custom_objects`'s values (a given
    ``custom_objects`` overrides them; ``kwargs`` go to ``load``); ``allow_pickle=True``: SB3's own
    load, which runs the file's pickles.

    Raises
    ------
    ValueError
        For an unreadable zip, spaces that do not fit, or a load that fails.
    UnsafeModelFileError
        For an entry only unpickling could rebuild.
    """
    raw, data = read_zip(path)
    custom = kwargs.pop("custom_objects", None) or {}
    if not allow_pickle:
        custom = {
            **safe_custom_objects(algo, data, observation_space, action_space, str(path)),
            **custom,
        }
    return algo.load(io.BytesIO(raw), custom_objects=custom, **kwargs)
