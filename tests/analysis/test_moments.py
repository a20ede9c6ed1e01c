"""Exact expected costs of linear laws (dg_env.analysis.moments): closed forms → statistics → API.

The exact value is checked against independent closed forms first (the LQG cost where the
filter is exact, the open loop's moments, the filter's own covariance, the optimality of the
LQG gains), then against the project's simulator on fixed seeds, each statistical test stating
its false-alarm rate over fresh seeds.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy import stats

from dg_env.agents.fixed_gain import FixedGainAgent
from dg_env.agents.lqg import expected_lqg_cost, lower_bound, unclipped_lqg_cost
from dg_env.analysis.moments import (
    episode_generators,
    expected_cost,
    law_gains_from_si,
    linearity_error,
    per_episode_costs,
)
from dg_env.envs.vector import DirectionalGyroVectorEnv
from dg_env.params import ErrorSource, Scenario
from dg_env.physics.model import N_STATES
from dg_env.scenarios import load_scenario
from dg_env.sim.plan import compile_scenario
from dg_env.sim.step import reset_batch, step_batch
from dg_env.task.cost import cost_matrices
from dg_env.task.riccati import action_input_matrix, lqg_solution

NOMINAL = load_scenario("nominal")
FOUR_SE = 4.0
"""|MC mean − exact| < 4 SE: a two-sided false-alarm rate of 2 Φ(−4) ≈ 6.3e-5 per check."""


def _all_prior(scenario: Scenario) -> Scenario:
    """The scenario with every systematic error drawn from the filter's prior: filter exact."""
    ins = scenario.instrument

    def prior(src: ErrorSource) -> ErrorSource:
        return dataclasses.replace(src, systematic_truth="prior")

    instrument = dataclasses.replace(
        ins,
        gyro_x=prior(ins.gyro_x),
        gyro_z=prior(ins.gyro_z),
        accelerometer=prior(ins.accelerometer),
    )
    return scenario.replace(name=f"{scenario.name}-prior", instrument=instrument)


URBAN_PRIOR = _all_prior(load_scenario("urban"))
"""Time-varying (turns, a stop) with a GNSS outage, and an exact filter."""


def _fixed_gains(scenario: Scenario) -> np.ndarray:
    """G (3, 9) of the paper's law in action units, read off the agent's own linear law."""
    # u = C x̂ with C e_j = control(e_j); a = −G x̂ with G = −diag(u_max)⁻¹ C
    C = FixedGainAgent(scenario.limits).control(np.eye(N_STATES)).T
    return law_gains_from_si(-C, compile_scenario(scenario).u_max)


def _closed_form(scenario: Scenario) -> float:
    """:func:`expected_lqg_cost` for the scenario's unclipped LQG law."""
    core = compile_scenario(scenario)
    cost = cost_matrices(scenario.reward)
    B = action_input_matrix(core.model.Gamma, scenario.limits)
    law = core.law
    return expected_lqg_cost(
        lqg_solution(scenario),
        B,
        cost.Q,
        cost.R,
        law.truth_mean,
        np.diag(law.truth_std**2),
        core.cov.P_post,
    )


# --------------------------------------------------------------------------- closed forms


@pytest.mark.parametrize("scenario", [NOMINAL, URBAN_PRIOR], ids=lambda s: s.name)
def test_lqg_exact_cost_equals_the_closed_form_where_the_filter_is_exact(
    scenario: Scenario,
) -> None:
    """The moment propagation of unclipped LQG equals the Riccati closed form to 1e-6 relative
    (measured: 2.5e-16 on ``nominal``, 226.845); also time-varying with an outage."""
    assert scenario.filter_is_exact
    exact = expected_cost(scenario, lqg_solution(scenario).K).total
    np.testing.assert_allclose(exact, _closed_form(scenario), rtol=1e-6)
    if scenario is NOMINAL:
        assert exact == pytest.approx(226.85, abs=0.005)


@pytest.mark.parametrize("scenario", [NOMINAL, URBAN_PRIOR], ids=lambda s: s.name)
def test_estimation_error_moments_equal_the_filters_covariance_where_it_is_exact(
    scenario: Scenario,
) -> None:
    """Under any linear law (here the paper's), E[x − x̂] = 0 and Cov[x − x̂] = the filter's
    P_post at every step: the joint recursion's filter block against covariance.py's Joseph
    recursion, to 1e-10 of √(P_ii P_jj) (measured: 1e-13)."""
    e = expected_cost(scenario, _fixed_gains(scenario))
    P = compile_scenario(scenario).cov.P_post
    # e = [I, −I] z
    D = np.hstack([np.eye(N_STATES), -np.eye(N_STATES)])
    mean_error = e.mean @ D.T
    cov_error = D @ e.covariance @ D.T
    sigma = np.sqrt(np.einsum("tii->ti", P))
    assert np.all(np.abs(mean_error) <= 1e-10 * sigma)
    assert np.all(np.abs(cov_error - P) <= 1e-10 * sigma[:, :, None] * sigma[:, None, :])


def test_zero_gains_cost_is_the_open_loops_trace() -> None:
    """Zero gains on ``paper`` (fixed drifts: a nonzero mean): the cost is
    Σ_k μ_{k+1}ᵀ Q μ_{k+1} + tr(Q Σ_{k+1}) of x_k = Φᵏ x_0 + Σ_j Φʲ w_{k−1−j}, no action cost."""
    sc = load_scenario("paper")
    core = compile_scenario(sc)
    Phi, Qd = core.model.Phi[0], core.model.Qd[0]
    Q = cost_matrices(sc.reward).Q
    mu, Sigma = core.law.truth_mean, np.diag(core.law.truth_std**2)
    expected = 0.0
    power = np.eye(N_STATES)
    noise = np.zeros((N_STATES, N_STATES))
    for _ in range(sc.n_steps):
        # Σ_w(k+1) = Σ_w(k) + Φᵏ Q_d Φᵏᵀ, then Φᵏ⁺¹
        noise += power @ Qd @ power.T
        power = Phi @ power
        # μ_{k+1} = Φᵏ⁺¹ μ_0, Σ_{k+1} = Φᵏ⁺¹ Σ_0 Φᵏ⁺¹ᵀ + Σ_w(k+1)
        m = power @ mu
        expected += m @ Q @ m + np.trace(Q @ (power @ Sigma @ power.T + noise))
    e = expected_cost(sc, np.zeros((3, N_STATES)))
    np.testing.assert_allclose(e.total, expected, rtol=1e-10)
    assert not e.action_cost.any()


def test_lqg_gains_minimize_the_exact_cost_to_second_order_on_nominal() -> None:
    """Perturbing the LQG gains raises the exact cost, quadratically: the increase at 2ε is
    4 times that at ε to 2 % (a stationary minimum; a first-order term would give 2)."""
    K = lqg_solution(NOMINAL).K
    base = expected_cost(NOMINAL, K).total
    rng = np.random.default_rng(8)
    for _ in range(3):
        delta = K * rng.standard_normal(K.shape)
        rise = [expected_cost(NOMINAL, K + eps * delta).total - base for eps in (0.01, 0.02)]
        assert rise[0] > 0.0 and rise[1] > 0.0
        assert rise[1] / rise[0] == pytest.approx(4.0, rel=0.02), rise


def test_reference_values_fixed_gain_on_nominal_and_lqg_on_paper() -> None:
    """Pins of the values measured when this was written (the MC tests below check them):
    paper's law on nominal 289.90; unclipped LQG on ``paper`` 227.72, not the closed form's
    226.85 (the filter is not exact there)."""
    fixed = expected_cost(NOMINAL, _fixed_gains(NOMINAL))
    assert fixed.total == pytest.approx(289.90, abs=0.005)
    paper = load_scenario("paper")
    assert unclipped_lqg_cost(paper) == pytest.approx(227.72, abs=0.005)
    assert _closed_form(paper) == pytest.approx(226.85, abs=0.005)
    # the totals are the sums of the per-step terms
    assert fixed.total == pytest.approx(fixed.state_cost.sum() + fixed.action_cost.sum())


def test_lower_bound_is_the_unclipped_lqg_cost_where_the_filter_is_exact_else_none() -> None:
    """The bound on nominal is the LQG law's exact cost, below the paper's law; None where the
    filter is not exact (fixed systematic values, a mismatch, a gate)."""
    bound = lower_bound(NOMINAL)
    assert bound is not None
    assert bound == pytest.approx(_closed_form(NOMINAL), rel=1e-12)
    assert bound < expected_cost(NOMINAL, _fixed_gains(NOMINAL)).total
    for name in ("paper", "mismatch", "gnss-faults", "randomized"):
        assert lower_bound(load_scenario(name)) is None


@pytest.mark.parametrize("name", ["gnss-faults", "randomized"])
def test_nonlinear_scenarios_raise_an_error_naming_the_scenario(name: str) -> None:
    """A gate and GNSS faults, or randomization: no exact cost, a ValueError that says why."""
    sc = load_scenario(name)
    assert linearity_error(sc) is not None
    with pytest.raises(ValueError, match=f"scenario '{name}' is not linear"):
        expected_cost(sc, np.zeros((3, N_STATES)))


def test_gains_of_the_wrong_shape_raise() -> None:
    with pytest.raises(ValueError, match=r"gains must have shape \(300, 3, 9\)"):
        expected_cost(NOMINAL, np.zeros((299, 3, N_STATES)))


# --------------------------------------------------------------------------- seeded statistics


@pytest.mark.parametrize(
    ("name", "law", "seed"),
    [
        ("nominal", "lqg", 10_000),
        ("nominal", "fixed-gain", 20_000),
        ("urban", "lqg", 30_000),
        ("mismatch", "lqg", 40_000),
    ],
)
def test_simulated_mean_cost_is_within_4_se_of_the_exact_cost(
    name: str, law: str, seed: int
) -> None:
    """2000 episodes of the unclipped law on the env's simulator (:func:`per_episode_costs`):
    |mean − exact| < 4 SE, false-alarm rate 6.3e-5 per check (the mean of 2000 episode
    costs is close to normal). Measured z, in the order below: +1.49, +0.80, −1.40, −0.53."""
    sc = load_scenario(name)
    gains = lqg_solution(sc).K if law == "lqg" else _fixed_gains(sc)
    exact = expected_cost(sc, gains).total
    J = per_episode_costs(sc, gains, episodes=2000, seed=seed)
    se = J.std(ddof=1) / np.sqrt(len(J))
    assert abs(J.mean() - exact) < FOUR_SE * se, (J.mean(), exact, se)


def test_simulated_final_state_mean_passes_a_chi2_test_against_the_exact_moments() -> None:
    """``mismatch`` (a nonzero, offset-driven mean), unclipped LQG, 2000 episodes: with the
    exact mean m_T and covariance Σ_T of z_T = [x_T; x̂_T], N (z̄ − m)ᵀ Σ⁻¹ (z̄ − m) ~ χ²(dof)
    exactly (z is Gaussian). Below the χ² quantile at 1 − 6.3e-5: that false-alarm rate.
    Directions of Σ (as a correlation matrix) with eigenvalue under 1e-10 are left out of the
    dof: the truth's three fixed systematic states (exactly constant) and x̂ of ω_x^r against
    x̂ of δa^r, whose correlation is 1 − 6e-14. Measured: 9.9 for 14 dof (bound 43.8)."""
    sc = load_scenario("mismatch")
    core = compile_scenario(sc)
    K = lqg_solution(sc).K
    N = 2000
    state = reset_batch(core, episode_generators(50_000, N))
    for k in range(sc.n_steps):
        # a_k = −K_k x̂_k, unclipped
        a = -state.x_hat @ K[k].T
        state, _ = step_batch(core, state, a * core.u_max)
    z = np.hstack([state.x, state.x_hat])
    e = expected_cost(sc, K)
    m, S = e.mean[-1], e.covariance[-1]
    sd = np.sqrt(np.diag(S))
    # standardize, then keep the directions of the correlation matrix with eigenvalue ≥ 1e-10
    scale = np.where(sd > 0, sd, 1.0)
    corr = S / np.outer(scale, scale)
    w, V = np.linalg.eigh(corr)
    keep = w >= 1e-10 * w.max()
    proj = V[:, keep].T @ ((z.mean(axis=0) - m) / scale)
    statistic = N * float(np.sum(proj**2 / w[keep]))
    dof = int(keep.sum())
    assert dof == 2 * N_STATES - 4
    assert statistic < stats.chi2.ppf(1 - 6.3e-5, dof), (statistic, dof)


# --------------------------------------------------------------------------- API


def test_episode_i_starts_from_the_vector_envs_sub_env_i_initial_state_bit_for_bit() -> None:
    """``episode_generators(seed, n)`` (what :func:`per_episode_costs` draws from) gives the
    initial true states of ``DirectionalGyroVectorEnv.reset(seed=seed)``, bit for bit."""
    sc = load_scenario("urban")
    envs = DirectionalGyroVectorEnv(num_envs=5, scenario=sc)
    _, info = envs.reset(seed=123)
    state = reset_batch(compile_scenario(sc), episode_generators(123, 5))
    np.testing.assert_array_equal(state.x, info["true_state"])


def test_per_episode_costs_equal_the_vector_envs_returns_under_zero_actions_bit_for_bit() -> None:
    """Zero gains and zero actions: each episode's cost is −(the vector env's sub-env i
    return), bit for bit (same seeds, same random numbers, same arithmetic)."""
    sc = load_scenario("urban")
    n, seed = 4, 7
    costs = per_episode_costs(sc, np.zeros((3, N_STATES)), episodes=n, seed=seed)
    envs = DirectionalGyroVectorEnv(num_envs=n, scenario=sc)
    envs.reset(seed=seed)
    total = np.zeros(n)
    for _ in range(sc.n_steps):
        _, reward, terminated, _, _ = envs.step(np.zeros((n, 3), dtype=np.float32))
        assert not terminated.any()
        total -= reward
    np.testing.assert_array_equal(costs, total)
