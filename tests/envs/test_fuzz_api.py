"""API abuse: every misuse of the env, the vector envs, the agents, the evaluation and the score
ends in a clear error of a documented kind whose message names the argument at fault — never a
raw numpy/stdlib traceback, a silent acceptance or a hang."""

from __future__ import annotations

import re
import warnings
from collections import Counter
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import dg_env
from dg_env.agents import make_agent
from dg_env.analysis.evaluation import evaluate
from dg_env.analysis.rollout import closed_loop, rollout
from dg_env.envs.sb3 import DirectionalGyroSB3VecEnv
from dg_env.envs.single import DirectionalGyroEnv
from dg_env.envs.vector import DirectionalGyroVectorEnv
from dg_env.scenarios import ScenarioError, load_scenario

CLEAR = (ValueError, TypeError, RuntimeError, FileNotFoundError, gym.error.Error)
"""The kinds of error the API raises for misuse (ScenarioError and MemoryBudgetError are
ValueErrors)."""


def _env() -> DirectionalGyroEnv:
    env = DirectionalGyroEnv()
    env.reset(seed=0)
    return env


def _venv(n: int = 2) -> DirectionalGyroVectorEnv:
    env = DirectionalGyroVectorEnv(num_envs=n)
    env.reset(seed=0)
    return env


def _closed(env: Any) -> Any:
    env.close()
    return env


def _paper() -> Any:
    return load_scenario("paper")


ABUSES: dict[str, tuple[Callable[[], Any], str]] = {
    # the single env's step
    "action NaN": (lambda: _env().step(np.array([np.nan, 0, 0])), "action has non-finite"),
    "action inf": (lambda: _env().step(np.array([0, np.inf, 0])), "action has non-finite"),
    "action (2,)": (lambda: _env().step(np.zeros(2)), r"action must have shape \(3,\)"),
    "action (4,)": (lambda: _env().step(np.zeros(4)), r"action must have shape \(3,\)"),
    "action (1, 3)": (lambda: _env().step(np.zeros((1, 3))), r"action must have shape \(3,\)"),
    "action str": (lambda: _env().step("abc"), "action must be a real numeric array"),
    "action None": (lambda: _env().step(None), "action must be a real numeric array"),
    "action object": (lambda: _env().step(object()), "action must be a real numeric array"),
    "action complex": (lambda: _env().step(np.zeros(3, complex)), "real numeric"),
    "action ragged": (lambda: _env().step([[0, 0], [0]]), "action"),
    "step before reset": (lambda: DirectionalGyroEnv().step(np.zeros(3)), r"reset\(\)"),
    "step after close": (lambda: _closed(_env()).step(np.zeros(3)), r"reset\(\)"),
    "render before reset": (
        lambda: DirectionalGyroEnv(render_mode="rgb_array").render(),
        r"reset\(\)",
    ),
    # reset
    "reset options": (lambda: DirectionalGyroEnv().reset(options={"x": 1}), "no options"),
    "reset options int": (lambda: DirectionalGyroEnv().reset(options=3), "no options"),
    "reset seed float": (lambda: DirectionalGyroEnv().reset(seed=1.5), "Seed must be"),
    "reset seed negative": (lambda: DirectionalGyroEnv().reset(seed=-1), "Seed must be"),
    "reset seed str": (lambda: DirectionalGyroEnv().reset(seed="3"), "Seed must be"),
    # construction
    "scenario unknown": (lambda: DirectionalGyroEnv("nope"), "scenario 'nope'"),
    "scenario int": (lambda: DirectionalGyroEnv(3), "scenario"),  # type: ignore[arg-type]
    "scenario None": (lambda: DirectionalGyroEnv(None), "scenario"),  # type: ignore[arg-type]
    "scenario dict": (lambda: DirectionalGyroEnv({"a": 1}), r"unknown fields \['a'\]"),
    "scenario missing file": (lambda: DirectionalGyroEnv("/nonexistent/x.yaml"), "x.yaml"),
    "render mode bad": (lambda: DirectionalGyroEnv(render_mode="bogus"), "render_mode"),
    "make kwarg typo": (lambda: gym.make(dg_env.ENV_ID, scenaro="paper"), "scenaro"),
    "make unknown id": (lambda: gym.make("dg_env/Nope-v0"), "Nope"),
    # the native vector env
    "num_envs 0": (lambda: DirectionalGyroVectorEnv(num_envs=0), "num_envs"),
    "num_envs -1": (lambda: DirectionalGyroVectorEnv(num_envs=-1), "num_envs"),
    "num_envs 2.5": (lambda: DirectionalGyroVectorEnv(num_envs=2.5), "num_envs"),  # type: ignore[arg-type]
    "num_envs '2'": (lambda: DirectionalGyroVectorEnv(num_envs="2"), "num_envs"),  # type: ignore[arg-type]
    "num_envs True": (lambda: DirectionalGyroVectorEnv(num_envs=True), "num_envs"),
    "num_envs 10**12": (lambda: DirectionalGyroVectorEnv(num_envs=10**12), "num_envs=.*GiB"),
    "vector action shape": (lambda: _venv().step(np.zeros((3, 3))), r"shape \(2, 3\)"),
    "vector action 1-d": (lambda: _venv().step(np.zeros(3)), r"shape \(2, 3\)"),
    "vector action NaN": (lambda: _venv().step(np.full((2, 3), np.nan)), "non-finite"),
    "vector seeds short": (lambda: DirectionalGyroVectorEnv(2).reset(seed=[0]), "2 entries"),
    "vector seed entry": (lambda: DirectionalGyroVectorEnv(2).reset(seed=[0, "a"]), "Seed"),
    "vector seed float": (lambda: DirectionalGyroVectorEnv(2).reset(seed=0.5), "Seed"),
    "vector options": (lambda: DirectionalGyroVectorEnv(2).reset(options={"a": 1}), "options"),
    "max_episode_steps 0": (
        lambda: DirectionalGyroVectorEnv(2, max_episode_steps=0),
        "max_episode_steps",
    ),
    "max_episode_steps 1000": (
        lambda: DirectionalGyroVectorEnv(2, max_episode_steps=1000),
        "max_episode_steps",
    ),
    "max_episode_steps 2.5": (
        lambda: DirectionalGyroVectorEnv(2, max_episode_steps=2.5),  # type: ignore[arg-type]
        "max_episode_steps",
    ),
    "vector render mode": (lambda: DirectionalGyroVectorEnv(2, render_mode="human"), "render"),
    "vector step after close": (lambda: _closed(_venv()).step(np.zeros((2, 3))), r"reset\(\)"),
    "make_vec num_envs 0": (lambda: gym.make_vec(dg_env.ENV_ID, num_envs=0), "num_envs"),
    # the SB3 VecEnv
    "sb3 num_envs 0": (lambda: DirectionalGyroSB3VecEnv(num_envs=0), "num_envs"),
    "sb3 action shape": (
        lambda: (lambda e: (e.reset(), e.step(np.zeros((5, 3)))))(DirectionalGyroSB3VecEnv(2)),
        r"shape \(2, 3\)",
    ),
    "sb3 negative seed": (
        lambda: (lambda e: (e.seed(-1), e.reset()))(DirectionalGyroSB3VecEnv(2)),
        "Seed must be",
    ),
    # agents
    "agent unknown": (lambda: make_agent("nope", "paper"), "unknown agent 'nope'"),
    "agent name int": (lambda: make_agent(3, "paper"), "agent name"),  # type: ignore[arg-type]
    "agent scenario": (lambda: make_agent("lqg", "nope"), "scenario 'nope'"),
    "agent sb3 empty": (lambda: make_agent("sb3:", "paper"), "sb3:"),
    "agent sb3 missing": (lambda: make_agent("sb3:/nonexistent/m.zip", "paper"), "m.zip"),
    "predict shape": (lambda: make_agent("lqg", "paper").predict(np.zeros(5)), "observation"),
    "predict (2, 5)": (
        lambda: make_agent("fixed-gain", "paper").predict(np.zeros((2, 5))),
        "observation",
    ),
    "predict NaN": (lambda: make_agent("lqg", "paper").predict(np.full(25, np.nan)), "finite"),
    "predict str": (lambda: make_agent("lqg", "paper").predict("x"), "observation"),
    "mpc predict shape": (lambda: make_agent("mpc", "paper").predict(np.zeros(7)), "observation"),
    # rollouts and the evaluation
    "rollout 0 episodes": (
        lambda: rollout(make_agent("zero", "paper"), _paper(), 0, 0),
        "num_envs",
    ),
    "rollout seed -1": (lambda: rollout(make_agent("zero", "paper"), _paper(), 2, -1), "Seed"),
    "closed_loop 0 runs": (lambda: closed_loop(_paper(), lambda x: 0 * x[:, :3], 0, 0), "runs"),
    "evaluate no agents": (lambda: evaluate(make_agent, [], [_paper()], 5, 0), "agent_names"),
    "evaluate no scenarios": (lambda: evaluate(make_agent, ["zero"], [], 5, 0), "scenarios"),
    "evaluate 1 episode": (lambda: evaluate(make_agent, ["zero"], [_paper()], 1, 0), "episodes"),
    "evaluate n_boot 0": (lambda: evaluate(make_agent, ["zero"], [_paper()], 5, 0, 0), "n_boot"),
    "evaluate seed -5": (lambda: evaluate(make_agent, ["zero"], [_paper()], 5, -5), "seed"),
    # the score
    "score scenario": (lambda: dg_env.score("nope", -1.0), "scenario 'nope'"),
    "score NaN": (lambda: dg_env.score("nominal", float("nan")), "mean_return"),
    "score str": (lambda: dg_env.score("nominal", "x"), "mean_return"),  # type: ignore[arg-type]
    "score unscored": (lambda: dg_env.score("torquer-limited", -1.0), "torquer-limited"),
    "score table": (
        lambda: dg_env.score("nominal", -1.0, path="/nonexistent.json"),  # type: ignore[arg-type]
        "/nonexistent.json",
    ),
    "scenario_env_id": (lambda: dg_env.scenario_env_id(3), "name"),  # type: ignore[arg-type]
    "load_scenario bytes": (lambda: load_scenario(b"paper"), "scenario"),  # type: ignore[arg-type]
}


def test_there_are_at_least_50_abuses() -> None:
    assert len(ABUSES) >= 50


FAST_PER_TARGET = 3
"""Abuses of each target (the first word of the name: ``action``, ``vector``, ``score`` …)
outside the ``slow`` marker, the first ones in name order: the fast tier's sample."""


def _params() -> list[Any]:
    """The abuses in name order, all but the first :data:`FAST_PER_TARGET` of each target
    marked ``slow``."""
    seen: Counter[str] = Counter()
    params = []
    for name in sorted(ABUSES):
        target = name.split()[0]
        marks = [pytest.mark.slow] if seen[target] >= FAST_PER_TARGET else []
        seen[target] += 1
        params.append(pytest.param(name, marks=marks))
    return params


@pytest.mark.parametrize("name", _params())
@pytest.mark.usefixtures("bounded")
def test_abuse_is_a_clear_error_naming_the_culprit(name: str) -> None:
    call, culprit = ABUSES[name]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Gymnasium's checker warns before some of these
        with pytest.raises(CLEAR) as caught:
            call()
    assert re.search(culprit, str(caught.value)), f"{name}: {caught.value!r}"
    assert len(str(caught.value)) <= 600, f"{name}: message of {len(str(caught.value))} chars"


def test_scenario_errors_are_value_errors() -> None:
    # callers may catch one kind for every bad input of the loader
    assert issubclass(ScenarioError, ValueError)
