"""Domain randomization: per-episode values, per-env matrices.

- Each env's matrices equal :func:`dg_env.discretize.model_sequence` of the scenario with its
  drawn values written in (exact discretization, to rounding).
- The drawn values lie in their ranges and are deterministic under the seed; the vector env
  equals N single envs bit for bit (also ``tests/test_4_env_api.py``, over every bundled
  scenario, across autoreset).
- The filter knows the drawn values: mean NEES and NIS in their 99 % bands. With
  ``filter_knows_levels: false`` the inconsistency is measured.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from conftest import seeded_rngs
from scipy import stats

from dg_env import ENV_ID
from dg_env.compiled import compile_scenario
from dg_env.config import ScenarioError, load_scenario
from dg_env.discretize import model_sequence
from dg_env.params import DEG, Scenario, Vehicle
from dg_env.randomize import draw_values, episode_models
from dg_env.simulator import reset_batch, step_batch
from dg_env.truth import initial_law

WriteYaml = Callable[..., Path]
GAINS = np.array([-0.2, -0.2, -0.1])


def _fixed(scenario: Scenario, values: np.ndarray) -> Scenario:
    """The scenario with one episode's drawn values written in (no randomize section)."""
    lat, psi, speed, drift, noise = values[:5]
    ins = scenario.instrument

    def scaled(src):  # type: ignore[no-untyped-def]
        return dataclasses.replace(
            src, systematic=drift * src.systematic, random_rms=drift * src.random_rms
        )

    ins = dataclasses.replace(
        ins,
        gyro_x=scaled(ins.gyro_x),
        gyro_z=scaled(ins.gyro_z),
        accel_noise_rms_mps2=noise * ins.accel_noise_rms_mps2,
    )
    gnss = dataclasses.replace(
        scenario.gnss, velocity_noise_rms_mps=noise * scenario.gnss.velocity_noise_rms_mps
    )
    return scenario.replace(
        vehicle=Vehicle(latitude_rad=lat, heading_rad=psi, speed_mps=speed),
        instrument=ins,
        gnss=gnss,
        randomize=type(scenario.randomize)(),
    )


def test_episode_matrices_equal_the_exact_model_of_their_values() -> None:
    sc = load_scenario("randomized")
    rngs = seeded_rngs(71, 5)
    values = np.stack([draw_values(rng, sc) for rng in rngs])
    em = episode_models(sc, values)
    for j in range(len(values)):
        fixed = _fixed(sc, values[j])
        m = model_sequence(fixed)
        D = np.sqrt(np.diag(initial_law(fixed).P0))
        np.testing.assert_allclose(em.Phi[j], m.Phi[0], rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(em.Qd[j] / np.outer(D, D), m.Qd[0] / np.outer(D, D), atol=1e-14)
        np.testing.assert_allclose(em.H[j], m.H[0], rtol=1e-14)
        np.testing.assert_allclose(em.R[j], m.R, rtol=1e-14)
        np.testing.assert_allclose(em.P0[j], initial_law(fixed).P0, rtol=1e-14)
        core = compile_scenario(fixed)
        # the filter's innovation map is the truth map's first 12 columns: [Φ | Γ], −H [Φ | Γ]
        innov = core.innovation_map[0]
        tm = em.truth_map[j]
        np.testing.assert_allclose(tm[:9, :12], innov[:9, :12], rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(-tm[9:, :12], innov[9:, :12], rtol=1e-12, atol=1e-15)
        # the truth's step matrix, noise factor included (L Lᵀ: L is unique up to rotation;
        # its eigen-decomposition rounds at ~1e-11 of the largest scaled entry)
        L = em.truth_map[j][:9, 12:21]
        np.testing.assert_allclose(
            (L @ L.T) / np.outer(D, D), m.Qd[0] / np.outer(D, D), rtol=0, atol=1e-12
        )


def test_drawn_values_lie_in_their_ranges_and_follow_the_seed() -> None:
    sc = load_scenario("randomized")
    n = 512
    venv = gym.make_vec(ENV_ID, num_envs=n, scenario="randomized")
    _, info = venv.reset(seed=3)
    v = info["randomized"]
    assert v.shape == (n, 11)
    # none of the further options: limits ×1, no outage, the filter knows the levels
    assert np.array_equal(v[:, 5:], np.tile([1.0, 1.0, 1.0, 0.0, 0.0, 1.0], (n, 1)))
    for j, r in enumerate(sc.randomize.ranges):
        assert r is not None
        assert np.all((v[:, j] >= r[0]) & (v[:, j] <= r[1])), j
        # uniform: with 512 draws the extremes come within 2 % of the range's ends
        # (P(miss) = 0.98^512 ≈ 3e-5 per end)
        width = r[1] - r[0]
        assert v[:, j].min() < r[0] + 0.02 * width and v[:, j].max() > r[1] - 0.02 * width
        # and a Kolmogorov-Smirnov test against U(low, high) (false-alarm rate 0.1 %)
        assert stats.kstest(v[:, j], "uniform", args=(r[0], width)).pvalue > 1e-3
    assert np.degrees(sc.randomize.ranges[1][1]) == pytest.approx(360.0)  # type: ignore[index]
    again = gym.make_vec(ENV_ID, num_envs=n, scenario="randomized")
    _, info2 = again.reset(seed=3)
    assert np.array_equal(info2["randomized"], v)
    _, info3 = again.reset(seed=4)
    assert not np.array_equal(info3["randomized"][0], v[0])
    # the next episode of an env draws new values, from the same stream
    env = gym.make(ENV_ID, scenario="randomized")
    _, first = env.reset(seed=3)
    assert np.array_equal(first["randomized"], v[0])
    _, second = env.reset()
    assert not np.array_equal(second["randomized"], first["randomized"])


def test_observation_context_follows_the_drawn_values() -> None:
    venv = gym.make_vec(ENV_ID, num_envs=8, scenario="randomized")
    obs, info = venv.reset(seed=5)
    lat, psi, speed = info["randomized"][:, 0], info["randomized"][:, 1], info["randomized"][:, 2]
    np.testing.assert_allclose(obs[:, 20], lat, rtol=1e-6)
    np.testing.assert_allclose(obs[:, 19], 0.1 * speed * np.sin(psi), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(obs[:, 21], np.sin(psi), rtol=1e-5, atol=1e-6)


N_RUNS = 300
STEPS = (5, 50, 150, 300)


def _consistency(core, seed: int) -> dict[str, dict[int, float]]:  # type: ignore[no-untyped-def]
    state = reset_batch(core, seeded_rngs(seed, N_RUNS))
    assert state.P is not None and state.episode is not None
    out: dict[str, dict[int, float]] = {"nees": {}, "nis": {}}
    for k in range(1, max(STEPS) + 1):
        state, res = step_batch(core, state, GAINS * state.x_hat[:, :3])
        if k in STEPS:
            # eᵀ P⁻¹ e per env in its own prior-scaled coordinates, via Cholesky
            D = np.sqrt(np.einsum("nii->ni", state.episode.P0))
            Ps = state.P / (D[:, :, None] * D[:, None, :])
            z = np.linalg.solve(np.linalg.cholesky(Ps), ((state.x - state.x_hat) / D)[..., None])
            out["nees"][k] = float(np.mean(np.sum(z[..., 0] ** 2, axis=-1)))
            out["nis"][k] = float(res.nis.mean())
    return out


def _band(dof: int, alpha: float) -> tuple[float, float]:
    return (
        stats.chi2.ppf(alpha / 2, dof * N_RUNS) / N_RUNS,
        stats.chi2.ppf(1 - alpha / 2, dof * N_RUNS) / N_RUNS,
    )


def test_randomized_filter_is_consistent() -> None:
    # every systematic state from the prior and the filter knows the drawn values: NEES ~
    # χ²(9), NIS ~ χ²(2) at every step; 1 % family-wise over 2 quantities × 4 steps
    core = compile_scenario(load_scenario("randomized"))
    r = _consistency(core, 72)
    print(r)
    for q, dof in (("nees", 9), ("nis", 2)):
        lo, hi = _band(dof, 0.01 / (2 * len(STEPS)))
        for k in STEPS:
            assert lo < r[q][k] < hi, (
                f"step {k}: mean {q} {r[q][k]:.2f} outside [{lo:.2f}, {hi:.2f}]"
            )


def test_filter_that_does_not_know_the_levels_is_inconsistent(write_yaml: WriteYaml) -> None:
    # the same draws, the filter on the nominal drift and noise levels: measured, not hidden
    sc = load_scenario(
        write_yaml("extends: randomized\nrandomize:\n  filter_knows_levels: false\n")
    )
    assert not sc.filter_is_exact
    r = _consistency(compile_scenario(sc), 72)
    print("filter on nominal levels:", r)
    hi = _band(9, 0.01)[1]
    assert max(r["nees"][k] for k in STEPS[1:]) > hi


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ("randomize:\n  speed_mps: 5\n", r"randomize\.speed_mps: expected a list \[low, high\]"),
        ("randomize:\n  speed_mps: [5, 1]\n", r"randomize\.speed_mps: low must be <= high"),
        ("randomize:\n  speed_mps: [-1, 3]\n", r"randomize\.speed_mps: must be >= 0"),
        ("randomize:\n  latitude_deg: [0, 89]\n", r"randomize\.latitude_deg: must be < 89"),
        ("randomize:\n  noise_scale: [0, 1]\n", r"randomize\.noise_scale: must be > 0"),
        ("randomize:\n  speed_mps: [1, x]\n", r"randomize\.speed_mps: expected a number"),
        ("randomize:\n  altitude_m: [1, 2]\n", r"randomize: unknown key 'altitude_m'"),
        (
            "randomize:\n  speed_mps: [1, 2]\nvehicle:\n  turn_rate_dps: 1\n",
            r"randomize: no fixed trajectory",
        ),
        (
            "randomize:\n  speed_mps: [1, 2]\nmismatch:\n  drift_factor: 2\n",
            r"randomize: not with a mismatch",
        ),
        (
            "randomize:\n  speed_mps: [1, 2]\nfilter:\n  gate_probability: 0.99\n",
            r"randomize: not with an innovation gate",
        ),
    ],
)
def test_randomize_loader_errors_name_key_and_file(
    write_yaml: WriteYaml, body: str, message: str
) -> None:
    path = write_yaml("extends: paper\n" + body)
    with pytest.raises(ScenarioError, match=message) as err:
        load_scenario(path)
    assert str(path) in str(err.value)


def test_ranges_convert_to_si() -> None:
    sc = load_scenario("randomized")
    assert sc.randomize.latitude_rad == pytest.approx((0.0, 75 * DEG))
    assert sc.randomize.speed_mps == (5.0, 40.0)


def test_gain_two_measurements_equals_the_general_gain() -> None:
    # the closed-form 2×2 inverse against kalman.gain's LAPACK solve, on the randomized
    # episodes' own P⁻, H, R (P spans 1e-13..1e-3: compared in prior-scaled units)
    from dg_env import kalman

    sc = load_scenario("randomized")
    values = np.stack([draw_values(rng, sc) for rng in seeded_rngs(73, 64)])
    em = episode_models(sc, values)
    P = kalman.predict_covariance(em.P0, em.Phi, em.Qd)
    for _ in range(20):
        fast = kalman.gain_two_measurements(P, em.H, em.R)
        ref = kalman.gain(P, em.H, em.R)
        D = np.sqrt(np.einsum("nii->ni", em.P0))
        scale = D[:, :, None] * D[:, None, :]
        np.testing.assert_allclose(fast.P / scale, ref.P / scale, rtol=0, atol=1e-12)
        np.testing.assert_allclose(fast.K, ref.K, rtol=1e-9, atol=1e-18)
        np.testing.assert_allclose(fast.S_inv, kalman.spd_inverse(ref.S), rtol=1e-9)
        P = kalman.predict_covariance(fast.P, em.Phi, em.Qd)
