"""Model files run no code by default, and run folders stay valid: ``dg_env.agents.model_files``,
``dg_env.training.files``.

A crafted ``model.zip`` (one pickled entry of its ``data`` JSON replaced by a pickle whose
unpickling writes a marker file) and a crafted statistics ``.pkl`` write no marker on any
default path (``make_agent("sb3:…")``, ``eval/evaluate.py``'s ``main``, ``train/ppo.py
--resume``), while ``cloudpickle.loads``/``pickle.loads``/``pickle.load`` raise if called; with
the opt-in the marker *is* written (the crafted files are live, so the tests can fail).
Then the files: atomic writes, the run folder's lock, race-free run-folder creation.

Order as in STYLE.md: exact (the loader's fidelity, the statistics' round trip) → API (crafted
files, errors, atomic writes, the lock, folder creation) → smoke (the scripts, in this process).
"""

from __future__ import annotations

import base64
import contextlib
import importlib.util
import json
import os
import pickle
import runpy
import shutil
import socket
import sys
import threading
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cloudpickle
import numpy as np
import pytest
import torch
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.vec_env import VecNormalize

from dg_env.agents import make_agent
from dg_env.agents.model_files import UnsafeModelFileError
from dg_env.agents.sb3_agent import SB3Agent
from dg_env.agents.sb3_zip import load_sb3
from dg_env.agents.serialized_entries import serialized_keys
from dg_env.agents.vecnormalize_stats import (
    ObsNormalizer,
    read_vecnormalize_json,
    vecnormalize_from_state,
    vecnormalize_json,
)
from dg_env.envs.single import action_space, observation_space
from dg_env.files.atomic import atomic_write_many, atomic_write_text
from dg_env.scenarios import load_scenario
from dg_env.training import TrainingError, make_vec_env
from dg_env.training.files import RunLock
from dg_env.training.run_folder import new_run_dir

ROOT = Path(__file__).resolve().parents[2]
torch.set_num_threads(1)
NOMINAL = "nominal"
FAST = [
    "--n-envs",
    "4",
    "--eval-freq",
    "100000",
    "--eval-episodes",
    "2",
    "--final-episodes",
    "2",
    "--final-scenarios",
    "nominal",
]
"""The smallest budget the training script takes (the total steps are given per call)."""


NO_READABLE_COPY = ("train_freq",)
"""Pickled entries SB3 stores no readable copy of (a NamedTuple has no ``__dict__``): read from
the pickle's opcodes when it is a plain ``TrainFreq``, refused when it is anything else."""


class RunsCode:
    """Unpickling it writes ``marker``: what a crafted model file could do instead."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> Any:
        return (Path.write_text, (self.marker, "code from a model file ran\n"))


def craft_zip(src: Path, dst: Path, key: str, marker: Path) -> Path:
    """``src`` with the pickle of its ``data`` entry ``key`` replaced by :class:`RunsCode`
    (the readable copy SB3 keeps beside it left as it was)."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            content = zin.read(item.filename)
            if item.filename == "data":
                data = json.loads(content)
                payload = cloudpickle.dumps(RunsCode(marker))
                data[key][":serialized:"] = base64.b64encode(payload).decode()
                content = json.dumps(data, indent=4).encode()
            zout.writestr(item, content)
    return dst


def craft_pickle(path: Path, marker: Path) -> Path:
    """A statistics pickle whose unpickling writes ``marker``."""
    path.write_bytes(pickle.dumps(RunsCode(marker)))
    return path


def _refuse(*args: Any, **kwargs: Any) -> Any:
    raise AssertionError("a model file was unpickled")


@pytest.fixture
def no_unpickling(monkeypatch: pytest.MonkeyPatch) -> None:
    """Unpickling from Python raises (torch's weights-only loader has its own)."""
    monkeypatch.setattr(cloudpickle, "loads", _refuse)
    monkeypatch.setattr(pickle, "loads", _refuse)
    monkeypatch.setattr(pickle, "load", _refuse)


@contextlib.contextmanager
def in_root(argv: list[str]) -> Iterator[None]:
    """The repository root as the working directory and ``argv`` as ``sys.argv``."""
    cwd, saved = Path.cwd(), sys.argv
    os.chdir(ROOT)
    sys.argv = list(argv)
    try:
        yield
    finally:
        os.chdir(cwd)
        sys.argv = saved


def train(*argv: str) -> int | str | None:
    """``train/ppo.py argv…`` in this process as ``__main__``; its exit code (0 if none) or
    message."""
    with in_root(["train/ppo.py", *argv]):
        try:
            runpy.run_path(str(ROOT / "train/ppo.py"), run_name="__main__")
        except SystemExit as exc:
            return exc.code
    return 0


def evaluate_main(argv: list[str]) -> dict[str, Any]:
    """``eval/evaluate.py``'s ``main(argv)``, in this process."""
    name = "eval_evaluate_under_test"
    if name not in sys.modules:  # a module of its own: its dataclass's hints resolve there
        spec = importlib.util.spec_from_file_location(name, ROOT / "eval/evaluate.py")
        assert spec is not None and spec.loader is not None
        sys.modules[name] = module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    with in_root(["eval/evaluate.py"]):
        return sys.modules[name].main(argv)  # type: ignore[no-any-return]


ON_TINY_RUN = pytest.mark.xdist_group("tiny-run")
"""The mark of the tests on :func:`tiny_run`: one worker makes it, once."""


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished run folder of train/ppo.py: 2048 steps, a checkpoint every 512."""
    runs = tmp_path_factory.mktemp("tiny") / "runs"
    code = train(
        "--total-timesteps", "2048", *FAST, "--checkpoint-freq", "512", "--runs-dir", str(runs)
    )
    assert code == 0, code
    (run,) = runs.iterdir()
    return run


@pytest.fixture(scope="module")
def sac_zip(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny SAC with the bundled file's policy_kwargs (a torch class in them), trained a
    little so that every training-state entry is saved."""
    venv = make_vec_env(load_scenario(NOMINAL), 2, 0, None)
    model = SAC(
        "MlpPolicy",
        venv,
        buffer_size=1000,
        learning_starts=16,
        batch_size=16,
        seed=0,
        device="cpu",
        policy_kwargs={"net_arch": [8], "activation_fn": torch.nn.ReLU},
    )
    model.learn(48)
    path = tmp_path_factory.mktemp("sac") / "sac.zip"
    model.save(path)
    return path


def copy_run(run: Path, tmp_path: Path) -> Path:
    return Path(shutil.copytree(run, tmp_path / run.name))


# --------------------------------------------------------------------------- exact


@pytest.mark.slow
@ON_TINY_RUN
@pytest.mark.parametrize("which", ["ppo", "sac"])
def test_safe_load_predicts_as_sb3s_own_load(
    which: str, tiny_run: Path, sac_zip: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path, algo = (tiny_run / "model.zip", PPO) if which == "ppo" else (sac_zip, SAC)
    reference = algo.load(path, device="cpu")
    with monkeypatch.context() as m:
        for module, name in ((cloudpickle, "loads"), (pickle, "loads"), (pickle, "load")):
            m.setattr(module, name, _refuse)
        model = load_sb3(algo, path, observation_space(), action_space(), device="cpu")
        with pytest.raises(AssertionError, match="unpickled"):  # the patch bites SB3's load
            algo.load(path, device="cpu")
    obs = np.random.default_rng(3).standard_normal((7, 25)).astype(np.float32)
    np.testing.assert_array_equal(
        model.predict(obs, deterministic=True)[0], reference.predict(obs, deterministic=True)[0]
    )
    for attr in ("policy_kwargs", "num_timesteps", "gamma", "learning_rate", "observation_space"):
        assert getattr(model, attr) == getattr(reference, attr), attr
    assert model.lr_schedule(0.5) == reference.lr_schedule(0.5)
    if which == "ppo":
        assert model.clip_range(0.5) == reference.clip_range(0.5) == 0.2
    else:
        assert model.train_freq == reference.train_freq
        assert model.replay_buffer_class is reference.replay_buffer_class


def _statistics_file_of(normalize: dict[str, Any], path: Path) -> tuple[VecNormalize, Any]:
    """A 2-env VecNormalize after 20 random steps, and its statistics written to ``path``
    and read back (:func:`read_vecnormalize_json`)."""
    venv = make_vec_env(load_scenario(NOMINAL), 2, 0, normalize)
    assert isinstance(venv, VecNormalize)
    venv.reset()
    for _ in range(20):
        venv.step(np.random.default_rng(0).uniform(-1, 1, (2, 3)))
    path.write_text(vecnormalize_json(venv))
    return venv, read_vecnormalize_json(path, (25,))


def test_statistics_round_trip_exactly(tmp_path: Path) -> None:
    venv, doc = _statistics_file_of({"clip_obs": 3.0, "gamma": 0.6}, tmp_path / "stats.json")
    rebuilt = vecnormalize_from_state(doc, venv.venv)
    for a, b in ((rebuilt.obs_rms, venv.obs_rms), (rebuilt.ret_rms, venv.ret_rms)):
        np.testing.assert_array_equal(a.mean, b.mean)  # type: ignore[union-attr]
        np.testing.assert_array_equal(a.var, b.var)  # type: ignore[union-attr]
        assert a.count == b.count  # type: ignore[union-attr]
    for key in ("clip_obs", "clip_reward", "gamma", "epsilon", "norm_obs", "norm_reward"):
        assert getattr(rebuilt, key) == getattr(venv, key), key
    obs = np.random.default_rng(1).standard_normal((4, 25)).astype(np.float32) * 10
    np.testing.assert_array_equal(rebuilt.normalize_obs(obs), venv.normalize_obs(obs))


def test_statistics_without_observation_normalization_round_trip(tmp_path: Path) -> None:
    # rl-zoo3's {norm_obs: false, norm_reward: true}: VecNormalize keeps no obs_rms, yet the
    # checkpoints and the final save write its statistics, and the agent reads them
    venv, doc = _statistics_file_of({"norm_obs": False, "gamma": 0.6}, tmp_path / "stats.json")
    assert not hasattr(venv, "obs_rms")
    assert doc["norm_obs"] is False and doc["norm_reward"] is True
    rebuilt = vecnormalize_from_state(doc, venv.venv)
    assert not rebuilt.norm_obs and not hasattr(rebuilt, "obs_rms")
    np.testing.assert_array_equal(rebuilt.ret_rms.var, venv.ret_rms.var)
    assert ObsNormalizer.from_state(doc) is None  # the agent passes observations through
    obs = np.random.default_rng(1).standard_normal((4, 25)).astype(np.float32) * 10
    np.testing.assert_array_equal(rebuilt.normalize_obs(obs), obs)


# --------------------------------------------------------------------------- API: crafted files


@pytest.mark.slow
@ON_TINY_RUN
@pytest.mark.parametrize("which", ["ppo", "sac"])
def test_every_crafted_entry_runs_nothing_through_make_agent(
    which: str, tiny_run: Path, sac_zip: Path, tmp_path: Path, no_unpickling: None
) -> None:
    src = tiny_run / "model.zip" if which == "ppo" else sac_zip
    data = json.loads(zipfile.ZipFile(src).read("data"))
    keys = serialized_keys(data)
    assert {"policy_class", "policy_kwargs", "observation_space", "lr_schedule"} <= set(keys)
    for key in keys:  # every pickled entry, each in turn
        folder = tmp_path / key
        folder.mkdir()
        marker = folder / "marker"
        crafted = craft_zip(src, folder / "model.zip", key, marker)
        if which == "ppo":
            shutil.copy(tiny_run / "vecnormalize.json", folder)
        if key in NO_READABLE_COPY:  # refused, naming the entry and the opt-in
            with pytest.raises(UnsafeModelFileError, match=f"'{key}'.*allow_pickle=True"):
                make_agent(f"sb3:{crafted}", NOMINAL)
        else:  # rebuilt from the readable copy SB3 stores beside the pickle
            agent = make_agent(f"sb3:{crafted}", NOMINAL)
            assert agent.predict(np.zeros(25, np.float32))[0].shape == (3,)
        assert not marker.exists(), key
    assert not list(tmp_path.rglob("marker"))


@pytest.mark.slow
@ON_TINY_RUN
def test_the_crafted_files_are_live_with_the_opt_in(tiny_run: Path, tmp_path: Path) -> None:
    # what the tests above would see if a default path unpickled: the marker is written
    marker = tmp_path / "marker"
    crafted = craft_zip(tiny_run / "model.zip", tmp_path / "model.zip", "_last_obs", marker)
    SB3Agent(crafted, allow_pickle=True)
    assert marker.is_file()
    marker.unlink()
    craft_pickle(tmp_path / "vecnormalize.pkl", marker)
    with pytest.raises(ValueError, match="expected a pickled VecNormalize"):
        SB3Agent(crafted, allow_pickle=True)
    assert marker.is_file()


@pytest.mark.slow
@ON_TINY_RUN
def test_a_statistics_pickle_is_refused_naming_it_and_the_flag(
    tiny_run: Path, tmp_path: Path, no_unpickling: None
) -> None:
    shutil.copy(tiny_run / "model.zip", tmp_path)
    pkl = craft_pickle(tmp_path / "vecnormalize.pkl", tmp_path / "marker")
    with pytest.raises(UnsafeModelFileError) as info:
        make_agent(f"sb3:{tmp_path / 'model.zip'}", NOMINAL)
    message = str(info.value)
    for needle in (str(pkl), "allow_pickle=True", "--allow-pickle", "only for files you trust"):
        assert needle in message, message
    # beside a statistics JSON, the pickle is never opened
    shutil.copy(tiny_run / "vecnormalize.json", tmp_path)
    assert make_agent(f"sb3:{tmp_path / 'model.zip'}", NOMINAL).normalizer is not None  # type: ignore[attr-defined]
    assert not (tmp_path / "marker").exists()


@pytest.mark.slow
@ON_TINY_RUN
@pytest.mark.parametrize(
    ("edit", "needles"),
    [
        ("mystery", ["'mystery'", "foo.Bar", "allow_pickle=True"]),
        ("activation", ["'policy_kwargs'", "policy_kwargs.activation_fn", "os.system"]),
        ("schedule", ["'lr_schedule'", "schedule whose value is not stored"]),
        ("env", ["'env'", "never saves"]),
    ],
)
def test_an_entry_only_unpickling_could_rebuild_is_refused(
    edit: str, needles: list[str], tiny_run: Path, tmp_path: Path, no_unpickling: None
) -> None:
    src, dst = tiny_run / "model.zip", tmp_path / "model.zip"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            content = zin.read(item.filename)
            if item.filename == "data":
                data = json.loads(content)
                fake = base64.b64encode(b"not read").decode()
                if edit == "mystery":
                    data["mystery"] = {":type:": "<class 'foo.Bar'>", ":serialized:": fake}
                elif edit == "env":  # JSON, not a pickle: load would gym.make it
                    data["env"] = "antigravity:Fly-v0"
                elif edit == "activation":
                    data["policy_kwargs"]["activation_fn"] = "<class 'os.system'>"
                else:
                    data["lr_schedule"]["value_schedule"] = "<function <lambda> at 0x7f>"
                content = json.dumps(data).encode()
            zout.writestr(item, content)
    with pytest.raises(UnsafeModelFileError) as info:
        make_agent(f"sb3:{dst}", NOMINAL)
    for needle in [str(dst), *needles] + (["runs code"] if edit != "env" else []):
        assert needle in str(info.value), str(info.value)


@pytest.mark.slow
@ON_TINY_RUN
def test_evaluate_main_runs_no_code_from_the_model_files(
    tiny_run: Path, tmp_path: Path, no_unpickling: None
) -> None:
    marker = tmp_path / "marker"
    crafted = craft_zip(tiny_run / "model.zip", tmp_path / "model.zip", "lr_schedule", marker)
    shutil.copy(tiny_run / "vecnormalize.json", tmp_path)
    argv = ["--agents", f"sb3:{crafted}", "--scenarios", NOMINAL, "--episodes", "5"]
    argv += ["--n-boot", "20", "--no-progress", "--out-dir", str(tmp_path / "out")]
    results = evaluate_main(argv)
    assert np.isfinite(results["scenarios"][NOMINAL]["agents"][f"sb3:{crafted}"]["return"]["value"])
    assert not marker.exists()
    # a statistics pickle: an exit naming it and the flag, before any rollout
    (tmp_path / "vecnormalize.json").unlink()
    pkl = craft_pickle(tmp_path / "vecnormalize.pkl", marker)
    with pytest.raises(SystemExit) as info:
        evaluate_main(argv)
    assert str(pkl) in str(info.value.code) and "--allow-pickle" in str(info.value.code)
    assert not marker.exists()


@pytest.mark.slow
@ON_TINY_RUN
def test_evaluate_allow_pickle_runs_the_files_code(tiny_run: Path, tmp_path: Path) -> None:
    marker = tmp_path / "marker"
    crafted = craft_zip(tiny_run / "model.zip", tmp_path / "model.zip", "lr_schedule", marker)
    shutil.copy(tiny_run / "vecnormalize.json", tmp_path)
    argv = ["--agents", f"sb3:{crafted}", "--scenarios", NOMINAL, "--episodes", "5"]
    argv += [
        "--n-boot",
        "20",
        "--no-progress",
        "--out-dir",
        str(tmp_path / "out"),
        "--allow-pickle",
    ]
    evaluate_main(argv)
    assert marker.is_file()


def test_evaluate_help_names_the_risk(capsys: pytest.CaptureFixture[str]) -> None:
    for script in ("eval/evaluate.py", "train/ppo.py"):
        with in_root([script, "--help"]), pytest.raises(SystemExit):
            runpy.run_path(str(ROOT / script), run_name="__main__")
        text = " ".join(capsys.readouterr().out.split())
        assert "--allow-pickle" in text and "model files from others are code" in text, script


def _newest_checkpoint(run: Path) -> tuple[Path, Path]:
    model = run / "checkpoints" / "model_2048_steps.zip"
    return model, run / "checkpoints" / "model_vecnormalize_2048_steps.json"


@pytest.mark.slow
@ON_TINY_RUN
def test_resume_runs_no_code_from_a_crafted_checkpoint(
    tiny_run: Path, tmp_path: Path, no_unpickling: None, capsys: pytest.CaptureFixture[str]
) -> None:
    marker = tmp_path / "marker"
    # a crafted model zip with its (valid) statistics: resumed without running it
    run = copy_run(tiny_run, tmp_path / "a")
    model, _ = _newest_checkpoint(run)
    craft_zip(tiny_run / "checkpoints" / model.name, model, "lr_schedule", marker)
    assert train("--resume", str(run)) == 0
    assert f"resuming {run} from {model.name} (2048 steps)" in capsys.readouterr().out
    assert not marker.exists()
    # a crafted statistics pickle in place of the JSON: an error naming it and the flag
    run = copy_run(tiny_run, tmp_path / "b")
    model, stats = _newest_checkpoint(run)
    stats.unlink()
    pkl = craft_pickle(stats.with_suffix(".pkl"), marker)
    message = str(train("--resume", str(run)))
    assert message.startswith("error: --resume: ") and str(pkl) in message, message
    assert "--allow-pickle" in message and "only for files you trust" in message
    assert not marker.exists()


@pytest.mark.slow
@ON_TINY_RUN
def test_resume_allow_pickle_runs_the_files_code(
    tiny_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    marker = tmp_path / "marker"
    run = copy_run(tiny_run, tmp_path / "a")
    model, _ = _newest_checkpoint(run)
    craft_zip(tiny_run / "checkpoints" / model.name, model, "lr_schedule", marker)
    assert train("--resume", str(run), "--allow-pickle") == 0
    assert marker.is_file()
    # and the opt-in is never read back from run.json: the next resume is safe again
    marker.unlink()
    assert json.loads((run / "run.json").read_text())["args"]["allow_pickle"] is False
    meta = json.loads((run / "run.json").read_text())
    meta["args"]["allow_pickle"] = True
    (run / "run.json").write_text(json.dumps(meta))
    assert train("--resume", str(run)) == 0
    assert not marker.exists()
    capsys.readouterr()


# --------------------------------------------------------------------------- API: the files


def test_an_interrupted_atomic_write_leaves_the_old_file(tmp_path: Path) -> None:
    target = tmp_path / "run.json"
    target.write_text("old")

    def half_then_fail(f: Any) -> None:
        f.write(b"new, but only ha")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic_write_many(
            [(tmp_path / "other.json", lambda f: f.write(b"x")), (target, half_then_fail)]
        )
    assert target.read_text() == "old" and not (tmp_path / "other.json").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.json"]  # no temporary left
    atomic_write_text(target, "new")
    assert target.read_text() == "new"


def test_the_lock_refuses_a_second_holder_naming_the_first(tmp_path: Path) -> None:
    lock = RunLock(tmp_path)
    with pytest.raises(TrainingError) as info:
        RunLock(tmp_path)
    message = str(info.value)
    assert f"pid {os.getpid()} on host {socket.gethostname()}" in message, message
    assert str(tmp_path / ".lock") in message
    lock.release()
    RunLock(tmp_path).release()  # free again


def test_run_folders_created_at_once_are_all_distinct(tmp_path: Path) -> None:
    n = 30
    barrier = threading.Barrier(n)
    made: list[Path] = []
    errors: list[BaseException] = []

    def create() -> None:
        barrier.wait()
        try:
            made.append(new_run_dir(tmp_path / "runs", NOMINAL, "ppo", 0))
        except BaseException as exc:  # the assertion below names it
            errors.append(exc)

    threads = [threading.Thread(target=create) for _ in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors, errors
    assert len(made) == n and len(set(made)) == n
    assert all((p / "checkpoints").is_dir() for p in made)


def test_dg_env_features_extractor_loads_without_pickles(tmp_path: Path) -> None:
    # a policy that names dg-env's ObservationSubset in policy_kwargs loads through the safe
    # loader (the class is on its whitelist), and sees only the entries it selects
    import gymnasium as gym
    import numpy as np
    from stable_baselines3 import SAC

    import dg_env
    from dg_env.agents.features import ObservationSubset
    from dg_env.agents.sb3_agent import SB3Agent

    kwargs = {
        "features_extractor_class": ObservationSubset,
        "features_extractor_kwargs": {"indices": list(range(9))},
        "net_arch": {"pi": [], "qf": [8]},
    }
    model = SAC("MlpPolicy", gym.make(dg_env.ENV_ID), policy_kwargs=kwargs, device="cpu", seed=0)
    path = tmp_path / "model.zip"
    model.save(path)
    agent = SB3Agent(path)
    obs = np.zeros(25, np.float32)
    changed = obs.copy()
    changed[9:] = 5.0  # σ, motion, GNSS flag, k/T: not among the features
    assert np.array_equal(agent.predict(obs)[0], agent.predict(changed)[0])
    changed[1] = 5.0  # γ̂ is
    assert not np.array_equal(agent.predict(obs)[0], agent.predict(changed)[0])


def test_a_folder_given_as_the_model_says_so_and_names_its_model_zip(tmp_path: Path) -> None:
    from dg_env.agents.sb3_model import resolve_model_path

    (tmp_path / "run").mkdir()
    with pytest.raises(FileNotFoundError, match=r"is a folder, not a model file$"):
        resolve_model_path(tmp_path / "run")
    (tmp_path / "run" / "model.zip").write_bytes(b"")
    with pytest.raises(FileNotFoundError, match=r"give the model file inside it: .*model\.zip"):
        resolve_model_path(tmp_path / "run")
