"""Model files read without running code from them.

**SB3 zips.** Stable-Baselines3 stores a model's hyperparameters as the zip's ``data`` JSON;
every entry JSON cannot hold (the policy class, the spaces, the schedules, ``policy_kwargs``
with a torch class in it, …) is a base64 *cloudpickle* marked ``:serialized:``, which
``BaseAlgorithm.load`` unpickles, so a crafted zip runs its code when loaded. The weights
(``*.pth``) are read with ``torch.load(..., weights_only=True)``, which runs none.
:func:`load_sb3` reads the JSON itself and hands ``load`` a safe value for *every* serialized
entry through ``custom_objects`` (so ``cloudpickle.loads`` is never reached): the policy class
is looked up among the algorithm's ``policy_aliases``, the spaces are the scenario's (after
the stored shape, dtype and action bounds are checked), the schedules are rebuilt from the
numbers SB3 writes beside the pickle (``ConstantSchedule(val=0.0003)``), ``policy_kwargs``
from its readable entries (torch classes by their qualified name, from a whitelist), and
training-only state (``_last_obs``, the episode-info deques) is dropped. The few pickles with
no readable copy (a class reference, ``TrainFreq``) are *read* as pickle opcodes
(:mod:`pickletools`, which parses and never imports or calls). An entry it cannot rebuild is
an :class:`UnsafeModelFileError` error naming it; ``allow_pickle=True`` loads the zip SB3's way.

**Normalization statistics** are JSON (:data:`STATS_FORMAT`): ``obs_rms`` and ``ret_rms``
(mean, var, count), ``clip_obs``, ``clip_reward``, ``gamma``, ``epsilon``, ``norm_obs``,
``norm_reward`` — VecNormalize's own pickle runs code when loaded.

Pickle-based model files are code: only load them (``allow_pickle=True``) when you trust them.
"""

from __future__ import annotations

import base64
import contextlib
import io
import json
import math
import pickletools
import re
import zipfile
import zlib
from collections import deque
from pathlib import Path
from typing import Any, TypeGuard

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common import buffers, torch_layers
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.type_aliases import TrainFreq, TrainFrequencyUnit
from stable_baselines3.common.utils import ConstantSchedule, FloatSchedule, LinearSchedule
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from dg_env.agents import features
from dg_env.agents.policies import POLICIES

PICKLE_RISK = "model files from others are code: only for files you trust"
"""What every opt-in to pickle-based model files says."""
STATS_FORMAT = "dg-env/vecnormalize/v1"
"""The ``format`` of a statistics JSON (:func:`vecnormalize_state`)."""
SERIALIZED = ":serialized:"
"""SB3's marker of a cloudpickled entry of a zip's ``data`` JSON."""


class UnsafeModelFileError(ValueError):
    """A model file (or an entry of one) that only unpickling could read; the message names
    it and the opt-in."""


OPT_IN = "allow_pickle=True (eval/evaluate.py --allow-pickle, train/*.py --allow-pickle)"
"""How to opt in to pickle-based model files, from the API and the scripts."""


def pickle_refusal(what: str, opt_in: str = OPT_IN) -> str:
    """The message refusing ``what`` (a file or an entry) without the opt-in."""
    return (
        f"{what} is a pickle, which runs code when loaded; load it with {opt_in} only if "
        f"you trust it: {PICKLE_RISK}"
    )


# --------------------------------------------------------------------------- the zip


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


def serialized_keys(data: dict[str, Any]) -> list[str]:
    """The entries of ``data`` that SB3 would unpickle."""
    return [k for k, v in data.items() if isinstance(v, dict) and SERIALIZED in v]


def _pickle_ops(entry: dict[str, Any]) -> list[tuple[str, Any]]:
    """The opcodes of a serialized entry's pickle, parsed (never executed)."""
    try:
        raw = base64.b64decode(str(entry[SERIALIZED]).encode(), validate=True)
        return [(op.name, arg) for op, arg, _ in pickletools.genops(raw)]
    except Exception as exc:  # base64 or opcode errors: parsing only, nothing runs
        raise ValueError(f"malformed pickle ({exc})") from exc


_STRING_OPS = {"SHORT_BINUNICODE", "BINUNICODE", "UNICODE", "BINUNICODE8"}
_INT_OPS = {"BININT", "BININT1", "BININT2", "LONG1", "INT"}
_FRAMING = {"PROTO", "FRAME", "MEMOIZE", "PUT", "BINPUT", "LONG_BINPUT", "STOP"}


def class_reference(entry: dict[str, Any]) -> tuple[str, str] | None:
    """``(module, name)`` if the entry's pickle is a bare class reference (how cloudpickle
    stores an importable class), else None."""
    ops = [(name, arg) for name, arg in _pickle_ops(entry) if name not in _FRAMING]
    if len(ops) == 3 and ops[2][0] == "STACK_GLOBAL" and all(n in _STRING_OPS for n, _ in ops[:2]):
        return str(ops[0][1]), str(ops[1][1])
    if len(ops) == 1 and ops[0][0] == "GLOBAL":  # protocol < 4: "module name"
        module, _, name = str(ops[0][1]).partition(" ")
        return module, name
    return None


_METHOD_REPR = re.compile(r"<function ([A-Za-z_]\w*)\.\w+ at 0x[0-9a-f]+>")


def class_names(entry: dict[str, Any]) -> list[str]:
    """The qualified names a stored class may have, most trusted first: the reference its
    pickle holds, then the readable copy's (``__module__`` and the class named by its
    methods' reprs, ``<function ActorCriticPolicy.__init__ at 0x…>``)."""
    names = []
    with contextlib.suppress(ValueError):  # a malformed pickle: the readable copy only
        if (ref := class_reference(entry)) is not None:
            names.append(".".join(ref))
    module = entry.get("__module__")
    owners = {
        m.group(1)
        for v in entry.values()
        if isinstance(v, str) and (m := _METHOD_REPR.fullmatch(v))
    }
    if isinstance(module, str) and len(owners) == 1:
        names.append(f"{module}.{owners.pop()}")
    return names


def _train_freq(entry: dict[str, Any]) -> TrainFreq | None:
    """A ``TrainFreq(frequency, unit)`` read from the opcodes of its pickle, or None if the
    pickle holds anything else (its references must be exactly TrainFreq's two classes)."""
    strings: list[str] = []
    ints: list[int] = []
    try:
        ops = _pickle_ops(entry)
    except ValueError:
        return None
    for name, arg in ops:
        if name in _STRING_OPS:
            strings.append(str(arg))
        elif name in _INT_OPS:
            ints.append(int(arg))
        elif name not in _FRAMING | {
            "STACK_GLOBAL",
            "BINGET",
            "LONG_BINGET",
            "GET",
            "TUPLE1",
            "TUPLE2",
            "REDUCE",
            "NEWOBJ",
        }:
            return None
    module = "stable_baselines3.common.type_aliases"
    units = {u.value: u for u in TrainFrequencyUnit}
    if (
        len(ints) == 1
        and len(strings) == 4
        and strings[0] == module
        and strings[1:3] == ["TrainFreq", "TrainFrequencyUnit"]
        and strings[3] in units
    ):
        return TrainFreq(ints[0], units[strings[3]])
    return None


_NUMBER = r"[-+]?(?:\d+\.?\d*(?:[eE][-+]?\d+)?|\.\d+(?:[eE][-+]?\d+)?|inf|nan)"
_CONSTANT_RE = re.compile(rf"ConstantSchedule\(val=({_NUMBER})\)")
_LINEAR_RE = re.compile(
    rf"LinearSchedule\(start=({_NUMBER}), end=({_NUMBER}), end_fraction=({_NUMBER})\)"
)
_SCHEDULE_TYPES = {
    "<class 'stable_baselines3.common.utils.FloatSchedule'>",
    "<class 'stable_baselines3.common.utils.ConstantSchedule'>",
    "<class 'stable_baselines3.common.utils.LinearSchedule'>",
}


def _schedule_from_repr(text: str) -> ConstantSchedule | LinearSchedule | None:
    if m := _CONSTANT_RE.fullmatch(text.strip()):
        return ConstantSchedule(float(m.group(1)))
    if m := _LINEAR_RE.fullmatch(text.strip()):
        return LinearSchedule(*(float(g) for g in m.groups()))
    return None


def _schedule(entry: dict[str, Any]) -> FloatSchedule | None:
    """A schedule rebuilt from the numbers SB3 stores beside its pickle."""
    kind = entry.get(":type:")
    inner: ConstantSchedule | LinearSchedule | None = None
    if kind == "<class 'stable_baselines3.common.utils.FloatSchedule'>":
        inner = _schedule_from_repr(str(entry.get("value_schedule", "")))
    elif kind == "<class 'stable_baselines3.common.utils.ConstantSchedule'>":
        if _is_number(entry.get("val")):
            inner = ConstantSchedule(float(entry["val"]))
    elif kind == "<class 'stable_baselines3.common.utils.LinearSchedule'>":
        values = [entry.get(k) for k in ("start", "end", "end_fraction")]
        if all(_is_number(v) for v in values):
            inner = LinearSchedule(*(float(v) for v in values))  # type: ignore[arg-type]
    return None if inner is None else FloatSchedule(inner)


def _is_number(value: Any) -> TypeGuard[int | float]:
    return isinstance(value, int | float) and not isinstance(value, bool)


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
    """The scenario's space ``expected`` if the stored one has its type, shape and dtype (and,
    for the actions, its bounds: else a Box with the stored bounds)."""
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
        For an entry only unpickling could rebuild (naming it and the opt-in).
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
        freq = _train_freq(entry)
        if freq is None:
            raise UnsafeModelFileError("not a plain TrainFreq")
        return freq
    if entry.get(":type:") in _SCHEDULE_TYPES:
        schedule = _schedule(entry)
        if schedule is None:
            kind = entry.get(":type:")
            raise UnsafeModelFileError(f"a schedule whose value is not stored ({kind})")
        return schedule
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
    """``algo.load`` of the zip at ``path`` without unpickling anything from it (see the
    module's docstring); ``allow_pickle=True``: SB3's own load (runs the file's pickles).

    ``kwargs`` go to ``algo.load`` (``env``, ``device``, …).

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


# --------------------------------------------------------------------------- statistics


def _rms_state(rms: RunningMeanStd) -> dict[str, Any]:
    return {
        "mean": np.asarray(rms.mean, dtype=np.float64).tolist(),
        "var": np.asarray(rms.var, dtype=np.float64).tolist(),
        "count": float(rms.count),
    }


def vecnormalize_state(vecnorm: VecNormalize) -> dict[str, Any]:
    """VecNormalize's statistics and settings as JSON-able values (floats exact: JSON writes
    a float's shortest round-tripping form).

    Raises
    ------
    ValueError
        For per-key (Dict-space) statistics.
    """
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


def _check_rms(doc: dict[str, Any], key: str, shape: tuple[int, ...] | None, where: str) -> None:
    rms = doc.get(key)
    if not isinstance(rms, dict) or not {"mean", "var", "count"} <= set(rms):
        raise ValueError(f"{where}: {key} must hold mean, var and count")
    mean, var = np.asarray(rms["mean"], dtype=float), np.asarray(rms["var"], dtype=float)
    if mean.shape != var.shape or (shape is not None and mean.shape != shape):
        raise ValueError(
            f"{where}: {key} mean and var have shapes {mean.shape}, {var.shape}"
            + (f"; expected {shape}" if shape is not None else "")
        )
    if not (np.all(np.isfinite(mean)) and np.all(np.isfinite(var)) and np.all(var >= 0)):
        raise ValueError(f"{where}: {key} must be finite with var >= 0")
    if not _is_number(rms["count"]) or not math.isfinite(rms["count"]) or rms["count"] <= 0:
        raise ValueError(f"{where}: {key}.count must be a positive number")


def read_vecnormalize_json(path: Path, obs_shape: tuple[int, ...] | None = None) -> dict[str, Any]:
    """A statistics file, checked (``obs_shape``: the shape ``obs_rms`` must have).

    Raises
    ------
    ValueError
        Naming the file and what is wrong (unreadable, truncated, a missing or bad field).
    """
    try:
        doc = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not a readable statistics file ({exc})") from exc
    if not isinstance(doc, dict) or doc.get("format") != STATS_FORMAT:
        raise ValueError(f"{path}: not a statistics file (format must be {STATS_FORMAT!r})")
    _check_rms(doc, "obs_rms", obs_shape, str(path))
    _check_rms(doc, "ret_rms", (), str(path))
    for key in ("clip_obs", "clip_reward", "gamma", "epsilon"):
        value = doc.get(key)
        if not _is_number(value) or not math.isfinite(value) or value < 0:
            raise ValueError(f"{path}: {key} must be a finite number >= 0, got {value!r}")
    for key in ("norm_obs", "norm_reward"):
        if not isinstance(doc.get(key), bool):
            raise ValueError(f"{path}: {key} must be true or false, got {doc.get(key)!r}")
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
