"""API: the SB3 adapter (:class:`dg_env.envs.sb3.DirectionalGyroSB3VecEnv`).

It marks time-outs as SB3 expects, a seed then a reset is deterministic, and PPO learns on it.
Warnings are errors here.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from env_helpers import HORIZON, random_actions, warnings_are_errors
from stable_baselines3 import PPO

from dg_env import ENV_ID
from dg_env.envs.sb3 import DirectionalGyroSB3VecEnv
from dg_env.scenarios import load_scenario


@pytest.fixture(autouse=True)
def _warnings_are_errors() -> Iterator[None]:
    # every test here runs with warnings as errors: a checker's warning is a failure
    with warnings_are_errors():
        yield


# ------------------------------------------------------------------ SB3 adapter


def test_sb3_adapter_marks_time_outs() -> None:
    n_envs = 3
    venv = DirectionalGyroSB3VecEnv(num_envs=n_envs, scenario="paper")
    venv.seed(40)
    venv.reset()
    singles = [gym.make(ENV_ID) for _ in range(n_envs)]
    for i, env in enumerate(singles):
        env.reset(seed=40 + i)
    zero = np.zeros((n_envs, 3), np.float32)
    for t in range(HORIZON):
        obs, _, dones, infos = venv.step(zero)
        last = [env.step(zero[i])[0] for i, env in enumerate(singles)]
        assert dones.tolist() == [t == HORIZON - 1] * n_envs
    for i, info in enumerate(infos):
        assert info["TimeLimit.truncated"] is True
        assert np.array_equal(info["terminal_observation"], last[i])
        # the returned obs already starts the next episode (SB3's autoreset)
        assert np.array_equal(np.asarray(obs)[i], singles[i].reset()[0])


def test_sb3_adapter_seed_then_reset_is_deterministic() -> None:
    actions = random_actions(5, (50, 4, 3))

    def run(seed: int) -> np.ndarray:
        venv = DirectionalGyroSB3VecEnv(num_envs=4, scenario="nominal")
        venv.seed(seed)
        out = [np.asarray(venv.reset())]
        out += [np.asarray(venv.step(a)[0]) for a in actions]
        return np.stack(out)

    assert np.array_equal(run(9), run(9))
    assert not np.array_equal(run(9), run(10))


@pytest.mark.slow
def test_ppo_learns_on_sb3_adapter() -> None:
    # (imported here: the rest of this file needs neither the agents nor the evaluation)
    from dg_env.agents import make_agent
    from dg_env.agents.sb3_agent import SB3Agent
    from dg_env.analysis.rollout import rollout
    from dg_env.analysis.statistics import paired_difference

    torch.set_num_threads(1)
    scenario = load_scenario("paper")
    venv = DirectionalGyroSB3VecEnv(num_envs=8, scenario=scenario)
    model = PPO(
        "MlpPolicy",
        venv,
        n_steps=64,
        batch_size=128,
        learning_rate=1e-3,
        gamma=0.6,  # as configs/train/ppo.yaml: a correction acts on the next step's error
        gae_lambda=0.9,
        policy_kwargs={"log_std_init": -1.0, "net_arch": [32, 32]},
        seed=0,
        device="cpu",
    )

    def returns(agent: Any) -> np.ndarray:
        # 32 held-out episodes (seeds 10⁶ …; training uses 0 … 7), the policy deterministic
        return rollout(agent, scenario, 32, 1_000_000).rewards.sum(axis=1)

    untrained = returns(SB3Agent.from_model(model, None))
    model.learn(2048)
    trained = returns(SB3Agent.from_model(model, None))
    zero = returns(make_agent("zero", scenario))
    # Measured over training seeds 0-7 (this test's 2048 steps, about 1 s): the trained mean
    # return is -290 … -410 (fixed gains: -321), the zero policy's -10 395 and the untrained
    # policy's -3 900 … -75 000, a paired gain over it of 4.4 to 80 standard errors. Asserted:
    # a cost 10x lower than no feedback, and a gain over the untrained policy > 3 s.e.
    assert trained.mean() > 0.1 * zero.mean(), (trained.mean(), zero.mean())
    gain = paired_difference(trained, untrained)
    assert gain.mean > 3 * gain.se, gain
