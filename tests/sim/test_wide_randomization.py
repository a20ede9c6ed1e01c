"""The wide randomization (``randomized-wide``) and the v1 observation.

- Exact: an episode with a drawn outage runs the filter of the fixed scenario with that
  outage written in (σ to rounding); the applied correction is the action times the episode's
  own drawn limits; v1's first 25 entries are v0's bit for bit, and its last 3 the limits.
- Statistical: the stop, axis-heading, outage and mismatch frequencies and the log-uniform
  limit factors follow their documented laws (binomial and Kolmogorov-Smirnov tests, each at
  a false-alarm rate of 1e-4).
- API: a scenario without the new options draws exactly what it drew before (one uniform
  call); the agents act on v1 observations in each episode's own limits; the registrations.
"""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
from conftest import seeded_rngs
from scipy import stats

import dg_env
from dg_env import ENV_ID, ENV_ID_V1
from dg_env.agents import make_agent
from dg_env.envs.vector import DirectionalGyroVectorEnv
from dg_env.params import ControlLimits, Outage, Vehicle
from dg_env.scenarios import ScenarioError, load_scenario, scenario_from_dict
from dg_env.sim.plan import compile_scenario
from dg_env.sim.randomize import N_VALUES, VALUE_NAMES, draw_values
from dg_env.sim.step import filter_sigma, reset_batch, step_batch
from dg_env.task.spaces import OBS_DIM, OBS_DIM_V1, OBS_GNSS, OBS_LIMITS, REFERENCE_LIMITS

WIDE = "randomized-wide"
N_DRAWS = 4000
ALPHA = 1e-4


def _binomial_ok(hits: int, n: int, p: float) -> bool:
    # two-sided exact binomial test at ALPHA
    return bool(stats.binomtest(hits, n, p).pvalue > ALPHA)


def test_value_names_match_the_layout() -> None:
    assert len(VALUE_NAMES) == N_VALUES == 11


def test_draws_follow_their_documented_laws() -> None:
    sc = load_scenario(WIDE)
    rz = sc.randomize
    values = np.stack([draw_values(rng, sc) for rng in seeded_rngs(11, N_DRAWS)])
    speed, psi = values[:, 2], values[:, 1]
    # a stop: speed exactly 0 with stop_probability (a drawn speed is 0 with probability 0)
    assert _binomial_ok(int(np.sum(speed == 0.0)), N_DRAWS, rz.stop_probability)
    # axis headings: within the window of 0 or π; the uniform draw lands there with
    # probability 4·width / 2π as well
    width = rz.heading_axis_width_rad
    near = np.minimum(np.abs(psi), np.minimum(np.abs(psi - np.pi), np.abs(psi - 2 * np.pi)))
    p_axis = rz.heading_axis_probability
    p_near = p_axis + (1 - p_axis) * 4 * width / (2 * np.pi)
    assert _binomial_ok(int(np.sum(near <= width)), N_DRAWS, p_near)
    # the limit factors: log-uniform on the range, each axis
    lo, hi = np.log(rz.control_limit_scale[0]), np.log(rz.control_limit_scale[1])  # type: ignore[index]
    for j in range(5, 8):
        logs = np.log(values[:, j])
        assert np.all((logs >= lo - 1e-12) & (logs <= hi + 1e-12))
        assert stats.kstest(logs, "uniform", args=(lo, hi - lo)).pvalue > ALPHA
    # an outage with outage_probability, its length uniform, inside the episode
    start, end = values[:, 8], values[:, 9]
    has = end > start
    assert _binomial_ok(int(has.sum()), N_DRAWS, rz.outage_probability)
    d_lo, d_hi = rz.outage_duration_s  # type: ignore[misc]
    lengths = (end - start)[has]
    assert stats.kstest(lengths, "uniform", args=(d_lo, d_hi - d_lo)).pvalue > ALPHA
    assert np.all(start >= 0.0) and np.all(end <= sc.n_steps * sc.episode.dt_s + 1e-9)
    # the filter keeps the nominal levels with mismatch_probability
    assert set(np.unique(values[:, 10])) <= {0.0, 1.0}
    assert _binomial_ok(int(np.sum(values[:, 10] == 0.0)), N_DRAWS, rz.mismatch_probability)


def test_a_scenario_without_the_new_options_draws_as_before() -> None:
    # one uniform call over the five ranges, nothing more: the stream after it is untouched
    sc = load_scenario("randomized")
    for a, b in zip(seeded_rngs(5, 20), seeded_rngs(5, 20), strict=True):
        values = draw_values(a, sc)
        ranges = np.array(sc.randomize.ranges)
        np.testing.assert_array_equal(values[:5], b.uniform(ranges[:, 0], ranges[:, 1]))
        assert a.random() == b.random()


def test_control_is_the_action_in_the_episodes_own_limits() -> None:
    env = DirectionalGyroVectorEnv(num_envs=64, scenario=WIDE)
    _, info = env.reset(seed=7)
    factors = info["randomized"][:, 5:8]
    action = np.tile(np.array([0.5, -0.25, 0.125], np.float32), (64, 1))
    _, _, _, _, info = env.step(action)
    u_nominal = np.array([ControlLimits().omega_x_radps, ControlLimits().omega_z_radps, 0.1])
    np.testing.assert_array_equal(info["control"], action * (u_nominal * factors))
    assert np.ptp(factors[:, 1]) > 1.0  # the factors do differ between the envs


def _episode_with_outage(seed: int) -> tuple[np.random.Generator, np.ndarray]:
    # a seed whose first episode has an outage and a filter that knows the levels
    sc = load_scenario(WIDE)
    for s in range(seed, seed + 200):
        rng = seeded_rngs(s, 1)[0]
        values = draw_values(rng, sc)
        if values[9] - values[8] > 30.0 and values[10] == 1.0 and values[2] > 1.0:
            return seeded_rngs(s, 1)[0], values
    raise AssertionError("no seed with an outage in 200")  # P ≈ (1 − 0.2)^200


def test_a_drawn_outage_runs_the_filter_of_that_fixed_outage() -> None:
    # the episode's values, legs and outage written into a fixed scenario: the same P
    sc = load_scenario(WIDE)
    rng, v = _episode_with_outage(100)
    core = compile_scenario(sc)
    state = reset_batch(core, [rng])
    assert state.episode is not None and np.array_equal(state.episode.values[0], v)
    fixed = _fixed_legs(sc, v, state.episode.legs[0])
    fixed = fixed.replace(
        gnss=dataclasses.replace(
            fixed.gnss, outages=(Outage(start_s=v[8], duration_s=v[9] - v[8]),)
        )
    )
    oracle = compile_scenario(fixed).cov.sigma_post
    D = oracle[0]
    out = 0
    for k in range(sc.n_steps):
        state, res = step_batch(core, state, np.zeros((1, 3)))
        np.testing.assert_allclose(filter_sigma(core, state)[0] / D, oracle[k + 1] / D, rtol=1e-9)
        if not fixed.gnss.available((k + 1) * sc.episode.dt_s):
            assert res.innovation[0, 1] == 0.0
            out += 1
    assert out >= 30


def test_the_gnss_flag_is_zero_inside_the_drawn_outage() -> None:
    sc = load_scenario(WIDE)
    n = 64
    venv = DirectionalGyroVectorEnv(num_envs=n, scenario=WIDE)
    obs, info = venv.reset(seed=9)
    start, end = info["randomized"][:, 8], info["randomized"][:, 9]
    assert np.sum(end > start) >= 5  # binomial(64, 0.33): P(< 5) ≈ 1e-5
    zeros = 0
    for k in range(sc.n_steps - 1):
        t = k * sc.episode.dt_s
        np.testing.assert_array_equal(obs[:, OBS_GNSS], ~((start <= t) & (t < end)))
        zeros += int(np.sum(obs[:, OBS_GNSS] == 0.0))
        obs, *_ = venv.step(np.zeros((n, 3), np.float32))
    assert zeros > 0


def test_v1_is_v0_and_the_limits() -> None:
    for scenario in ("paper", "torquer-limited", WIDE):
        v0 = DirectionalGyroVectorEnv(num_envs=16, scenario=scenario)
        v1 = DirectionalGyroVectorEnv(num_envs=16, scenario=scenario, observe_limits=True)
        o0, _ = v0.reset(seed=3)
        o1, info = v1.reset(seed=3)
        assert o0.shape == (16, OBS_DIM) and o1.shape == (16, OBS_DIM_V1)
        actions = np.random.default_rng(0).uniform(-0.1, 0.1, (400, 16, 3)).astype(np.float32)
        for a in actions:
            np.testing.assert_array_equal(o1[:, :OBS_DIM], o0)
            sc = v1.scenario
            factors = info["randomized"][:, 5:8] if sc.randomize.is_set else np.ones((16, 3))
            u_max = np.array([sc.limits.omega_x_radps, sc.limits.omega_z_radps, 0.1])
            u_max = u_max * np.array([1.0, 1.0, sc.limits.accel_mps2 / 0.1]) * factors
            np.testing.assert_allclose(
                o1[:, OBS_LIMITS], np.log10(u_max / REFERENCE_LIMITS), rtol=1e-6, atol=1e-6
            )
            o0, *_ = v0.step(a)
            o1, _, _, _, info = v1.step(a)
        assert v1.single_observation_space.contains(o1[0])


def test_v1_ids_are_registered_for_every_scenario() -> None:
    assert set(dg_env.SCENARIO_IDS_V1) == set(dg_env.SCENARIO_IDS)
    env = gym.make(dg_env.SCENARIO_IDS_V1[WIDE])
    obs, _ = env.reset(seed=0)
    assert obs.shape == (OBS_DIM_V1,) and env.unwrapped.scenario.name == WIDE
    assert gym.make(ENV_ID_V1).observation_space.shape == (OBS_DIM_V1,)
    with pytest.raises(ValueError, match="observe_limits must be True or False"):
        gym.make(ENV_ID, observe_limits="yes")


@pytest.mark.parametrize("name", ["fixed-gain", "lqg"])
def test_agents_act_in_each_episodes_own_limits(name: str) -> None:
    # the agent's correction in SI does not depend on the limits it is given (to the float32
    # rounding of the observed limits), as long as nothing clips
    agent = make_agent(name, "nominal")
    env = DirectionalGyroVectorEnv(num_envs=256, scenario=WIDE, observe_limits=True)
    obs, _ = env.reset(seed=21)
    same = make_agent(name, "nominal")
    a_v1, _ = agent.predict(obs)
    a_v0, _ = same.predict(obs[:, :OBS_DIM])
    u_max_rows = REFERENCE_LIMITS * 10.0 ** obs[:, OBS_LIMITS].astype(float)
    u_agent = a_v0.astype(float) * agent.limits_vector  # type: ignore[operator]
    u_rows = a_v1.astype(float) * u_max_rows
    inside = (np.abs(a_v1) < 1.0) & (np.abs(a_v0) < 1.0)
    assert inside.sum() > 100
    np.testing.assert_allclose(u_rows[inside], u_agent[inside], rtol=1e-5, atol=1e-12)


def test_option_errors_name_the_key() -> None:
    raw = dataclasses.asdict(load_scenario(WIDE))
    raw["randomize"] = {**raw["randomize"], "outage_duration_s": None}
    with pytest.raises(ScenarioError, match="outage_probability, outage_duration_s: give both"):
        scenario_from_dict(raw)


def test_axis_headings_reach_the_model() -> None:
    # V_E = V sin ψ of the drawn heading is what the env observes, and its H of the first
    # step uses V_E at that step's end, t_1 = h, which the legs' turns and speed changes move
    # from V sin ψ by at most ((V + a h) max |ψ̇| + max |a|) h
    sc = load_scenario(WIDE)
    env = DirectionalGyroVectorEnv(num_envs=500, scenario=WIDE)
    obs, info = env.reset(seed=0)
    v = info["randomized"]
    near = np.abs(np.sin(v[:, 1])) <= np.sin(sc.randomize.heading_axis_width_rad)
    assert near.sum() > 50  # binomial(500, ≥ 0.25): P(≤ 50) < 1e-12
    np.testing.assert_allclose(obs[:, 19], 0.1 * v[:, 2] * np.sin(v[:, 1]), rtol=1e-5, atol=1e-6)
    em = env._state.episode
    assert em is not None
    assert np.all(em.H[:, 1, 1] == -em.v_east_next[:, 0])
    h = sc.episode.dt_s
    rate, accel = np.abs(em.legs[:, :, 1]).max(axis=1), np.abs(em.legs[:, :, 2]).max(axis=1)
    bound = ((v[:, 2] + accel * h) * rate + accel) * h * 1.01 + 1e-9
    assert np.all(np.abs(em.v_east_next[:, 0] - v[:, 2] * np.sin(v[:, 1])) <= bound)


# ------------------------------------------------------------------ procedural trajectories


def _fixed_legs(sc, values: np.ndarray, legs: np.ndarray):  # type: ignore[no-untyped-def]
    """The episode as a fixed scenario: its values, its drawn legs as a trajectory section."""
    from dg_env.params import Leg, Trajectory

    fixed_legs = []
    v = values[2]
    for d, rate, accel in legs:
        if d == 0.0:
            continue
        if rate != 0.0:
            fixed_legs.append(Leg(kind="turn", duration_s=d, turn_rate_radps=rate))
        elif accel != 0.0:
            v = max(v + accel * d, 0.0)
            fixed_legs.append(Leg(kind="speed", duration_s=d, speed_mps=v))
        else:
            fixed_legs.append(Leg(kind="straight", duration_s=d))
    ins = sc.instrument

    def scaled(src):  # type: ignore[no-untyped-def]
        return dataclasses.replace(
            src, systematic=values[3] * src.systematic, random_rms=values[3] * src.random_rms
        )

    return sc.replace(
        vehicle=Vehicle(latitude_rad=values[0], heading_rad=values[1], speed_mps=values[2]),
        trajectory=Trajectory(legs=tuple(fixed_legs)),
        instrument=dataclasses.replace(
            ins,
            gyro_x=scaled(ins.gyro_x),
            gyro_z=scaled(ins.gyro_z),
            accel_noise_rms_mps2=values[4] * ins.accel_noise_rms_mps2,
        ),
        gnss=dataclasses.replace(
            sc.gnss, velocity_noise_rms_mps=values[4] * sc.gnss.velocity_noise_rms_mps
        ),
        randomize=type(sc.randomize)(),
    )


def test_the_interpolated_step_model_is_the_exact_one() -> None:
    from dg_env.sim.procedural import exact_step_model, moving_model

    sc = load_scenario(WIDE)
    model = moving_model(sc)
    omega = np.random.default_rng(0).uniform(-1.0, 1.0, 50) * model.omega_max
    for fitted, exact in zip(model.at(omega), exact_step_model(sc, omega), strict=True):
        tol = 1e-12 * np.abs(exact).max(axis=0) + 1e-15 * np.abs(exact).max()
        assert np.all(np.abs(fitted - exact) <= tol)


def test_the_truth_noise_factor_reproduces_qd() -> None:
    from dg_env.physics.truth import initial_law
    from dg_env.sim.procedural import exact_step_model, noise_factor_rows

    sc = load_scenario(WIDE)
    step = exact_step_model(sc, np.linspace(-1e-4, 1e-4, 7))
    # in prior-scaled coordinates (as tests/sim/test_randomization.py compares Q_d)
    D = np.sqrt(np.diag(initial_law(sc).P0))
    scale = np.outer(D, D)
    for drift in (0.0, 0.5, 10.0):
        Q = drift**2 * step.Qd_gyro + step.Qd_acc
        L = noise_factor_rows(Q)
        np.testing.assert_allclose((L @ np.swapaxes(L, 1, 2)) / scale, Q / scale, atol=1e-14)


def test_a_procedural_episode_runs_the_filter_of_its_fixed_legs() -> None:
    # straight runs, turns, speed changes and stops: P and the observed motion of each drawn
    # episode equal the fixed scenario with its legs and values written in (no outage, the
    # filter knowing the levels: the oracle's own model)
    sc = load_scenario(WIDE)
    sc = sc.replace(
        randomize=dataclasses.replace(
            sc.randomize, outage_probability=0.0, outage_duration_s=None, mismatch_probability=0.0
        )
    )
    core = compile_scenario(sc)
    n = 6
    state = reset_batch(core, seeded_rngs(31, n))
    em = state.episode
    assert em is not None
    kinds = set()
    oracles = []
    for i in range(n):
        fixed = _fixed_legs(sc, em.values[i], em.legs[i])
        kinds |= {leg.kind for leg in fixed.trajectory.legs}
        oracles.append(compile_scenario(fixed))
    assert {"turn", "speed", "straight"} <= kinds
    for k in range(sc.n_steps):
        obs = state_obs(core, state)
        for i, oracle in enumerate(oracles):
            D = oracle.cov.sigma_post[0]
            np.testing.assert_allclose(
                filter_sigma(core, state)[i] / D, oracle.cov.sigma_post[k] / D, rtol=1e-9
            )
            np.testing.assert_allclose(
                obs[i, 18:23], oracle.static_obs[k, 9:14], rtol=1e-6, atol=1e-6
            )
        state, _ = step_batch(core, state, np.zeros((n, 3)))


def state_obs(core, state):  # type: ignore[no-untyped-def]
    from dg_env.sim.step import observe

    return observe(core, state)


def test_procedural_draws_cover_the_kinds_and_keep_speeds_in_range() -> None:
    from dg_env.sim.procedural import draw_legs

    sc = load_scenario(WIDE)
    tr = sc.randomize.trajectory
    n_legs, kinds, ends = [], {"turn": 0, "speed": 0, "straight": 0}, []
    for rng in seeded_rngs(8, 2000):
        v0 = float(rng.uniform(0.0, 250.0))
        legs = draw_legs(rng, sc, v0)
        used = legs[legs[:, 0] > 0]
        n_legs.append(len(used))
        v = v0
        for d, rate, accel in used:
            kinds["turn" if rate else "speed" if accel else "straight"] += 1
            assert tr.turn_rate_rad[0] <= abs(rate) <= tr.turn_rate_rad[1] or rate == 0.0  # type: ignore[index]
            assert abs(accel) <= tr.max_accel_mps2 + 1e-12
            v = max(v + accel * d, 0.0)
            ends.append(v)
    counts = np.bincount(n_legs, minlength=7)[1:]
    # the number of legs is uniform on 1..6 (χ² test, false-alarm rate 1e-4)
    assert stats.chisquare(counts).pvalue > ALPHA
    assert min(ends) >= 0.0 and max(ends) <= 250.0 + 1e-9
    assert sum(e == 0.0 for e in ends) > 0  # stops reach 0
    # a turn with turn_probability: binomial over the legs drawn
    total = sum(kinds.values())
    assert _binomial_ok(kinds["turn"], total, tr.turn_probability)


def test_legs_that_could_leave_the_latitude_range_are_refused() -> None:
    raw = dataclasses.asdict(load_scenario(WIDE))
    raw["episode"]["duration_s"] = 30_000.0  # 250 m/s for 30 000 s: 67 deg of latitude
    with pytest.raises(ScenarioError, match=r"randomize.trajectory: legs at up to 250 m/s"):
        scenario_from_dict(raw)
