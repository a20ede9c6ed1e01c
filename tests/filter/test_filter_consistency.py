"""Seeded statistics: the filter is consistent where its model is exactly right, and stays SPD.

In the ``nominal`` scenario every initial state, systematic ones included, is drawn from the
filter's own prior, and the truth uses the filter's Φ, Γ, Q_d, H, R: the filter is exactly
right, so at any step k the NEES eᵀ P⁻¹ e (e = x − x̂) is χ²(9) and the NIS χ²(2), independent
across runs. The mean over N runs is then χ²(9N)/N (χ²(2N)/N): a two-sided band of the chi-square
quantiles. Seeds are fixed, so each test is deterministic; its false-alarm rate is the chance a
fresh seed would fail a correct filter.

The covariance recursions the env runs (the shared sequence, the per-env Joseph updates of a
randomized scenario and of a gated one) stay SPD, symmetric and below the open-loop covariance
far beyond an episode (10⁶ updates on the randomized path alone).
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import seeded_rngs
from scipy import stats

from dg_env.filter import covariance_loop, kalman
from dg_env.filter.covariance import covariance_sequence
from dg_env.physics.discretize import model_sequence
from dg_env.physics.truth import initial_law
from dg_env.scenarios import load_scenario
from dg_env.sim.randomize import draw_values, episode_models
from dg_env.sim.state import CompiledScenario
from dg_env.sim.step import reset_batch, step_batch

N_RUNS = 400
CHECK_STEPS = (1, 10, 100, 300)
"""Steps at which NEES and NIS are tested: transient, convergence, steady state, the end."""
# Family-wise false-alarm rate 1 % per quantity (NEES, NIS): each of the 4 checks uses a
# two-sided band at 1 − 0.01/4 (Bonferroni); each band alone would be the 99 % band.
ALPHA = 0.01 / len(CHECK_STEPS)


def _band(dof_per_run: int, n_runs: int) -> tuple[float, float]:
    """Two-sided (1 − ALPHA) band of the mean of n_runs χ²(dof) draws."""
    lo = stats.chi2.ppf(ALPHA / 2, dof_per_run * n_runs) / n_runs
    hi = stats.chi2.ppf(1 - ALPHA / 2, dof_per_run * n_runs) / n_runs
    return lo, hi


def _nees(e: np.ndarray, P: np.ndarray, D: np.ndarray) -> np.ndarray:
    """eᵀ P⁻¹ e per row of e (N, 9), via a Cholesky solve in scaled coordinates.

    P's entries span 1e-13..1e-3: with e_s = D⁻¹ e and P_s = D⁻¹ P D⁻¹ = L Lᵀ,
    NEES = ‖L⁻¹ e_s‖², which never forms P⁻¹.
    """
    L = np.linalg.cholesky(P / np.outer(D, D))
    z = np.linalg.solve(L, (e / D).T)
    return np.sum(z * z, axis=0)


@pytest.fixture(scope="module")
def nominal_monte_carlo(nominal_core: CompiledScenario) -> dict[str, np.ndarray]:
    core = nominal_core
    state = reset_batch(core, seeded_rngs(20260, N_RUNS))
    D = np.sqrt(np.diag(core.law.P0))
    gains = np.array([-0.2, -0.2, -0.1])
    nees, nis = {}, {}
    for k in range(1, core.n_steps + 1):
        # the paper's feedback: the filter knows the applied control, so consistency holds
        state, res = step_batch(core, state, gains * state.x_hat[:, :3])
        if k in CHECK_STEPS:
            nees[k] = _nees(state.x - state.x_hat, core.cov.P_post[k], D)
            nis[k] = res.nis.copy()
    return {
        "nees": np.array([nees[k] for k in CHECK_STEPS]),
        "nis": np.array([nis[k] for k in CHECK_STEPS]),
    }


@pytest.mark.parametrize("j", range(len(CHECK_STEPS)))
@pytest.mark.parametrize(("quantity", "dof"), [("nees", 9), ("nis", 2)])
def test_mean_nees_and_nis_in_chi2_band(
    nominal_monte_carlo: dict[str, np.ndarray], quantity: str, dof: int, j: int
) -> None:
    # NEES: 9 states; NIS: 2 measurements. Family-wise false-alarm rate 1 % per quantity.
    lo, hi = _band(dof, N_RUNS)
    mean = float(nominal_monte_carlo[quantity][j].mean())
    assert lo < mean < hi, (
        f"step {CHECK_STEPS[j]}: mean {quantity} {mean:.3f} outside [{lo:.3f}, {hi:.3f}]"
    )


def test_nees_detects_a_wrong_filter(nominal_core: CompiledScenario) -> None:
    # the same check must fail for a filter whose covariance is wrong: halve P at step 100
    # (NEES doubles in expectation, 18 ≫ the upper band edge ≈ 9.5; a miss has probability ≈ 0)
    core = nominal_core
    state = reset_batch(core, seeded_rngs(4242, N_RUNS))
    for _ in range(100):
        state, _ = step_batch(core, state, np.zeros((N_RUNS, 3)))
    D = np.sqrt(np.diag(core.law.P0))
    nees = _nees(state.x - state.x_hat, 0.5 * core.cov.P_post[100], D)
    assert nees.mean() > _band(9, N_RUNS)[1]


# ------------------------------------------------------------------ covariance recursions
#
# The filter's covariance recursions as the env runs them, far past an episode: SPD (a
# Cholesky factorization of the prior-scaled P of every step raises if not), exactly symmetric
# (kalman.symmetrize), finite, and bounded by two exact inequalities of the Riccati recursion:
# an update never raises a variance (P⁺ = P⁻ − K S Kᵀ ≤ P⁻), and P stays below the open-loop
# covariance P_ol (P_ol,k+1 = Φ P_ol,k Φᵀ + Q_d from the same P0, no updates), since the
# predict is monotone in the Loewner order; both are checked on the diagonal, to rounding.
# The estimates are the NEES tests' above; the textbook kalman.predict/update, which the env
# does not run, is checked against filterpy in test_filterpy_oracle.py.

UPDATE_RTOL = 1e-12
"""An update may leave a variance unchanged (no information on it): rounding only."""
OPEN_LOOP_RTOL = 1e-9
"""P against P_ol: rounding accumulated over the run, far below any real violation."""


def _assert_spd_and_symmetric(P: np.ndarray, D: np.ndarray) -> None:
    """Every P (..., 9, 9) finite, exactly symmetric and SPD, in the scaled D⁻¹ P D⁻¹."""
    assert np.all(np.isfinite(P))
    assert np.array_equal(P, np.swapaxes(P, -1, -2))
    # raises LinAlgError if any P is not SPD
    np.linalg.cholesky(P / (D[..., :, None] * D[..., None, :]))


def _variances(P: np.ndarray) -> np.ndarray:
    return np.einsum("...ii->...i", P)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["paper", "urban"])
def test_shared_covariance_sequence_stays_spd_and_below_the_open_loop(name: str) -> None:
    # covariance_sequence, the recursion the env computes once per scenario and shares
    # among its envs (the path of every scenario without a gate or randomization): the
    # time-invariant paper run for 20 000 steps, and urban's 300 steps (turns, a stop, a 30 s
    # GNSS outage updated with y1 only) repeated 40 times (12 000 steps, 1 200 without y2)
    sc = load_scenario(name)
    m = model_sequence(sc)
    P0 = initial_law(sc).P0
    D = np.sqrt(np.diag(P0))
    repeats = 40
    if m.time_invariant:
        T = 20_000
        Phi, Qd, H = (np.broadcast_to(a[:1], (T, *a.shape[1:])) for a in (m.Phi, m.Qd, m.H))
        available = None
    else:
        Phi, Qd, H = (np.tile(a, (repeats, 1, 1)) for a in (m.Phi, m.Qd, m.H))
        T = len(Phi)
        # step k's update at t_{k+1}: y1 always, y2 when the GNSS is available (compile_scenario)
        gnss = np.tile(m.gnss_available[1:], repeats)
        assert not gnss.all()
        available = np.stack([np.ones(T, dtype=bool), gnss], axis=-1)
    cov = covariance_sequence(
        P0, Phi, Qd, H, m.R, time_invariant=m.time_invariant, available=available
    )
    _assert_spd_and_symmetric(cov.P_post, D)
    _assert_spd_and_symmetric(cov.P_prior, D)
    assert np.all(_variances(cov.P_post[1:]) <= _variances(cov.P_prior) * (1 + UPDATE_RTOL))
    P_ol = P0
    for k in range(T):
        # P_ol ← Φ P_ol Φᵀ + Q_d
        P_ol = kalman.predict_covariance(P_ol, Phi[k], Qd[k])
        assert np.all(_variances(cov.P_post[k + 1]) <= _variances(P_ol) * (1 + OPEN_LOOP_RTOL))


@pytest.mark.slow
def test_randomized_per_env_covariances_stay_spd_over_a_million_updates() -> None:
    # the per-env path of a randomized scenario (filter_update.per_env): each of 1000 episodes
    # with its own drawn matrices (randomize.draw_values, episode_models, as at a reset) steps
    # its own P with the compiled predict and Joseph update (covariance_loop.covariance_step, which
    # the
    # env runs), 1000 steps each: 10⁶ updates, every one checked
    sc = load_scenario("randomized")
    n_envs, n_steps = 1000, 1000
    rng = np.random.default_rng(1_000_000)
    em = episode_models(sc, np.stack([draw_values(rng, sc) for _ in range(n_envs)]))
    D = np.sqrt(_variances(em.P0))
    # the drawn levels span a factor 6 in drift and 4 in noise: the 1000 models differ
    assert np.ptp(em.Qd[:, 4, 4]) > 0 and np.ptp(em.R[:, 1, 1]) > 0
    P, P_ol = em.P0.copy(), em.P0.copy()
    K, S_inv, taken = np.empty((n_envs, 9, 2)), np.empty((n_envs, 2, 2)), np.ones((1, 2))
    for _ in range(n_steps):
        # P⁻ = Φ P Φᵀ + Q_d, then the Joseph update
        P_prior = kalman.predict_covariance(P, em.Phi, em.Qd)
        covariance_loop.covariance_step(P, em.Phi, em.Qd, em.H, em.R, taken, K, S_inv)
        P_ol = kalman.predict_covariance(P_ol, em.Phi, em.Qd)
        _assert_spd_and_symmetric(P, D)
        assert np.all(_variances(P) <= _variances(P_prior) * (1 + UPDATE_RTOL))
        assert np.all(_variances(P) <= _variances(P_ol) * (1 + OPEN_LOOP_RTOL))


@pytest.mark.slow
def test_gated_per_env_covariances_stay_spd_under_rejections_and_outages() -> None:
    # the per-env path behind an innovation gate (filter_update.gated): kalman.gated_update on
    # urban's time-varying matrices and outage, 256 filters over urban's 300 steps repeated 4
    # times, each update rejected with probability 0.2 (threshold −1 < NIS) or taken (∞): a
    # rejected update keeps the prior's P bit for bit, and the envs' P differ, as rejections
    # make them in the env
    sc = load_scenario("urban")
    m = model_sequence(sc)
    P0 = initial_law(sc).P0
    D = np.sqrt(np.diag(P0))
    n_envs, n_steps, T = 256, 1200, sc.n_steps
    rng = np.random.default_rng(1_200)
    P = np.broadcast_to(P0, (n_envs, 9, 9)).copy()
    P_ol = P0
    x0, nu = np.zeros((n_envs, 9)), np.zeros((n_envs, 2))
    for step in range(n_steps):
        k = step % T
        P_prior = kalman.predict_covariance(P, m.Phi[k], m.Qd[k])
        P_ol = kalman.predict_covariance(P_ol, m.Phi[k], m.Qd[k])
        taken = np.broadcast_to([1.0, float(m.gnss_available[k + 1])], (n_envs, 2))
        reject = rng.random(n_envs) < 0.2
        threshold = np.where(reject, -1.0, np.inf)
        g = kalman.gated_update(x0, P_prior, nu, m.H[k], m.R, taken, threshold)
        assert np.array_equal(g.rejected, reject)
        assert np.array_equal(g.P[reject], P_prior[reject])
        P = g.P
        _assert_spd_and_symmetric(P, D)
        assert np.all(_variances(P) <= _variances(P_prior) * (1 + UPDATE_RTOL))
        assert np.all(_variances(P) <= _variances(P_ol) * (1 + OPEN_LOOP_RTOL))
    # the rejections made the envs' covariances differ (each env's own P is needed)
    assert np.ptp(P[:, 1, 1]) > 0
