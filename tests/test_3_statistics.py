"""Seeded statistics: the filter is consistent where its model is exactly right, and stays SPD.

In the ``nominal`` scenario every initial state, systematic ones included, is drawn from the
filter's own prior, and the truth uses the filter's Φ, Γ, Q_d, H, R: the filter is exactly
right, so at any step k the NEES eᵀ P⁻¹ e (e = x − x̂) is χ²(9) and the NIS χ²(2), independent
across runs. The mean over N runs is then χ²(9N)/N (χ²(2N)/N): a two-sided band of the chi-square
quantiles. Seeds are fixed, so each test is deterministic; its false-alarm rate is the chance a
fresh seed would fail a correct filter.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import seeded_rngs
from scipy import stats

from dg_env import kalman
from dg_env.simulator import ScenarioCore, reset_batch, step_batch
from dg_env.truth import NOISE_PER_STEP, propagate_and_measure, step_matrix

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
def nominal_monte_carlo(nominal_core: ScenarioCore) -> dict[str, np.ndarray]:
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


def test_nees_detects_a_wrong_filter(nominal_core: ScenarioCore) -> None:
    # the same check must fail for a filter whose covariance is wrong: halve P at step 100
    # (NEES doubles in expectation, 18 ≫ the upper band edge ≈ 9.5; a miss has probability ≈ 0)
    core = nominal_core
    state = reset_batch(core, seeded_rngs(4242, N_RUNS))
    for _ in range(100):
        state, _ = step_batch(core, state, np.zeros((N_RUNS, 3)))
    D = np.sqrt(np.diag(core.law.P0))
    nees = _nees(state.x - state.x_hat, 0.5 * core.cov.P_post[100], D)
    assert nees.mean() > _band(9, N_RUNS)[1]


@pytest.mark.slow
def test_covariance_spd_over_a_million_steps(paper_core: ScenarioCore) -> None:
    # 10⁶ steps of the full filter (paper scenario, time-invariant matrices): kalman.predict
    # and kalman.update (Joseph form), a Cholesky factorization of the scaled P at every step
    # (raises if P is not SPD), and the truth of a small batch propagated alongside.
    m = paper_core.model
    Phi, Gamma, Qd, H, R = m.Phi[0], m.Gamma[0], m.Qd[0], m.H[0], m.R
    M = step_matrix(Phi, Gamma, m.L[0], H, m.R_sqrt)
    D = np.sqrt(np.diag(paper_core.law.P0))
    DD = np.outer(D, D)
    rng = np.random.default_rng(1_000_000)
    n_batch, chunk, n_steps = 4, 10_000, 1_000_000
    x = paper_core.law.truth_mean + paper_core.law.truth_std * rng.standard_normal((n_batch, 9))
    x_hat = np.zeros((n_batch, 9))
    P = paper_core.law.P0.copy()
    u = np.zeros((n_batch, 3))
    for _ in range(n_steps // chunk):
        z = rng.standard_normal((chunk, n_batch, NOISE_PER_STEP))
        for c in range(chunk):
            x, y = propagate_and_measure(x, u, z[c], M)
            pred = kalman.predict(x_hat, P, u, Phi, Gamma, Qd)
            upd = kalman.update(pred.x, pred.P, y, H, R)
            x_hat, P = upd.x, upd.P
            np.linalg.cholesky(P / DD)  # raises LinAlgError if P is not SPD
        assert np.all(np.isfinite(P)) and np.all(np.isfinite(x_hat)) and np.all(np.isfinite(x))
        assert np.array_equal(P, P.T)  # symmetrize() keeps P exactly symmetric
    assert np.linalg.eigvalsh(P / DD).min() > 0
