"""``policy: GainScheduledPolicy`` (dg_env.agents.policies): the mean action μ = K(c) ȳ, linear
in small estimates, with gains set by the rest of the observation.

- Exact: μ is K(c) ȳ, ȳ = b tanh(y / b) of the estimate y in the units of ESTIMATE_UNITS, so
  it is 0 where the estimate is 0 and linear in small estimates for a fixed context; the first
  policy is the paper's law; the learned gains (own error and drifts) stay in their boxes, the
  others are the paper's, and the LQG law is of the class; the mean action is the extractor's
  output.
- API: a hyperparameter file names it (and must leave the observation unnormalized); the safe
  loader rebuilds a saved one, which acts as the model does; a non-flat space is refused.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
import yaml
from stable_baselines3 import PPO

import dg_env
from dg_env.agents.fixed_gain import FixedGainAgent
from dg_env.agents.lqg import LQGAgent
from dg_env.agents.policies import (
    ESTIMATE_BOUND,
    ESTIMATE_UNITS,
    INTEGRATOR_ROW,
    OWN_ERROR,
    GainScheduledPolicy,
    base_gains,
    learned_gains,
)
from dg_env.agents.sb3_agent import SB3Agent
from dg_env.params import ControlLimits
from dg_env.physics.model import StateIndex
from dg_env.scenarios import load_scenario
from dg_env.task.spaces import OBS_ESTIMATE, OBS_STATE_SCALE, REFERENCE_LIMITS
from dg_env.training import TrainingError
from dg_env.training.hyperparameters import load_hyperparameters

KWARGS = {"net_arch": {"pi": [16, 16], "vf": [16]}, "log_std_init": -1.0}


def _model(env_id: str = dg_env.ENV_ID_V1) -> PPO:
    return PPO(GainScheduledPolicy, gym.make(env_id), policy_kwargs=KWARGS, device="cpu", seed=0)


def _observations(n: int = 32) -> np.ndarray:
    env = gym.make(dg_env.ENV_ID_V1)
    obs, _ = env.reset(seed=3)
    rows = []
    rng = np.random.default_rng(0)
    for _ in range(n):
        obs, *_ = env.step(rng.uniform(-0.05, 0.05, 3).astype(np.float32))
        rows.append(obs)
    return np.array(rows)


def _mean(model: PPO, obs: np.ndarray) -> np.ndarray:
    with torch.no_grad():
        dist = model.policy.get_distribution(torch.as_tensor(obs))
        return dist.distribution.mean.numpy()


def test_the_mean_action_is_the_gains_times_the_estimate() -> None:
    model = _model()
    # trained a little, so that K depends on the context
    for p in model.policy.mlp_extractor.gain_head.parameters():
        torch.nn.init.normal_(p, std=0.5)
    obs = _observations()
    extractor = model.policy.mlp_extractor
    with torch.no_grad():
        K = extractor.gains(torch.as_tensor(obs)).numpy()
    y = obs[:, OBS_ESTIMATE] / (OBS_STATE_SCALE * ESTIMATE_UNITS)
    bounded = ESTIMATE_BOUND * np.tanh(y / ESTIMATE_BOUND)
    np.testing.assert_allclose(
        _mean(model, obs), np.einsum("nij,nj->ni", K, bounded), rtol=1e-4, atol=1e-7
    )
    assert np.ptp(K, axis=0).max() > 0.01  # the gains vary with the context
    assert np.abs(y).max() > ESTIMATE_BOUND  # some entries are bounded
    # zero where the estimate is zero, linear in small estimates for a fixed context
    zero = obs.copy()
    zero[:, OBS_ESTIMATE] = 0.0
    assert np.all(_mean(model, zero) == 0.0)
    small, double = obs.copy(), obs.copy()
    small[:, OBS_ESTIMATE] *= 1e-3
    double[:, OBS_ESTIMATE] *= 2e-3
    np.testing.assert_allclose(_mean(model, double), 2 * _mean(model, small), rtol=1e-4, atol=1e-9)


def test_the_first_policy_is_its_base_law() -> None:
    model = _model()
    assert isinstance(model.policy.action_net, torch.nn.Identity)
    obs = _observations()
    y = obs[:, OBS_ESTIMATE] / (OBS_STATE_SCALE * ESTIMATE_UNITS)
    mean = _mean(model, obs)
    # the paper's law in the default limits' units, to ΔK ~ GAIN_INIT_SCALE
    paper = FixedGainAgent(ControlLimits()).act(obs[:, :25].astype(float))
    np.testing.assert_allclose(mean, paper, atol=0.05 * np.abs(y).max())
    assert np.abs(paper).max() > 0.05 * np.abs(y).max()  # the comparison is not of zeros
    # z = 0 is the paper's gains exactly (to float32)
    extractor = model.policy.mlp_extractor
    for p in extractor.gain_head.parameters():
        torch.nn.init.zeros_(p)
    with torch.no_grad():
        K = extractor.gains(torch.as_tensor(obs)).numpy()
    np.testing.assert_allclose(K, np.broadcast_to(base_gains(), K.shape), atol=1e-6)


def test_the_learned_gains_stay_in_their_boxes_and_the_optimum_is_inside() -> None:
    model = _model()
    extractor = model.policy.mlp_extractor
    for p in extractor.gain_head.parameters():  # a network far from its start
        torch.nn.init.normal_(p, std=20.0)
    with torch.no_grad():
        K = extractor.gains(torch.as_tensor(_observations())).numpy()
    rows, cols, low, high = learned_gains()
    # each torquer's own error and drifts: 3 gains a row, the integrator none
    assert sorted(zip(rows.tolist(), cols.tolist(), strict=True)) == [
        (0, StateIndex.BETA), (0, StateIndex.OMEGA_X_S), (0, StateIndex.OMEGA_X_R),
        (1, StateIndex.GAMMA), (1, StateIndex.OMEGA_Z_S), (1, StateIndex.OMEGA_Z_R),
    ]  # fmt: skip
    learned = K[:, rows, cols]
    low32, high32 = low.astype(np.float32), high.astype(np.float32)  # K's dtype
    assert np.all((learned >= low32) & (learned <= high32))
    # the saturated network sits at the ends of the boxes, both ends reached
    at_low, at_high = learned < low + 0.01 * (high - low), learned > high - 0.01 * (high - low)
    assert (at_low | at_high).mean() > 0.5 and at_low.any() and at_high.any()
    # every other gain is the paper's, whatever the network
    others = np.ones((3, 9), dtype=bool)
    others[rows, cols] = False
    paper = base_gains().astype(np.float32)
    assert np.all(K[:, others] == paper[others])
    # a correction's gain on its own error keeps (1 + K) per second stable
    own = np.array([OWN_ERROR[r] == c for r, c in zip(rows, cols, strict=True)])
    assert own.sum() == 2 and np.all((low[own] > -2.0) & (high[own] <= 0.0))
    # the LQG law of nominal, in the policy's units, is of the class: inside, 0 elsewhere
    lqg = LQGAgent(load_scenario("nominal"))
    for k in (0, 150, 299):
        G = -lqg.control_gains_si(k) * ESTIMATE_UNITS / REFERENCE_LIMITS[:, None]
        assert np.all((low < G[rows, cols]) & (G[rows, cols] < high))
        assert np.abs(G[others]).max() < 1e-3


@pytest.mark.parametrize("learn_integrator", [False, True])
def test_the_integrator_gain_is_the_papers_unless_learned(learn_integrator: bool) -> None:
    kwargs = {**KWARGS, "learn_integrator": learn_integrator}
    model = PPO(GainScheduledPolicy, gym.make(dg_env.ENV_ID_V1), policy_kwargs=kwargs, device="cpu")
    for p in model.policy.mlp_extractor.gain_head.parameters():
        torch.nn.init.normal_(p, std=0.5)
    with torch.no_grad():
        K = model.policy.mlp_extractor.gains(torch.as_tensor(_observations(8))).numpy()
    base = base_gains().astype(np.float32)  # the buffer's dtype
    # the torquer rows are learned either way
    assert np.abs(K[:, :INTEGRATOR_ROW] - base[:INTEGRATOR_ROW]).max() > 0.1
    row = K[:, INTEGRATOR_ROW] - base[INTEGRATOR_ROW]
    own = OWN_ERROR[INTEGRATOR_ROW]
    assert (np.abs(row[:, own]).max() > 0.01) if learn_integrator else np.all(row == 0.0)
    assert np.all(np.delete(row, own, axis=1) == 0.0)  # its other gains are the paper's


def test_a_saved_policy_is_rebuilt_safely_and_acts_as_the_model(tmp_path: Path) -> None:
    model = _model()
    model.learn(64)
    model.save(tmp_path / "model.zip")
    agent = SB3Agent(tmp_path / "model.zip")  # no pickle read
    assert isinstance(agent.model.policy, GainScheduledPolicy)
    obs = _observations(8)
    np.testing.assert_array_equal(agent.predict(obs)[0], model.predict(obs, deterministic=True)[0])


def test_a_hyperparameter_file_names_it_with_raw_observations(tmp_path: Path) -> None:
    path = tmp_path / "gs.yaml"
    path.write_text(
        yaml.safe_dump({"policy": "GainScheduledPolicy", "normalize": {"norm_obs": False}})
    )
    assert load_hyperparameters(path, PPO).policy is GainScheduledPolicy
    path.write_text(yaml.safe_dump({"policy": "GainScheduledPolicy", "normalize": True}))
    with pytest.raises(TrainingError, match="norm_obs: false") as info:
        load_hyperparameters(path, PPO)
    assert str(path) in str(info.value)


def test_a_non_flat_observation_or_other_actions_are_refused() -> None:
    space = gym.spaces.Box(-1, 1, (4, 4))
    with pytest.raises(ValueError, match="flat observation"):
        GainScheduledPolicy(space, gym.spaces.Box(-1, 1, (3,)), lambda _: 3e-4)
    with pytest.raises(ValueError, match="shape"):  # the weave env's four actions
        GainScheduledPolicy(
            gym.spaces.Box(-1, 1, (28,)), gym.spaces.Box(-1, 1, (4,)), lambda _: 3e-4
        )
