"""What train/ppo.py and train/sac.py share: hyperparameter files, run folders, evaluation
during training, checkpoints, resume and interruption. The scripts themselves stay flat.
"""

from __future__ import annotations

import dataclasses
import inspect
import json
import platform
import re
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import yaml
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback
from stable_baselines3.common.logger import configure as configure_logger
from stable_baselines3.common.vec_env import VecEnv, VecMonitor, VecNormalize

from agents import make_agent
from dg_env.config import load_scenario
from dg_env.evaluation import evaluate, markdown_table, rollout
from dg_env.params import Scenario
from dg_env.sb3 import DirectionalGyroSB3VecEnv

ZOO_KEYS = ("n_envs", "n_timesteps", "policy", "normalize")
"""rl-zoo3's keys that are not algorithm keyword arguments."""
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
TRAIN_SEED_STRIDE = 10_000
"""Training envs of seed s use env seeds s·10 000 + i: disjoint across training seeds."""
EVAL_SEED = 1_000_000
"""First seed of the held-out episodes evaluated during training (never used for training)."""
FINAL_EVAL_SEED = 2_000_000
"""First seed of the held-out episodes of the final evaluation."""
MODEL_FILE = "model.zip"
VECNORMALIZE_FILE = "vecnormalize.pkl"
CHECKPOINT_RE = re.compile(r"model_(?:interrupted_)?(\d+)_steps\.zip$")


class TrainingError(RuntimeError):
    """A bad hyperparameter file, run folder or checkpoint; the message names it."""


@dataclass(frozen=True)
class Hyperparameters:
    """A hyperparameter file, resolved."""

    n_envs: int
    n_timesteps: int
    policy: str
    normalize: dict[str, Any] | None
    """VecNormalize keyword arguments, or None for no normalization."""
    algo_kwargs: dict[str, Any]
    """Keyword arguments of the algorithm (policy_kwargs' activation_fn as a class)."""
    raw: dict[str, Any]
    """The file's content, as written."""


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


def load_hyperparameters(path: Path, algo: type[BaseAlgorithm]) -> Hyperparameters:
    """Read ``path`` strictly: every key an argument of ``algo`` or one of rl-zoo3's four.

    Raises
    ------
    TrainingError
        Naming the file and the key for a missing file, malformed YAML, an unknown key, an
        unknown activation or VecNormalize argument, or a wrong type.
    """
    if not path.is_file():
        raise TrainingError(f"hyperparameter file {path} does not exist")
    try:
        raw = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise TrainingError(f"{path}: malformed YAML: {exc}") from exc
    if not isinstance(raw, dict):
        raise TrainingError(f"{path}: expected a mapping of hyperparameters")
    params = inspect.signature(algo.__init__).parameters
    valid = sorted(set(params) - set(NOT_FROM_FILE) - {"_init_setup_model"})
    kwargs: dict[str, Any] = {}
    for key, value in raw.items():
        if key in ZOO_KEYS:
            continue
        if key not in valid:
            raise TrainingError(
                f"{path}: unknown hyperparameter {key!r} for {algo.__name__}; valid keys: "
                f"{', '.join([*ZOO_KEYS, *valid])}"
            )
        kwargs[key] = _coerce(value, params[key].default, f"{path}: {key}")
    if "policy_kwargs" in kwargs:
        pk = dict(kwargs["policy_kwargs"] or {})
        if "activation_fn" in pk:
            name = pk["activation_fn"]
            if name not in ACTIVATIONS:
                raise TrainingError(
                    f"{path}: policy_kwargs.activation_fn {name!r} unknown; valid: "
                    f"{', '.join(ACTIVATIONS)}"
                )
            pk["activation_fn"] = ACTIVATIONS[name]
        kwargs["policy_kwargs"] = pk
    normalize = raw.get("normalize", False)
    if normalize is True:
        normalize = {}
    elif normalize is False or normalize is None:
        normalize = None
    elif isinstance(normalize, dict):
        vn_params = set(inspect.signature(VecNormalize.__init__).parameters) - {"self", "venv"}
        for key in normalize:
            if key not in vn_params:
                raise TrainingError(
                    f"{path}: normalize.{key} is not a VecNormalize argument; valid: "
                    f"{', '.join(sorted(vn_params))}"
                )
    else:
        raise TrainingError(f"{path}: normalize must be true, false or a mapping")
    try:
        n_envs = int(raw.get("n_envs", 16))
        n_timesteps = int(float(raw.get("n_timesteps", 1e6)))
    except (TypeError, ValueError) as exc:
        raise TrainingError(f"{path}: n_envs and n_timesteps must be numbers ({exc})") from exc
    return Hyperparameters(
        n_envs=n_envs,
        n_timesteps=n_timesteps,
        policy=str(raw.get("policy", "MlpPolicy")),
        normalize=normalize,
        algo_kwargs=kwargs,
        raw=raw,
    )


def make_vec_env(
    scenario: Scenario, n_envs: int, seed: int, normalize: dict[str, Any] | None
) -> VecEnv:
    """The native batched env through its SB3 adapter, monitored and (optionally) normalized."""
    venv: VecEnv = DirectionalGyroSB3VecEnv(num_envs=n_envs, scenario=scenario)
    venv.seed(seed * TRAIN_SEED_STRIDE)
    venv = VecMonitor(venv)
    if normalize is not None:
        venv = VecNormalize(venv, **normalize)
    return venv


def versions() -> dict[str, str]:
    """Versions of Python and of every package a run depends on."""
    import filterpy
    import gymnasium
    import scipy
    import stable_baselines3

    import dg_env

    return {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "torch": torch.__version__,
        "gymnasium": gymnasium.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "filterpy": filterpy.__version__,
        "dg_env": dg_env.__version__,
    }


def new_run_dir(root: Path, scenario: str, algo: str, seed: int) -> Path:
    """``root/<scenario>__<algo>__<seed>__<time>/``, created."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    run = root / f"{scenario}__{algo}__{seed}__{stamp}"
    suffix = 1
    while run.exists():
        suffix += 1
        run = root / f"{scenario}__{algo}__{seed}__{stamp}-{suffix}"
    (run / "checkpoints").mkdir(parents=True)
    return run


def write_run_files(
    run: Path, args: Any, scenario: Scenario, hyper: Hyperparameters, algo: str
) -> None:
    """The resolved scenario (SI units), hyperparameters, seeds, versions and arguments."""
    (run / "scenario.yaml").write_text(
        "# resolved scenario, SI units (rad, rad/s, m/s, m/s², s)\n"
        + yaml.safe_dump(dataclasses.asdict(scenario), sort_keys=False, allow_unicode=True)
    )
    resolved = {**hyper.raw, "n_envs": hyper.n_envs, "n_timesteps": hyper.n_timesteps}
    (run / "hyperparameters.yaml").write_text(
        f"# resolved from {args.hyperparameters} and the command line\n"
        + yaml.safe_dump(resolved, sort_keys=False)
    )
    meta = {
        "algo": algo,
        "args": {k: str(v.resolve()) if isinstance(v, Path) else v for k, v in vars(args).items()},
        "seeds": {
            "train_env_seeds": [
                args.seed * TRAIN_SEED_STRIDE,
                args.seed * TRAIN_SEED_STRIDE + hyper.n_envs - 1,
            ],
            "algorithm_seed": args.seed,
            "eval_seed": EVAL_SEED,
            "final_eval_seed": FINAL_EVAL_SEED,
        },
        "versions": versions(),
        "command": sys.argv,
        "started": time.strftime("%Y-%m-%dT%H:%M:%S"),
    }
    (run / "run.json").write_text(json.dumps(meta, indent=1) + "\n")


class PolicyAgent:
    """An in-training SB3 model as an agent: deterministic, with the live VecNormalize stats."""

    def __init__(self, model: BaseAlgorithm, normalizer: VecNormalize | None) -> None:
        self.model = model
        self.normalizer = normalizer

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[Any, Any]:
        obs = observation if self.normalizer is None else self.normalizer.normalize_obs(observation)
        action, _ = self.model.predict(obs, deterministic=True)
        return action, None


def find_normalizer(venv: VecEnv) -> VecNormalize | None:
    """The VecNormalize in a wrapper chain, if any."""
    while True:
        if isinstance(venv, VecNormalize):
            return venv
        inner = getattr(venv, "venv", None)
        if inner is None:
            return None
        venv = inner


class PairedEvalCallback(BaseCallback):
    """Every ``eval_freq`` env steps, the policy's return on held-out seeds, paired with
    ``fixed-gain`` and ``lqg`` on the same seeds; logged to TensorBoard and to
    ``learning_curve.json`` in the run folder."""

    def __init__(self, scenario: Scenario, eval_freq: int, episodes: int, out: Path) -> None:
        super().__init__()
        self.scenario = scenario
        self.eval_freq = eval_freq
        self.episodes = episodes
        self.out = out
        self.curve: list[dict[str, float]] = (
            json.loads(out.read_text())["points"] if out.is_file() else []
        )
        self._next = 0
        base = {
            name: rollout(make_agent(name, scenario), scenario, episodes, EVAL_SEED).rewards.sum(1)
            for name in ("fixed-gain", "lqg")
        }
        self.baselines = base

    def _on_training_start(self) -> None:
        self._next = self.num_timesteps

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next:
            self._next = self.num_timesteps + self.eval_freq
            self.evaluate_now()
        return True

    def evaluate_now(self) -> dict[str, float]:
        agent = PolicyAgent(self.model, find_normalizer(self.training_env))
        ret = rollout(agent, self.scenario, self.episodes, EVAL_SEED).rewards.sum(1)
        fixed, lqg = self.baselines["fixed-gain"], self.baselines["lqg"]
        diff = ret - fixed
        point = {
            "timesteps": int(self.num_timesteps),
            "return": float(ret.mean()),
            "return_se": float(ret.std(ddof=1) / np.sqrt(len(ret))),
            "minus_fixed_gain": float(diff.mean()),
            "minus_fixed_gain_se": float(diff.std(ddof=1) / np.sqrt(len(diff))),
            "gap_to_lqg": float((lqg.mean() - ret.mean()) / abs(lqg.mean())),
            "fixed_gain_return": float(fixed.mean()),
            "lqg_return": float(lqg.mean()),
        }
        for key in ("return", "minus_fixed_gain", "gap_to_lqg"):
            self.logger.record(f"eval/{key}", point[key])
        self.curve.append(point)
        self.out.write_text(
            json.dumps(
                {
                    "scenario": self.scenario.name,
                    "episodes": self.episodes,
                    "seed": EVAL_SEED,
                    "points": self.curve,
                },
                indent=1,
            )
            + "\n"
        )
        return point


def latest_checkpoint(run: Path) -> tuple[Path, Path | None, int]:
    """The newest checkpoint of a run folder: model zip, VecNormalize pickle (or None), steps.

    Raises
    ------
    TrainingError
        If the folder, its run.json or any checkpoint is missing.
    """
    if not run.is_dir():
        raise TrainingError(f"--resume: run folder {run} does not exist")
    if not (run / "run.json").is_file():
        raise TrainingError(f"--resume: {run} has no run.json: not a run folder of train/")
    found = []
    for p in (run / "checkpoints").glob("*.zip"):
        m = CHECKPOINT_RE.search(p.name)
        if m:
            found.append((int(m.group(1)), p.stat().st_mtime, p))
    if not found:
        raise TrainingError(f"--resume: {run}/checkpoints holds no checkpoint to resume from")
    steps, _, model = max(found)
    stem = model.name.replace(".zip", "").replace("model_", "model_vecnormalize_")
    pkl = model.with_name(stem + ".pkl")
    return model, (pkl if pkl.is_file() else None), steps


def read_run_json(run: Path) -> dict[str, Any]:
    """run.json of a run folder, or a TrainingError naming it."""
    try:
        return json.loads((run / "run.json").read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise TrainingError(f"--resume: {run}/run.json is unreadable ({exc})") from exc


def save_interrupted(model: BaseAlgorithm, venv: VecEnv, run: Path) -> Path:
    """Save a checkpoint named ``model_interrupted_<steps>_steps`` (and its VecNormalize)."""
    path = run / "checkpoints" / f"model_interrupted_{model.num_timesteps}_steps.zip"
    model.save(path)
    norm = find_normalizer(venv)
    if norm is not None:
        norm.save(str(path).replace("model_", "model_vecnormalize_").replace(".zip", ".pkl"))
    return path


def learn_with_interrupt(
    model: BaseAlgorithm, steps: int, callback: BaseCallback, run: Path, resume_cmd: str
) -> bool:
    """``model.learn``; on Ctrl-C (or SIGTERM) save a checkpoint and return False."""

    def _term(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, _term)
    try:
        model.learn(
            total_timesteps=steps,
            callback=callback,
            reset_num_timesteps=False,
            progress_bar=sys.stderr.isatty(),
            tb_log_name="tb",
        )
    except KeyboardInterrupt:
        path = save_interrupted(model, model.get_env(), run)  # type: ignore[arg-type]
        print(f"\ninterrupted at {model.num_timesteps} steps; checkpoint {path}")
        print(f"resume with: {resume_cmd}")
        return False
    finally:
        signal.signal(signal.SIGTERM, previous)
    return True


def checkpoint_callback(run: Path, every_steps: int, n_envs: int) -> CheckpointCallback:
    """SB3's CheckpointCallback saving model and VecNormalize every ``every_steps`` env steps."""
    return CheckpointCallback(
        save_freq=max(every_steps // n_envs, 1),
        save_path=str(run / "checkpoints"),
        name_prefix="model",
        save_vecnormalize=True,
    )


def final_evaluation(run: Path, algo: str, scenarios: list[str], episodes: int) -> dict[str, Any]:
    """Evaluate the saved model against fixed-gain and lqg on held-out seeds; write
    ``evaluation.json`` and ``evaluation.md`` to the run folder and return the results."""
    model_name = f"sb3:{run / MODEL_FILE}"

    def factory(name: str, scenario: Scenario) -> Any:
        return make_agent(model_name if name == algo else name, scenario)

    results = evaluate(
        factory,
        [algo, "fixed-gain", "lqg"],
        [load_scenario(s) for s in scenarios],
        episodes,
        FINAL_EVAL_SEED,
        progress=sys.stderr.isatty(),
    )
    results["model"] = str(run / MODEL_FILE)
    (run / "evaluation.json").write_text(json.dumps(results, indent=1) + "\n")
    md = markdown_table(results)
    (run / "evaluation.md").write_text(md + "\n")
    return results


def summary_lines(results: dict[str, Any], algo: str) -> list[str]:
    """One line per scenario: the policy's return vs fixed-gain (paired) and its gap to lqg."""
    lines = []
    for name, sc in results["scenarios"].items():
        row = sc["agents"][algo]
        d, g = row["return_minus_reference"], row["optimality_gap"]
        lines.append(
            f"{name:>10s}: {algo} − fixed-gain = {d['value']:+.1f} [{d['ci_low']:+.1f}, "
            f"{d['ci_high']:+.1f}]  gap to lqg = {100 * g['value']:.1f}% "
            f"[{100 * g['ci_low']:.1f}, {100 * g['ci_high']:.1f}]"
            + ("" if sc["proven_optimum"] else "  (no proven optimum here)")
        )
    return lines


def set_threads(threads: int) -> None:
    """torch threads (1 by default: SB3's small MLPs run fastest single-threaded on 2 cores)."""
    torch.set_num_threads(threads)


Factory = Callable[[str, Scenario], Any]


@dataclass
class TrainArgs:
    """Arguments shared by the training scripts (each script subclasses it for --help)."""

    scenario: str = "nominal"
    """scenario to train on: a bundled name or a YAML path"""
    hyperparameters: Path = Path("configs/train/ppo.yaml")
    """hyperparameter YAML (keys are SB3 keyword arguments; rl-zoo3 layout)"""
    seed: int = 0
    """training seed (algorithm and env seeds derive from it); must be < 100"""
    total_timesteps: int = 0
    """override the file's n_timesteps (0: use the file's)"""
    n_envs: int = 0
    """override the file's n_envs (0: use the file's)"""
    eval_freq: int = 250_000
    """env steps between paired evaluations on held-out seeds"""
    eval_episodes: int = 100
    """held-out episodes per evaluation during training"""
    final_episodes: int = 200
    """held-out episodes of the final evaluation"""
    final_scenarios: str = "nominal,paper"
    """comma-separated scenarios of the final evaluation"""
    checkpoint_freq: int = 1_000_000
    """env steps between checkpoints"""
    runs_dir: Path = Path("runs")
    """where run folders are created"""
    resume: str = ""
    """a run folder to resume from its latest checkpoint"""
    threads: int = 1
    """torch threads"""


def run(algo_name: str, algo: type[BaseAlgorithm], args: TrainArgs, script: str) -> Path:
    """Train (or resume), save, evaluate on held-out seeds and print the comparison.

    Returns the run folder.
    """
    set_threads(args.threads)
    if not 0 <= args.seed < 100:
        raise TrainingError(
            f"--seed must be in [0, 100) so env seeds stay disjoint, got {args.seed}"
        )
    resume_from: tuple[Path, Path | None, int] | None = None
    if args.resume:
        run_dir = Path(args.resume)
        resume_from = latest_checkpoint(run_dir)
        saved = read_run_json(run_dir)["args"]
        if saved.get("hyperparameters"):
            args.hyperparameters = Path(saved["hyperparameters"])
        defaults = type(args)()
        for key, value in saved.items():
            if key in ("resume", "hyperparameters") or not hasattr(args, key):
                continue
            # the model depends on these: always the run's own
            fixed = key in ("scenario", "seed", "n_envs")
            # the rest: the command line wins where it was given (differs from the default)
            if fixed or getattr(args, key) == getattr(defaults, key):
                setattr(args, key, type(getattr(defaults, key))(value))
    scenario = load_scenario(args.scenario)
    hyper = load_hyperparameters(args.hyperparameters, algo)
    n_envs = args.n_envs or hyper.n_envs
    total = args.total_timesteps or hyper.n_timesteps
    hyper = dataclasses.replace(hyper, n_envs=n_envs, n_timesteps=total)
    venv = make_vec_env(scenario, n_envs, args.seed, hyper.normalize)
    if resume_from is None:
        run_dir = new_run_dir(args.runs_dir, scenario.name, algo_name, args.seed)
        write_run_files(run_dir, args, scenario, hyper, algo_name)
        model = algo(
            hyper.policy,
            venv,
            seed=args.seed,
            device="cpu",
            tensorboard_log=str(run_dir),
            **hyper.algo_kwargs,
        )
        print(f"run folder: {run_dir}")
    else:
        ckpt, pkl, steps = resume_from
        if pkl is not None:
            venv = VecNormalize.load(str(pkl), find_normalizer(venv).venv)  # type: ignore[union-attr]
        try:
            model = algo.load(ckpt, env=venv, device="cpu", tensorboard_log=str(run_dir))
        except Exception as exc:
            raise TrainingError(f"--resume: checkpoint {ckpt} is unreadable ({exc})") from exc
        print(f"resuming {run_dir} from {ckpt.name} ({steps} steps)")
    callback = CallbackList(
        [
            PairedEvalCallback(
                scenario, args.eval_freq, args.eval_episodes, run_dir / "learning_curve.json"
            ),
            checkpoint_callback(run_dir, args.checkpoint_freq, n_envs),
        ]
    )
    remaining = total - model.num_timesteps
    t0 = time.perf_counter()
    done = remaining <= 0 or learn_with_interrupt(
        model, remaining, callback, run_dir, f"python {script} --resume {run_dir}"
    )
    if not done:
        raise SystemExit(130)
    elapsed = time.perf_counter() - t0
    if remaining <= 0:  # nothing was learned, so the callbacks were never bound to the model
        model.set_logger(configure_logger(None, []))
        callback.init_callback(model)
    callback.callbacks[0].evaluate_now()  # type: ignore[attr-defined]
    model.save(run_dir / MODEL_FILE)
    norm = find_normalizer(venv)
    if norm is not None:
        norm.save(str(run_dir / VECNORMALIZE_FILE))
    meta = read_run_json(run_dir)
    meta["training"] = {
        "timesteps": int(model.num_timesteps),
        "wall_s_this_session": elapsed,
        "fps_this_session": remaining / elapsed if elapsed > 0 and remaining > 0 else None,
    }
    (run_dir / "run.json").write_text(json.dumps(meta, indent=1) + "\n")
    scenarios = [s.strip() for s in args.final_scenarios.split(",") if s.strip()]
    results = final_evaluation(run_dir, algo_name, scenarios, args.final_episodes)
    print(markdown_table(results))
    print("\n".join(summary_lines(results, algo_name)))
    print(
        f"saved {run_dir / MODEL_FILE} (evaluate with: python eval/evaluate.py "
        f"--agents sb3:{run_dir / MODEL_FILE},fixed-gain,lqg)"
    )
    return run_dir
