"""Domain randomization: per-episode values, per-env matrices.

- Each env's matrices equal :func:`dg_env.physics.discretize.model_sequence` of the scenario with
its
  drawn values written in (exact discretization, to rounding).
- The drawn values lie in their ranges and are deterministic under the seed; the vector env
  equals N single envs bit for bit (also ``tests/envs/test_vector_env.py``, over every bundled
  scenario, across autoreset).
- The filter knows the drawn values: mean NEES and NIS in their 99 % bands. With
  ``filter_knows_levels: false`` the inconsistency is measured.
"""

from __future__ import annotations

import dataclasses
import tempfile
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from conftest import seeded_rngs
from scipy import stats

from dg_env import ENV_ID
from dg_env.envs.vector import DirectionalGyroVectorEnv
from dg_env.params import DEG, Scenario, Vehicle
from dg_env.physics.discretize import model_sequence
from dg_env.physics.truth import initial_law
from dg_env.scenarios import load_scenario
from dg_env.sim import step as step_module
from dg_env.sim.plan import compile_scenario
from dg_env.sim.randomize import EpisodeModels, draw_values, episode_models
from dg_env.sim.step import reset_batch, step_batch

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
    loader_error: Callable[[str, str], None], body: str, message: str
) -> None:
    loader_error(body, message)


def test_ranges_convert_to_si() -> None:
    sc = load_scenario("randomized")
    assert sc.randomize.latitude_rad == pytest.approx((0.0, 75 * DEG))
    assert sc.randomize.speed_mps == (5.0, 40.0)


def test_gain_two_measurements_equals_the_general_gain() -> None:
    # the closed-form 2×2 inverse against kalman.gain's LAPACK solve, on the randomized
    # episodes' own P⁻, H, R (P spans 1e-13..1e-3: compared in prior-scaled units)
    from dg_env.filter import kalman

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


def _covariance_kernel(
    P: np.ndarray, em: EpisodeModels, taken: np.ndarray, rows: slice = slice(None)
) -> tuple[np.ndarray, np.ndarray]:
    # covariance_loop.covariance_step on the episodes ``rows`` of em, P in place
    from dg_env.filter import covariance_loop

    K, S_inv = np.empty((len(P), 9, 2)), np.empty((len(P), 2, 2))
    m = (em.Phi[rows], em.Qd[rows], em.H[rows], em.R[rows])
    covariance_loop.covariance_step(P, *m, taken[rows], K, S_inv)
    return K, S_inv


def test_the_compiled_covariance_step_equals_the_numpy_formulas() -> None:
    # covariance_loop.covariance_step (block-structured predict, Joseph form factor by factor)
    # against
    # kalman.predict_covariance + gain_two_measurements on the rows taken, over 30 steps of 64
    # randomized episodes, with y2 left out on a third of the updates (an outage); compared in
    # prior-scaled units as above
    from dg_env.filter import kalman

    sc = load_scenario("randomized")
    values = np.stack([draw_values(rng, sc) for rng in seeded_rngs(79, 64)])
    em = episode_models(sc, values)
    D = np.sqrt(np.einsum("nii->ni", em.P0))
    scale = D[:, :, None] * D[:, None, :]
    P, P_ref = em.P0.copy(), em.P0.copy()
    rng = np.random.default_rng(0)
    for _ in range(30):
        taken = np.ones((64, 2))
        taken[rng.random(64) < 1 / 3, 1] = 0.0
        K, S_inv = _covariance_kernel(P, em, taken)
        H, R = kalman.masked_measurements(em.H, em.R, taken)
        ref = kalman.gain_two_measurements(kalman.predict_covariance(P_ref, em.Phi, em.Qd), H, R)
        np.testing.assert_allclose(P / scale, ref.P / scale, rtol=0, atol=1e-12)
        assert np.all(P == np.swapaxes(P, 1, 2))
        np.testing.assert_allclose(K, ref.K, rtol=1e-9, atol=1e-18)
        np.testing.assert_allclose(S_inv, ref.S_inv, rtol=1e-9)
        assert np.all(K[taken[:, 1] == 0.0, :, 1] == 0.0)
        P_ref = ref.P


def test_the_compiled_loops_give_each_row_the_bits_it_has_alone() -> None:
    # N envs equal N single envs: each row of the compiled loops (the covariance step, the
    # per-step rewrite of a procedural trajectory, the propagation) is bit for bit what it is
    # as a batch of one
    from dg_env.physics.model import GRAVITY_MPS2
    from dg_env.sim import model_loops, procedural

    sc = load_scenario("randomized-wide")
    n, k = 24, 7
    rngs = seeded_rngs(83, n)
    values = np.stack([draw_values(rng, sc) for rng in rngs])
    legs = np.stack(
        [procedural.draw_legs(r, sc, float(v[2])) for r, v in zip(rngs, values, strict=True)]
    )
    moving = compile_scenario(sc).moving
    assert moving is not None
    em = episode_models(sc, values, legs, moving)

    def refresh(rows: slice) -> tuple[np.ndarray, ...]:
        out = (em.truth_map[rows].copy(), em.Qd[rows].copy(), em.H[rows].copy())
        model_loops.refresh_step(
            em.omega_mid[rows, k] / moving.omega_max,
            em.v_east_next[rows, k],
            em.values[rows, 3],
            em.values[rows, 10] == 1.0,
            moving.coefficients,
            moving.varying,
            procedural.NOISE_STATE_INDEX,
            GRAVITY_MPS2,
            *out,
        )
        return out

    batch = refresh(slice(None))
    assert not np.array_equal(batch[0][:, 0, :9], em.truth_map[:, 0, :9])  # step k ≠ step 0
    P = em.P0 * np.random.default_rng(1).uniform(0.5, 2.0, (n, 1, 1))
    taken = np.ones((n, 2))
    taken[::3, 1] = 0.0
    P_batch = P.copy()
    K, S_inv = _covariance_kernel(P_batch, em, taken)
    gen = np.random.default_rng(2)
    x, x_hat, u = gen.standard_normal((n, 9)), gen.standard_normal((n, 9)), gen.random((n, 3))
    noise = gen.standard_normal((n, 11))
    prop = [np.empty((n, 9)), np.empty((n, 2)), np.empty((n, 9)), np.empty((n, 2))]
    model_loops.propagate(batch[0], x, u, noise, x_hat, *prop)
    for i in (0, 5, n - 1):
        one = slice(i, i + 1)
        for a, b in zip(refresh(one), batch, strict=True):
            assert a.tobytes() == b[one].tobytes()
        P_one = P[one].copy()
        K_one, S_one = _covariance_kernel(P_one, em, taken, one)
        assert P_one.tobytes() == P_batch[one].tobytes()
        assert K_one.tobytes() == K[one].tobytes() and S_one.tobytes() == S_inv[one].tobytes()
        alone = [np.empty((1, 9)), np.empty((1, 2)), np.empty((1, 9)), np.empty((1, 2))]
        model_loops.propagate(batch[0][one], x[one], u[one], noise[one], x_hat[one], *alone)
        for a, b in zip(alone, prop, strict=True):
            assert a.tobytes() == b[one].tobytes()


def test_the_propagation_loop_is_the_two_products() -> None:
    # model_loops.propagate against the truth's step map and the filter's innovation map built
    # from the same Φ, Γ, H (kalman.innovation_matrix), as the other paths multiply them
    from dg_env.filter import kalman
    from dg_env.physics import truth
    from dg_env.sim import model_loops

    sc = load_scenario("randomized")
    n = 32
    em = episode_models(sc, np.stack([draw_values(rng, sc) for rng in seeded_rngs(89, n)]))
    gen = np.random.default_rng(4)
    x, x_hat = gen.standard_normal((n, 9)) * 1e-3, gen.standard_normal((n, 9)) * 1e-3
    u, noise = gen.standard_normal((n, 3)) * 1e-5, gen.standard_normal((n, 11))
    out = [np.empty((n, 9)), np.empty((n, 2)), np.empty((n, 9)), np.empty((n, 2))]
    model_loops.propagate(em.truth_map, x, u, noise, x_hat, *out)
    measured = truth.propagate_and_measure(x, u, noise, em.truth_map)
    innov = kalman.innovation_matrix(em.Phi, em.truth_map[:, :9, 9:12], em.H)
    inn = kalman.innovation_step(x_hat, u, measured.y, innov)
    for got, ref in zip(out, (measured.x, measured.y, inn.x_prior, inn.nu), strict=True):
        np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())


def test_a_coupled_error_state_is_refused_by_the_block_structured_step() -> None:
    from dg_env.filter import covariance_loop

    Phi = np.broadcast_to(np.eye(9), (3, 9, 9)).copy()
    covariance_loop.check_block_structure(Phi, "identity")
    Phi[1, 4, 3] = 1e-9
    with pytest.raises(ValueError, match=r"test Φ: the error states of Φ are coupled"):
        covariance_loop.check_block_structure(Phi, "test Φ")


def test_the_matrix_exponentials_rounding_in_the_error_rows_is_cleared_not_refused() -> None:
    # found by the scenario property: h = 60 s and speeds to 300 m/s, where scipy's expm of the
    # Van Loan block leaves ~5e-15 in the exact zeros of Φ's error rows (the dynamic block
    # reaches 2e4); those are rounding, set to 0 so that the truth and the filter share Φ
    from dg_env.filter import covariance_loop

    Phi = np.broadcast_to(np.eye(9), (2, 9, 9)).copy()
    Phi[0, 5, 1] = 5e-15
    covariance_loop.check_block_structure(Phi, "rounded Φ")
    assert Phi[0, 5, 1] == 0.0 and np.array_equal(Phi, np.broadcast_to(np.eye(9), (2, 9, 9)))
    doc = "extends: paper\nepisode: {dt_s: 60.0, duration_s: 600.0}\n"
    doc += "randomize: {speed_mps: [0.0, 300.0], filter_knows_levels: false}\n"
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "s.yaml"
        path.write_text(doc)
        env = DirectionalGyroVectorEnv(num_envs=3, scenario=str(path))
        obs, _ = env.reset(seed=0)
        for _ in range(10):
            obs, reward, *_ = env.step(np.ones((3, 3), np.float32))
        assert np.isfinite(obs).all() and np.isfinite(reward).all()


@pytest.mark.parametrize("name", ["randomized-wide", "weave-randomized"])
def test_a_reset_in_chunks_builds_the_same_episodes(
    name: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    # the reset builds its episodes' matrices RESET_CHUNK at a time (memory): every episode's
    # matrices are its own, so any chunk size gives the same bits, in a first reset and an
    # autoreset of some rows
    compiled = compile_scenario(load_scenario(name))
    which = np.arange(40) % 3 == 0
    states = []
    for chunk in (7, 10**6):
        monkeypatch.setattr(step_module, "RESET_CHUNK", chunk)
        state = reset_batch(compiled, seeded_rngs(5, 40))
        reset_batch(compiled, seeded_rngs(6, 40), state, which)
        states.append(state)
    a, b = states
    assert a.episode is not None and b.episode is not None
    for field_name in EpisodeModels._fields:
        assert np.array_equal(getattr(a.episode, field_name), getattr(b.episode, field_name))
    assert np.array_equal(a.x, b.x) and np.array_equal(a.noise, b.noise)
    assert a.P is not None and b.P is not None and np.array_equal(a.P, b.P)
