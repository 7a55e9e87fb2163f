"""OMPL planning: around an obstacle (checked with coal directly), reproducible, clear failures."""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin
import pytest

from graspplan.errors import InputError
from graspplan.robot import load_robot
from graspplan.robot.collision import CollisionChecker
from graspplan.robot.planning import PLANNERS, path_length, plan_motion, plan_path
from graspplan.scene import Scene


def _dense(path, step=0.005):
    """The polyline ``path`` (k, nq) sampled every ``step`` rad (Euclidean), ends included."""
    out = [path[0]]
    for a, b in zip(path[:-1], path[1:]):
        m = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
        out.extend(a + (b - a) * s for s in np.linspace(0, 1, m + 1)[1:])
    return np.array(out)


@pytest.fixture(scope="module")
def pillar_scene():
    """The Panda at home, a table, and a pillar across the straight joint path to ``q_goal``."""
    r = load_robot("panda")
    q_goal = r.q_home.copy()
    q_goal[[0, 1, 3]] += [1.4, 0.5, 0.4]
    a = 0.7
    centre = [0.42 * np.cos(a), 0.42 * np.sin(a), 0.3]
    scene = Scene.from_dict({"table": 0.0, "box": [
        {"name": "pillar", "size": [0.12, 0.12, 0.6], "pose": [*centre, 1, 0, 0, 0]}]})
    checker = CollisionChecker(r, scene)
    # the same bodies for the independent check (coal on the meshes)
    obstacles = [
        ("pillar", coal.Box(0.12, 0.12, 0.6), pin.SE3(np.eye(3), np.array(centre))),
        ("table", coal.Box(2.0, 2.0, 0.1), pin.SE3(np.eye(3), np.array([0.0, 0.0, -0.05]))),
    ]
    return r, q_goal, obstacles, checker


def test_planned_path_avoids_what_the_straight_path_hits(pillar_scene, mesh_clearance):
    r, q_goal, obstacles, checker = pillar_scene
    ref = mesh_clearance(r, obstacles)  # coal on the meshes, not the planner's checker
    straight = _dense(np.stack([r.q_home, q_goal]))
    assert not ref.collides(r.q_home) and not ref.collides(q_goal)
    assert any(ref.collides(q) for q in straight)  # the pillar is in the way
    res = plan_path(r, r.q_home, q_goal, checker.is_free, seed=1)
    assert res.success, res.reason
    assert res.reason == "planned" and not res.straight and res.planner == "RRTConnect"
    assert np.array_equal(res.path[0], r.q_home) and np.array_equal(res.path[-1], q_goal)
    assert res.length == pytest.approx(path_length(res.path))
    assert res.length <= res.raw_length + 1e-9  # the simplifier never lengthens
    assert np.all(res.path >= r.q_min) and np.all(res.path <= r.q_max)
    # plan_path's contract: every state at the motion-check resolution is free (by coal on
    # the meshes); between them a contact-only path may graze, which is why plan_motion
    # certifies (its paths and trajectories are checked densely in the tests below)
    assert not any(ref.collides(q) for q in _dense(res.path, step=0.02))
    certified = plan_motion(r, checker, r.q_home, q_goal, seed=1)
    assert certified.result.success and certified.certificate.ok
    assert not any(ref.collides(q) for q in _dense(certified.result.path))
    # the executed (time-parametrised) trajectory, at 500 Hz, stays clear too
    traj = certified.trajectory
    ts = np.arange(0.0, traj.duration, 0.002)
    qs = traj.sample_many(ts)[0]
    assert min(ref.distance(q) for q in qs[::5]) > 0.0
    assert not any(ref.collides(q) for q in qs)


def test_reproducible_with_a_seed(pillar_scene):
    r, q_goal, _, checker = pillar_scene
    a = plan_path(r, r.q_home, q_goal, checker.is_free, seed=7)
    b = plan_path(r, r.q_home, q_goal, checker.is_free, seed=7)
    assert a.success and b.success
    assert np.array_equal(a.path, b.path)


def test_straight_segment_is_returned_when_free(pillar_scene):
    r, _, _, checker = pillar_scene
    q = r.q_home.copy()
    q[6] += 0.5  # wrist roll only
    res = plan_path(r, r.q_home, q, checker.is_free)
    assert res.success and res.straight and res.reason == "straight segment is free"
    assert res.path.shape == (2, r.nq)


@pytest.mark.parametrize("planner", ["RRT", "BKPIECE1"])
def test_other_planners_by_name(pillar_scene, planner):
    r, q_goal, _, checker = pillar_scene
    res = plan_path(r, r.q_home, q_goal, checker.is_free, planner=planner, time_limit=5.0)
    assert res.planner == planner
    assert res.success, res.reason


def test_bad_planner_name_lists_the_valid_ones(pillar_scene):
    r, q_goal, _, checker = pillar_scene
    with pytest.raises(InputError, match="RRTConnect") as e:
        plan_path(r, r.q_home, q_goal, checker.is_free, planner="RRTConect")
    assert all(p in str(e.value) for p in PLANNERS)


@pytest.mark.parametrize("t", [0.0, -1.0, float("nan"), float("inf")])
def test_non_positive_planning_time(pillar_scene, t):
    r, q_goal, _, checker = pillar_scene
    with pytest.raises(InputError, match="planning time"):
        plan_path(r, r.q_home, q_goal, checker.is_free, time_limit=t)


def test_bad_inputs(pillar_scene):
    r, q_goal, _, checker = pillar_scene
    with pytest.raises(InputError, match="outside its limits"):
        plan_path(r, r.q_home, r.q_max + 0.1, checker.is_free)
    with pytest.raises(InputError, match="joints"):
        plan_path(r, r.q_home, q_goal[:3], checker.is_free)
    with pytest.raises(InputError, match="resolution"):
        plan_path(r, r.q_home, q_goal, checker.is_free, resolution=0.05)


def test_goal_in_collision_is_a_clear_failure(pillar_scene):
    r, q_goal, _, checker = pillar_scene
    q_bad = next(q for q in _dense(np.stack([r.q_home, q_goal])) if not checker.is_free(q))
    res = plan_path(r, r.q_home, q_bad, checker.is_free)
    assert not res.success and "goal" in res.reason and res.path.shape == (0, r.nq)


def test_unreachable_goal_times_out_with_a_reason(pillar_scene):
    """A goal walled off from the start (its region is valid, the way there is not)."""
    r, q_goal, _, _ = pillar_scene
    wall = r.q_home[0] + 0.7  # joint 1 may not cross this value

    def is_valid(q):
        return abs(q[0] - wall) > 0.05

    res = plan_path(r, r.q_home, q_goal, is_valid, time_limit=0.2)
    assert not res.success
    assert "no path found within 0.2 s" in res.reason and res.planner == "RRTConnect"
    assert res.planning_time < 5.0 and np.isnan(res.length)


def test_validity_checker_errors_propagate(pillar_scene):
    r, q_goal, _, _ = pillar_scene
    calls = []

    def is_valid(q):
        calls.append(1)
        if len(calls) > 3:
            raise RuntimeError("scene broke")
        return True

    with pytest.raises(RuntimeError, match="scene broke"):
        plan_path(r, r.q_home, q_goal, is_valid)


def test_plan_motion_keeps_the_margin_and_tracks_with_the_collision_limit(pillar_scene,
                                                                        mesh_clearance):
    """What reach calls: plan with 1 cm of clearance, time-parametrise, then track the joint
    reference with the collision limit on; the executed motion keeps >= 1 cm (coal meshes)."""
    from graspplan.robot.controller import QPController
    from graspplan.robot.limits import collision_limit, default_limits

    r, q_goal, obstacles, checker = pillar_scene
    plan = plan_motion(r, checker, r.q_home, q_goal, seed=3)
    assert plan.result.success and plan.margin == 0.01 and plan.trajectory is not None
    traj = plan.trajectory
    ref = mesh_clearance(r, obstacles)
    dt = 0.002
    ctl = QPController(r, dt, limits=default_limits(r) + (collision_limit(checker),))
    q = r.q_home.copy()
    worst = np.inf
    for k in range(int(traj.duration / dt) + 50):
        s = traj.sample(k * dt)
        st = ctl.step(q, r.fk_se3(s.q), None, s.q, s.qd, 1.0, 50.0)  # as reach's joint phase
        q = q + st.qdot * dt
        if k % 10 == 0:
            worst = min(worst, ref.distance(q))
    assert worst >= 0.01
    assert np.abs(q - q_goal).max() < 0.02  # it got there


def test_the_fallback_planner_searches_what_the_first_leaves(pillar_scene, monkeypatch):
    """plan_motion's portfolio: the first planner in 40 % of the search budget; where it finds
    no path the fallback (LBKPIECE1 by default) searches in the rest, and the result names
    it; with fallback=None the first planner has the whole budget; a bad name is refused."""
    import graspplan.robot.planning as planning

    r, q_goal, obstacles, checker = pillar_scene
    real = planning.plan_path
    calls = []

    def first_fails(robot, qa, qb, is_valid, *, planner, time_limit, **kw):
        calls.append((planner, time_limit))
        if planner == "RRTConnect":  # as if the search ran out of its share
            return planning.PlanResult(False, np.zeros((0, robot.nq)),
                                       f"no path found within {time_limit:.3g} s by RRTConnect",
                                       planner, time_limit, float("nan"))
        return real(robot, qa, qb, is_valid, planner=planner, time_limit=time_limit,
                    try_straight=False, **kw)

    monkeypatch.setattr(planning, "plan_path", first_fails)
    plan = plan_motion(r, checker, r.q_home, q_goal, seed=3, time_limit=2.0)
    assert [p for p, _ in calls] == ["RRTConnect", "LBKPIECE1"]
    assert calls[0][1] == pytest.approx(0.4 * 0.8 * 2.0, rel=0.05)  # its share
    assert calls[1][1] > calls[0][1]  # the rest
    assert plan.result.success and plan.result.planner == "LBKPIECE1"
    assert plan.certificate is not None and plan.certificate.ok
    calls.clear()
    alone = plan_motion(r, checker, r.q_home, q_goal, seed=3, time_limit=2.0, fallback=None)
    assert [p for p, _ in calls] == ["RRTConnect"] and not alone.result.success
    assert calls[0][1] == pytest.approx(0.8 * 2.0, rel=0.05)
    with pytest.raises(InputError, match="unknown fallback planner 'Nope'"):
        plan_motion(r, checker, r.q_home, q_goal, fallback="Nope")
