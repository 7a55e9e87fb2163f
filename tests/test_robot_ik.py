"""Inverse kinematics: reachable targets within 1 mm / 1°, limits respected, failures reported."""

from __future__ import annotations

import numpy as np
import pytest

from graspplan.errors import InputError
from graspplan.robot import available_robots, load_robot
from graspplan.robot.ik import IKResult, solve_ik

POS_TOL, ROT_TOL = 1e-3, np.deg2rad(1.0)


@pytest.mark.parametrize("name", available_robots())
def test_reachable_targets_are_solved_inside_the_limits(name):
    r = load_robot(name)
    rng = np.random.default_rng(10)
    for q_true in r.random_configuration(rng, 25):
        target = r.fk(q_true)
        res = solve_ik(r, target, rng=rng, time_budget=2.0, max_restarts=500)
        assert isinstance(res, IKResult)
        assert res.success, res.reason
        assert res.position_error <= POS_TOL and res.orientation_error <= ROT_TOL
        assert np.all((res.q >= r.q_min) & (res.q <= r.q_max))
        # the reported errors are the true ones
        got = r.fk_se3(res.q)
        assert np.linalg.norm(got.translation - target[:3]) == pytest.approx(
            res.position_error, abs=1e-12)


def test_the_seed_is_used():
    r = load_robot("panda")
    q_true = r.random_configuration(np.random.default_rng(11))
    res = solve_ik(r, r.fk(q_true), q0=q_true, rng=np.random.default_rng(0))
    assert res.success and res.iterations == 0 and res.restarts == 0
    np.testing.assert_array_equal(res.q, q_true)


def test_deterministic_for_a_seed_when_restarts_end_the_search():
    r = load_robot("panda")
    target = np.array([2.0, 0.0, 0.5, 1.0, 0.0, 0.0, 0.0])
    a = solve_ik(r, target, rng=np.random.default_rng(3), max_restarts=5, time_budget=10.0)
    b = solve_ik(r, target, rng=np.random.default_rng(3), max_restarts=5, time_budget=10.0)
    np.testing.assert_array_equal(a.q, b.q)
    assert a.iterations == b.iterations


def test_unreachable_target_fails_within_the_budget():
    r = load_robot("panda")
    target = np.array([2.0, 0.0, 0.5, 1.0, 0.0, 0.0, 0.0])  # 2 m away: beyond the arm
    res = solve_ik(r, target, rng=np.random.default_rng(0), time_budget=0.02)
    assert not res.success
    assert "time budget" in res.reason
    assert res.time < 0.5  # generous: the budget is checked every iteration
    assert np.all(np.isfinite(res.q)) and np.all((res.q >= r.q_min) & (res.q <= r.q_max))
    assert np.isfinite(res.position_error) and res.position_error > 0.5
    d = res.to_dict()
    assert d["success"] is False and len(d["q"]) == 7


def test_singular_start_and_target_stay_finite():
    """UR5 with every joint at 0 is the outstretched singular pose."""
    r = load_robot("ur5")
    q_sing = np.zeros(r.nq)
    target = r.fk(q_sing)
    res = solve_ik(r, target, q0=q_sing + 1e-9, rng=np.random.default_rng(0))
    assert res.success
    res = solve_ik(r, r.fk(r.q_home), q0=q_sing, rng=np.random.default_rng(0))
    assert res.success and np.all(np.isfinite(res.q))


@pytest.mark.parametrize(
    "target, match",
    [
        ([0.5, 0, 0.3, 1.1, 0, 0, 0], "norm"),
        ([0.5, 0, 0.3, 1, 0, 0], "7 numbers"),
        ([np.nan, 0, 0.3, 1, 0, 0, 0], "NaN"),
    ],
)
def test_bad_targets(target, match):
    with pytest.raises(InputError, match=match):
        solve_ik(load_robot("panda"), target)


def test_bad_seed():
    with pytest.raises(InputError, match="7 joints"):
        solve_ik(load_robot("panda"), [0.5, 0, 0.3, 0, 1, 0, 0], q0=[0.0, 0.0])
