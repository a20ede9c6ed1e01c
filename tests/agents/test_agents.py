"""Tests of the agents: closed forms → reference oracles → seeded statistics → API.

All randomness comes from explicit numpy Generators with fixed seeds, so every test is
deterministic; the statistical ones state the false-alarm rate their bound would have over
fresh seeds.
"""

from __future__ import annotations

import json
import os
import pickle
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import scipy.linalg
import scipy.optimize
import warm_python

from dg_env.agents import AGENT_NAMES, FixedGainAgent, LQGAgent, ZeroAgent, make_agent
from dg_env.agents.lqg import expected_lqg_cost
from dg_env.analysis.metrics import episode_metrics
from dg_env.analysis.rollout import Rollout, rollout
from dg_env.analysis.statistics import paired_difference
from dg_env.files.generated import curve_indices
from dg_env.params import ARCMIN, DEG_PER_H
from dg_env.physics.discretize import model_sequence
from dg_env.physics.model import StateIndex
from dg_env.scenarios import load_scenario
from dg_env.sim.plan import compile_scenario
from dg_env.sim.step import observe, reset_batch, step_batch
from dg_env.task.cost import cost_matrices, reward_terms
from dg_env.task.riccati import action_input_matrix, lqg_solution, riccati_recursion
from dg_env.task.spaces import OBS_DIM, OBS_ELAPSED, OBS_STATE_SCALE, control_limits_vector

NOMINAL = load_scenario("nominal")


def _block_model(scenario: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Φ, B (action input) of the controllable block (β, γ, δV_N), and the env's Q, R there.

    The disturbance states only feed the block (A is block upper-triangular and B is zero on
    them), so the block's Φ and Γ are the top-left blocks of the full model's.
    """
    m = model_sequence(scenario)
    block = slice(0, 3)
    Phi = np.array(m.Phi[0][block, block])
    B = action_input_matrix(m.Gamma[0][block], scenario.limits)
    cost = cost_matrices(scenario.reward)
    return Phi, B, cost.Q[block, block], cost.R


# --------------------------------------------------------------------------- closed forms


@pytest.mark.parametrize(
    ("a", "b", "q", "r", "w"), [(1.0, 1.0, 1.0, 1.0, 0.3), (0.9, 0.5, 2.0, 0.1, 1.0)]
)
def test_scalar_riccati_recursion_equals_its_closed_form(
    a: float, b: float, q: float, r: float, w: float
) -> None:
    """p_{k} = f(p_{k+1}) is a Möbius map; its closed form comes from its two fixed points.

    f(p) = q + a² r p / (r + b² p) = ((q b² + a² r) p + q r) / (b² p + r) has fixed points p⁺ > 0 >
    p⁻ (roots of b² p² + (r − q b² − a² r) p − q r = 0), and
    (p_k − p⁺)/(p_k − p⁻) = λ^{T−k} (p_T − p⁺)/(p_T − p⁻), λ = (b² p⁻ + r)/(b² p⁺ + r).
    """
    T = 40
    one = np.ones((T, 1, 1))
    sol = riccati_recursion(a * one, b * one, np.array([[q]]), np.array([[r]]), w * one)
    p_plus, p_minus = sorted(np.roots([b**2, r - q * b**2 - a**2 * r, -q * r]).real)[::-1]
    lam = (b**2 * p_minus + r) / (b**2 * p_plus + r)
    rho_T = (q - p_plus) / (q - p_minus)
    n = T - np.arange(T + 1)
    rho = lam**n * rho_T
    p = (p_plus - rho * p_minus) / (1.0 - rho)
    np.testing.assert_allclose(sol.P[:, 0, 0], p, rtol=1e-12)
    # K_k = a b p_{k+1} / (r + b² p_{k+1})
    np.testing.assert_allclose(sol.K[:, 0, 0], a * b * p[1:] / (r + b**2 * p[1:]), rtol=1e-12)
    # c_k = Σ_{j=k}^{T−1} w p_{j+1}
    c = np.concatenate([np.cumsum((w * p[1:])[::-1])[::-1], [0.0]])
    np.testing.assert_allclose(sol.c, c, rtol=1e-12)


# --------------------------------------------------------------------------- reference oracles


def test_early_gains_equal_dare_on_the_controllable_block() -> None:
    """Far from the horizon (k ≪ T) the recursion's gains are the DARE's on (β, γ, δV_N).

    With the env's own cost (no weight on δV_N), the δV_N mode is driven only through the
    −δV_N/R term of β̇, and the DARE's closed loop leaves it at eigenvalue 1 − 9e-7
    (time constant ~1e6 s): the gains on δV_N then do not converge within any episode, and
    only the (β, γ) gains are compared. With a weight on δV_N all modes are fast and every
    gain is compared.
    """
    Phi, B, Q, R = _block_model(NOMINAL)
    T = NOMINAL.n_steps
    Q_weighted = Q.copy()
    Q_weighted[2, 2] = 1.0 / 0.03**2
    for Q_case, compared in ((Q, np.s_[:2, :2]), (Q_weighted, np.s_[:, :])):
        P_inf = scipy.linalg.solve_discrete_are(Phi, B, Q_case, R)
        K_inf = np.linalg.solve(R + B.T @ P_inf @ B, B.T @ P_inf @ Phi)
        sol = riccati_recursion(
            np.broadcast_to(Phi, (T, 3, 3)), np.broadcast_to(B, (T, 3, 3)), Q_case, R
        )
        for k in (0, 10, 100):
            np.testing.assert_allclose(sol.K[k][compared], K_inf[compared], rtol=1e-8)


def test_bellman_identity_holds_for_the_9_state_recursion() -> None:
    """V_k(x) = xᵀQx + min_a [aᵀRa + E V_{k+1}(Φx + Ba + w)], minimized numerically.

    E V_{k+1}(Φx + Ba + w) = (Φx + Ba)ᵀ P_{k+1} (Φx + Ba) + tr(P_{k+1} W) + c_{k+1}.
    """
    m = model_sequence(NOMINAL)
    cost = cost_matrices(NOMINAL.reward)
    B = action_input_matrix(m.Gamma, NOMINAL.limits)
    sol = lqg_solution(NOMINAL)
    std = compile_scenario(NOMINAL).law.truth_std
    rng = np.random.default_rng(20240604)
    for k in (0, 150, NOMINAL.n_steps - 1):
        x = std * rng.standard_normal(9)
        Phi, Bk, W, Pn = m.Phi[k], B[k], m.Qd[k], sol.P[k + 1]

        def bracket(a: np.ndarray, x=x, Phi=Phi, Bk=Bk, W=W, Pn=Pn, k=k) -> float:
            nxt = Phi @ x + Bk @ a
            return float(
                x @ cost.Q @ x + a @ cost.R @ a + nxt @ Pn @ nxt + np.trace(Pn @ W) + sol.c[k + 1]
            )

        best = scipy.optimize.minimize(
            bracket, np.zeros(3), method="BFGS", options={"gtol": 1e-12, "xrtol": 1e-14}
        )
        value = float(x @ sol.P[k] @ x + sol.c[k])
        np.testing.assert_allclose(best.fun, value, rtol=1e-9)
        np.testing.assert_allclose(best.x, -sol.K[k] @ x, rtol=1e-4, atol=1e-6)
        # the Joseph-like P_k equals the textbook Q + Φᵀ P_{k+1} (Φ − B K_k)
        textbook = cost.Q + Phi.T @ Pn @ (Phi - Bk @ sol.K[k])
        np.testing.assert_allclose(
            sol.P[k], textbook, rtol=1e-9, atol=1e-9 * np.abs(textbook).max()
        )


def test_value_is_the_expected_cost_of_the_full_information_law() -> None:
    """E J under a_k = −K_k x_k from a known x_0 is V_0(x_0) − x_0ᵀQx_0 (moments propagated)."""
    m = model_sequence(NOMINAL)
    cost = cost_matrices(NOMINAL.reward)
    B = action_input_matrix(m.Gamma, NOMINAL.limits)
    sol = lqg_solution(NOMINAL)
    x0 = compile_scenario(NOMINAL).law.truth_std * np.random.default_rng(7).standard_normal(9)
    mean, cov = x0.copy(), np.zeros((9, 9))
    expected = 0.0
    for k in range(NOMINAL.n_steps):
        KRK = sol.K[k].T @ cost.R @ sol.K[k]
        expected += mean @ KRK @ mean + np.trace(KRK @ cov)
        closed = m.Phi[k] - B[k] @ sol.K[k]
        mean, cov = closed @ mean, closed @ cov @ closed.T + m.Qd[k]
        expected += mean @ cost.Q @ mean + np.trace(cost.Q @ cov)
    np.testing.assert_allclose(expected, x0 @ (sol.P[0] - cost.Q) @ x0 + sol.c[0], rtol=1e-9)


def test_fixed_gain_action_is_the_papers_law() -> None:
    rng = np.random.default_rng(3)
    obs = rng.normal(size=(5, OBS_DIM)).astype(np.float32)
    obs[:, OBS_ELAPSED] = 0.5
    limits = NOMINAL.limits
    k1, k2, k3 = -0.2, -0.2, -0.1
    o = obs.astype(np.float64)
    beta, gamma, dv, omega_z_s = o[:, 0] * ARCMIN, o[:, 1] * ARCMIN, o[:, 2], o[:, 5] * DEG_PER_H
    for zcomp in (False, True):
        agent = FixedGainAgent(limits, z_compensation=zcomp)
        expected = np.stack(
            [
                k1 * beta / limits.omega_x_radps,
                (k2 * gamma - (omega_z_s if zcomp else 0.0)) / limits.omega_z_radps,
                k3 * dv / limits.accel_mps2,
            ],
            axis=1,
        )
        raw = agent.act(obs.astype(np.float64))
        np.testing.assert_allclose(raw, expected, rtol=1e-12, atol=0)
        action, _ = agent.predict(obs)
        np.testing.assert_array_equal(action, np.clip(raw, -1, 1).astype(np.float32))
    # beyond the limits the action saturates: γ̂ = 10 deg at k2 = −0.2 1/s needs 2 deg/s
    big = np.zeros(OBS_DIM, dtype=np.float32)
    big[1] = 600.0
    assert FixedGainAgent(limits).predict(big)[0][1] == -1.0


# --------------------------------------------------------------------------- seeded statistics


def test_lqg_expected_cost_matches_the_simulator() -> None:
    """Unclipped a_k = −K_k x̂_k on ``nominal`` in the batched simulator: mean J = E J.

    1000 seeded episodes; |mean − E J| < 3 SE, a two-sided false-alarm rate of 0.27 % over
    fresh seeds (the return is a sum of 300 terms; its mean is close to normal at N = 1000).
    """
    core = compile_scenario(NOMINAL)
    sol = lqg_solution(NOMINAL)
    m = core.model
    cost = cost_matrices(NOMINAL.reward)
    B = action_input_matrix(m.Gamma, NOMINAL.limits)
    u_max = control_limits_vector(NOMINAL.limits)
    seeds = np.random.SeedSequence(99).spawn(1000)
    state = reset_batch(core, [np.random.default_rng(s) for s in seeds])
    J = np.zeros(len(seeds))
    for k in range(NOMINAL.n_steps):
        # a_k = −K_k x̂_k, here without clipping (as in the formula)
        a = -state.x_hat @ sol.K[k].T
        state, _ = step_batch(core, state, a * u_max)
        J -= reward_terms(core.cost, state.x, a).reward
    law = core.law
    EJ = expected_lqg_cost(
        sol, B, cost.Q, cost.R, law.truth_mean, np.diag(law.truth_std**2), core.cov.P_post
    )
    se = J.std(ddof=1) / np.sqrt(len(J))
    assert abs(J.mean() - EJ) < 3.0 * se, (J.mean(), EJ, se)


@pytest.fixture(scope="module")
def nominal_rollouts() -> dict[str, Rollout]:
    """200 paired episodes through the native vector env (episode i uses seed 0 + i)."""
    names = ("lqg", "fixed-gain", "zero")
    return {n: rollout(make_agent(n, NOMINAL), NOMINAL, episodes=200, seed=0) for n in names}


def test_mean_return_orders_lqg_above_fixed_gain_above_zero(
    nominal_rollouts: dict[str, Rollout],
) -> None:
    """Mean return lqg > fixed-gain > zero on ``nominal``, 200 paired episodes (same seeds).

    Each paired mean difference must exceed 3 of its standard errors (one-sided z test). Were
    two agents equally good, this would pass with probability 0.13 %; with the margins
    measured here (about 9 SE each) the false-alarm rate, failing although the ordering
    holds by that margin, is P(Z < 3 − 9) < 1e-8.
    """
    metrics = {n: episode_metrics(r) for n, r in nominal_rollouts.items()}
    ret = {n: m["return"] for n, m in metrics.items()}
    for better, worse in (("lqg", "fixed-gain"), ("fixed-gain", "zero")):
        d = paired_difference(ret[better], ret[worse])
        assert d.mean > 3.0 * d.se, (better, worse, d)
    assert not any(m["diverged"].any() for m in metrics.values())
    # clipping rarely binds for the LQG law on nominal (it would no longer be optimal): under
    # 1 % of its steps have an action entry at ±1. The 1 % is the claim, not a fitted bound:
    # seeds 0-199 measure a mean of 0.097 %, and even the worst episode only 1 % (3 of 300
    # steps); its false-alarm rate over fresh seeds is not derived
    assert metrics["lqg"]["saturated_fraction"].mean() < 0.01


# --------------------------------------------------------------------------- API


def _observations(n: int) -> np.ndarray:
    """Real observations of ``nominal`` a few steps into n seeded episodes."""
    core = compile_scenario(NOMINAL)
    state = reset_batch(core, [np.random.default_rng(100 + i) for i in range(n)])
    for _ in range(5):
        state, _ = step_batch(core, state, np.zeros((n, 3)))
    return observe(core, state)


@pytest.mark.parametrize("name", ["fixed-gain", "fixed-gain-zcomp", "lqg", "zero"])
def test_predict_of_one_observation_equals_its_row_of_a_batch(name: str) -> None:
    agent = make_agent(name, NOMINAL)
    obs = _observations(4)
    batch, state = agent.predict(obs, deterministic=True)
    assert state is None
    assert batch.shape == (4, 3) and batch.dtype == np.float32
    assert np.all(np.abs(batch) <= 1.0)
    single, _ = agent.predict(obs[2])
    assert single.shape == (3,) and single.dtype == np.float32
    np.testing.assert_array_equal(single, batch[2])


def test_zero_agent_and_lqg_at_reset_act_zero() -> None:
    obs = _observations(3)
    np.testing.assert_array_equal(ZeroAgent().predict(obs)[0], np.zeros((3, 3), np.float32))
    # at reset the filter estimate is x̂0 = 0, so the LQG action is zero
    core = compile_scenario(NOMINAL)
    state = reset_batch(core, [np.random.default_rng(1)])
    np.testing.assert_array_equal(LQGAgent(NOMINAL).predict(observe(core, state))[0], 0.0)


def test_lqg_reads_the_step_from_the_observation() -> None:
    agent = LQGAgent(NOMINAL)
    obs = np.zeros((2, OBS_DIM), np.float32)
    obs[:, 0] = 1.0  # β̂ = 1 arcmin
    obs[:, OBS_ELAPSED] = [0.0, 299 / 300]
    raw = agent.act(obs.astype(float))
    beta_hat = 1.0 / OBS_STATE_SCALE[StateIndex.BETA]
    np.testing.assert_allclose(raw[0], -agent.gains[0][:, StateIndex.BETA] * beta_hat, rtol=1e-6)
    np.testing.assert_allclose(raw[1], -agent.gains[299][:, StateIndex.BETA] * beta_hat, rtol=1e-6)
    obs[:, OBS_ELAPSED] = 0.5 / 300  # not a step of this scenario's T = 300
    with pytest.raises(ValueError, match="elapsed fraction"):
        agent.predict(obs)


def test_bad_observations_are_errors() -> None:
    agent = make_agent("fixed-gain", NOMINAL)
    with pytest.raises(ValueError, match=r"D = 25 \(v0\) or 28 \(v1\), got \(24,\)"):
        agent.predict(np.zeros(24))
    bad = np.zeros(OBS_DIM)
    bad[3] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        agent.predict(bad)


def test_unknown_agent_name_lists_the_valid_ones() -> None:
    with pytest.raises(ValueError, match="unknown agent 'pid'") as info:
        make_agent("pid", NOMINAL)
    for name in AGENT_NAMES:
        assert name in str(info.value)
    with pytest.raises(ValueError, match="after 'sb3:'"):
        make_agent("sb3:", NOMINAL)


# --------------------------------------------------------------------------- SB3 loader


class _StubEnv(gym.Env):
    """Minimal env with the benchmark's spaces (or another observation shape)."""

    def __init__(self, obs_dim: int = OBS_DIM) -> None:
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
        self._t = 0

    def _obs(self) -> np.ndarray:
        return (3.0 * self.np_random.standard_normal(self.observation_space.shape) + 1.0).astype(
            np.float32
        )

    def reset(self, *, seed: int | None = None, options: Any = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self._t = 0
        return self._obs(), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        self._t += 1
        return self._obs(), -float(np.sum(np.square(action))), False, self._t >= 16, {}


def _tiny_ppo(env: Any) -> Any:
    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    return PPO(
        "MlpPolicy",
        env,
        n_steps=32,
        batch_size=32,
        n_epochs=1,
        seed=0,
        device="cpu",
        policy_kwargs={"net_arch": [8]},
    )


def test_sb3_agent_loads_model_and_vecnormalize(tmp_path: Path) -> None:
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from dg_env.agents.sb3_agent import SB3Agent

    venv = VecNormalize(DummyVecEnv([_StubEnv]), clip_obs=2.0, epsilon=0.5)
    venv.seed(0)
    model = _tiny_ppo(venv)
    model.learn(64)
    model.save(tmp_path / "model.zip")
    from dg_env.agents.vecnormalize_stats import vecnormalize_json

    (tmp_path / "vecnormalize.json").write_text(vecnormalize_json(venv))

    agent = make_agent(f"sb3:{tmp_path / 'model'}", NOMINAL)  # ".zip" may be left out
    assert isinstance(agent, SB3Agent) and agent.algorithm == "PPO"
    obs = (5.0 * np.random.default_rng(5).standard_normal((6, OBS_DIM)) + 1.0).astype(np.float32)
    venv.training = False
    reference = np.asarray(venv.normalize_obs(obs))
    assert agent.normalizer is not None
    np.testing.assert_array_equal(agent.normalizer(obs.astype(np.float64)), reference)
    assert np.abs(reference).max() == 2.0  # the clip_obs bound was exercised
    expected, _ = model.predict(reference, deterministic=True)
    action, _ = agent.predict(obs)
    np.testing.assert_allclose(action, np.clip(expected, -1, 1), rtol=1e-6)
    single, _ = agent.predict(obs[0])  # torch's batched and single products differ in the ulp
    np.testing.assert_allclose(single, action[0], rtol=1e-6)

    (tmp_path / "vecnormalize.json").write_text('{"format": "dg-env/vecnormalize/v1"')
    with pytest.raises(ValueError, match=r"vecnormalize\.json: not a readable statistics file"):
        SB3Agent(tmp_path / "model.zip")
    # a pickle is read only with the opt-in (it runs code), and checked then too
    (tmp_path / "vecnormalize.json").unlink()
    (tmp_path / "vecnormalize.pkl").write_bytes(b"not a pickle")
    with pytest.raises(ValueError, match=r"vecnormalize\.pkl .*allow-pickle"):
        SB3Agent(tmp_path / "model.zip")
    with pytest.raises(ValueError, match=r"vecnormalize\.pkl: not a readable VecNormalize"):
        SB3Agent(tmp_path / "model.zip", allow_pickle=True)
    (tmp_path / "vecnormalize.pkl").write_bytes(pickle.dumps({"a": 1}))
    with pytest.raises(ValueError, match="expected a pickled VecNormalize, got dict"):
        SB3Agent(tmp_path / "model.zip", allow_pickle=True)


def test_sb3_agent_names_a_missing_corrupt_or_mismatched_model(tmp_path: Path) -> None:
    from dg_env.agents.sb3_agent import SB3Agent

    with pytest.raises(FileNotFoundError, match="nothing-here"):
        make_agent(f"sb3:{tmp_path / 'nothing-here.zip'}", NOMINAL)

    corrupt = tmp_path / "corrupt.zip"
    corrupt.write_bytes(b"PK\x03\x04 this is not really a zip")
    with pytest.raises(ValueError, match=r"corrupt\.zip: not a readable SB3 model zip"):
        SB3Agent(corrupt)

    wrong = tmp_path / "model.zip"
    _tiny_ppo(_StubEnv(obs_dim=7)).save(wrong)
    with pytest.raises(ValueError, match=r"model\.zip.*shape \(7,\).*shape \(25,\)"):
        SB3Agent(wrong)


# --------------------------------------------------------------------------- smoke


@pytest.mark.slow
def test_evaluate_script_writes_its_documented_outputs(tmp_path: Path) -> None:
    """``eval/evaluate.py`` on a tiny budget writes the Markdown, JSON (README layout), PNG."""
    import json

    root = Path(__file__).resolve().parents[2]
    agents = ["fixed-gain", "zero"]  # lqg is added as the optimum's reference
    done = warm_python.run(
        [
            str(root / "eval" / "evaluate.py"),
            "--agents",
            ",".join(agents),
            "--scenarios",
            "nominal,paper",
            "--episodes",
            "5",
            "--n-boot",
            "20",
            "--out-dir",
            str(tmp_path),
            "--no-progress",
        ],
        cwd=root,
        env={**os.environ, "MPLBACKEND": "Agg"},
        timeout=300,
    )
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-3000:]
    for suffix in ("md", "json", "png"):
        assert (tmp_path / f"evaluation.{suffix}").stat().st_size > 0
    doc = json.loads((tmp_path / "evaluation.json").read_text())
    assert doc["schema"] == "dg-env/evaluation/v2"
    assert (doc["episodes"], doc["seed"]) == (5, 1000)
    assert (doc["reference"], doc["optimum"]) == ("fixed-gain", "lqg")
    assert list(doc["scenarios"]) == ["nominal", "paper"]
    estimates = (
        "return",
        "return_iqm",
        "heading_rms_pooled_arcmin",
        "heading_rms_episode_mean_arcmin",
        "paper_metric_arcmin",
        "final_rms_arcmin",
        "saturated_fraction",
        "gap_to_lqg",
        "return_minus_reference",
        "prob_improvement",
    )
    for name, proven in (("nominal", True), ("paper", False)):
        sc = doc["scenarios"][name]
        assert sc["optimum_proven"] is proven and sc["episodes"] == 5
        assert (sc["lower_bound"] is not None) is proven
        assert sc["control_variates"] == ["fixed-gain", "lqg"]
        assert list(sc["agents"]) == agents and list(sc["reference_agents"]) == ["lqg"]
        for row in sc["agents"].values():
            for key in estimates:
                est = row[key]
                assert set(est) == {"value", "ci_low", "ci_high"}, key
                assert all(np.isfinite(v) for v in est.values()), (key, est)
            cost = row["expected_cost"]
            assert cost["ci_low"] <= cost["value"] <= cost["ci_high"] and cost["se"] >= 0
            assert ("gap_to_bound" in row) is proven
            assert 0.0 <= row["diverged_fraction"] <= 1.0
        for curve in (sc["curves"][a] for a in agents):
            assert set(curve) == {"t_s", "rms", "lo", "hi"}
            # the written curve is the 300-step one thinned (dg_env.files.generated.thin_curve)
            steps = [float(k) for k in range(1, 301)]
            assert curve["t_s"] == [steps[i] for i in curve_indices(steps)]
            assert len(curve["rms"]) == len(curve["lo"]) == len(curve["hi"]) == len(curve["t_s"])
    assert "## paper" in (tmp_path / "evaluation.md").read_text()


# --------------------------------------------------------------------------- shipped policies


@pytest.mark.parametrize("name", ["ppo-nominal", "ppo-generalist"])
def test_shipped_policies_load_safely_and_record_their_training(name: str) -> None:
    from dg_env.agents import TRAINED_AGENTS
    from dg_env.files.package_data import TRAINED_AGENT_DIR

    assert name in TRAINED_AGENTS and name in AGENT_NAMES
    folder = TRAINED_AGENT_DIR / name
    files = {"model.zip", "vecnormalize.json", "policy.json", "agent.json"}
    assert {p.name for p in folder.iterdir()} == files
    meta = json.loads((folder / "agent.json").read_text())
    assert meta["name"] == name and meta["command"].startswith("python train/")
    agent = make_agent(name, "nominal")
    assert agent.name == name
    generalist = name == "ppo-generalist"
    assert agent.observation_dim == (28 if generalist else 25)
    # the generalist acts in the default limits' units (its recipe's action_limits)
    assert agent.action_limits == ("reference" if generalist else "episode")  # type: ignore[attr-defined]
    # the generalist's actor is the gain-scheduled one of its recipe
    from dg_env.agents.policies import GainScheduledPolicy

    policy = agent.model.policy  # type: ignore[attr-defined]
    assert isinstance(policy, GainScheduledPolicy) == generalist
    # a model file of a few hundred KB at most: the weights, no optimizer state
    assert (folder / "model.zip").stat().st_size < 400_000


@pytest.mark.parametrize("name", ["ppo-nominal", "ppo-generalist"])
def test_shipped_policies_beat_the_paper_gains_on_nominal(name: str) -> None:
    # 300 held-out episodes (seeds never used in training), paired with fixed-gain
    from dg_env.analysis.evaluation import evaluate

    res = evaluate(make_agent, [name, "fixed-gain"], [load_scenario("nominal")], 300, 4_000_000)
    diff = res["scenarios"]["nominal"]["agents"][name]["return_minus_reference"]
    assert diff["ci_low"] > 0, diff
