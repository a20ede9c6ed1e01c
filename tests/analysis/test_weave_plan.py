"""The exact cost of a weave plan (dg_env.analysis.weave_plan), the planned-weave agent and the
weave score: exact → statistical → API.

Exact first: a plan's loop is the env's own (its route cost, heading offset, cross-track
distance and filter covariance bit for bit the weave env's), the zero plan's exact cost is the
three-action scenario's, the steering laws' plans do not depend on the noise, and the committed
table's costs are what the code computes from its plans. Then the exact cost against the env's
Monte Carlo (|MC − exact| < 4 SE: a false-alarm rate of 6.3e-5 per check). Then the API: bad
plans, gains and tables raise naming what is wrong.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from dg_env import score
from dg_env.agents import make_agent
from dg_env.agents.weave_agents import PeriodicWeave, PlannedWeave, SigmaWeave, WeaveAgent
from dg_env.analysis import moments, weave_plan
from dg_env.analysis.rollout import rollout_weave
from dg_env.analysis.score import WEAVE_PLANS, weave_row, weave_score_reference
from dg_env.envs.weave import WeaveEnv
from dg_env.params import DEG
from dg_env.physics.model import StateIndex
from dg_env.scenarios import load_scenario

FIXED = ("weave-heading-1deg", "weave-heading-179deg")
ONE = load_scenario("weave-heading-1deg")
FOUR_SE = 4.0
"""|MC mean − exact| < 4 SE: a two-sided false-alarm rate of 2 Φ(−4) ≈ 6.3e-5 per check."""


def _periodic_plan(sc=ONE):  # type: ignore[no-untyped-def]
    lqg = make_agent("lqg", sc)
    return weave_plan.recorded_plan(WeaveAgent(lqg, PeriodicWeave(sc, 20 * DEG, 30.0)), sc)


# ---------------------------------------------------------------- exact


def test_a_plans_loop_is_the_weave_envs_own_bit_for_bit() -> None:
    """Route cost, δψ, e and the filter's σ_γ of the loop equal the weave env's at every step
    under the same plan and seed, whatever the corrections (lqg's here); another seed's episode
    draws legs of other lengths along the same straight route, which moves the route's
    rounding only (the loops within 1e-12 of their scale)."""
    lqg = make_agent("lqg", ONE)
    agent = WeaveAgent(lqg, PeriodicWeave(ONE, 20 * DEG, 30.0))
    plan = weave_plan.recorded_plan(agent, ONE)
    pl = weave_plan.plan_loop(ONE, plan, seed=11)
    other = weave_plan.plan_loop(ONE, plan, seed=0)
    for a, b in zip(pl.loop, other.loop, strict=True):
        if b is None:  # no offset
            assert a is None
            continue
        # within 1e-12 of each matrix's scale (its rounding-level entries aside)
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * np.abs(b).max())
    np.testing.assert_allclose(pl.sigma_gamma, other.sigma_gamma, rtol=1e-12)
    env = WeaveEnv(ONE)
    obs, _ = env.reset(seed=11)
    for k in range(ONE.n_steps):
        action, _ = agent.predict(obs)
        assert action[3] == plan[k]
        obs, _, terminated, _, info = env.step(action)
        assert not terminated
        assert info["cost_route"] == pl.route_cost[k]
        assert info["heading_offset_rad"] == pl.heading_offset[k + 1]
        assert info["cross_track_m"] == pl.cross_track[k + 1]
        P = env._state.P[0]
        assert np.sqrt(P[StateIndex.GAMMA, StateIndex.GAMMA]) == pl.sigma_gamma[k + 1]


def test_the_zero_plans_exact_cost_is_the_three_action_scenarios() -> None:
    """No weave: the loop is paper-heading-1deg's but for the procedural model's interpolant in
    ω_η (its Φ within 1e-8 of the exact discretization's, relative), which the filter's gains
    on the weakly observed γ carry to 5e-4 by the episode's end: the costs within 1e-3."""
    lqg = make_agent("lqg", ONE)
    G = lqg.linear_gains(ONE.n_steps)
    zero = weave_plan.plan_cost(ONE, np.zeros(ONE.n_steps), G)
    straight = moments.expected_cost(load_scenario("paper-heading-1deg"), G)
    assert zero.route == 0.0
    assert zero.total == pytest.approx(straight.total, rel=1e-3)


def test_time_varying_lqg_along_a_plan_costs_what_lqgs_gains_cost_there() -> None:
    """The plan moves Φ_k only through ω_η's V_E / R, so the Riccati gains along the zero and
    the periodic plan cost what lqg's do, to 1e-9."""
    G = make_agent("lqg", ONE).linear_gains(ONE.n_steps)
    for plan in (np.zeros(ONE.n_steps), _periodic_plan()):
        tv = weave_plan.plan_cost(ONE, plan).total
        assert tv == pytest.approx(weave_plan.plan_cost(ONE, plan, G).total, rel=1e-9)


@pytest.mark.parametrize("name", FIXED)
def test_the_steering_laws_plans_do_not_depend_on_the_noise(name: str) -> None:
    sc = load_scenario(name)
    lqg = make_agent("lqg", sc)
    for steering in (PeriodicWeave(sc, 20 * DEG, 30.0), SigmaWeave(sc, 20 * DEG, 30.0, 8.0)):
        agent = WeaveAgent(lqg, steering)
        a, b = (weave_plan.recorded_plan(agent, sc, seed) for seed in (0, 123))
        np.testing.assert_array_equal(a, b)
        assert np.abs(a).max() > 0.5  # it weaves


@pytest.mark.parametrize("name", FIXED)
def test_the_committed_table_holds_the_costs_of_its_plans(name: str) -> None:
    """dg_env/data/weave_plans.json: the planned weave's and no weave's exact costs are what the
    code computes from the stored plan now, the planned weave beats the heuristic's exact cost,
    and the score's ends are those costs."""
    sc = load_scenario(name)
    row = weave_row(sc)
    plan = weave_plan.shipped_plan(sc)
    planned = weave_plan.plan_cost(sc, plan)
    assert planned.total == pytest.approx(row["planned"]["cost"], rel=1e-5)
    assert planned.route == pytest.approx(row["planned"]["route"], rel=1e-5)
    G = make_agent("lqg", sc).linear_gains(sc.n_steps)
    none = weave_plan.plan_cost(sc, np.zeros(sc.n_steps), G).total
    assert none == pytest.approx(row["no_weave"]["cost"], rel=1e-5)
    heuristic = row["controllers"]["σ_γ heuristic"]["exact_cost"]
    assert planned.total < heuristic
    ref = weave_score_reference(sc)
    assert score(sc, -planned.total) == pytest.approx(100.0, abs=1e-3)
    assert score(sc, -ref.fixed_gain_cost) == pytest.approx(0.0, abs=1e-9)


@pytest.mark.slow
def test_optimize_plan_never_returns_a_worse_plan_than_its_start() -> None:
    """Two iterations from the heuristic's plan: a plan inside the box whose exact cost is at
    most the start's."""
    lqg = make_agent("lqg", ONE)
    start = weave_plan.recorded_plan(WeaveAgent(lqg, SigmaWeave(ONE, 20 * DEG, 30.0, 8.0)), ONE)
    result = weave_plan.optimize_plan(ONE, start, spacing=10, max_iterations=2)
    assert result.cost <= weave_plan.plan_cost(ONE, start).total
    assert result.cost == pytest.approx(weave_plan.plan_cost(ONE, result.actions).total)
    assert np.abs(result.actions).max() <= 1.0
    assert result.evaluations > 2


def test_offset_plan_reaches_reachable_offsets_and_clips_the_rate() -> None:
    r_max_deg = 3.0  # the bundled weave scenarios' limit
    knots = np.array([0.0, 10.0, 10.0, 100.0]) * DEG  # 10° in 5 s: 2°/s; 90° in 5 s: clipped
    plan = weave_plan.offset_plan(ONE, knots, spacing=5)
    assert np.abs(plan).max() == 1.0
    offset = np.cumsum(plan.astype(float)) * r_max_deg  # deg after each step
    assert offset[9] == pytest.approx(10.0, abs=1e-5)
    assert offset[14] == pytest.approx(10.0 + 5 * r_max_deg, abs=1e-5)


# ---------------------------------------------------------------- statistical


@pytest.mark.slow
@pytest.mark.parametrize("name", FIXED)
def test_exact_costs_are_within_4_se_of_the_weave_envs_monte_carlo(name: str) -> None:
    """The periodic weave with lqg's corrections, and the planned weave, on 600 episodes each."""
    sc = load_scenario(name)
    lqg = make_agent("lqg", sc)
    periodic = WeaveAgent(lqg, PeriodicWeave(sc, 20 * DEG, 30.0))
    planned = PlannedWeave(sc)
    cases = (
        (periodic, weave_plan.recorded_plan(periodic, sc), lqg.linear_gains(sc.n_steps)),
        (planned, planned.plan, planned.gains),
    )
    for agent, plan, gains in cases:
        exact = weave_plan.plan_cost(sc, plan, gains).total
        cost = -rollout_weave(agent, sc, 600, 7_000_000).rewards.sum(axis=1)
        se = cost.std(ddof=1) / np.sqrt(len(cost))
        assert abs(cost.mean() - exact) < FOUR_SE * se, (agent, cost.mean(), exact, se)


def test_planned_weave_agent_runs_in_the_env_at_its_exact_cost() -> None:
    """The fast tier's check: 200 episodes on weave-heading-1deg."""
    agent = PlannedWeave(ONE)
    exact = weave_plan.plan_cost(ONE, agent.plan, agent.gains).total
    cost = -rollout_weave(agent, ONE, 200, 8_000_000).rewards.sum(axis=1)
    se = cost.std(ddof=1) / np.sqrt(len(cost))
    assert abs(cost.mean() - exact) < FOUR_SE * se


# ---------------------------------------------------------------- API


def test_fixed_episode_error_names_what_a_randomized_weave_draws() -> None:
    for name in FIXED:
        assert weave_plan.fixed_episode_error(load_scenario(name)) is None
    why = weave_plan.fixed_episode_error(load_scenario("weave-randomized"))
    assert why is not None and "weave-randomized" in why and "randomize." in why
    assert "no weave section" in str(weave_plan.fixed_episode_error(load_scenario("nominal")))


@pytest.mark.parametrize(
    ("plan", "message"),
    [
        (np.zeros(299), r"shape \(300,\)"),
        (np.full(300, np.nan), "finite"),
        (np.full(300, 1.5), r"\[-1, 1\]"),
        (np.array(["a"] * 300), "finite real"),
    ],
)
def test_bad_plans_raise_naming_the_problem(plan: np.ndarray, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        weave_plan.plan_cost(ONE, plan)


def test_bad_gains_raise() -> None:
    with pytest.raises(ValueError, match="shape"):
        weave_plan.plan_cost(ONE, np.zeros(300), np.zeros((3, 8)))
    with pytest.raises(ValueError, match="finite"):
        weave_plan.plan_cost(ONE, np.zeros(300), np.full((3, 9), np.inf))
    with pytest.raises(ValueError, match="shape"):
        PlannedWeave(ONE, np.zeros(300), np.zeros((300, 3, 8)))


def test_a_scenario_without_a_weave_or_a_plan_is_refused() -> None:
    with pytest.raises(ValueError, match="no weave section"):
        weave_plan.plan_loop(load_scenario("nominal"), np.zeros(300))
    with pytest.raises(KeyError, match="no planned weave for scenario 'weave-randomized'"):
        PlannedWeave(load_scenario("weave-randomized"))


def test_planned_weave_predicts_sb3_shapes_and_holds_its_plan_at_the_end() -> None:
    agent = PlannedWeave(ONE)
    env = WeaveEnv(ONE)
    obs, _ = env.reset(seed=3)
    action, state = agent.predict(obs)
    assert action.shape == (4,) and action.dtype == np.float32 and state is None
    assert action[3] == agent.plan[0]
    batch, _ = agent.predict(np.stack([obs, obs]))
    assert batch.shape == (2, 4)
    final = obs.copy()
    final[24] = 1.0  # k = T: the last step's plan
    assert agent.predict(final)[0][3] == agent.plan[-1]


def _tampered_table(tmp_path: Path, edit) -> Path:  # type: ignore[no-untyped-def]
    table = json.loads(WEAVE_PLANS.read_text())
    edit(table)
    path = tmp_path / "weave_plans.json"
    path.write_text(json.dumps(table))
    return path


def test_a_table_edited_by_hand_or_for_another_scenario_is_refused(tmp_path: Path) -> None:
    def cheaper(table):  # type: ignore[no-untyped-def]
        table["scenarios"]["weave-heading-1deg"]["planned"]["cost"] = 1.0

    with pytest.raises(ValueError, match="does not match its digest"):
        weave_row(ONE, _tampered_table(tmp_path, cheaper))
    other = ONE.replace(weave=dataclasses.replace(ONE.weave, route_ref_m=40.0))
    with pytest.raises(ValueError, match="fingerprint"):
        weave_row(other, WEAVE_PLANS)
    with pytest.raises(ValueError, match="table version"):
        weave_row(ONE, _tampered_table(tmp_path, lambda t: t.update(schema="old")))
    with pytest.raises(FileNotFoundError, match=r"eval/plan_weave\.py"):
        weave_row(ONE, tmp_path / "missing.json")
