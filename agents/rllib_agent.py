"""A policy trained with RLlib (``train/rllib_ppo.py``) as an agent, acting with the mean of its
diagonal Gaussian (the first half of ``action_dist_inputs``; RLlib trains here on the raw
observation, so the module alone is the policy), clipped to [−1, 1] by
:meth:`RLlibAgent.predict` as RLlib clips an action to the space.

An RLlib checkpoint is pickles (``class_and_ctor_args.pkl``, ``module_state.pkl``): loading one
runs its code. So ``train/rllib_ppo.py`` also writes the policy network in a form that runs no
code (:data:`POLICY_NET`: its layers in order as JSON, the weights in an ``.npz`` read with
``allow_pickle=False``, bound by their SHA-256), and :class:`RLlibAgent` reads that, without Ray
or torch. A checkpoint without it is read only with ``allow_pickle=True`` (RLlib's own
``RLModule.from_checkpoint``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from dg_env.agents.base import Agent, Array
from dg_env.agents.model_files import UnsafeModelFileError, is_number, pickle_refusal
from dg_env.files.strict_json import content_digest, read_json_object
from dg_env.task.spaces import ACTION_DIM, OBS_DIM, OBS_DIM_V1

POLICY_NET = "dg_env_policy.json"
"""The readable description of the policy network, in the checkpoint folder (module docstring):
``{"format", "observation_dim", "action_dim", "layers": [{"linear": i} | {"activation":
name}], "weights": {"file", "sha256"}}``."""
POLICY_NET_FORMAT = "dg-env/rllib-policy/v1"
POLICY_WEIGHTS = "dg_env_policy.npz"
"""The weights of :data:`POLICY_NET`'s linear layers: ``w<i>`` (out, in) and ``b<i>`` (out,)."""
ACTIVATIONS = {
    "tanh": np.tanh,
    "relu": lambda x: np.maximum(x, 0.0),
    "silu": lambda x: x / (1.0 + np.exp(-x)),
    "elu": lambda x: np.where(x > 0, x, np.expm1(np.minimum(x, 0.0))),
}
"""The activations a policy network may use (RLlib's names, lower case)."""
RLLIB_OPT_IN = "allow_pickle=True (eval/evaluate.py --allow-pickle)"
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


def _check_width(width: int, where: str) -> int:
    if width not in (OBS_DIM, OBS_DIM_V1):
        raise ValueError(
            f"{where}: the policy observes {width} entries, not {OBS_DIM} (v0) or {OBS_DIM_V1} (v1)"
        )
    return width


def read_policy_net(folder: Path) -> tuple[int, list[tuple[str, Any]]]:
    """The observation width and the layers (``("linear", (W, b))`` or ``("activation", f)``)
    of :data:`POLICY_NET` in ``folder``; a ValueError naming the file and the field for anything
    malformed: the format, a width, an unknown activation, weights that are not the recorded
    ones (their SHA-256) or whose shapes do not chain from the observation to 2 × 3 outputs."""
    path = folder / POLICY_NET
    doc = read_json_object(path, "policy description")
    if doc.get("format") != POLICY_NET_FORMAT:
        raise ValueError(f"{path}: format must be {POLICY_NET_FORMAT!r}, got {doc.get('format')!r}")
    if set(doc) != {"format", "observation_dim", "action_dim", "layers", "weights"}:
        raise ValueError(f"{path}: expected format, observation_dim, action_dim, layers, weights")
    width = doc["observation_dim"]
    if not is_number(width) or int(width) != width:
        raise ValueError(f"{path}: observation_dim must be an integer, got {width!r}")
    _check_width(int(width), str(path))
    if doc["action_dim"] != ACTION_DIM:
        raise ValueError(f"{path}: action_dim must be {ACTION_DIM}, got {doc['action_dim']!r}")
    weights = doc["weights"]
    if not isinstance(weights, dict) or set(weights) != {"file", "sha256"}:
        raise ValueError(f"{path}: weights must hold file and sha256")
    npz = folder / str(weights["file"])
    if Path(str(weights["file"])).name != weights["file"] or not npz.is_file():
        raise ValueError(f"{path}: weights.file {weights['file']!r} is not a file beside it")
    if content_digest(npz.read_bytes()) != weights["sha256"]:
        raise ValueError(f"{npz}: not the weights {path} recorded (edited or swapped)")
    try:
        with np.load(npz, allow_pickle=False) as arrays:
            tensors = {k: np.asarray(arrays[k], dtype=np.float64) for k in arrays.files}
    except (OSError, ValueError) as exc:
        raise ValueError(f"{npz}: not readable weights ({exc})") from exc
    if not isinstance(doc["layers"], list) or not doc["layers"]:
        raise ValueError(f"{path}: layers must be a non-empty list")
    layers: list[tuple[str, Any]] = []
    size = int(width)
    for i, layer in enumerate(doc["layers"]):
        where = f"{path}: layers[{i}]"
        if isinstance(layer, dict) and set(layer) == {"activation"}:
            if layer["activation"] not in ACTIVATIONS:
                raise ValueError(f"{where}: activation must be one of {sorted(ACTIVATIONS)}")
            layers.append(("activation", ACTIVATIONS[layer["activation"]]))
            continue
        if not (isinstance(layer, dict) and set(layer) == {"linear"}):
            raise ValueError(f'{where}: expected {{"linear": i}} or {{"activation": name}}')
        w, b = tensors.get(f"w{layer['linear']}"), tensors.get(f"b{layer['linear']}")
        if w is None or b is None or w.ndim != 2 or w.shape[1] != size or b.shape != w.shape[:1]:
            raise ValueError(
                f"{where}: weights w/b {layer['linear']} missing or not ({{out}}, {size})"
            )
        if not (np.isfinite(w).all() and np.isfinite(b).all()):
            raise ValueError(f"{where}: weights must be finite")
        layers.append(("linear", (w, b)))
        size = w.shape[0]
    if size != 2 * ACTION_DIM:
        raise ValueError(f"{path}: the network ends in {size} outputs, not {2 * ACTION_DIM}")
    return int(width), layers


class RLlibAgent(Agent):
    """The deterministic policy of an RLlib checkpoint.

    Parameters
    ----------
    path : str or Path
        The algorithm checkpoint (``algo.save(path)``) or its RLModule folder.
    allow_pickle : bool
        Where the checkpoint has no :data:`POLICY_NET`, load its pickled module with RLlib
        (runs the checkpoint's code: only for checkpoints you trust; needs Ray and torch).

    Raises
    ------
    FileNotFoundError
        If the folder holds neither a policy description nor a saved module
        (:func:`module_folder`).
    UnsafeModelFileError
        Without ``allow_pickle``, for a checkpoint without :data:`POLICY_NET`.
    ValueError
        If the policy does not observe 25 (v0) or 28 (v1) entries, or its description or
        weights are malformed (:func:`read_policy_net`).
    """

    name = "rllib"

    def __init__(self, path: str | Path, allow_pickle: bool = False) -> None:
        path = Path(path)
        self.layers: list[tuple[str, Any]] | None = None
        self.module: Any = None
        if (path / POLICY_NET).is_file():
            self.observation_dim, self.layers = read_policy_net(path)
            self.path = path
            return
        self.path = module_folder(path)
        if not allow_pickle:
            raise UnsafeModelFileError(
                pickle_refusal(
                    f"{path} (an RLlib checkpoint without {POLICY_NET}: its module is pickled, "
                    "class_and_ctor_args.pkl and module_state.pkl)",
                    RLLIB_OPT_IN,
                )
            )
        from ray.rllib.core.rl_module.rl_module import RLModule

        self.module = RLModule.from_checkpoint(str(self.path.resolve()))  # absolute: a URI
        space = self.module.observation_space
        width = int(np.prod(space.shape)) if space is not None and space.shape else 0
        self.observation_dim = _check_width(width, str(path))

    def act(self, obs: Array) -> Array:
        """The Gaussian's mean for each observation row."""
        if self.layers is not None:
            x = np.asarray(obs, dtype=np.float64)
            for kind, op in self.layers:
                x = x @ op[0].T + op[1] if kind == "linear" else op(x)
            return x[:, :ACTION_DIM]
        import torch

        with torch.no_grad():
            out = self.module.forward_inference({"obs": torch.as_tensor(obs, dtype=torch.float32)})
        inputs = out["action_dist_inputs"].cpu().numpy().astype(np.float64)
        return inputs[:, :ACTION_DIM]
