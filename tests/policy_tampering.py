"""Tamperings of a readable RLlib policy (``dg_env_policy.json`` and its ``.npz``, as
``train/rllib_ppo.py`` writes them beside a checkpoint) that fit a policy of any shape: shared by
the fuzz of synthetic policies (``tests/agents/test_rllib_files.py``) and the trained
checkpoint's (``tests/distributed/test_distributed.py``). Each one edits the folder in place;
loading it must then fail with an error that names the folder."""

from __future__ import annotations

import io
import json
import random
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from dg_env.agents.rllib_agent import POLICY_NET, POLICY_WEIGHTS
from dg_env.files.strict_json import content_digest

Tamper = Callable[[Path], None]


def edit_doc(edit: Callable[[dict[str, Any]], None]) -> Tamper:
    """The description's JSON, edited."""

    def tamper(folder: Path) -> None:
        doc = json.loads((folder / POLICY_NET).read_text())
        edit(doc)
        (folder / POLICY_NET).write_text(json.dumps(doc))

    return tamper


def write_weights(arrays: dict[str, Any], folder: Path, reseal: bool) -> None:
    """``arrays`` as the weights file; ``reseal``: its digest updated in the description, so that
    only the checks of the weights themselves remain."""
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    (folder / POLICY_WEIGHTS).write_bytes(buffer.getvalue())
    if reseal:
        doc = json.loads((folder / POLICY_NET).read_text())
        doc["weights"]["sha256"] = content_digest(buffer.getvalue())
        (folder / POLICY_NET).write_text(json.dumps(doc))


def edit_weights(edit: Callable[[dict[str, np.ndarray]], None], reseal: bool = True) -> Tamper:
    """The weights, edited (``edit`` changes the dict of arrays in place)."""

    def tamper(folder: Path) -> None:
        with np.load(folder / POLICY_WEIGHTS, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        edit(arrays)
        write_weights(arrays, folder, reseal)

    return tamper


def edit_text(edit: Callable[[str], str]) -> Tamper:
    """The description's text, edited (invalid JSON, duplicate keys)."""

    def tamper(folder: Path) -> None:
        path = folder / POLICY_NET
        path.write_text(edit(path.read_text()))

    return tamper


def _first(arrays: dict[str, np.ndarray]) -> str:
    return sorted(arrays)[0]


def _nan(arrays: dict[str, np.ndarray]) -> None:
    a = arrays[_first(arrays)].astype(float)
    a.flat[0] = np.nan
    arrays[_first(arrays)] = a


def _transpose(arrays: dict[str, np.ndarray]) -> None:
    name = next(k for k in sorted(arrays) if arrays[k].ndim == 2)
    arrays[name] = arrays[name].T.copy()


def _drop(arrays: dict[str, np.ndarray]) -> None:
    del arrays[sorted(arrays)[-1]]


def _perturb(arrays: dict[str, np.ndarray]) -> None:
    arrays[_first(arrays)] = arrays[_first(arrays)] * 1.0001


def generic_tamperings(rng: random.Random) -> list[Tamper]:
    """Tamperings that fit any readable policy (module docstring)."""
    return [
        edit_doc(lambda d: d.update(format="dg-env/rllib-policy/v0")),
        edit_doc(lambda d: d.update(observation_dim=d["observation_dim"] - 1)),
        edit_doc(lambda d: d.update(observation_dim=25.5)),
        edit_doc(lambda d: d.update(action_dim=4)),
        edit_doc(lambda d: d.update(extra=1)),
        edit_doc(lambda d: d["layers"].append({"activation": "softmax"})),
        edit_doc(lambda d: d["layers"].insert(1, {"linear": 0})),
        edit_doc(lambda d: d["layers"].__setitem__(0, {"conv": 0})),
        edit_doc(lambda d: d.update(layers=[])),
        edit_doc(lambda d: d["weights"].update(file="../weights.npz")),
        edit_doc(lambda d: d["weights"].update(sha256="0" * 64)),
        edit_doc(lambda d: d.update(weights=POLICY_WEIGHTS)),
        edit_weights(_perturb, reseal=False),
        edit_weights(_nan),
        edit_weights(_transpose),
        edit_weights(_drop),
        edit_text(lambda t: t.replace('"format"', '"format": "x", "format"', 1)),
        edit_text(lambda t: t[: rng.randrange(len(t) - 1)]),
        edit_text(lambda t: re.sub(r'"observation_dim":\s*\d+', '"observation_dim": NaN', t)),
        lambda folder: (folder / POLICY_WEIGHTS).unlink(),
    ]


def contents(folder: Path) -> dict[str, bytes]:
    """Every file of ``folder`` (a tampering must change one)."""
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}
