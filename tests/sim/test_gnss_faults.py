"""GNSS faults and the innovation gate: exact, statistical, API.

- A gate that never rejects (probability 1, threshold inf) runs the per-env covariance path;
  it equals the shared fast path (``compile_scenario``'s recursion) to 1e-10, outage included.
- Faults draw their normals from a child generator: the truth's states and y1 are
  bit-identical to the same scenario without faults (the other scenarios' streams unchanged).
- With outliers and a 99.9 % gate, every spike is rejected and the clean updates are rejected
  at the gate's false-alarm rate; with the filter's model right, NEES and NIS stay in their
  bands behind the gate. The Gauss-Markov error the filter does not model is measured, not
  hidden (NEES about 2.5× its χ²(9) mean on ``gnss-faults``).
- A genuine error beyond the gate locks a hard gate out for the whole episode (a union bound
  of noncentral χ² probabilities); ``gate_max_consecutive`` ends the lock-out, after which an
  episode rejects no more clean updates than a right filter's false alarms allow (binomial).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from conftest import seeded_rngs
from scipy import stats

from dg_env import ENV_ID
from dg_env.params import Scenario
from dg_env.physics.model import StateIndex
from dg_env.scenarios import load_scenario
from dg_env.sim.plan import compile_scenario
from dg_env.sim.state import CompiledScenario
from dg_env.sim.step import reset_batch, step_batch

WriteYaml = Callable[..., Path]
GAINS = np.array([-0.2, -0.2, -0.1])
EXACT = "instrument:\n" + "".join(
    f"  {src}:\n    systematic_truth: prior\n" for src in ("gyro_x", "gyro_z", "accelerometer")
)
"""Every systematic state drawn from the filter's prior: the filter's model is right."""


def _scenario(write_yaml: WriteYaml, base: str, body: str, name: str) -> Scenario:
    return load_scenario(write_yaml(f"extends: {base}\n{EXACT}{body}", f"{name}.yaml"))


def _nees(e: np.ndarray, P: np.ndarray, D: np.ndarray) -> np.ndarray:
    # eᵀ P⁻¹ e per env, in prior-scaled coordinates (P spans 1e-13..1e-3), via Cholesky
    L = np.linalg.cholesky(P / np.outer(D, D))
    z = np.linalg.solve(L, (e / D)[..., None])[..., 0]
    return np.sum(z * z, axis=-1)


def _band(dof: float, n: int, alpha: float) -> tuple[float, float]:
    """Two-sided band of the mean of n χ²(dof) draws at false-alarm rate alpha."""
    return stats.chi2.ppf(alpha / 2, dof * n) / n, stats.chi2.ppf(1 - alpha / 2, dof * n) / n


GATE_FALSE_ALARM = 0.001
"""P(a clean update is rejected) at the 99.9 % gate while the filter is right: NIS ~ χ²(2)."""


def _onset_bound(n_updates: int, n_episodes: int, alpha: float = 1e-6) -> int:
    """The most false-alarm onsets any of n_episodes may have, at family-wise rate alpha.

    An onset is a clean update rejected after an update that was not a clean rejection (an
    accepted one or a rejected spike). While the filter is right its innovations are white
    and its NIS χ²(2), so each such update is rejected with probability 0.001 whatever came
    before: an episode's onsets are at most Binomial(n_updates, 0.001), and the bound is its
    1 − alpha / n_episodes quantile (Bonferroni over the episodes).
    """
    return int(stats.binom.ppf(1 - alpha / n_episodes, n_updates, GATE_FALSE_ALARM))


# ------------------------------------------------------------------ exact


def test_gate_that_never_rejects_equals_the_shared_path(write_yaml: WriteYaml) -> None:
    # urban has turns, a stop and a GNSS outage (updates with y1 only): the per-env P path
    # (kalman.gated_update) against the shared recursion (covariance.covariance_sequence)
    shared = compile_scenario(_scenario(write_yaml, "urban", "", "shared"))
    gated_sc = _scenario(write_yaml, "urban", "filter:\n  gate_probability: 1.0\n", "gated")
    gated = compile_scenario(gated_sc)
    assert shared.gate is None and gated.gate is not None and np.all(np.isinf(gated.gate))
    n = 16
    a = reset_batch(shared, seeded_rngs(61, n))
    b = reset_batch(gated, seeded_rngs(61, n))
    assert b.P is not None and b.n_rejected is not None
    D = np.sqrt(np.diag(shared.law.P0))
    worst = 0.0
    for k in range(shared.n_steps):
        a, res_a = step_batch(shared, a, GAINS * a.x_hat[:, :3])
        b, res_b = step_batch(gated, b, GAINS * b.x_hat[:, :3])
        np.testing.assert_allclose(b.x_hat / D, a.x_hat / D, rtol=0, atol=1e-10, err_msg=f"{k}")
        P_err = np.abs(b.P - shared.cov.P_post[k + 1]) / np.outer(D, D)
        worst = max(worst, float(P_err.max()))
        np.testing.assert_allclose(res_b.nis, res_a.nis, rtol=1e-8, atol=1e-12)
    print(f"largest scaled |P_env − P_shared| over the run: {worst:.2e}")
    assert worst < 1e-10
    assert not b.n_rejected.any()


def test_fault_normals_leave_the_other_streams_unchanged(write_yaml: WriteYaml) -> None:
    # zero correction: the truth's states do not depend on y, so with the faults' normals from
    # a spawned child generator they are bit-identical to the same scenario without faults
    plain = compile_scenario(load_scenario("highway"))
    faulty = compile_scenario(load_scenario("gnss-faults"))
    assert faulty.faults is not None and plain.faults is None
    a = reset_batch(plain, seeded_rngs(62, 8))
    b = reset_batch(faulty, seeded_rngs(62, 8))
    for _ in range(plain.n_steps):
        a, res_a = step_batch(plain, a, np.zeros((8, 3)))
        b, res_b = step_batch(faulty, b, np.zeros((8, 3)))
        assert np.array_equal(a.x, b.x)
        assert np.array_equal(res_a.y[:, 0], res_b.y[:, 0])  # y1 untouched
    assert not np.array_equal(res_a.y[:, 1], res_b.y[:, 1])


# ------------------------------------------------------------------ seeded statistics

N_RUNS = 200


def _run(
    core: CompiledScenario, seed: int, steps: tuple[int, ...], n_runs: int = N_RUNS
) -> dict[str, object]:
    """Closed loop with the paper's gains; NEES (against each env's P) and NIS at ``steps``,
    and the counts of outliers, rejections and false alarms over the whole run."""
    N = n_runs
    state = reset_batch(core, seeded_rngs(seed, N))
    D = np.sqrt(np.diag(core.law.P0))
    out: dict[str, object] = {"nees": {}, "nis": {}}
    counts = {"samples": 0, "outliers": 0, "rejected_outliers": 0, "onsets": 0, "eligible": 0}
    counts["longest_run"] = 0
    previous = np.zeros(N, dtype=bool)
    run = np.zeros(N, dtype=int)
    false_alarm = np.zeros(N, dtype=bool)
    # per episode: clean updates rejected, and the onsets of their runs (_onset_bound)
    clean_rejected = np.zeros(N, dtype=int)
    clean_onsets = np.zeros(N, dtype=int)
    previous_clean = np.zeros(N, dtype=bool)
    for k in range(1, core.n_steps + 1):
        state, res = step_batch(core, state, GAINS * state.x_hat[:, :3])
        spike = res.outlier if res.outlier is not None else np.zeros(N, dtype=bool)
        rejected = res.rejected if res.rejected is not None else np.zeros(N, dtype=bool)
        counts["samples"] += N
        counts["outliers"] += int(spike.sum())
        counts["rejected_outliers"] += int((spike & rejected).sum())
        # a false alarm's onset: a clean update rejected after an accepted one (after a
        # rejection the next innovation carries the same uncorrected error: not independent)
        eligible = ~spike & ~previous
        counts["eligible"] += int(eligible.sum())
        counts["onsets"] += int((rejected & eligible).sum())
        false_alarm |= rejected & ~spike
        clean = rejected & ~spike
        clean_rejected += clean
        clean_onsets += clean & ~previous_clean
        previous_clean = clean
        run = np.where(rejected, run + 1, 0)
        counts["longest_run"] = max(counts["longest_run"], int(run.max()))
        previous = rejected
        if k in steps:
            P = state.P if state.P is not None else core.cov.P_post[k]
            out["nees"][k] = float(_nees(state.x - state.x_hat, P, D).mean())  # type: ignore[index]
            out["nis"][k] = float(res.nis[~spike].mean())  # type: ignore[index]
    counts["episodes_with_false_alarm"] = int(false_alarm.sum())
    counts["most_clean_rejected"] = int(clean_rejected.max())
    counts["most_clean_onsets"] = int(clean_onsets.max())
    out["counts"] = counts
    if state.n_rejected is not None:
        out["n_rejected"] = int(state.n_rejected.sum())
        out["most_rejected"] = int(state.n_rejected.max())
    return out


STEPS = (5, 50, 100, 200, 300)


def test_gate_rejects_injected_outliers(write_yaml: WriteYaml) -> None:
    # 3 m/s spikes on 5 % of the GNSS samples, no Gauss-Markov error: a spike's NIS is of
    # order (3 / 0.1)² ≈ 900 ≫ 13.8 (χ²(2) at 99.9 %), so every spike is rejected; a clean
    # update is rejected with probability 0.001 while the filter is right.
    # Bands: binomial, two-sided, false-alarm rate 1 % each
    p = 0.05
    body = (
        f"gnss:\n  outlier_probability: {p}\n  outlier_mps: 3.0\nfilter:\n"
        "  gate_probability: 0.999\n"
    )
    core = compile_scenario(_scenario(write_yaml, "highway", body, "outliers"))
    r = _run(core, 63, STEPS)
    c = r["counts"]
    assert isinstance(c, dict)
    print(c, "most rejections in one episode:", r["most_rejected"])
    lo, hi = stats.binom.ppf([0.005, 0.995], c["samples"], p)
    assert lo <= c["outliers"] <= hi, (c["outliers"], lo, hi)
    assert c["rejected_outliers"] == c["outliers"]
    # episodes with a false alarm (a clean update rejected): until the first one the filter
    # is exact (the spikes, rejected always, are independent of the state), so each of the T
    # updates is, independently, clean and rejected with probability (1 − p) 0.001, and an
    # episode has one with probability 1 − (1 − (1 − p) 0.001)^T (binomial band, 1 %)
    q = 1.0 - (1.0 - (1.0 - p) * GATE_FALSE_ALARM) ** core.n_steps
    lo, hi = stats.binom.ppf([0.005, 0.995], N_RUNS, q)
    assert lo <= c["episodes_with_false_alarm"] <= hi, (c["episodes_with_false_alarm"], lo, hi)
    # a false alarm can lock a hard gate out (a genuine error keeps the NIS above 13.8 while
    # the filter coasts; seed 63 has one such episode, seeds 1-4 none): not asserted here, but
    # in test_hard_gate_locks_out_on_a_genuine_error_and_max_consecutive_ends_it. A
    # locked-out P grows meanwhile, so the NEES below stays in its band.
    # Behind the gate the filter stays consistent: NEES ~ χ²(9), clean NIS ~ χ²(2)
    # (1 % family-wise over the steps)
    for k in STEPS:
        nees, nis = r["nees"][k], r["nis"][k]  # type: ignore[index]
        lo, hi = _band(9, N_RUNS, 0.01 / len(STEPS))
        assert lo < nees < hi, f"step {k}: NEES {nees:.2f} outside [{lo:.2f}, {hi:.2f}]"
        lo, hi = _band(2, N_RUNS, 0.01 / len(STEPS))
        assert lo < nis < hi, f"step {k}: NIS {nis:.2f} outside [{lo:.2f}, {hi:.2f}]"


def test_gated_filter_without_faults_is_consistent(write_yaml: WriteYaml) -> None:
    # no outliers, no Gauss-Markov error, a 99.9 % gate: the filter's model is right, so
    # NEES ~ χ²(9) and NIS ~ χ²(2) (computed before the gate's decision) at every step (1 %
    # family-wise over the steps and quantities). Until its first rejection an episode's
    # filter is exact and its NIS independent χ²(2), so P(an episode has a rejection) =
    # 1 − 0.999³⁰⁰ = 0.259 exactly (binomial band, 1 %). After a rejection the next NIS are
    # not independent of it (the discarded error stays), so later rejections are not counted
    body = "filter:\n  gate_probability: 0.999\n"
    core = compile_scenario(_scenario(write_yaml, "highway", body, "gated-clean"))
    assert core.faults is None and core.gate is not None
    n_runs = 1000
    r = _run(core, 65, STEPS, n_runs)
    c = r["counts"]
    assert isinstance(c, dict)
    print(r)
    for k in STEPS:
        nees, nis = r["nees"][k], r["nis"][k]  # type: ignore[index]
        lo, hi = _band(9, n_runs, 0.01 / (2 * len(STEPS)))
        assert lo < nees < hi, f"step {k}: NEES {nees:.2f} outside [{lo:.2f}, {hi:.2f}]"
        lo, hi = _band(2, n_runs, 0.01 / (2 * len(STEPS)))
        assert lo < nis < hi, f"step {k}: NIS {nis:.2f} outside [{lo:.2f}, {hi:.2f}]"
    q = 1.0 - 0.999**core.n_steps
    lo, hi = stats.binom.ppf([0.005, 0.995], n_runs, q)
    assert lo <= c["episodes_with_false_alarm"] <= hi, (c["episodes_with_false_alarm"], lo, hi)


def test_gate_max_consecutive_caps_runs_and_clean_rejections_per_episode(
    write_yaml: WriteYaml,
) -> None:
    # the same run with gate_max_consecutive: 5. No run of rejections is longer than 5 (the
    # rule, exactly). And no episode stays locked out: with the filter right again after each
    # run, an episode has at most _onset_bound(300, 200) = 7 false-alarm onsets
    # (Binomial(300, 0.001) quantile, family-wise false-alarm rate 1e-6 over the 200
    # episodes), each starting at most 5 clean rejections, so at most 35 clean rejections.
    # (Seed 63 measured: at most 2 onsets and 6 clean rejections in one episode; the hard gate
    # of the test above rejects 205 clean updates in its locked-out episode.)
    body = (
        "gnss:\n  outlier_probability: 0.05\n  outlier_mps: 3.0\nfilter:\n"
        "  gate_probability: 0.999\n  gate_max_consecutive: 5\n"
    )
    core = compile_scenario(_scenario(write_yaml, "highway", body, "outliers-max5"))
    r = _run(core, 63, STEPS)
    c = r["counts"]
    assert isinstance(c, dict)
    print(c, "most rejections in one episode:", r["most_rejected"])
    assert c["longest_run"] <= 5
    n_onsets = _onset_bound(core.n_steps, N_RUNS)
    assert c["most_clean_onsets"] <= n_onsets, (c["most_clean_onsets"], n_onsets)
    assert c["most_clean_rejected"] <= 5 * n_onsets, (c["most_clean_rejected"], 5 * n_onsets)


def test_hard_gate_locks_out_on_a_genuine_error_and_max_consecutive_ends_it(
    write_yaml: WriteYaml,
) -> None:
    # A genuine error the filter does not know of: every true tilt starts 20 σ (20 arcmin) off
    # the prior mean; the rest of the truth is drawn from the filter's prior and model. While
    # the filter rejects it coasts, and its error is then e_k = Φ e_{k−1} + w (the known
    # correction cancels) with mean μ_k = Φ μ_{k−1}, μ_0 = δ, and covariance exactly its own P⁻_k:
    # ν_k ~ N(H μ_k, S_k), so NIS_k is noncentral χ²(2, λ_k), λ_k = (H μ_k)ᵀ S_k⁻¹ (H μ_k).
    # An episode accepts an update only if some NIS_k of that coasting path is ≤ the gate:
    # probability ≤ ε = Σ_k P(χ²(2, λ_k) ≤ gate_k) (union bound), computed here (≈ 1e-22).
    body = "filter:\n  gate_probability: 0.999\n"
    hard = compile_scenario(_scenario(write_yaml, "highway", body, "lock-out"))
    max5 = compile_scenario(
        _scenario(write_yaml, "highway", body + "  gate_max_consecutive: 5\n", "lock-out-max5")
    )
    law, m, T, N = hard.law, hard.model, hard.n_steps, N_RUNS
    assert hard.gate is not None and hard.faults is None and hard.truth_offset is None
    assert np.array_equal(law.truth_mean, law.x0_filter)
    np.testing.assert_allclose(law.truth_std**2, np.diag(law.P0), rtol=1e-12)
    beta = StateIndex.BETA
    delta = np.zeros(9)
    delta[beta] = 20 * np.sqrt(law.P0[beta, beta])
    mu, P = delta, law.P0
    lam = np.empty(T)
    for k in range(T):
        # the coasting filter's P⁻ = Φ P Φᵀ + Q_d and S = H P⁻ Hᵀ + R; μ ← Φ μ
        mu = m.Phi[k] @ mu
        P = m.Phi[k] @ P @ m.Phi[k].T + m.Qd[k]
        S = m.H[k] @ P @ m.H[k].T + m.R
        h_mu = m.H[k] @ mu
        lam[k] = h_mu @ np.linalg.solve(S, h_mu)
    p_accept = stats.ncx2.cdf(hard.gate, 2, lam)
    # false-alarm rate of the asserts below on rejections 1..5 (max5) and 1..T (hard)
    assert N * p_accept.sum() < 1e-9, N * p_accept.sum()

    def rejections(core: CompiledScenario) -> np.ndarray:
        state = reset_batch(core, seeded_rngs(66, N))
        state.x[:, beta] += delta[beta]
        rejected = np.empty((T, N), dtype=bool)
        for k in range(T):
            state, res = step_batch(core, state, GAINS * state.x_hat[:, :3])
            assert res.rejected is not None
            rejected[k] = res.rejected
        return rejected

    # the hard gate rejects every update of every episode: locked out
    assert rejections(hard).all()
    # gate_max_consecutive: 5 rejects updates 1-5, then takes update 6 whatever its NIS
    rejected = rejections(max5)
    assert rejected[:5].all() and not rejected[5].any()
    # The taken update removes the error y1 sees (g β + δa, with R/S ≈ 1e-3 of it left) and
    # leaves one that y1 and y2 do not see yet, so the NIS is χ²(2) again: after it an
    # episode rejects like a right filter, at most 5 after each of at most _onset_bound
    # false-alarm onsets (family-wise 1e-6). Seed 66 measured: at most 3 rejections after it.
    most = int(rejected[6:].sum(axis=0).max())
    assert most <= 5 * _onset_bound(T - 6, N), most


def test_without_the_gate_outliers_lift_nees_above_its_band(write_yaml: WriteYaml) -> None:
    # the same spikes with the fixed gains of the shared path: measured, the NEES leaves its
    # band by far (this is what the gate is for)
    body = "gnss:\n  outlier_probability: 0.05\n  outlier_mps: 3.0\n"
    core = compile_scenario(_scenario(write_yaml, "highway", body, "outliers-ungated"))
    assert core.gate is None
    r = _run(core, 63, STEPS)
    print({k: round(v, 1) for k, v in r["nees"].items()})  # type: ignore[attr-defined]
    hi = _band(9, N_RUNS, 0.01)[1]
    assert min(r["nees"][k] for k in STEPS[1:]) > hi  # type: ignore[index]


def test_unmodelled_gnss_markov_error_lifts_nees_and_false_alarms_above_their_bands(
    write_yaml: WriteYaml,
) -> None:
    # gnss-faults with the systematic states from the prior: the only modelling error left is
    # the 0.05 m/s, τ = 30 s Gauss-Markov error, which the filter takes for white noise.
    # Measured (seed 64, 200 runs): NEES ≈ 17-24 against χ²(9)'s 9, clean NIS ≈ 1.8-2.4, and
    # the gate rejects about 0.2 % of the clean updates instead of 0.1 %
    core = compile_scenario(_scenario(write_yaml, "gnss-faults", "", "faults-exact"))
    r = _run(core, 64, STEPS)
    c = r["counts"]
    assert isinstance(c, dict)
    nees = r["nees"]
    print(
        "gnss-faults: mean NEES",
        {k: round(v, 1) for k, v in nees.items()},  # type: ignore[attr-defined]
        "NIS",
        {k: round(v, 2) for k, v in r["nis"].items()},  # type: ignore[attr-defined]
        f"false-alarm onset rate {c['onsets'] / c['eligible']:.4f}",
    )
    # the inconsistency: the NEES is above its band (the 99 % band of a right filter) after
    # the first minute
    hi = _band(9, N_RUNS, 0.01)[1]
    assert min(nees[k] for k in STEPS[2:]) > hi  # type: ignore[index]
    # and more clean updates are rejected than a right filter's 0.1 % would allow: above the
    # 99.5 % binomial quantile of the onsets at 0.001 (about 0.135 % of ~57 000 eligible
    # updates; the measured 0.21 % is about 4 of its standard errors above it)
    assert c["onsets"] > stats.binom.ppf(0.995, c["eligible"], GATE_FALSE_ALARM)


# ------------------------------------------------------------------ API and loader


def test_info_counts_rejections_per_episode() -> None:
    env = gym.make(ENV_ID, scenario="gnss-faults")
    _, info = env.reset(seed=5)
    assert info["n_rejected"] == 0
    total, spikes = 0, 0
    for _ in range(300):
        _, _, terminated, truncated, info = env.step(np.zeros(3, np.float32))
        total += int(info["rejected"])
        spikes += int(info["gnss_outlier"])
        assert info["n_rejected"] == total
        assert isinstance(info["n_rejected"], int) and isinstance(info["rejected"], bool)
    assert truncated and not terminated
    assert total >= spikes > 0
    _, info = env.reset()
    assert info["n_rejected"] == 0


def test_vector_env_counts_rejections_per_env() -> None:
    venv = gym.make_vec(ENV_ID, num_envs=4, scenario="gnss-faults")
    venv.reset(seed=9)
    total = np.zeros(4, dtype=int)
    for _ in range(50):
        *_, info = venv.step(np.zeros((4, 3), np.float32))
        total += info["rejected"]
    assert np.array_equal(info["n_rejected"], total) and total.sum() > 0


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ("gnss:\n  markov_rms_mps: -0.1\n", r"gnss\.markov_rms_mps: must be >= 0"),
        ("gnss:\n  markov_tau_s: 0\n", r"gnss\.markov_tau_s: must be > 0"),
        ("gnss:\n  outlier_probability: 1.5\n", r"gnss\.outlier_probability: must be <= 1"),
        ("gnss:\n  outlier_mps: x\n", r"gnss\.outlier_mps: expected a number"),
        ("filter:\n  gate_probability: 0\n", r"filter\.gate_probability: must be > 0"),
        ("filter:\n  gate_probability: 1.01\n", r"filter\.gate_probability: must be <= 1"),
        ("filter:\n  gate_chi2: 10\n", r"filter: unknown key 'gate_chi2'"),
        ("filter: 3\n", r"filter: expected a mapping"),
        (
            "filter:\n  gate_probability: 0.99\n  gate_max_consecutive: 2.5\n",
            r"filter: gate_max_consecutive: must be a whole number",
        ),
        (
            "filter:\n  gate_max_consecutive: 3\n",
            r"filter: gate_max_consecutive: needs gate_probability",
        ),
    ],
)
def test_fault_and_gate_loader_errors_name_key_and_file(
    loader_error: Callable[[str, str], None], body: str, message: str
) -> None:
    loader_error(body, message)


def test_bundled_gnss_faults_is_not_exact() -> None:
    sc = load_scenario("gnss-faults")
    assert sc.gnss.has_faults and sc.filter_options.gating and not sc.filter_is_exact
    assert not load_scenario("highway").gnss.has_faults
