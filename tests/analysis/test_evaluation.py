"""Tests of the paired Monte Carlo evaluation: closed forms → oracles → seeded statistics → API.

The engine is :mod:`dg_env.analysis.evaluation`, the CLI ``eval/evaluate.py`` (run in a subprocess);
the paper's own closed loop (:func:`dg_env.analysis.rollout.closed_loop` with the fixed-gain law,
the
reproduction's path) is the oracle the evaluation must agree with. All randomness comes from
explicit Generators with fixed seeds; each statistical test states the false-alarm rate its
bound would have over fresh seeds.
"""

from __future__ import annotations

import dataclasses
import json
import os
import runpy
import sys
from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import warm_python
from scipy import stats

import dg_env
import dg_env.envs.vector  # importing dg_env registers DirectionalGyro-v0
from dg_env.agents import AGENT_NAMES, make_agent
from dg_env.agents.fixed_gain import FixedGainAgent
from dg_env.agents.lqg import lower_bound
from dg_env.analysis import moments
from dg_env.analysis.evaluation import evaluate
from dg_env.analysis.metrics import episode_metrics, paper_metric
from dg_env.analysis.rollout import ClosedLoopRun, Rollout, closed_loop, rollout
from dg_env.analysis.statistics import bootstrap, control_variate_mean, mean_ci, paired_difference
from dg_env.analysis.summary import summarize
from dg_env.params import ARCMIN
from dg_env.physics.model import StateIndex
from dg_env.scenarios import bundled_scenarios, load_scenario

ROOT = Path(__file__).resolve().parents[2]

EPISODES = 200
AGENTS = ("lqg", "fixed-gain", "fixed-gain-zcomp", "zero")


def _rollout_of_returns(returns: np.ndarray) -> Rollout:
    """A one-step Rollout whose episode returns are ``returns`` (no divergence)."""
    n = len(returns)
    return Rollout(
        rewards=np.asarray(returns, dtype=float)[:, None],
        gamma_arcmin=np.ones((n, 1)),
        saturated=np.zeros((n, 1), dtype=bool),
        alive=np.ones((n, 1), dtype=bool),
        dt_s=1.0,
    )


def _paper_loop(runs: int, seed: int) -> ClosedLoopRun:
    """The reproduction's closed loop: the paper's law on ``paper``."""
    law = FixedGainAgent(load_scenario("paper").limits)
    return closed_loop("paper", law.control, runs=runs, seed=seed)


# --------------------------------------------------------------------------- closed forms


def test_paper_metric_is_the_absolute_mean_over_the_last_50_s() -> None:
    """h = 10 s: the window is the last 5 steps of those run; NaN past them is ignored."""
    gamma = np.array([[100.0, 1, 2, -3, 4, -9, 0], [7.0, 1, 1, 1, 1, 1, np.nan]])
    np.testing.assert_array_equal(paper_metric(gamma, 10.0, np.array([7, 6])), [1.2, 1.0])
    # an episode shorter than the window is averaged over the steps it ran
    np.testing.assert_array_equal(paper_metric(gamma[:, :2], 10.0), [50.5, 4.0])


def test_mean_ci_is_the_normal_interval() -> None:
    x = np.array([1.0, 2.0, 4.0, 9.0])
    m = mean_ci(x)
    # mean ± 1.96 s/√N, s with ddof 1
    assert m.value == 4.0 and m.half_width == pytest.approx(1.96 * np.std(x, ddof=1) / 2.0)
    assert (m.lo, m.hi) == (4.0 - m.half_width, 4.0 + m.half_width)
    assert np.isnan(mean_ci([3.0]).half_width)


def test_iqm_of_one_to_eight_is_the_mean_of_the_middle_half() -> None:
    x = np.arange(1.0, 9.0)
    rng = np.random.default_rng(0)
    row = summarize({"a": _rollout_of_returns(rng.permutation(x))}, rng, n_boot=50)["a"]
    # IQM(1..8) = mean(3, 4, 5, 6) = 4.5; the mean is 4.5 too, so check a skewed sample
    assert row["return_iqm"].value == 4.5
    x[-1] = 100.0  # the outlier moves the mean to 128/8 = 16, not the IQM
    row = summarize({"a": _rollout_of_returns(x)}, rng, n_boot=50)["a"]
    assert row["return_iqm"].value == 4.5 and row["return"].value == 16.0


def test_probability_of_improvement_of_identical_samples_is_one_half() -> None:
    """Every pair ties and ties count one half: P = 0.5 exactly, in every bootstrap resample."""
    rng = np.random.default_rng(1)
    same = rng.normal(size=EPISODES)
    better = same + 1.0
    rollouts = {
        "fixed-gain": _rollout_of_returns(same),
        "copy": _rollout_of_returns(same.copy()),
        "better": _rollout_of_returns(better),
    }
    out = summarize(rollouts, rng, reference="fixed-gain", optimum="better", n_boot=200)
    for name in ("fixed-gain", "copy"):
        assert tuple(out[name]["prob_improvement"]) == (0.5, 0.5, 0.5)
        assert tuple(out[name]["return_minus_reference"]) == (0.0, 0.0, 0.0)
    assert tuple(out["better"]["prob_improvement"]) == (1.0, 1.0, 1.0)
    # the optimum's own gap is (J − J)/|J| = 0 in every resample
    assert tuple(out["better"]["gap_to_lqg"]) == (0.0, 0.0, 0.0)


def test_diverged_episode_is_scored_on_the_steps_it_ran() -> None:
    """Episode 1 diverges at step 2 (of 4): its final γ is the one at divergence, not 0."""
    nan = np.nan
    r = Rollout(
        rewards=np.array([[-1.0, -1, -1, -1], [-1, -2, -9, 0]]),
        gamma_arcmin=np.array([[1.0, 2, 3, 4], [1, 3, 600, nan]]),
        saturated=np.array([[0, 0, 1, 1], [0, 1, 1, 0]], dtype=bool),
        alive=np.array([[1, 1, 1, 1], [1, 1, 1, 0]], dtype=bool),
        dt_s=25.0,  # the paper's 50 s window is the last 2 steps
    )
    m = episode_metrics(r)
    np.testing.assert_array_equal(m["return"], [-4.0, -12.0])
    np.testing.assert_array_equal(m["final_gamma_arcmin"], [4.0, 600.0])
    np.testing.assert_array_equal(m["paper_metric_arcmin"], [3.5, 301.5])
    np.testing.assert_allclose(m["heading_rms_arcmin"], np.sqrt([30 / 4, 360010 / 3]))
    np.testing.assert_array_equal(m["saturated_fraction"], [0.5, 2 / 3])
    np.testing.assert_array_equal(m["diverged"], [0.0, 1.0])


# --------------------------------------------------------------------------- reference oracles


def test_iqm_equals_scipy_trim_mean() -> None:
    rng = np.random.default_rng(2)
    x = rng.standard_exponential(EPISODES)
    row = summarize({"a": _rollout_of_returns(x)}, rng, n_boot=50)["a"]
    assert row["return_iqm"].value == pytest.approx(stats.trim_mean(x, 0.25), rel=1e-12)


def test_paired_difference_is_scipys_paired_t() -> None:
    rng = np.random.default_rng(3)
    a = rng.normal(size=50)
    b = a + rng.normal(0.3, 0.5, size=50)
    d = paired_difference(a, b)
    assert d.mean == pytest.approx(np.mean(a - b), rel=1e-12)
    assert d.mean / d.se == pytest.approx(stats.ttest_rel(a, b).statistic, rel=1e-12)


def test_evaluation_and_reproduction_agree_run_by_run_on_common_streams(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Given the same random streams, both paths compute the same closed loop.

    The paths seed differently (episode i: ``SeedSequence(seed + i)`` through the vector env;
    run i: ``SeedSequence(seed).spawn(N)[i]`` in the reproduction), so the vector env is given
    the reproduction's streams here. What remains is the float32 observation the agent reads
    its estimates from (relative rounding 6e-8): measured max |Δγ| = 1.0e-8 of max |γ|; the
    bound is 1e-6. Fixed-gain never saturates on ``paper`` (checked), where the reproduction's
    unclipped law and the env's clipped action would part.
    """
    sc = load_scenario("paper")
    n, root, first = 64, 7, 5000
    children = np.random.SeedSequence(root).spawn(n)

    def np_random(seed: int | None = None) -> tuple[np.random.Generator, Any]:
        assert seed is not None and first <= seed < first + n, seed
        return np.random.default_rng(children[seed - first]), seed

    monkeypatch.setattr(dg_env.envs.vector, "seeding", SimpleNamespace(np_random=np_random))
    r = rollout(make_agent("fixed-gain", sc), sc, n, first)
    run = _paper_loop(runs=n, seed=root)
    m = episode_metrics(r)
    assert not m["saturated_fraction"].any() and not m["diverged"].any()
    gamma_run = run.x[1:, :, StateIndex.GAMMA].T / ARCMIN  # (N, T): γ after each step
    scale = np.abs(gamma_run).max()
    np.testing.assert_allclose(r.gamma_arcmin, gamma_run, rtol=0, atol=1e-6 * scale)
    np.testing.assert_allclose(
        m["paper_metric_arcmin"], paper_metric(gamma_run, r.dt_s), rtol=0, atol=1e-6 * scale
    )


# --------------------------------------------------------------------------- seeded statistics


def test_bootstrap_interval_covers_the_true_mean_95_percent_of_the_time() -> None:
    """400 seeded N(3, 2²) samples of 200: the interval holds μ = 3 in 367..393 of them.

    367..393 is 95 % ± 3 binomial SDs (SD = √(400·0.95·0.05) = 4.4). The percentile interval
    of a mean of n = 200 normal values covers with P(|t₁₉₉| < 1.96·√(199/200)) ≈ 0.9485, so
    the false-alarm rate is P(X ∉ [367, 393]) ≈ 0.25 % for X ~ Binomial(400, 0.9485).
    """
    rng = np.random.default_rng(20240605)
    covered = 0
    for _ in range(400):
        x = rng.normal(3.0, 2.0, size=EPISODES)
        est = bootstrap(lambda s: s.mean(axis=1), x, rng=rng)
        covered += est.lo <= 3.0 <= est.hi
    assert 367 <= covered <= 393, covered


@pytest.fixture(scope="module")
def paired_rollouts() -> dict[str, dict[str, Rollout]]:
    """200 paired episodes (seeds 0..199) of every built-in agent on nominal and paper."""
    out = {}
    for name in ("nominal", "paper"):
        sc = load_scenario(name)
        out[name] = {a: rollout(make_agent(a, sc), sc, EPISODES, seed=0) for a in AGENTS}
    return out


def test_no_agent_beats_lqg_on_nominal(paired_rollouts: dict[str, dict[str, Rollout]]) -> None:
    """On ``nominal`` KF + LQG is the optimum: no agent's return is above lqg's beyond MC error.

    For each agent, mean(r_agent − r_lqg) < 3 SE (paired, 200 episodes). For an agent exactly
    as good as lqg the one-sided false-alarm rate is 0.13 % (≤ 0.4 % over the three agents);
    measured here all three are about 9 SE below lqg.
    """
    ret = {a: episode_metrics(r)["return"] for a, r in paired_rollouts["nominal"].items()}
    for agent in ("fixed-gain", "fixed-gain-zcomp", "zero"):
        d = paired_difference(ret[agent], ret["lqg"])
        assert d.mean < 3.0 * d.se, (agent, d)


@pytest.mark.parametrize("scenario", ["nominal", "paper"])
def test_table_orders_lqg_over_fixed_gain_over_zero(
    paired_rollouts: dict[str, dict[str, Rollout]], scenario: str
) -> None:
    """lqg ≥ fixed-gain ≥ zero, as the table's "Δ return vs fixed-gain" column states it.

    That column is ``return_minus_reference``: the paired bootstrap 95 % interval of
    mean(r_agent − r_fixed-gain). lqg's lies above 0 and zero's below 0. Both margins are
    about 9 SE here, so the chance of an interval reaching 0 on fresh seeds is below 1e-10.
    """
    table = summarize(paired_rollouts[scenario], np.random.default_rng(4))
    assert table["lqg"]["return_minus_reference"].lo > 0.0, table["lqg"]
    assert table["zero"]["return_minus_reference"].hi < 0.0, table["zero"]
    assert table["lqg"]["return"].value >= table["fixed-gain"]["return"].value
    assert table["fixed-gain"]["return"].value >= table["zero"]["return"].value


def test_evaluation_and_reproduction_agree_within_monte_carlo_error() -> None:
    """Fixed-gain on ``paper`` by each path on its own seeds: the same heading figures.

    The evaluation (episodes 1000..1199) and ``run_paper_closed_loop`` (runs from
    SeedSequence(0)) draw independent samples; the paper's metric (|mean γ| over the last
    50 s) and the heading RMS differ by less than 4 SE of the two-sample difference. The
    two-sided false-alarm rate is 6.3e-5 per figure.
    """
    sc = load_scenario("paper")
    ours = episode_metrics(rollout(make_agent("fixed-gain", sc), sc, EPISODES, seed=1000))
    run = _paper_loop(runs=EPISODES, seed=0)
    gamma = run.x[1:, :, StateIndex.GAMMA].T / ARCMIN  # (N, T)
    theirs = {
        "paper_metric_arcmin": paper_metric(gamma, sc.episode.dt_s),
        "heading_rms_arcmin": np.sqrt(np.mean(gamma**2, axis=1)),
    }
    for key, b in theirs.items():
        a = ours[key]
        se = np.hypot(a.std(ddof=1), b.std(ddof=1)) / np.sqrt(EPISODES)
        assert abs(a.mean() - b.mean()) < 4.0 * se, (key, a.mean(), b.mean(), se)


# --------------------------------------------------------------------------- API: bad input


class CliResult:
    """Exit status, stderr and, when it wrote one, the JSON of one ``eval/evaluate.py`` run."""

    def __init__(self, returncode: int, stderr: str, out: Path) -> None:
        self.returncode, self.stderr = returncode, stderr
        path = out / "evaluation.json"
        self.results = json.loads(path.read_text()) if path.is_file() else None


def _cli_argv(tmp_path: Path, agents: str, scenarios: str) -> list[str]:
    # 2 episodes, 10 bootstrap resamples, into tmp_path/out
    argv = ["--agents", agents, "--scenarios", scenarios, "--episodes", "5", "--n-boot", "10"]
    return [*argv, "--out-dir", str(tmp_path / "out"), "--no-progress"]


RunCli = Callable[..., CliResult]


@pytest.fixture
def run_cli(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> RunCli:
    """``eval/evaluate.py`` run in this process as ``__main__`` (its own main block) on 2
    episodes; an exit message counts as stderr, as Python prints it."""

    def run(agents: str, scenarios: str = "nominal") -> CliResult:
        monkeypatch.chdir(ROOT)
        monkeypatch.setattr(
            sys, "argv", ["eval/evaluate.py", *_cli_argv(tmp_path, agents, scenarios)]
        )
        code: object = 0
        try:
            runpy.run_path(str(ROOT / "eval" / "evaluate.py"), run_name="__main__")
        except SystemExit as exc:
            code = exc.code
        stderr = capsys.readouterr().err
        if isinstance(code, str):
            stderr, code = stderr + code, 1
        return CliResult(int(code or 0), stderr, tmp_path / "out")

    return run


@pytest.mark.slow
def test_cli_error_is_a_message_without_traceback(tmp_path: Path) -> None:
    # the one subprocess run: what a user sees on the terminal
    res = warm_python.run(
        ["eval/evaluate.py", *_cli_argv(tmp_path, "fixed-gain,pid", "nominal")],
        cwd=ROOT,
        env={**os.environ, "MPLBACKEND": "Agg"},
        timeout=300,
    )
    assert res.returncode == 1 and "Traceback" not in res.stderr, res.stderr
    assert res.stderr.startswith("--agents: unknown agent 'pid'"), res.stderr


def test_unknown_agent_lists_the_valid_ones(tmp_path: Path, run_cli: RunCli) -> None:
    res = run_cli("fixed-gain,pid")
    assert res.returncode != 0 and "unknown agent 'pid'" in res.stderr
    for name in AGENT_NAMES:
        assert name in res.stderr
    assert not (tmp_path / "out").exists()


def test_unknown_scenario_lists_the_bundled_ones(run_cli: RunCli) -> None:
    res = run_cli("fixed-gain", "nominal,moon")
    assert res.returncode != 0 and "--scenarios: unknown scenario 'moon'" in res.stderr
    for name in bundled_scenarios():
        assert name in res.stderr


def _tiny_ppo(env_id: str) -> Any:
    """An untrained PPO on ``env_id`` (saving it needs no learning)."""
    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    return PPO("MlpPolicy", gym.make(env_id), n_steps=16, batch_size=16, seed=0, device="cpu")


def test_bad_model_files_are_clear_errors_naming_the_path(tmp_path: Path, run_cli: RunCli) -> None:
    missing = tmp_path / "missing.zip"
    res = run_cli(f"fixed-gain,sb3:{missing}")
    assert res.returncode != 0 and f"--agents: SB3 model {missing} not found" in res.stderr

    corrupt = tmp_path / "corrupt.zip"
    corrupt.write_bytes(b"PK\x03\x04 not really a zip")
    res = run_cli(f"sb3:{corrupt}")
    assert res.returncode != 0 and f"{corrupt}: not a readable SB3 model zip" in res.stderr

    wrong = tmp_path / "pendulum.zip"
    _tiny_ppo("Pendulum-v1").save(wrong)
    res = run_cli(f"sb3:{wrong}", "paper")
    assert res.returncode != 0
    assert f"{wrong}: the model's observation space is Box shape (3,)" in res.stderr
    assert "(25,)" in res.stderr
    assert not (tmp_path / "out").exists()


def test_a_saved_model_is_evaluated_like_any_agent(tmp_path: Path, run_cli: RunCli) -> None:
    model = tmp_path / "ppo.zip"
    _tiny_ppo("DirectionalGyro-v0").save(model)
    res = run_cli(f"sb3:{model}")
    assert res.returncode == 0 and res.results is not None, res.stderr
    row = res.results["scenarios"]["nominal"]["agents"][f"sb3:{model}"]
    assert np.isfinite(row["return"]["value"])
    md = (tmp_path / "out" / "evaluation.md").read_text()
    assert "Generated by `python eval/evaluate.py --agents" in md


def test_paired_difference_rejects_unpaired_samples() -> None:
    with pytest.raises(ValueError, match=r"a and b must be 1-D of one length >= 2.*\(3,\), \(2,\)"):
        paired_difference(np.zeros(3), np.zeros(2))


def test_pooled_heading_rms_is_the_rms_over_every_step_run() -> None:
    # the Rollout of the divergence test: Σγ² = 30 over 4 steps, 360010 over 3
    r = Rollout(
        rewards=np.array([[-1.0, -1, -1, -1], [-1, -2, -9, 0]]),
        gamma_arcmin=np.array([[1.0, 2, 3, 4], [1, 3, 600, np.nan]]),
        saturated=np.zeros((2, 4), dtype=bool),
        alive=np.array([[1, 1, 1, 1], [1, 1, 1, 0]], dtype=bool),
        dt_s=25.0,
    )
    row = summarize({"a": r}, np.random.default_rng(0), n_boot=20)["a"]
    assert row["heading_rms_pooled_arcmin"].value == pytest.approx(np.sqrt(360040 / 7))
    assert row["heading_rms_episode_mean_arcmin"].value == pytest.approx(
        np.mean(np.sqrt([30 / 4, 360010 / 3]))
    )


def test_control_variates_keep_the_mean_and_shrink_its_error() -> None:
    # y = 2 c + small noise, c of known mean 0: the estimate is within 4 se of E[y] = 5
    # (false-alarm rate 6e-5) and its se is far below the plain mean's
    rng = np.random.default_rng(12)
    c = rng.standard_normal((400, 2))
    y = 5.0 + 2.0 * c[:, 0] - c[:, 1] + 0.1 * rng.standard_normal(400)
    est = control_variate_mean(y, c, [0.0, 0.0])
    plain = control_variate_mean(y, np.zeros((400, 0)), np.zeros(0))
    assert abs(est.mean - 5.0) < 4 * est.se
    assert est.se < 0.1 * plain.se and est.variance_ratio < 0.01
    np.testing.assert_allclose(est.beta, [2.0, -1.0], atol=0.05)


def test_default_evaluation_measures_the_fixed_gain_gap_to_the_bound_within_a_point() -> None:
    # the acceptance figure: on nominal, the sized evaluation's fixed-gain gap to the proven
    # bound is within ±1 point of its exact value, with a 95 % half-width ≤ 1 point
    nominal = load_scenario("nominal")
    agent = make_agent("fixed-gain", nominal)
    exact = moments.expected_cost(nominal, agent.linear_gains(nominal.n_steps)).total
    bound = lower_bound(nominal)
    assert bound is not None
    results = evaluate(make_agent, ["fixed-gain"], [nominal], None, 1000, n_boot=50)
    gap = results["scenarios"]["nominal"]["agents"]["fixed-gain"]["gap_to_bound"]
    assert abs(gap["value"] - (exact - bound) / bound) <= 0.01
    assert (gap["ci_high"] - gap["ci_low"]) / 2 <= 0.01


def test_score_is_undefined_where_the_references_are_not_resolved_apart() -> None:
    # torquer-limited: fixed-gain and the best reference differ by 0.44 [0.27, 0.62] per
    # episode (docs/reference_costs.md): a score there would be noise, and score() says so
    with pytest.raises(ValueError, match="'torquer-limited' has no normalized score"):
        dg_env.score("torquer-limited", -1300.0)
    assert dg_env.score("nominal", -289.8992278873) == pytest.approx(0.0, abs=1e-6)


def test_evaluation_scores_paired_and_only_the_scenario_of_the_table_row() -> None:
    # fixed-gain scores 0 exactly (its own paired difference); a scenario named nominal
    # whose content differs from the table's row gets no score (fingerprint)
    nominal = load_scenario("nominal")
    out = evaluate(make_agent, ["fixed-gain", "lqg"], [nominal], 20, 1000, n_boot=20)
    agents = out["scenarios"]["nominal"]["agents"]
    assert agents["fixed-gain"]["score"]["value"] == 0.0
    assert 80.0 < agents["lqg"]["score"]["value"] < 110.0
    changed = nominal.replace(reward=dataclasses.replace(nominal.reward, action_weight=0.02))
    out = evaluate(make_agent, ["fixed-gain"], [changed], 20, 1000, n_boot=20)
    assert "score" not in out["scenarios"]["nominal"]["agents"]["fixed-gain"]
