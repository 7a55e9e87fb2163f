"""One IK core: every IK goes through ``ik_step``; one seed order, prefilter and approach rule."""

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from graspplan.reachability import PlacementGrid, _solver, compute_reachability
from graspplan.robot import ik, load_robot
from graspplan.robot.kinematics import KinematicChain, chain_of

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


@pytest.fixture(scope="module")
def hammer():
    from graspplan.menu import GraspMenu

    return GraspMenu.load(ROOT / "models" / "hammer.json")


@pytest.fixture(scope="module")
def grasps(panda):
    """Reachable grasp poses (from random configurations), world frame (40, 7)."""
    qs = panda.random_configuration(np.random.default_rng(11), 40)
    return np.array([panda.fk(q) for q in qs])


@pytest.fixture
def spy(monkeypatch):
    """Count the calls of the one step (and the lanes they carry), wherever it is called."""
    calls = {"calls": 0, "lanes": 0}
    real = ik.ik_step

    def counted(*args, **kw):
        calls["calls"] += 1
        calls["lanes"] += 1 if np.ndim(args[3]) == 1 else len(args[3])
        return real(*args, **kw)

    monkeypatch.setattr(ik, "ik_step", counted)
    monkeypatch.setattr(_solver, "ik_step", counted)
    return calls


@pytest.fixture
def broken(monkeypatch):
    """A step that never converges: every IK that goes through it must fail."""
    real = ik.ik_step

    def never(*args, **kw):
        st = real(*args, **kw)
        no = np.zeros_like(st.converged, dtype=bool) if np.ndim(st.converged) else False
        return st._replace(converged=no)

    monkeypatch.setattr(ik, "ik_step", never)
    monkeypatch.setattr(_solver, "ik_step", never)


def test_the_reachability_scheduler_imports_the_one_step():
    assert _solver.ik_step is ik.ik_step
    assert _solver.attempt_seeds is ik.attempt_seeds
    assert _solver.poses_in_base is ik.poses_in_base


# ------------------------------------------------------------------ every caller, one step
def test_scalar_ik_evaluates_only_through_the_step(panda, grasps, spy):
    res = ik.solve_ik(panda, grasps[0], rng=np.random.default_rng(0), time_budget=1e9)
    assert res.success
    # one evaluation per step plus the last one of each attempt
    assert spy["calls"] == res.iterations + res.restarts + 1
    assert spy["lanes"] == spy["calls"]  # one lane each


def test_batch_ik_goes_through_the_step(panda, grasps, spy):
    res = ik.solve_ik_batch(panda, grasps)
    assert res.success.all()
    assert spy["calls"] >= 1
    # every step of every target, and one final evaluation per target and attempt
    assert spy["lanes"] >= int(res.iterations.sum()) + len(grasps)


def test_approach_solver_goes_through_the_step(panda, grasps, spy):
    res = ik.solve_approach_batch(panda, grasps[:10], waypoints=3)
    assert res.success.any()
    n0 = spy["lanes"]
    assert n0 >= 10 * 2  # the pre-grasp and grasp poses at least
    ok, _ = ik.solve_approach_path(panda, grasps[:10][res.success], res.q_pregrasp[res.success],
                                   res.q_goal[res.success], waypoints=3)
    assert ok.all() and spy["lanes"] >= n0 + 3 * int(res.success.sum())


def test_reachability_scheduler_goes_through_the_step(hammer, panda, spy):
    grid = PlacementGrid(region=(0.5, 0.5, 0.0, 0.0, 0.05), nx=1, ny=1, yaws=1)
    rep = compute_reachability(hammer, panda, placements=grid, samples=2, executor="serial")
    assert rep.reachable.any()
    assert spy["lanes"] == rep.stats["ik_iterations"] > 0  # every lane iteration is one step


def test_a_broken_step_breaks_every_ik(panda, grasps, hammer, broken):
    assert not ik.solve_ik(panda, grasps[0], max_restarts=2, time_budget=1e9).success
    assert not ik.solve_ik_batch(panda, grasps[:5]).success.any()
    assert not ik.solve_approach_batch(panda, grasps[:5]).success.any()
    grid = PlacementGrid(region=(0.5, 0.5, 0.0, 0.0, 0.05), nx=1, ny=1, yaws=1)
    rep = compute_reachability(hammer, panda, placements=grid, samples=2, executor="serial")
    assert not rep.reachable.any()


# ------------------------------------------------------------------ the step itself
def test_ik_step_one_lane_equals_a_batch_of_one(panda, grasps):
    chain = chain_of(panda)
    R_T, p_T = ik.poses_in_base(panda, grasps[:3])
    q = np.tile(panda.q_home, (3, 1))
    R, p, J = chain.fk(q, jacobian=True)
    args = (chain.q_min, chain.q_max, chain.full_turn)
    batch = ik.ik_step(R, p, J, q, R_T, p_T, np.full(3, np.inf), np.zeros(3, int), 0, *args)
    assert not batch.done.any() and batch.q.shape == q.shape  # every lane steps
    for i in range(3):
        one = ik.ik_step(R[i], p[i], J[i], q[i], R_T[i], p_T[i], np.inf, 0, 0, *args)
        assert one.converged == batch.converged[i] and one.done == batch.done[i]
        np.testing.assert_allclose(one.q, batch.q[i], atol=1e-12)
        assert one.cost == pytest.approx(batch.cost[i], rel=1e-12)


def test_ik_step_ends_an_attempt_on_stall_and_on_the_last_iteration(panda, grasps):
    chain = chain_of(panda)
    R_T, p_T = ik.poses_in_base(panda, grasps[:2])
    q = np.tile(panda.q_home, (2, 1))
    R, p, J = chain.fk(q, jacobian=True)
    s = ik.IKSettings()
    args = (chain.q_min, chain.q_max, chain.full_turn, s)
    # the cost did not go below STALL_FACTOR of the previous one: one more stalled step
    prev = np.zeros(2)
    st = ik.ik_step(R, p, J, q, R_T, p_T, prev, np.array([0, s.patience - 1]), 0, *args)
    assert st.stall.tolist() == [1, s.patience] and st.done.tolist() == [False, True]
    assert st.q.shape == (1, panda.nq)  # only the lane that goes on is stepped
    assert np.abs(st.q[0] - q[0]).max() > 0
    last = ik.ik_step(R, p, None, q, R_T, p_T, np.full(2, np.inf), np.zeros(2, int),
                      s.max_iter - 1, *args)
    assert last.done.all() and last.prev.tolist() == last.cost.tolist()


# ------------------------------------------------------------------ one seed order
def test_attempt_seeds_order():
    home = np.full(2, 9.0)
    lib = np.arange(20.0).reshape(10, 2)
    near = np.array([[3, 1, 4, 5], [3, 1, 4, 5], [3, 1, 4, 5]])
    first = np.array([[-1.0, -1.0], [-2.0, -2.0], lib[3]])
    has = np.array([True, False, True])
    start = np.array([0, 0, 1])  # lane 2's first seed is its nearest library configuration
    got = [ik.attempt_seeds(np.full(3, a), first, has, home, lib, near, start) for a in range(4)]
    # lane 0: seed, home, library 3, 1; lane 1: home, library 3, 1, 4; lane 2: lib 3, home, 1, 4
    np.testing.assert_array_equal([g[0] for g in got], [first[0], home, lib[3], lib[1]])
    np.testing.assert_array_equal([g[1] for g in got], [home, lib[3], lib[1], lib[4]])
    np.testing.assert_array_equal([g[2] for g in got], [lib[3], home, lib[1], lib[4]])


def test_within_reach_is_the_prefilter_of_the_approach_and_the_study(monkeypatch, panda,
                                                                     hammer, grasps):
    monkeypatch.setattr(KinematicChain, "within_reach",
                        lambda self, R, *ps: np.zeros(len(R), bool))
    res = ik.solve_approach_batch(panda, grasps[:4])
    assert (res.reason == "outside the robot's reach").all()
    grid = PlacementGrid(region=(0.5, 0.5, 0.0, 0.0, 0.05), nx=1, ny=1, yaws=1)
    rep = compute_reachability(hammer, panda, placements=grid, samples=2, executor="serial")
    assert rep.stats["prefiltered"] == rep.stats["candidates"] and not rep.reachable.any()


def test_poses_in_base_applies_the_robot_base(grasps):
    r = load_robot("panda").at_base([0.3, -0.2, 0.1, np.cos(0.4), 0.0, 0.0, np.sin(0.4)])
    R, p = ik.poses_in_base(r, grasps[:5])
    for i, g in enumerate(grasps[:5]):
        from graspplan.robot.robot import pose_to_se3

        M = r.world_to_base(pose_to_se3(g))
        np.testing.assert_allclose(R[i], M.rotation, atol=1e-12)
        np.testing.assert_allclose(p[i], M.translation, atol=1e-12)


# ------------------------------------------------------------------ one approach rule
def _study_verdicts(panda, poses, attempts, checker=None, waypoints=0):
    """The reachability scheduler's verdict of each pose, one query each, one placement."""
    chk = _solver._Checker(panda, attempts=attempts)
    n = len(poses)
    cands = [(np.arange(n), np.zeros(n, int), poses)]
    task = SimpleNamespace(waypoints=waypoints, sweep=1, pregrasp_offset=ik.PREGRASP_OFFSET)
    ok, _ = _solver._RowSolver(chk, cands, n, task, None if checker is None else [checker],
                               row_nx=1).run()
    return ok, chk


def _rule_verdicts(panda, poses, chk, attempts, checker=None, waypoints=0):
    """solve_approach_batch (the selector's rule) from the study's seeds, then the checks."""
    R, p = ik.poses_in_base(panda, poses)
    near, _ = chk.library.nearest(R, p - ik.PREGRASP_OFFSET * R[:, :, 2], 1)
    app = ik.solve_approach_batch(panda, poses, q0=chk.library.q[near[:, 0]],
                                  attempts=attempts, waypoints=waypoints)
    ok = app.success.copy()
    if checker is not None:
        for i in np.flatnonzero(ok):
            qs = [app.q_goal[i], app.q_pregrasp[i], *app.q_path[i]]
            ok[i] = all(checker.is_free(q) for q in qs)
    return ok


def _hard_poses(panda, grasps):
    """Reachable poses, the same pushed away from the base, and turned about the vertical."""
    rng = np.random.default_rng(5)
    from graspplan import quaternion as quat

    far = grasps.copy()
    far[:, :3] *= 1.0 + rng.uniform(0.0, 0.6, size=(len(grasps), 1))
    turned = quat.turn_about_axis(grasps, np.array([0.0, 0.0, 1.0]), np.array([2.5]))[:, 0]
    return np.vstack([grasps, far, turned])


def test_study_verdict_equals_the_approach_rule_ik_only(panda, grasps):
    poses = _hard_poses(panda, grasps)
    got, chk = _study_verdicts(panda, poses, attempts=2)
    want = _rule_verdicts(panda, poses, chk, attempts=2)
    assert 0 < want.sum() < len(poses)  # both verdicts occur
    np.testing.assert_array_equal(got, want)


def test_study_verdict_equals_the_approach_rule_with_a_table(panda, grasps):
    from graspplan.robot.collision import CollisionChecker
    from graspplan.scene import Scene

    poses = _hard_poses(panda, grasps)[::2]
    checker = CollisionChecker(panda, Scene(table=0.12))
    W = ik.approach_waypoints(ik.PREGRASP_OFFSET)
    got, chk = _study_verdicts(panda, poses, 2, checker, W)
    want = _rule_verdicts(panda, poses, chk, 2, checker, W)
    assert 0 < want.sum() < len(poses)
    np.testing.assert_array_equal(got, want)


def test_plain_check_follows_the_approach_rule(panda, grasps, monkeypatch):
    seen = []
    real = _solver.solve_approach_batch

    def rule(*a, **kw):
        seen.append(kw.get("waypoints"))
        return real(*a, **kw)

    monkeypatch.setattr(_solver, "solve_approach_batch", rule)
    x = grasps[0]
    assert _solver.plain_check(panda, x, [0, 0, 0, 1, 0, 0, 0], None, np.random.default_rng(0),
                               waypoints=4)
    assert seen == [4]


def test_selector_candidates_are_the_approach_rule(hammer, panda):
    from graspplan.selector import GraspSelector

    sel = GraspSelector(hammer, panda, table=0.0, refine=0)
    obj = np.array([0.5, 0.0, 0.015, 1.0, 0.0, 0.0, 0.0])
    res = sel.select(obj, clusters="handle", n_candidates=6, rng=np.random.default_rng(1),
                     clearance=0)
    assert res.candidates
    W = ik.approach_waypoints(sel.pregrasp_offset, sel.approach_step)
    g = np.array([c.grasp_pose for c in res.candidates])
    # a girdle's sweep angles are solved with 2 seeds (q_current = home, then home)
    app = ik.solve_approach_batch(panda, g, q0=panda.q_home, attempts=2, waypoints=W,
                                  settings=sel.ik)
    assert app.success.all()
    for i, c in enumerate(res.candidates):
        np.testing.assert_allclose(c.q_pregrasp, app.q_pregrasp[i], atol=1e-9)
        np.testing.assert_allclose(c.q_goal, app.q_goal[i], atol=1e-9)
        np.testing.assert_allclose(c.q_approach, app.q_path[i], atol=1e-9)


class _NoObstacles:
    """A collision checker of an empty world (every configuration is free)."""

    def is_free(self, q) -> bool:
        return True


def test_study_solves_the_approach_waypoints_as_solve_approach_path(panda, grasps, spy):
    """The same waypoint descents (seeded between the ends), counted lane by lane."""
    W = 4
    chk = _solver._Checker(panda, attempts=2)
    poses = grasps[_rule_verdicts(panda, grasps, chk, 2, None, W)]
    assert len(poses) >= 20
    R, p = ik.poses_in_base(panda, poses)
    near, _ = chk.library.nearest(R, p - ik.PREGRASP_OFFSET * R[:, :, 2], 1)
    app = ik.solve_approach_batch(panda, poses, q0=chk.library.q[near[:, 0]], attempts=2)
    spy["lanes"] = 0
    path_ok, _ = ik.solve_approach_path(panda, poses, app.q_pregrasp, app.q_goal, waypoints=W)
    path_lanes = spy["lanes"]
    assert path_ok.all() and path_lanes >= W * len(poses)
    n = len(poses)
    task = SimpleNamespace(waypoints=W, sweep=1, pregrasp_offset=ik.PREGRASP_OFFSET)
    study = _solver._RowSolver(chk, [(np.arange(n), np.zeros(n, int), poses)], n, task,
                               [_NoObstacles()], row_nx=1)
    ok, stats = study.run()
    assert ok.all()
    assert stats["ik_iterations_approach"] == path_lanes


def test_approach_with_waypoints_is_the_ends_then_solve_approach_path(panda, grasps):
    W = 5
    full = ik.solve_approach_batch(panda, grasps, waypoints=W)
    ends = ik.solve_approach_batch(panda, grasps)
    ok = ends.success
    path_ok, path = ik.solve_approach_path(panda, grasps[ok], ends.q_pregrasp[ok],
                                           ends.q_goal[ok], waypoints=W)
    want = ok.copy()
    want[ok] = path_ok
    np.testing.assert_array_equal(full.success, want)
    np.testing.assert_allclose(full.q_path[want], path[path_ok], atol=1e-12)
    np.testing.assert_allclose(full.q_goal[want], ends.q_goal[want], atol=1e-12)
