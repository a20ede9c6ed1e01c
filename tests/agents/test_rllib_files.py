"""RLlib checkpoints run no code without consent: a crafted checkpoint (pickles that write a
marker when loaded) is refused without the opt-in and runs only with it; the readable copy of
the policy (``dg_env_policy.json`` and its ``.npz``) acts as its layers say, and a fuzz of
tampered copies, generated from a seed, ends each in an error naming the file."""

from __future__ import annotations

import importlib.util
import io
import json
import pickle
import random
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from policy_tampering import Tamper, contents, edit_weights, generic_tamperings

from dg_env.agents import agent_factory, make_agent
from dg_env.agents.model_files import UnsafeModelFileError
from dg_env.agents.rllib_agent import (
    MODULE_PATH,
    POLICY_NET,
    POLICY_NET_FORMAT,
    POLICY_WEIGHTS,
    RLlibAgent,
)
from dg_env.files.strict_json import content_digest


class _Marker:
    """Unpickled, writes its marker file: what a crafted checkpoint's code could do."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple[Any, ...]:
        return (exec, (f"open({str(self.marker)!r}, 'w').close()",))


def _crafted_checkpoint(folder: Path, marker: Path) -> Path:
    module = folder.joinpath(*MODULE_PATH)
    module.mkdir(parents=True)
    for name in ("class_and_ctor_args.pkl", "module_state.pkl", "metadata.json"):
        content = pickle.dumps(_Marker(marker)) if name.endswith(".pkl") else b"{}"
        (module / name).write_bytes(content)
    return folder


def test_a_crafted_checkpoint_runs_nothing_without_the_opt_in(tmp_path: Path) -> None:
    marker = tmp_path / "marker"
    checkpoint = _crafted_checkpoint(tmp_path / "checkpoint", marker)
    for name in (f"rllib:{checkpoint}", f"rllib:{checkpoint.joinpath(*MODULE_PATH)}"):
        with pytest.raises(UnsafeModelFileError, match=r"is a pickle.*allow_pickle=True"):
            make_agent(name, "nominal")
        with pytest.raises(UnsafeModelFileError):
            agent_factory(allow_pickle=False)(name, "nominal")
    assert not marker.exists()


@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="needs Ray (sweep extra)")
def test_the_opt_in_does_run_the_checkpoints_code(tmp_path: Path) -> None:
    # the other side of the refusal: with allow_pickle=True RLlib unpickles the file
    marker = tmp_path / "marker"
    checkpoint = _crafted_checkpoint(tmp_path / "checkpoint", marker)
    with pytest.raises(Exception):  # noqa: B017 (RLlib then fails on the bad module)
        agent_factory(allow_pickle=True)(f"rllib:{checkpoint}", "nominal")
    assert marker.exists()


def _policy(folder: Path, rng: np.random.Generator, width: int = 25) -> list[np.ndarray]:
    # a readable policy as train/rllib_ppo.py writes one: 25 → 8 → tanh → 6
    folder.mkdir(parents=True, exist_ok=True)
    w0, b0 = rng.normal(size=(8, width)), rng.normal(size=8)
    w1, b1 = rng.normal(size=(6, 8)), rng.normal(size=6)
    buffer = io.BytesIO()
    np.savez(buffer, w0=w0, b0=b0, w1=w1, b1=b1)
    (folder / POLICY_WEIGHTS).write_bytes(buffer.getvalue())
    doc = {
        "format": POLICY_NET_FORMAT,
        "observation_dim": width,
        "action_dim": 3,
        "layers": [{"linear": 0}, {"activation": "tanh"}, {"linear": 1}],
        "weights": {"file": POLICY_WEIGHTS, "sha256": content_digest(buffer.getvalue())},
    }
    (folder / POLICY_NET).write_text(json.dumps(doc))
    return [w0, b0, w1, b1]


def test_the_readable_policy_acts_as_its_layers_say(tmp_path: Path) -> None:
    w0, b0, w1, b1 = _policy(tmp_path / "ckpt", np.random.default_rng(0))
    agent = make_agent(f"rllib:{tmp_path / 'ckpt'}", "nominal")
    obs = np.random.default_rng(1).normal(size=(4, 25))
    mean = (np.tanh(obs @ w0.T + b0) @ w1.T + b1)[:, :3]
    action, _ = agent.predict(obs.astype(np.float32))
    assert np.allclose(action, np.clip(mean, -1, 1), atol=1e-6)


def _tamperings(rng: random.Random) -> list[Tamper]:
    # the generic ones (tests/policy_tampering.py) and those of this policy's own shapes
    w = np.ones((8, 25))
    return [
        *generic_tamperings(rng),
        edit_weights(lambda a: a.update(w0=w, b0=np.ones(8)), reseal=False),
        edit_weights(lambda a: a.update(b1=np.ones(6) * np.nan)),
        edit_weights(lambda a: a.update(w1=np.ones((5, 8)), b1=np.ones(5))),
        edit_weights(lambda a: a.update(b0=np.ones(7))),
        edit_weights(lambda a: a.update(w1=np.array([None] * 48).reshape(6, 8))),
    ]


N_TAMPERINGS = 25


@pytest.mark.parametrize("index", range(N_TAMPERINGS))
def test_a_tampered_readable_policy_is_refused_naming_the_file(tmp_path: Path, index: int) -> None:
    rng = random.Random(20261225 + index)
    folder = tmp_path / "ckpt"
    _policy(folder, np.random.default_rng(index))
    before = contents(folder)
    _tamperings(rng)[index](folder)
    assert contents(folder) != before, f"tampering {index} changed nothing"
    with pytest.raises(ValueError) as err:
        agent = RLlibAgent(folder)
        pytest.fail(f"case {index}: loaded {agent.name}")
    assert str(folder) in str(err.value), err.value


def test_every_tampering_is_a_case() -> None:
    assert len(_tamperings(random.Random(0))) == N_TAMPERINGS
