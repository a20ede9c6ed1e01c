"""The weave env (``DirectionalGyroWeave-v0``, :mod:`dg_env.sim.weave_route`): active sensing.

- Exact: with the fourth action at zero the weave env is ``DirectionalGyro-v1`` bit for bit
  (observations, rewards, true states, autoresets included); the single env is the vector env
  of one; a held heading offset gives V_E = V sin(ψ + δψ) in the observation and the model,
  and the cross-track distance its closed form.
- Statistical: under a weave the filter stays consistent where its prior is exact
  (``weave-randomized``: the final normalized γ error has mean 1, a χ² test at a false-alarm
  rate of 1e-4); near 0° heading a periodic weave with lqg reduces the heading error against
  no weave (paired one-sided test, false-alarm rate 1e-4).
- API: Gymnasium's and SB3's env checkers, the registrations, clear errors for a scenario
  without a weave section, bad actions, a weave without a route.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from scipy import stats
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import dg_env
from dg_env.agents import make_agent
from dg_env.agents.weave_agents import NoWeave, PeriodicWeave, WeaveAgent
from dg_env.analysis.rollout import rollout_weave
from dg_env.envs.vector import DirectionalGyroVectorEnv
from dg_env.envs.weave import WeaveEnv, WeaveVectorEnv
from dg_env.params import DEG
from dg_env.scenarios import ScenarioError, load_scenario

ALPHA = 1e-4
WEAVE_SCENARIOS = ("weave-heading-1deg", "weave-heading-179deg", "weave-randomized")


@pytest.mark.parametrize("scenario", WEAVE_SCENARIOS)
def test_zero_heading_rate_is_v1_bit_for_bit(scenario: str) -> None:
    n = 6
    weave, plain = (
        WeaveVectorEnv(n, scenario),
        DirectionalGyroVectorEnv(n, scenario, observe_limits=True),
    )
    ow, _ = weave.reset(seed=11)
    op, _ = plain.reset(seed=11)
    assert ow[:, :28].tobytes() == op.tobytes()
    rng = np.random.default_rng(0)
    ended = 0
    for _ in range(650):  # two autoresets per env (300-step episodes)
        a = rng.uniform(-1.3, 1.3, (n, 3))
        ow, rw, tw, uw, iw = weave.step(np.concatenate([a, np.zeros((n, 1))], axis=1))
        op, rp, tp, up, ip = plain.step(a)
        assert ow[:, :28].tobytes() == op.tobytes()
        assert rw.tobytes() == rp.tobytes()
        assert iw["true_state"].tobytes() == ip["true_state"].tobytes()
        assert np.array_equal(tw, tp) and np.array_equal(uw, up)
        assert np.array_equal(iw["n_clipped"], ip["n_clipped"])
        assert not ow[:, 28:30].any()  # on the route
        ended += int((tw | uw).sum())
    assert ended >= 2 * n  # every env autoreset at least twice


def test_single_env_is_the_vector_env_of_one_while_weaving() -> None:
    single, vector = WeaveEnv("weave-randomized"), WeaveVectorEnv(1, "weave-randomized")
    o1, _ = single.reset(seed=4)
    o2, _ = vector.reset(seed=4)
    assert o1.tobytes() == o2[0].tobytes()
    rng = np.random.default_rng(1)
    for _ in range(300):
        a = rng.uniform(-1, 1, 4)
        o1, r1, _, u1, i1 = single.step(a)
        o2, r2, t2, u2, i2 = vector.step(a[None])
        obs2 = i2["final_obs"][0] if (t2 | u2)[0] else o2[0]
        assert o1.tobytes() == obs2.tobytes()
        assert r1 == r2[0]
        assert i1["cross_track_m"] == (i2["final_info"] if u2[0] else i2)["cross_track_m"][0]
    assert u1 and u2[0]


def test_a_held_heading_offset_moves_the_velocity_and_the_cross_track_exactly() -> None:
    sc = load_scenario("weave-heading-1deg")
    env = WeaveVectorEnv(1, sc)
    env.reset(seed=0)
    r_max = sc.weave.heading_rate_limit_rad
    assert r_max is not None
    h, v, psi = sc.episode.dt_s, sc.vehicle.speed_mps, sc.vehicle.heading_rad
    # one step at the full rate, then straight on at the offset δ = r_max h
    obs, *_, info = env.step(np.array([[0.0, 0.0, 0.0, 1.0]]))
    delta = r_max * h
    e = h * v * np.sin(0.5 * delta)
    for _ in range(1, 20):
        obs, *_, info = env.step(np.zeros((1, 4)))
        e += h * v * np.sin(delta)
        assert info["cross_track_m"][0] == pytest.approx(e, rel=1e-12)
    em = env._state.episode
    assert em is not None
    # the observation's V_E (÷ 10) and sin ψ, and the model's H, at the actual heading
    assert obs[0, 19] == pytest.approx(v * np.sin(psi + delta) / 10, rel=1e-6)
    assert obs[0, 21] == pytest.approx(np.sin(psi + delta), rel=1e-6)
    assert em.H[0, 1, 1] == pytest.approx(-v * np.sin(psi + delta), rel=1e-9)
    assert obs[0, 28] == pytest.approx(delta, rel=1e-6)
    assert obs[0, 29] == pytest.approx(e / 1000, rel=1e-6)


def test_the_filter_stays_consistent_while_weaving() -> None:
    # weave-randomized draws every error from the filter's prior: the filter is exact, under a
    # weave as on the route, so E[(γ − γ̂)² / σ_γ²] = 1 at every step
    sc = load_scenario("weave-randomized")
    n = 2000
    env = WeaveVectorEnv(n, sc)
    obs, _ = env.reset(seed=123)
    agent = WeaveAgent(make_agent("lqg", sc), PeriodicWeave(sc, 15 * DEG, 30.0))
    largest = 0.0
    for _ in range(sc.n_steps - 1):
        obs, *_, info = env.step(agent.predict(obs)[0])
        largest = max(largest, float(np.abs(obs[:, 28]).max()))
    assert largest > 10 * DEG  # it weaved
    err = info["true_state"][:, 1] - env._state.x_hat[:, 1]
    sigma = np.sqrt(env._state.P[:, 1, 1])
    nees = float(np.sum((err / sigma) ** 2))
    lo, hi = stats.chi2.ppf([ALPHA / 2, 1 - ALPHA / 2], n)
    assert lo < nees < hi, nees / n


@pytest.mark.parametrize("scenario", ["weave-heading-1deg", "weave-heading-179deg"])
def test_a_periodic_weave_reduces_the_heading_error_near_the_axis(scenario: str) -> None:
    # paired, one-sided: the mean per-episode γ² with the weave is lower than without it
    sc = load_scenario(scenario)
    lqg = make_agent("lqg", sc)
    still = rollout_weave(WeaveAgent(lqg, NoWeave(sc)), sc, 100, 77)
    weave = rollout_weave(WeaveAgent(lqg, PeriodicWeave(sc, 10 * DEG, 30.0)), sc, 100, 77)
    d = np.nanmean(still.gamma_arcmin**2, axis=1) - np.nanmean(weave.gamma_arcmin**2, axis=1)
    t = d.mean() / (d.std(ddof=1) / np.sqrt(len(d)))
    assert t > stats.t.ppf(1 - ALPHA, len(d) - 1), t
    # and the filter learns γ: its final σ_γ is below a fifth of the route's
    assert np.nanmean(weave.sigma_gamma_arcmin[:, -1]) < 0.2 * np.nanmean(
        still.sigma_gamma_arcmin[:, -1]
    )


def test_gymnasium_and_sb3_checkers_pass() -> None:
    gym_check_env(gym.make(dg_env.ENV_ID_WEAVE).unwrapped)
    sb3_check_env(WeaveEnv("weave-heading-1deg"), warn=True)


def test_registrations_and_spaces() -> None:
    env = gym.make(dg_env.ENV_ID_WEAVE)
    assert env.unwrapped.scenario.name == "weave-heading-1deg"
    assert env.action_space.shape == (4,) and env.observation_space.shape == (31,)
    for name, env_id in dg_env.WEAVE_SCENARIO_IDS.items():
        vec = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point")
        obs, _ = vec.reset(seed=0)
        assert vec.unwrapped.scenario.name == name and obs.shape == (3, 31)
    # the three-action suite is unchanged: no weave scenario among its bundled ones
    assert not set(dg_env.WEAVE_SCENARIO_IDS) & set(dg_env.bundled_scenarios())


def test_clear_errors(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="no weave section"):
        WeaveEnv("paper")
    with pytest.raises(ValueError, match="no weave section"):
        WeaveVectorEnv(2, "nominal")
    env = WeaveVectorEnv(2, "weave-heading-1deg")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(2, 4\)"):
        env.step(np.zeros((2, 3)))
    bad = np.zeros((2, 4))
    bad[1, 3] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        env.step(bad)
    # a clipped heading rate is counted like a clipped correction
    _, _, _, _, info = env.step(np.array([[0, 0, 0, 2.0], [0, 0, 0, 0.5]]))
    assert info["n_clipped"].tolist() == [1, 0]
    path = tmp_path / "bad.yaml"
    path.write_text("extends: paper\nweave:\n  heading_rate_limit_dps: 3.0\n")
    with pytest.raises(ScenarioError, match=r"weave: needs randomize\.trajectory"):
        load_scenario(path)


@pytest.mark.parametrize("rate_dps", [0.01, 45.0])
def test_the_rate_limits_bounds_give_observations_inside_the_box(
    tmp_path: Path, rate_dps: float
) -> None:
    # each end of the documented range of heading_rate_limit_dps, over a 300-step episode of
    # random actions, the corners among them
    path = tmp_path / "weave.yaml"
    path.write_text(f"extends: weave-heading-1deg\nweave:\n  heading_rate_limit_dps: {rate_dps}\n")
    env = WeaveVectorEnv(4, str(path))
    space = env.single_observation_space
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=0)
    for k in range(300):
        assert np.isfinite(obs).all() and all(space.contains(o) for o in obs), (k, obs[:, 28:])
        action = rng.choice([-1.0, 1.0], size=(4, 4)) if k % 2 else rng.uniform(-1, 1, (4, 4))
        obs, *_ = env.step(action)


def test_a_rate_limit_below_the_documented_range_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "weave.yaml"
    path.write_text("extends: weave-heading-1deg\nweave:\n  heading_rate_limit_dps: 0.001\n")
    with pytest.raises(ScenarioError, match=r"heading_rate_limit_dps"):
        load_scenario(path)


def test_a_trained_weave_policy_loads_without_pickles_and_ships(tmp_path: Path) -> None:
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from dg_env.agents.vecnormalize_stats import vecnormalize_json
    from dg_env.agents.weave_agents import WeavePolicy
    from dg_env.envs.sb3 import DirectionalGyroSB3VecEnv
    from dg_env.training.export import export_weave_agent

    venv = VecNormalize(DirectionalGyroSB3VecEnv(vector_env=WeaveVectorEnv(4, "weave-randomized")))
    venv.seed(0)
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, seed=0)
    model.learn(128)
    run = tmp_path / "weave__ppo__0__x"
    run.mkdir()
    model.save(run / "model.zip")
    (run / "vecnormalize.json").write_text(vecnormalize_json(venv))
    (run / "run.json").write_text('{"args": {"seed": "0"}, "final_evaluation": {}}')
    obs, _ = WeaveVectorEnv(5, "weave-heading-1deg").reset(seed=0)
    loaded = WeavePolicy(run / "model.zip")
    action, _ = loaded.predict(obs)
    expected, _ = model.predict(venv.normalize_obs(obs), deterministic=True)
    assert action.shape == (5, 4)
    np.testing.assert_allclose(action, np.clip(expected, -1, 1), rtol=0, atol=1e-6)
    shipped = export_weave_agent(run, tmp_path / "ppo-weave-seed0", "train/ppo_weave.py")
    again, _ = WeavePolicy(shipped / "model.zip").predict(obs)
    assert again.tobytes() == action.tobytes()
    assert (shipped / "agent.json").is_file()
    with pytest.raises(ValueError, match=r"\(31,\)"):
        from dg_env.agents.sb3_agent import SB3Agent

        SB3Agent(run / "model.zip")  # a weave model is not a three-action agent


def test_the_off_policy_recipe_explores_all_four_actions() -> None:
    # td3-weave.yaml's Gaussian exploration noise has one entry per action of the weave env
    # (the three-action recipes keep three)
    from stable_baselines3 import TD3

    from dg_env.envs.weave import WEAVE_ACTION_DIM
    from dg_env.files.package_data import TRAIN_CONFIG_DIR
    from dg_env.training.hyperparameters import load_hyperparameters

    weave = load_hyperparameters(TRAIN_CONFIG_DIR / "td3-weave.yaml", TD3, WEAVE_ACTION_DIM)
    noise = weave.algo_kwargs["action_noise"]
    assert noise().shape == (WEAVE_ACTION_DIM,) and weave.algo_kwargs["gamma"] == 0.98
    nominal = load_hyperparameters(TRAIN_CONFIG_DIR / "td3.yaml", TD3)
    assert nominal.algo_kwargs["action_noise"]().shape == (3,)
