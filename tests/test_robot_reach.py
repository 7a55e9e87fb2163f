"""The simulated reach: limits never violated, convergence, unreachable targets stop."""

from __future__ import annotations

import json

import numpy as np
import pytest

from graspplan.errors import InputError
from graspplan.robot import available_robots, load_robot
from graspplan.robot.reach import ReachOptions, ReachPlan, ReachReport, plan_reach, reach, simulate

POS_TOL, ROT_TOL = 1e-3, np.deg2rad(1.0)


def _unreachable(robot, rng):
    """A pose 1.5–2.5 m from the base: beyond every arm here."""
    d = rng.normal(size=3)
    d /= np.linalg.norm(d)
    q = rng.normal(size=4)
    return np.concatenate([d * rng.uniform(1.5, 2.5), q / np.linalg.norm(q)])


def _check_limits(robot, rep):
    assert rep.peak_velocity_ratio <= 1.0 + 1e-9
    assert rep.min_limit_margin >= -1e-12
    assert np.all(rep.qs >= robot.q_min - 1e-12) and np.all(rep.qs <= robot.q_max + 1e-12)
    assert np.all(np.isfinite(rep.qs))
    # the recorded motion never exceeds the velocity limits either
    dq = np.abs(np.diff(rep.qs, axis=0)) / np.diff(rep.ts)[:, None]
    assert np.all(dq <= robot.v_max * (1.0 + 1e-9))


def test_limits_never_violated_over_200_random_reaches():
    """150 reachable and 50 unreachable targets over the three arms, at 125 Hz to stay quick."""
    rng = np.random.default_rng(42)
    names = available_robots()
    n_conv = n_reachable = 0
    for i in range(200):
        r = load_robot(names[i % len(names)])
        reachable = i % 4 != 3
        target = r.fk(r.random_configuration(rng)) if reachable else _unreachable(r, rng)
        q0 = r.q_home if i % 2 else r.random_configuration(rng)
        rep = reach(r, target, q0=q0, rate=125.0, rng=rng, record_every=1,
                    ik_time_budget=30.0, ik_max_restarts=100)  # deterministic: no wall clock
        _check_limits(r, rep)
        if reachable:
            n_reachable += 1
            n_conv += rep.converged
        else:
            assert not rep.converged and rep.reason
            assert rep.final_speed < 0.05  # stopped
    assert n_conv == n_reachable


@pytest.mark.parametrize("name", available_robots())
def test_reachable_targets_converge(name):
    r = load_robot(name)
    rng = np.random.default_rng(7)
    for _ in range(8):
        rep = reach(r, r.fk(r.random_configuration(rng)), rng=rng, ik_time_budget=30.0)
        assert isinstance(rep, ReachReport)
        assert rep.converged, rep.reason
        assert rep.position_error <= POS_TOL and rep.orientation_error <= ROT_TOL
        assert rep.reason == "converged"
        assert rep.ticks > 0 and rep.duration == pytest.approx(rep.ticks / rep.rate)
        assert rep.tick_time_median_us > 0 and rep.tick_time_p99_us >= rep.tick_time_median_us
        np.testing.assert_allclose(r.fk(rep.q_final)[:3], rep.pose_final[:3], atol=1e-12)
        _check_limits(r, rep)


def test_unreachable_target_stops_with_a_reason_and_no_nan():
    r = load_robot("panda")
    rep = reach(r, [2.0, 0.0, 0.5, 1.0, 0.0, 0.0, 0.0], rng=np.random.default_rng(0))
    assert not rep.converged
    assert "unreachable" in rep.reason
    assert rep.final_speed < 0.05  # the robot has stopped
    assert rep.position_error > 0.5
    d = rep.to_dict(include_trajectory=True)
    text = json.dumps(d, allow_nan=False)
    assert "NaN" not in text
    assert len(d["qs"]) == len(d["ts"]) and len(d["q_final"]) == r.nq
    assert d["converged"] is False


def test_no_ik_check_uses_a_cartesian_reference():
    r = load_robot("xarm7")
    target = r.fk(r.clip(r.q_home + 0.2))
    rep = reach(r, target, ik_check=False)
    assert rep.approach == "cartesian" and rep.ik is None
    assert rep.converged, rep.reason


def test_start_configuration_and_rate():
    r = load_robot("panda")
    q0 = r.clip(r.q_home + 0.3)
    target = r.fk(r.clip(r.q_home - 0.2))
    rep = reach(r, target, q0=q0, rate=250.0)
    assert rep.converged and rep.rate == 250.0
    np.testing.assert_array_equal(rep.qs[0], q0)


def test_bad_input():
    r = load_robot("panda")
    good = r.fk(r.q_home)
    with pytest.raises(InputError, match="outside its limits"):
        reach(r, good, q0=np.zeros(7))
    with pytest.raises(InputError, match="norm"):
        reach(r, [0.5, 0, 0.3, 0.5, 0, 0, 0])
    with pytest.raises(InputError, match="rate"):
        reach(r, good, rate=-1.0)
    with pytest.raises(InputError, match="unstable"):
        reach(r, good, rate=10.0)


# ------------------------------------------------ options, plan_reach + simulate, candidates
def test_options_are_validated_by_name():
    r = load_robot("panda")
    good = r.fk(r.q_home)
    with pytest.raises(InputError, match="unknown reach option 'rat'"):
        reach(r, good, rat=250.0)
    with pytest.raises(InputError, match="rate"):
        ReachOptions(rate=0.0)
    with pytest.raises(InputError, match="planner 'RRTfast'"):
        ReachOptions().replace(planner="RRTfast")


def test_reach_is_plan_reach_then_simulate():
    r = load_robot("ur5")
    target = r.fk(r.clip(r.q_home + 0.3))
    opts = ReachOptions(rate=250.0, settle_time=1.0)
    a = reach(r, target, rate=250.0, settle_time=1.0, rng=np.random.default_rng(3))
    b = reach(r, target, opts, rng=np.random.default_rng(3))
    plan = plan_reach(r, target, rng=np.random.default_rng(3), options=opts)
    assert isinstance(plan, ReachPlan) and plan.refused is None and plan.options is opts
    c = simulate(r, plan)
    for rep in (b, c):
        assert rep.converged and rep.rate == 250.0
        np.testing.assert_array_equal(rep.qs, a.qs)
        assert rep.to_dict().keys() == a.to_dict().keys()


@pytest.fixture(scope="module")
def coarse_candidate():
    """A Panda grasp of the hammer selected at a non-default approach step (2 cm: 4 checked
    configurations between the pre-grasp and the grasp, instead of 19 at 5 mm)."""
    from graspplan.menu import GraspMenu
    from graspplan.selector import GraspSelector

    r = load_robot("panda")
    sel = GraspSelector(GraspMenu.load("hammer"), r, table=0.0, approach_step=0.02)
    best = sel.select([0.5, -0.1, 0.015, 1.0, 0.0, 0.0, 0.0], clusters="handle",
                      n_candidates=4, rng=np.random.default_rng(1)).best
    assert best is not None and best.q_approach.shape == (4, r.nq)
    return r, best


def test_reach_executes_the_candidates_configurations(coarse_candidate):
    """At the selector's own (non-default) step: the approach the controller tracks passes
    through exactly the candidate's pre-grasp, approach and grasp configurations, and the
    executed ticks pass through each of them (to the tracking error), none re-solved."""
    r, c = coarse_candidate
    chain = np.vstack([c.q_pregrasp, c.q_approach, c.q_goal])  # (6, nq)
    plan = plan_reach(r, candidate=c)
    assert plan.given and plan.approach == "joint to pre-grasp, straight approach"
    np.testing.assert_array_equal(plan.approach_qs, chain)  # bit for bit
    approach = plan.phases[-1]
    assert not approach.guarded
    np.testing.assert_array_equal(approach.segment.waypoints, chain)
    at = np.array([approach.segment.sample(t).q for t in approach.segment.boundaries])
    np.testing.assert_allclose(at, chain, atol=1e-12)  # the reference is at each of them
    np.testing.assert_array_equal(plan.phases[0].segment.goal, c.q_pregrasp)
    rep = simulate(r, plan._replace(options=ReachOptions(record_every=1)))
    assert rep.converged, rep.reason
    # the executed ticks pass by every one of the candidate's configurations
    gap = np.abs(rep.qs[:, None, :] - chain[None]).max(axis=2).min(axis=0)  # (6,)
    assert np.all(gap < 2e-3), gap
    np.testing.assert_allclose(rep.q_final, c.q_goal, atol=2e-3)


def test_a_candidates_approach_is_checked_for_shape(coarse_candidate):
    import dataclasses

    r, c = coarse_candidate
    bad = dataclasses.replace(c, q_approach=c.q_approach[:, :3])
    with pytest.raises(InputError, match="q_approach"):
        plan_reach(r, candidate=bad)
