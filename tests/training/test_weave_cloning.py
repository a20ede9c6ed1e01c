"""Behaviour cloning of the planned weave (dg_env.training.weave_cloning): the teacher's
tracking form is the plan on its own path and returns to it off the path; the data are seeded;
the fit lowers the error. The script's run is smoke-tested in tests/scripts."""

from __future__ import annotations

import dataclasses

import numpy as np

from dg_env.agents.weave_agents import HEADING_OFFSET, PlannedWeave
from dg_env.envs.weave import WeaveEnv
from dg_env.scenarios import load_scenario
from dg_env.training.weave_cloning import CloneArgs, clone, teacher_data

ONE = load_scenario("weave-heading-1deg")


def test_the_tracking_teacher_is_the_plan_on_its_own_path() -> None:
    plan, tracking = PlannedWeave(ONE), PlannedWeave(ONE, track=True)
    env = WeaveEnv(ONE)
    obs, _ = env.reset(seed=5)
    for _ in range(ONE.n_steps):
        a, _ = plan.predict(obs)
        b, _ = tracking.predict(obs)
        np.testing.assert_array_equal(a[:3], b[:3])
        # the observation's δψ is float32: the rates agree to its rounding
        assert abs(float(a[3] - b[3])) < 1e-6
        obs, _, terminated, _, _ = env.step(a)
        assert not terminated


def test_the_tracking_teacher_steers_back_to_the_plans_offset() -> None:
    """Ten steps at the full rate the other way, then the teacher: 60 steps later the heading
    offset is the plan's again (to 1e-6 rad); the plan replayed would keep the 30° error."""
    tracking = PlannedWeave(ONE, track=True)
    env = WeaveEnv(ONE)
    obs, _ = env.reset(seed=5)
    for k in range(ONE.n_steps):
        a, _ = tracking.predict(obs)
        if 20 <= k < 30:
            a[3] = -np.sign(tracking.plan[k]) or -1.0
        obs, _, _, _, info = env.step(a)
        if k == 90:
            break
    assert abs(info["heading_offset_rad"] - tracking.offsets[k + 1]) < 1e-6
    assert abs(obs[HEADING_OFFSET] - tracking.offsets[k + 1]) < 1e-6


def test_teacher_data_are_seeded_and_the_fit_lowers_the_error() -> None:
    args = CloneArgs(seed=3, teacher_episodes=2, epochs=4, batch_size=256)
    obs, actions = teacher_data(args)
    again, _ = teacher_data(args)
    other, _ = teacher_data(dataclasses.replace(args, seed=4))
    assert obs.shape == (2 * 2 * ONE.n_steps, 31) and actions.shape == (len(obs), 4)
    np.testing.assert_array_equal(obs, again)
    assert not np.array_equal(obs, other)
    assert np.abs(actions).max() <= 1.0
    _, _, losses = clone(args, obs, actions)
    assert len(losses) == 4 and losses[-1] < losses[0]
