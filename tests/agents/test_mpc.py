"""Tests of the mpc agent: closed forms → reference oracle → configuration → fallback → API →
a seeded paired comparison with lqg.

All randomness comes from explicit numpy Generators or the env's seeds; the statistical test
states its false-alarm rate.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import scipy.linalg
import scipy.optimize

from dg_env.agents import AGENT_NAMES, LQGAgent, make_agent
from dg_env.agents.base import Starts
from dg_env.agents.mpc import (
    DEFAULT_CONFIG,
    MPCAgent,
    MPCConfig,
    MPCConfigError,
    MPCState,
    load_mpc_config,
    mpc_problem,
    prediction_matrices,
)
from dg_env.analysis.metrics import episode_metrics
from dg_env.analysis.rollout import rollout
from dg_env.analysis.statistics import paired_difference
from dg_env.params import Scenario
from dg_env.scenarios import bundled_scenarios, load_scenario
from dg_env.sim.plan import compile_scenario
from dg_env.sim.step import observe, reset_batch, step_batch
from dg_env.task.spaces import OBS_ELAPSED, OBS_ESTIMATE, OBS_STATE_SCALE

NOMINAL = load_scenario("nominal")
SMALL = MPCConfig(horizon_steps=8)
"""A short horizon where the test is about the code path, not the horizon."""


def _observations(scenario: Scenario, n: int, steps: int = 5) -> np.ndarray:
    """Real observations (n, 25) of ``scenario`` after ``steps`` uncontrolled steps."""
    compiled = compile_scenario(scenario)
    state = reset_batch(compiled, [np.random.default_rng(200 + i) for i in range(n)])
    for _ in range(steps):
        state, _ = step_batch(compiled, state, np.zeros((n, 3)))
    return observe(compiled, state).astype(np.float64)


def _at_step(obs: np.ndarray, k: int, scale: float = 1.0) -> np.ndarray:
    """``obs`` with the elapsed fraction of step k and the estimate multiplied by ``scale``."""
    out = obs.copy()
    out[:, OBS_ESTIMATE] *= scale
    out[:, OBS_ELAPSED] = k / 300
    return out


# --------------------------------------------------------------------------- closed forms


def test_prediction_matrices_reproduce_the_simulated_states() -> None:
    """x_{k+i} = S^x_i x_k + S^u_i a equals x_{j+1} = Φ_j x_j + B_j a_j stepped (time-varying)."""
    problem = mpc_problem(load_scenario("urban"), 6)
    rng = np.random.default_rng(1)
    s = problem.steps(150)
    Phi, B = problem.Phi[s], problem.B[s]
    pred = prediction_matrices(Phi, B)
    x0, a = rng.normal(size=9), rng.normal(size=3 * len(B))
    x = x0
    for i in range(len(B)):
        x = Phi[i] @ x + B[i] @ a[3 * i : 3 * i + 3]
        np.testing.assert_allclose(pred.Sx[i] @ x0 + pred.Su[i] @ a, x, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("name", ["nominal", "aircraft"])
@pytest.mark.parametrize("k", [0, 137, 285, 299])
def test_unconstrained_minimizer_is_the_riccati_closed_loop(name: str, k: int) -> None:
    """−H⁻¹F = 𝒢_k (first block −K_k), and the minimum x̂ᵀ(C − FᵀH⁻¹F)x̂ = x̂ᵀ(P_k − Q)x̂.

    k = 285 and 299 truncate the horizon at T (H_k = 15, 1: terminal P_T = Q).
    """
    problem = mpc_problem(load_scenario(name), 30)
    qp, G = problem.qp(k), problem.gain(k)
    assert len(G) == 3 * min(30, 300 - k)
    # a* = −H⁻¹ F x̂, by solve
    minimizer = -np.linalg.solve(qp.H, qp.F)
    np.testing.assert_allclose(minimizer, G, rtol=1e-7, atol=1e-9 * np.abs(G).max())
    np.testing.assert_array_equal(G[:3], -problem.riccati.K[k])
    # C − Fᵀ H⁻¹ F = P_k − Q
    P, Q = problem.riccati.P[k], problem.Q
    np.testing.assert_allclose(
        qp.C + qp.F.T @ minimizer, P - Q, rtol=1e-8, atol=1e-8 * np.abs(P).max()
    )


# --------------------------------------------------------------------------- oracle


@pytest.mark.parametrize("name", ["nominal", "torquer-limited", "urban"])
def test_constrained_solution_equals_bounded_least_squares(name: str) -> None:
    """Where the box binds, OSQP's sequence equals scipy's exact active-set BVLS to 1e-8.

    aᵀHa + 2aᵀFx̂ = ‖Lᵀa + L⁻¹Fx̂‖² + const with H = L Lᵀ: a bounded least-squares problem.
    """
    sc = load_scenario(name)
    agent = MPCAgent(sc)
    obs = _at_step(_observations(sc, 6), 40, scale=30.0)
    action, state = agent.step(obs, None, None)
    assert agent.n_qp == 6 and agent.n_fallbacks == 0
    qp = agent.problem.qp(40)
    L = np.linalg.cholesky(qp.H)
    for i, x_hat in enumerate(obs[:, OBS_ESTIMATE] / OBS_STATE_SCALE):
        b = -scipy.linalg.solve_triangular(L, qp.F @ x_hat, lower=True)
        ref = scipy.optimize.lsq_linear(L.T, b, bounds=(-1, 1), method="bvls", tol=1e-14).x
        assert np.any(np.abs(ref) == 1.0)  # the box binds
        np.testing.assert_allclose(state.solution[i, : len(ref)], ref, rtol=0, atol=1e-8)
    assert np.all(np.abs(action) <= 1.0)


@pytest.mark.parametrize("name", ["nominal", "urban"])
def test_unconstrained_action_equals_lqg(name: str) -> None:
    """With a state small enough that nothing saturates, mpc's action is lqg's to 1e-8."""
    sc = load_scenario(name)
    agent = MPCAgent(sc)
    lqg = LQGAgent(sc)
    for k in (3, 150, 299, 300):  # 300: the final observation, acted on with K_{T−1} by both
        obs = _at_step(_observations(sc, 8), k, scale=0.1)
        np.testing.assert_allclose(agent.act(obs), lqg.act(obs), rtol=0, atol=1e-8)
    assert agent.n_unconstrained == agent.n_actions == 32 and agent.n_qp == 0


# --------------------------------------------------------------------------- configuration


def test_the_bundled_configuration_is_the_default() -> None:
    assert load_mpc_config() == MPCConfig()
    assert DEFAULT_CONFIG.name == "mpc.yaml"


def test_configuration_errors_name_the_key_and_the_file(tmp_path: Path) -> None:
    path = tmp_path / "mpc.yaml"
    cases = {
        "horizon: 30\n": "unknown key 'horizon'",
        "horizon_steps: ten\n": "horizon_steps: expected a number",
        "horizon_steps: 2.5\n": "horizon_steps: expected an integer",
        "polish: 1\n": "polish: expected true or false",
        "eps_abs: true\n": "eps_abs: expected a number",
        "max_iter: 0\n": "max_iter must be >= 1",
        "eps_abs: 0\neps_rel: 0\n": "not both zero",
        "- 1\n": "expected a mapping",
        "horizon_steps: [1\n": "malformed YAML",
    }
    for text, message in cases.items():
        path.write_text(text)
        with pytest.raises(MPCConfigError, match=message) as info:
            load_mpc_config(path)
        assert str(path) in str(info.value)
    path.write_text("eps_abs: 1e-6\nmax_iter: 1e3\n")  # PyYAML reads both as strings
    assert load_mpc_config(path) == MPCConfig(eps_abs=1e-6, max_iter=1000)
    with pytest.raises(MPCConfigError, match="does not exist"):
        load_mpc_config(tmp_path / "missing.yaml")


# --------------------------------------------------------------------------- fallback


def test_an_unconverged_solve_falls_back_to_the_clipped_lqg_action() -> None:
    """max_iter = 1: OSQP stops unsolved; the action is clip(−K_k x̂), counted, never NaN."""
    agent = MPCAgent(NOMINAL, MPCConfig(horizon_steps=8, max_iter=1))
    obs = _at_step(_observations(NOMINAL, 4), 20, scale=30.0)
    action, state = agent.predict(obs)
    assert agent.n_fallbacks == 4 and agent.n_qp == 0
    expected, _ = LQGAgent(NOMINAL).predict(obs)
    np.testing.assert_array_equal(action, expected)
    assert np.all(state.step == -1)  # nothing to warm-start from


# --------------------------------------------------------------------------- API


def test_mpc_is_registered() -> None:
    assert "mpc" in AGENT_NAMES
    assert isinstance(make_agent("mpc", "nominal"), MPCAgent)


@pytest.mark.parametrize("name", sorted(bundled_scenarios()))
def test_every_bundled_scenario_gives_actions_in_the_box(name: str) -> None:
    sc = load_scenario(name)
    agent = MPCAgent(sc, SMALL)
    obs = np.concatenate([_observations(sc, 3, steps=1), _at_step(_observations(sc, 3), 7, 50.0)])
    raw, state = agent.step(obs, None, None)
    assert np.all(np.isfinite(raw)) and np.all(np.abs(raw) <= 1.0)
    assert isinstance(state, MPCState) and agent.n_qp >= 3 and agent.n_fallbacks == 0


def test_predict_of_one_observation_equals_its_row_of_a_batch() -> None:
    agent = MPCAgent(NOMINAL, SMALL)
    obs = _at_step(_observations(NOMINAL, 4), 10, scale=30.0)
    batch, state = agent.predict(obs, deterministic=True)
    assert batch.shape == (4, 3) and batch.dtype == np.float32 and isinstance(state, MPCState)
    single, _ = agent.predict(obs[2])
    assert single.shape == (3,)
    np.testing.assert_allclose(single, batch[2], rtol=0, atol=1e-6)


def test_warm_started_rollout_equals_cold_started() -> None:
    """The state only warm-starts OSQP: dropping it changes no action beyond the tolerance."""
    sc = load_scenario("torquer-limited")

    class Cold(MPCAgent):
        def step(self, obs: np.ndarray, state: Any, episode_start: Starts) -> tuple[Any, Any]:
            return super().step(obs, None, episode_start)[0], None

    warm_agent, cold_agent = MPCAgent(sc, SMALL), Cold(sc, SMALL)
    warm, cold = rollout(warm_agent, sc, 6, seed=5), rollout(cold_agent, sc, 6, seed=5)
    assert warm_agent.n_qp > 100  # Z saturates for most of the episode
    np.testing.assert_allclose(warm.rewards, cold.rewards, rtol=1e-6)


# --------------------------------------------------------------------------- statistics


def test_mpc_is_not_worse_than_lqg_on_nominal() -> None:
    """200 paired episodes (seeds 0-199): mean return mpc − lqg > −4 SE.

    mpc solves the constrained problem whose unconstrained solution lqg clips, so its expected
    return is at least lqg's; were they equal, a paired mean below −4 SE has probability
    P(Z < −4) = 3e-5 (one-sided, normal approximation of the paired mean). Measured: the
    difference is 4e-9 ± 4e-9 (SE): clipping costs nothing measurable on nominal, where only
    the first action of the horizon saturates and the action Hessian R + BᵀPB is diagonal to
    3e-5 (so the box's projection of the unconstrained first action is its clip).
    """
    mpc = episode_metrics(rollout(make_agent("mpc", NOMINAL), NOMINAL, 200, seed=0))
    lqg = episode_metrics(rollout(make_agent("lqg", NOMINAL), NOMINAL, 200, seed=0))
    d = paired_difference(mpc["return"], lqg["return"])
    # the 1e-9 allows for OSQP's tolerance where the SE itself is of that order
    assert d.mean > -4.0 * d.se - 1e-9, d
    assert not mpc["diverged"].any()
