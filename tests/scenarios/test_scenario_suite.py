"""The scenario suite: trajectories, GNSS outages, model mismatch, and their loader.

Ordered as the rest of the suite: closed forms (leg kinematics against quadrature and finite
differences, a CSV table against the legs it samples), then seeded statistics (NEES/NIS in
chi-square bands where the filter's model is right; the measured inconsistency where it is
not), then the acceptance figure (σ_γ of ``urban`` after its turns below the straight
``paper`` run's), the strict loader's errors for each new section, and that every new
scenario is bundled (so ``tests/envs/`` checks its API).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from conftest import seeded_rngs
from scipy import integrate, stats

import dg_env
from dg_env import ENV_ID
from dg_env.filter import filterpy_oracle as filterpy_reference
from dg_env.params import DEG, Scenario
from dg_env.params.earth import EARTH_RADIUS_M
from dg_env.physics.kinematics import kinematics, vehicle_acceleration
from dg_env.scenarios import ScenarioError, load_scenario
from dg_env.sim.plan import compile_scenario
from dg_env.sim.state import CompiledScenario
from dg_env.sim.step import reset_batch, step_batch

WriteYaml = Callable[..., Path]
NEW_SCENARIOS = (
    "urban",
    "highway",
    "aircraft",
    "high-latitude",
    "torquer-limited",
    "mismatch",
    "gnss-faults",
    "randomized",
)


# ------------------------------------------------------------------ closed forms


def test_leg_kinematics_match_quadrature_and_finite_differences() -> None:
    sc = load_scenario("urban")
    t = np.linspace(0.0, 300.0, 30_001)
    kin = kinematics(sc, t)
    # ψ after the legs: +90 −90 −90 +90 deg of turns, back to the initial 45 deg
    assert kin.heading_rad[-1] == pytest.approx(45 * DEG, abs=1e-12)
    assert kinematics(sc, 50.0).heading_rad == pytest.approx(135 * DEG, abs=1e-12)
    # the stop (t in [86, 106] s): V = 0
    stop = (t > 86.0) & (t < 106.0)
    assert np.all(np.hypot(kin.v_north_mps, kin.v_east_mps)[stop] == 0.0)
    # φ(t) = φ0 + ∫ V_N / R, closed form against the trapezoid rule on a 10 ms grid, whose
    # error is ≤ T h² max|f''| / 12 = 300 · 1e-4 · (12 m/s · (9 deg/s)² / R) / 12 ≈ 1.2e-10 rad
    # (the latitude moves by 1.5e-4 rad: a wrong closed form errs by far more)
    lat_quad = sc.vehicle.latitude_rad + integrate.cumulative_trapezoid(
        kin.v_north_mps / EARTH_RADIUS_M, t, initial=0.0
    )
    np.testing.assert_allclose(kin.latitude_rad, lat_quad, rtol=0, atol=2e-10)
    # dV/dt against central differences of the velocity, away from the leg boundaries
    acc = vehicle_acceleration(sc, t)
    dvn = np.gradient(kin.v_north_mps, t)
    dve = np.gradient(kin.v_east_mps, t)
    bounds = np.cumsum([0.0] + [leg.duration_s for leg in sc.trajectory.legs])
    inner = np.min(np.abs(t[:, None] - bounds[None, :]), axis=1) > 0.02
    np.testing.assert_allclose(acc.a_north_mps2[inner], dvn[inner], atol=1e-5)
    np.testing.assert_allclose(acc.a_east_mps2[inner], dve[inner], atol=1e-5)
    # a 9 deg/s turn at 12 m/s: centripetal V ψ̇ = 1.885 m/s²
    a_turn = np.hypot(*vehicle_acceleration(sc, 45.0))
    assert a_turn == pytest.approx(12.0 * 9 * DEG, rel=1e-12)


def test_existing_scenarios_keep_their_kinematics(turn_scenario: Scenario) -> None:
    paper = load_scenario("paper")
    assert paper.time_invariant and not paper.trajectory.is_set
    t = np.arange(301.0)
    kin = kinematics(turn_scenario, t)
    # ψ(t) = ψ0 + ψ̇ t, V_N = V cos ψ, latitude held (the original model, unchanged)
    heading = turn_scenario.vehicle.heading_rad + turn_scenario.vehicle.turn_rate_radps * t
    assert np.array_equal(kin.heading_rad, heading)
    assert np.array_equal(kin.v_north_mps, 20.0 * np.cos(heading))
    assert np.all(kin.latitude_rad == turn_scenario.vehicle.latitude_rad)


def test_csv_table_reproduces_the_legs_it_samples(write_yaml: WriteYaml) -> None:
    legs = load_scenario("aircraft")
    t = np.arange(0.0, 301.0, 0.5)
    kin = kinematics(legs, t)
    speed = np.hypot(kin.v_north_mps, kin.v_east_mps)
    rows = [
        f"{ti},{np.degrees(h) % 360.0},{v},{np.degrees(lat)}"
        for ti, h, v, lat in zip(t, kin.heading_rad, speed, kin.latitude_rad, strict=True)
    ]
    write_yaml("time_s,heading_deg,speed_mps,latitude_deg\n" + "\n".join(rows) + "\n", "a.csv")
    table = load_scenario(write_yaml("extends: paper\ntrajectory:\n  csv: a.csv\n", "csv.yaml"))
    assert not table.time_invariant
    # at the samples the interpolant is the table (heading unwrapped across 360 deg)
    got = kinematics(table, t)
    np.testing.assert_allclose(got.v_north_mps, kin.v_north_mps, atol=1e-9)
    np.testing.assert_allclose(got.v_east_mps, kin.v_east_mps, atol=1e-9)
    np.testing.assert_allclose(got.latitude_rad, kin.latitude_rad, atol=1e-13)
    # between samples, linear interpolation of a 3 deg/s turn errs by < V (ψ̇ Δt)² / 8
    mid = kinematics(table, t[:-1] + 0.25)
    exact = kinematics(legs, t[:-1] + 0.25)
    bound = 250.0 * (3 * DEG * 0.5) ** 2 / 8 + 1e-9
    assert np.abs(mid.v_east_mps - exact.v_east_mps).max() < bound


# ------------------------------------------------------------------ oracles


def test_outage_steps_equal_filterpy_with_y1_only() -> None:
    # urban: time-varying Φ, H and a 30 s outage. filterpy, given H and R of the measurements
    # taken at each step (y1 only in the outage), must give our estimates and covariances
    from dg_env.filter import kalman

    core = compile_scenario(load_scenario("urban"))
    m = core.model
    state = reset_batch(core, seeded_rngs(66, 1))
    kf = filterpy_reference.make_filterpy(
        core.law.x0_filter, core.law.P0, m.Phi[0], m.Gamma[0], m.Qd[0], m.H[0], m.R
    )
    rng = np.random.default_rng(5)
    for k in range(core.n_steps):
        u = rng.uniform(-1, 1, (1, 3)) * 1e-4
        state, res = step_batch(core, state, u)
        kf.F, kf.B, kf.Q = m.Phi[k], m.Gamma[k], m.Qd[k]
        kf.predict(u=u.reshape(3, 1))
        kf.P = kalman.symmetrize(kf.P)
        have = [0, 1] if m.gnss_available[k + 1] else [0]
        kf.update(res.y[0, have].reshape(-1, 1), R=m.R[np.ix_(have, have)], H=m.H[k][have])
        kf.P = kalman.symmetrize(kf.P)
        D = np.sqrt(np.diag(core.law.P0))
        np.testing.assert_allclose(state.x_hat[0] / D, kf.x[:, 0] / D, rtol=0, atol=1e-9)
        np.testing.assert_allclose(
            core.cov.P_post[k + 1] / np.outer(D, D), kf.P / np.outer(D, D), rtol=0, atol=1e-10
        )
        if len(have) == 1:
            # no GNSS: no y2 gain, ν2 reported as 0, NIS = ν1² / S11
            assert np.all(core.cov.K[k][:, 1] == 0.0) and res.innovation[0, 1] == 0.0
            assert res.nis[0] == pytest.approx(res.innovation[0, 0] ** 2 / core.cov.S[k][0, 0])


def test_gnss_flag_in_the_observation_follows_the_schedule() -> None:
    env = gym.make(ENV_ID, scenario="urban")
    obs, _ = env.reset(seed=0)
    flags = [obs[23]]
    for _ in range(300):
        obs, *_ = env.step(np.zeros(3, np.float32))
        flags.append(obs[23])
    t = np.arange(301.0)
    np.testing.assert_array_equal(flags, ((t < 160) | (t >= 190)).astype(np.float32))
    assert load_scenario("paper").gnss.available(t).all()


# ------------------------------------------------------------------ seeded statistics

N_RUNS = 300
ALPHA = 0.01
"""Family-wise false-alarm rate per quantity and scenario; split over the checked steps."""


def _band(dof: float, n_runs: int, n_checks: int) -> tuple[float, float]:
    """Two-sided band of the mean of n_runs χ²(dof) draws at 1 − ALPHA / n_checks."""
    a = ALPHA / n_checks
    return (
        stats.chi2.ppf(a / 2, dof * n_runs) / n_runs,
        stats.chi2.ppf(1 - a / 2, dof * n_runs) / n_runs,
    )


def _nees(e: np.ndarray, P: np.ndarray, D: np.ndarray) -> np.ndarray:
    # eᵀ P⁻¹ e in prior-scaled coordinates (P spans 1e-13..1e-3), via Cholesky
    L = np.linalg.cholesky(P / np.outer(D, D))
    z = np.linalg.solve(L, (e / D).T)
    return np.sum(z * z, axis=0)


def _monte_carlo(
    core: CompiledScenario, seed: int, steps: tuple[int, ...], n_runs: int = N_RUNS
) -> dict[str, dict[int, np.ndarray]]:
    """NEES (against the filter's P) and NIS at ``steps``, closed loop with the paper's gains."""
    state = reset_batch(core, seeded_rngs(seed, n_runs))
    D = np.sqrt(np.diag(core.law.P0))
    gains = np.array([-0.2, -0.2, -0.1])
    out: dict[str, dict[int, np.ndarray]] = {"nees": {}, "nis": {}}
    for k in range(1, max(steps) + 1):
        state, res = step_batch(core, state, gains * state.x_hat[:, :3])
        if k in steps:
            out["nees"][k] = _nees(state.x - state.x_hat, core.cov.P_post[k], D)
            out["nis"][k] = res.nis.copy()
    return out


def _exact(write_yaml: WriteYaml, base: str, extra: str = "") -> Scenario:
    """``base`` with every systematic state drawn from the filter's prior: the filter is exact."""
    text = f"extends: {base}\ninstrument:\n" + "".join(
        f"  {src}:\n    systematic_truth: prior\n" for src in ("gyro_x", "gyro_z", "accelerometer")
    )
    return load_scenario(write_yaml(text + extra, f"{base}-exact.yaml"))


URBAN_STEPS = (5, 45, 95, 150, 175, 195, 300)
"""Straight, mid-turn, during the stop (V = 0), after the stop, in the GNSS outage, just after
it, the end."""


@pytest.mark.parametrize("quantity", ["nees", "nis"])
def test_urban_filter_is_consistent(write_yaml: WriteYaml, quantity: str) -> None:
    # truth and filter share the time-varying model and the prior: NEES ~ χ²(9) and NIS ~
    # χ²(measurements taken: 2, or 1 in the outage) at every step; false-alarm rate 1 %
    # (Bonferroni over the 7 steps)
    core = compile_scenario(_exact(write_yaml, "urban"))
    assert core.nis_dof[175 - 1] == 1 and core.nis_dof[195 - 1] == 2
    mc = _monte_carlo(core, 6006, URBAN_STEPS)
    for k in URBAN_STEPS:
        dof = 9 if quantity == "nees" else int(core.nis_dof[k - 1])
        lo, hi = _band(dof, N_RUNS, len(URBAN_STEPS))
        mean = float(mc[quantity][k].mean())
        assert lo < mean < hi, f"step {k}: mean {quantity} {mean:.3f} outside [{lo:.3f}, {hi:.3f}]"


MISMATCH_STEPS = (50, 100, 200)
MISMATCH_RUNS = 100


def _mismatch_figures(core: CompiledScenario) -> dict[str, list[float]]:
    """Mean NEES (against the filter's P) and NIS at MISMATCH_STEPS, the paper's gains."""
    mc = _monte_carlo(core, 7007, MISMATCH_STEPS, MISMATCH_RUNS)
    return {q: [float(mc[q][k].mean()) for k in MISMATCH_STEPS] for q in ("nees", "nis")}


def _mean_innovation_nis(core: CompiledScenario, steps: tuple[int, ...]) -> list[float]:
    """m_kᵀ S_k⁻¹ m_k of the mean innovation m_k = E ν_k, closed loop with the paper's gains.

    Truth and filter are linear in their noises and u = G x̂ is linear in x̂, so the means of x
    and x̂ follow the steps with the noise at zero: x⁺ = Φ_t x + Γ_t u + d_x,
    y = H_t (x⁺ − d_x) + d_y (the truth's model and offset [d_x; d_y], whose d_y holds H_t d_x
    already), x̂⁻ = Φ x̂ + Γ u, ν = y − H x̂⁻, x̂ = x̂⁻ + K ν. Then
    E NIS_k = m_kᵀ S_k⁻¹ m_k + E zᵀz ≥ m_kᵀ S_k⁻¹ m_k (z = S^{-1/2}(ν − m)).
    """
    from dg_env.physics.mismatch import truth_model

    tm = truth_model(core.scenario)
    t, f, cov = tm.model, core.model, core.cov
    offset = core.truth_offset if core.truth_offset is not None else np.zeros((core.n_steps, 11))
    gains = np.array([-0.2, -0.2, -0.1])
    x, x_hat = tm.law.truth_mean.copy(), core.law.x0_filter.copy()
    out = []
    for k in range(max(steps)):
        u = gains * x_hat[:3]
        x = t.Phi[k] @ x + t.Gamma[k] @ u + offset[k, :9]
        x_prior = f.Phi[k] @ x_hat + f.Gamma[k] @ u
        nu = t.H[k] @ (x - offset[k, :9]) + offset[k, 9:] - f.H[k] @ x_prior
        x_hat = x_prior + cov.K[k] @ nu
        if k + 1 in steps:
            out.append(float(nu @ cov.S_inv[k] @ nu))
    return out


def _offset_bias_nees(core: CompiledScenario, steps: tuple[int, ...]) -> list[float]:
    """b_kᵀ P_k⁻¹ b_k of the error b_k that the truth's offset alone adds.

    Where the truth's Φ and H are the filter's and only the offset d differs, the error
    e = x − x̂ of a run with the offset is the error of the same run (same noise) without it
    plus b_k: b⁻ = Φ b + d_x, b = b⁻ − K (H Φ b + d_y), b_0 = 0 (d_y holds H d_x already;
    the correction u enters x and x̂ alike and cancels in e).
    """
    from dg_env.physics.mismatch import truth_model

    tm = truth_model(core.scenario)
    assert core.truth_offset is not None
    assert np.array_equal(tm.model.Phi, core.model.Phi) and np.array_equal(tm.model.H, core.model.H)
    m, cov, offset = core.model, core.cov, core.truth_offset
    b = np.zeros(9)
    out = []
    for k in range(max(steps)):
        Phi_b = m.Phi[k] @ b
        b = Phi_b + offset[k, :9] - cov.K[k] @ (m.H[k] @ Phi_b + offset[k, 9:])
        if k + 1 in steps:
            out.append(float(b @ np.linalg.solve(cov.P_post[k + 1], b)))
    return out


def test_no_mismatch_means_the_same_model_object() -> None:
    from dg_env.physics.mismatch import truth_model

    for name in ("paper", "urban", "highway"):
        sc = load_scenario(name)
        tm = truth_model(sc)
        assert tm.model is compile_scenario(sc).model and tm.offset is None
    assert not load_scenario("mismatch").filter_is_exact


def test_each_mismatch_shows_in_nees_or_nis_except_the_absorbed_scale_factor(
    write_yaml: WriteYaml,
) -> None:
    # The filter's model is wrong, so its NEES leaves the χ²(9) band; each mismatch measured
    # alone on the highway (fixed systematic values, the paper's gains). Printed figures are
    # the record; the asserts are only what the physics makes true.
    base = load_scenario("highway")
    lo, hi = _band(9, MISMATCH_RUNS, len(MISMATCH_STEPS))
    cases = {
        "none": "",
        "drift_factor 2": "  drift_factor: 2.0\n",
        "scale factor 5000 ppm": "  gyro_scale_factor_ppm: 5000\n",
        "acceleration sensed": "  vehicle_acceleration_sensed: true\n",
    }
    figures, cores = {}, {}
    for label, body in cases.items():
        text = "extends: highway\n" + (f"mismatch:\n{body}" if body else "")
        cores[label] = compile_scenario(load_scenario(write_yaml(text, "mm.yaml")))
        figures[label] = _mismatch_figures(cores[label])
    figures["bundled mismatch"] = _mismatch_figures(compile_scenario(load_scenario("mismatch")))
    print(f"\nmean NEES at steps {MISMATCH_STEPS} (χ²(9) band [{lo:.2f}, {hi:.2f}]):")
    for label, f in figures.items():
        print(f"  {label:>22s}: NEES {np.round(f['nees'], 2)}  NIS {np.round(f['nis'], 2)}")
    assert base.mismatch.is_set is False
    # twice the drifts: the filter underestimates its error (NEES above the band at every step)
    assert min(figures["drift_factor 2"]["nees"]) > hi
    assert min(figures["bundled mismatch"]["nees"]) > hi
    # acceleration in y1 read as tilt: once the curves start (t > 60 s) the sensed a_N is an
    # offset of y1 (0.17 m/s² at t = 200 s, against √S₁₁ ≈ 1.1e-4 m/s²), and the mean NIS
    # explodes: above 100 × its χ²(2) mean. Its expectation is ≥ m_kᵀ S_k⁻¹ m_k of the mean
    # innovation (_mean_innovation_nis: 5.6e6 at step 100, 6.0e4 at 200, computed here, at
    # least 100 times the threshold); the mean over the runs falls below 200 only if their
    # zero-mean parts z_i average to about −|a|/2 along a = S^{-1/2} m (|a| ≥ 240): far
    # beyond their spread (measured means: 5.6e6, 6.0e4)
    lam = _mean_innovation_nis(cores["acceleration sensed"], MISMATCH_STEPS[1:])
    assert min(lam) > 100 * (100 * 2), lam
    assert min(figures["acceleration sensed"]["nis"][1:]) > 100 * 2
    # a torquer scale factor of 5000 ppm leaves ε ω_ζ ≈ 0.065 deg/h on γ̇, which the ω_z^s
    # prior (σ 0.2 deg/h) absorbs: the NEES within 10 % of the run without it. The offset
    # enters additively (_offset_bias_nees), so with the same seeds every run's error is the
    # one without it plus b_k, and mean NEES_sf − mean NEES_none = λ_b + 2 bᵀP⁻¹ē (ē: the
    # runs' mean error); by Cauchy-Schwarz and Jensen (ēᵀP⁻¹ē ≤ mean NEES_none),
    # |mean NEES_sf − mean NEES_none| ≤ λ_b + 2 √(λ_b mean NEES_none), λ_b = bᵀ P⁻¹ b: a bound
    # with no false alarms, to rounding. λ_b ≤ 0.015 (computed) puts it under 10 % for any
    # mean NEES_none above 6 (its χ²(9) band here starts at 7.8).
    no, sf = np.array(figures["none"]["nees"]), np.array(figures["scale factor 5000 ppm"]["nees"])
    lam_b = np.array(_offset_bias_nees(cores["scale factor 5000 ppm"], MISMATCH_STEPS))
    bound = lam_b + 2.0 * np.sqrt(lam_b * no)
    assert np.all(np.abs(sf - no) <= bound * (1 + 1e-9)), (sf - no, bound)
    assert np.all(bound < 0.1 * no), (bound, no)


# ------------------------------------------------------------------ acceptance


def test_urban_turns_bring_sigma_gamma_below_the_straight_paper_run() -> None:
    # On a straight run γ is set by the prior along (γ, δV_N, ω_x^s) ∝ (1/ω', V_E/ω', 1)
    # (docs/model.md, Observability); the turns change V_E and so that direction: σ_γ falls
    # below it.
    urban = compile_scenario(load_scenario("urban"))
    paper = compile_scenario(load_scenario("paper"))
    last_turn_end = int(sum(leg.duration_s for leg in urban.scenario.trajectory.legs))
    after = slice(last_turn_end, urban.n_steps + 1)
    ratio = urban.sigma_arcmin[after, 1] / paper.sigma_arcmin[after, 1]
    print(
        f"σ_γ at t = {last_turn_end}..300 s: urban {urban.sigma_arcmin[after, 1].max():.2f} "
        f"arcmin, paper {paper.sigma_arcmin[after, 1].min():.2f} arcmin; largest ratio "
        f"{ratio.max():.3f}"
    )
    assert np.all(ratio < 1.0)
    # and before the first turn (slower: 12 vs 20 m/s) urban is not better: the gain is the turns'
    assert urban.sigma_arcmin[40, 1] > paper.sigma_arcmin[40, 1]


# ------------------------------------------------------------------ loader errors


@pytest.mark.parametrize(
    ("body", "message"),
    [
        # trajectory
        ("trajectory:\n  legs: {kind: turn}\n", r"trajectory\.legs: expected a list"),
        ("trajectory:\n  legs:\n    - {kind: loop, duration_s: 3}\n", r"legs\[0\]\.kind"),
        ("trajectory:\n  legs:\n    - {kind: turn}\n", r"legs\[0\]\.duration_s: required"),
        (
            "trajectory:\n  legs:\n    - {kind: turn, duration_s: 3}\n",
            r"legs\[0\]: turn_rate_dps: a 'turn' leg needs a nonzero rate",
        ),
        (
            "trajectory:\n  legs:\n    - {kind: straight, duration_s: 3, turn_rate_dps: 1}\n",
            r"legs\[0\]: turn_rate_dps",
        ),
        (
            "trajectory:\n  legs:\n    - {kind: speed, duration_s: 3}\n",
            r"legs\[0\]: speed_mps: a 'speed' leg needs its final speed",
        ),
        (
            "trajectory:\n  legs:\n    - {kind: speed, duration_s: 3, speed_mps: -1}\n",
            r"legs\[0\]\.speed_mps: must be >= 0",
        ),
        (
            "trajectory:\n  legs:\n    - {kind: stop, duration_s: 3}\n",
            r"trajectory\.legs\[0\]: a 'stop' leg entered at 20.0 m/s",
        ),
        (
            "trajectory:\n  legs:\n    - {kind: straight, duration_s: 0}\n",
            r"legs\[0\]\.duration_s: must be > 0",
        ),
        ("trajectory:\n  legs:\n    - {kind: straight, duration_s: 1, x: 2}\n", "unknown key 'x'"),
        ("trajectory:\n  lgs: []\n", "unknown key 'lgs'"),
        (
            "vehicle:\n  turn_rate_dps: 1\ntrajectory:\n  legs:\n"
            "    - {kind: straight, duration_s: 1}\n",
            r"vehicle\.turn_rate_dps: must be 0 when a trajectory is given",
        ),
        ("trajectory:\n  csv: 3\n", r"trajectory\.csv: expected a string"),
        ("trajectory:\n  csv: nowhere.csv\n", r"trajectory\.csv: trajectory file .* not exist"),
        # gnss.outages
        ("gnss:\n  outages: {start_s: 3}\n", r"gnss\.outages: expected a list"),
        ("gnss:\n  outages:\n    - {start_s: 3}\n", r"outages\[0\]\.duration_s: required"),
        (
            "gnss:\n  outages:\n    - {start_s: -1, duration_s: 3}\n",
            r"outages\[0\]\.start_s: must be >= 0",
        ),
        (
            "gnss:\n  outages:\n    - {start_s: 1, duration_s: 3, end_s: 4}\n",
            r"outages\[0\]: unknown key 'end_s'",
        ),
        # mismatch
        ("mismatch:\n  drift_factor: -1\n", r"mismatch\.drift_factor: must be >= 0"),
        ("mismatch:\n  drift: 2\n", r"mismatch: unknown key 'drift'"),
        (
            "mismatch:\n  vehicle_acceleration_sensed: 1\n",
            r"mismatch\.vehicle_acceleration_sensed: expected true or false",
        ),
        ("mismatch:\n  gyro_scale_factor_ppm: yes\n", r"gyro_scale_factor_ppm: expected a number"),
    ],
)
def test_new_section_loader_errors_name_key_and_file(
    loader_error: Callable[[str, str], None], body: str, message: str
) -> None:
    loader_error(body, message)


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ("t,heading_deg,speed_mps\n0,1,2\n", "line 1: header must be"),
        ("time_s,heading_deg,speed_mps\n0,1,2\n400,1\n", "line 3: expected 3 values"),
        ("time_s,heading_deg,speed_mps\n0,1,2\n400,x,2\n", "line 3, column heading_deg"),
        ("time_s,heading_deg,speed_mps\n1,1,2\n400,1,2\n", "line 2, column time_s: must start"),
        ("time_s,heading_deg,speed_mps\n0,1,2\n0,1,2\n", "line 3, column time_s: times must"),
        ("time_s,heading_deg,speed_mps\n0,1,-2\n400,1,2\n", "line 2, column speed_mps"),
        ("time_s,heading_deg,speed_mps,latitude_deg\n0,1,2,89\n400,1,2,0\n", "latitude_deg"),
        ("time_s,heading_deg,speed_mps\n0,1,2\n100,1,2\n", r"must reach the episode's end"),
    ],
)
def test_trajectory_csv_errors_name_line_and_file(
    write_yaml: WriteYaml, table: str, message: str
) -> None:
    csv_path = write_yaml(table, "t.csv")
    with pytest.raises(ScenarioError, match=message) as err:
        load_scenario(write_yaml("extends: paper\ntrajectory:\n  csv: t.csv\n"))
    assert str(csv_path) in str(err.value)


def test_legs_and_csv_together_is_an_error(write_yaml: WriteYaml) -> None:
    write_yaml("time_s,heading_deg,speed_mps\n0,1,2\n400,1,2\n", "t.csv")
    legs = "  legs:\n    - {kind: straight, duration_s: 1}\n"
    text = "extends: paper\ntrajectory:\n  csv: t.csv\n" + legs
    with pytest.raises(ScenarioError, match="legs, csv: give one of them"):
        load_scenario(write_yaml(text))


# ------------------------------------------------------------------ API


def test_new_scenarios_are_bundled() -> None:
    # bundled, so tests/envs/test_*_env.py run both env checkers (warnings as errors) and the
    # vector-env equivalence on each of them; running the checkers here again would only
    # repeat those
    assert set(NEW_SCENARIOS) <= set(dg_env.bundled_scenarios())


def test_torquer_limits_bind_for_the_paper_gains() -> None:
    # 1 deg/min on the Z torquer: k2 γ̂ = 0.2/s · γ̂ passes it while |γ̂| > 5 arcmin
    from dg_env.agents import make_agent

    venv = gym.make_vec(ENV_ID, num_envs=64, scenario="torquer-limited")
    agent = make_agent("fixed-gain", "torquer-limited")
    obs, _ = venv.reset(seed=1)
    saturated = []
    for _ in range(60):
        action, _ = agent.predict(obs, deterministic=True)  # the agent clips to ±1 itself
        saturated.append(np.abs(action[:, 1]) >= 1.0)
        obs, *_ = venv.step(action)
    fraction = np.mean(saturated, axis=1)
    print(f"Z action at its limit: most {fraction.max():.2f} of envs, {fraction[-1]:.2f} at 60 s")
    # once the filter has found γ (|γ̂| ~ 1 deg ≫ 5 arcmin) most envs are held at the limit:
    # an env is at it while |γ̂| > 5 arcmin, and with γ̂ ≈ γ0 ~ N(0, (1 deg)²) (the prior)
    # that is a share p = P(|γ0| > 5 arcmin) = 0.934 of the envs; the max over the 60 steps
    # stays ≤ 0.5 only if even its best step has ≤ 32 of 64, P(Bin(64, 0.934) ≤ 32) ≈ 4e-21
    # (an estimate: γ̂ lags γ0 early and the correction shrinks γ; measured max 0.95)
    assert fraction[0] == 0.0  # x̂0 = 0
    assert fraction.max() > 0.5
