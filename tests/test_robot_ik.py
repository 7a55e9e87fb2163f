"""Inverse kinematics: reachable targets within 1 mm / 1°, limits respected, failures reported."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from graspplan import quaternion as quat
from graspplan.cli import main
from graspplan.errors import InputError
from graspplan.robot import available_robots, load_robot
from graspplan.robot.ik import (
    APPROACH_STEP,
    MAX_JOINT_STEP,
    IKResult,
    IKSettings,
    approach_waypoints,
    nearest_turn,
    pregrasp_pose,
    solve_approach_batch,
    solve_ik,
    solve_ik_batch,
)
from graspplan.robot.kinematics import KinematicChain, log3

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


def test_unreachable_target_stops_at_the_budget():
    """A spent budget (0 s: expired once the first step is taken) ends the search at once.

    No wall clock: with the budget ignored the 200 restarts would run (and say so).
    """
    r = load_robot("panda")
    target = np.array([2.0, 0.0, 0.5, 1.0, 0.0, 0.0, 0.0])  # 2 m away: beyond the arm
    res = solve_ik(r, target, rng=np.random.default_rng(0), time_budget=0.0, max_restarts=200)
    assert not res.success
    assert res.reason.startswith("no configuration") and "time budget 0 ms spent" in res.reason
    assert res.restarts == 0 and res.iterations == 1  # one step, then the deadline
    # (how long giving up takes on the wall clock: benchmarks/ik.py)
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


# ------------------------------------------------------------------------- independent FK
def _pin_fk(r, q):
    """The grasp frame in the world through Pinocchio directly (not through graspplan's FK)."""
    d = r.model.createData()
    pin.forwardKinematics(r.model, d, np.asarray(q, float))
    pin.updateFramePlacements(r.model, d)
    M = d.oMf[r.grasp_frame_id]
    B = pin.XYZQUATToSE3(np.concatenate([r.base[:3], r.base[4:], r.base[3:4]]))
    return B * M


def _errors(r, q, target):
    """Position [m] and rotation [rad] error of q against a wxyz target, via Pinocchio."""
    M = _pin_fk(r, q)
    T = pin.XYZQUATToSE3(np.concatenate([target[:3], target[4:], target[3:4]]))
    return (float(np.linalg.norm(M.translation - T.translation)),
            float(np.linalg.norm(pin.log3(M.rotation.T @ T.rotation))))


# ------------------------------------------------------------------------- batched kinematics
@pytest.mark.parametrize("name", available_robots())
def test_batched_kinematics_match_pinocchio(name):
    r = load_robot(name)
    chain = KinematicChain(r)
    qs = r.random_configuration(np.random.default_rng(3), 30)
    R, p, J = chain.fk(qs, jacobian=True)
    d = r.model.createData()
    for n, q in enumerate(qs):
        Jp = pin.computeFrameJacobian(r.model, d, q, r.grasp_frame_id, pin.LOCAL_WORLD_ALIGNED)
        M = d.oMf[r.grasp_frame_id]
        np.testing.assert_allclose(R[n], M.rotation, atol=1e-10)
        np.testing.assert_allclose(p[n], M.translation, atol=1e-10)
        np.testing.assert_allclose(J[n], Jp, atol=1e-10)


@pytest.mark.parametrize("name", available_robots())
def test_batched_joint_frames_are_pinocchios(name):
    r = load_robot(name)
    chain = KinematicChain(r)
    qs = r.random_configuration(np.random.default_rng(4), 20)
    W = chain.joint_frames(qs)
    assert W.shape == (len(chain.joints), len(qs), 4, 4)
    d = r.model.createData()
    for n, q in enumerate(qs):
        pin.forwardKinematics(r.model, d, q)
        for s, j in enumerate(chain.joints):
            np.testing.assert_allclose(W[s, n], d.oMi[int(j)].homogeneous, atol=1e-10)


@pytest.mark.parametrize("name", available_robots())
def test_batched_jacobian_matches_finite_differences(name):
    r = load_robot(name)
    chain = KinematicChain(r)
    h = 1e-6
    for q in r.random_configuration(np.random.default_rng(5), 10):
        _, _, J = chain.fk(q[None], jacobian=True)
        fd = np.zeros((6, r.nq))
        for i in range(r.nq):
            qp, qm = q.copy(), q.copy()
            qp[i] += h
            qm[i] -= h
            (Rp,), (pp,) = chain.fk(qp[None])
            (Rm,), (pm,) = chain.fk(qm[None])
            fd[:3, i] = (pp - pm) / (2 * h)
            fd[3:, i] = pin.log3(Rp @ Rm.T) / (2 * h)  # world-aligned angular velocity
        np.testing.assert_allclose(J[0], fd, atol=1e-6)


def test_log3_matches_pinocchio_also_near_pi():
    rng = np.random.default_rng(8)
    axis = rng.normal(size=(400, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    angle = np.concatenate([rng.uniform(0, np.pi, 200), np.pi - 10.0 ** rng.uniform(-8, -1, 200)])
    Rs = np.array([pin.exp3(a * t) for a, t in zip(axis, angle)])
    w, th = log3(Rs)
    ref = np.array([pin.log3(R) for R in Rs])
    np.testing.assert_allclose(w, ref, atol=1e-7)
    np.testing.assert_allclose(th, np.linalg.norm(ref, axis=1), atol=1e-7)


# ------------------------------------------------------------------------- one IK core
@pytest.mark.parametrize("name", available_robots())
def test_batched_and_scalar_ik_agree(name):
    """Same targets and seeds, one attempt each: the same verdicts and the same solutions."""
    r = load_robot(name).at_base([0.1, -0.2, 0.3, 0.9659258, 0.0, 0.0, 0.2588190])  # both
    rng = np.random.default_rng(21)
    targets = np.array([r.fk(q) for q in r.random_configuration(rng, 60)])
    seeds = r.random_configuration(rng, 60)
    batch = solve_ik_batch(r, targets, q0=seeds, attempts=1)
    scalar = [solve_ik(r, t, q0=s0, max_restarts=0, time_budget=1e9)
              for t, s0 in zip(targets, seeds)]
    ok = np.array([x.success for x in scalar])
    np.testing.assert_array_equal(batch.success, ok)
    assert 0.2 < ok.mean() < 1.0  # some of each: the comparison means something
    s = IKSettings()
    for i in np.flatnonzero(ok):
        for q in (batch.q[i], scalar[i].q):
            dp, dr = _errors(r, q, targets[i])
            assert dp <= s.pos_tol and dr <= s.rot_tol
        np.testing.assert_allclose(batch.q[i], scalar[i].q, atol=1e-6)
        assert batch.iterations[i] == scalar[i].iterations
    np.testing.assert_allclose(batch.position_error[ok],
                               [scalar[i].position_error for i in np.flatnonzero(ok)], atol=1e-9)


def test_batched_ik_with_attempts_solves_reachable_targets():
    r = load_robot("panda")
    rng = np.random.default_rng(22)
    targets = np.array([r.fk(q) for q in r.random_configuration(rng, 200)])
    res = solve_ik_batch(r, targets)  # home, then the seed library
    assert res.success.mean() >= 0.97
    assert np.all((res.q >= r.q_min) & (res.q <= r.q_max))
    for i in np.flatnonzero(res.success)[:40]:
        dp, dr = _errors(r, res.q[i], targets[i])
        assert dp == pytest.approx(res.position_error[i], abs=1e-9) and dp <= 1e-3
        assert dr <= np.deg2rad(1.0)
    far = solve_ik_batch(r, [[2.0, 0, 0.5, 1, 0, 0, 0]])
    assert not far.success[0] and far.position_error[0] > 0.5


def test_settings_are_the_constants_and_overrides_apply():
    s = IKSettings()
    assert (s.max_iter, s.pos_tol, s.patience, s.max_joint_step, s.pregrasp_offset) == (
        25, 1e-3, 3, MAX_JOINT_STEP, 0.10)
    with pytest.raises(InputError, match="max_iter"):
        IKSettings(max_iter=0)
    with pytest.raises(InputError, match="pos_tol"):
        IKSettings(pos_tol=-1.0)
    r = load_robot("panda")
    target = r.fk(r.random_configuration(np.random.default_rng(2)))
    one = solve_ik(r, target, max_iter=1, max_restarts=3, time_budget=1e9)
    assert one.iterations == 0 and not one.success  # one evaluation per attempt, no step
    loose = solve_ik(r, target, settings=IKSettings(pos_tol=0.5, rot_tol=3.2), max_restarts=0)
    assert loose.success and loose.iterations == 0  # home is within 0.5 m / 3.2 rad


# ------------------------------------------------------------------------- full-turn joints
def test_xarm7_solution_is_nearest_the_seed():
    """Issue 12 item 5: from home (q1 = 0) the xArm7 gave q1 = -6.19 for this target."""
    r = load_robot("xarm7")
    target = [0.4, 0.1, 0.2, 0.0, 1.0, 0.0, 0.0]
    res = solve_ik(r, target)
    assert res.success
    assert np.all(np.abs(res.q - r.q_home) <= np.pi + 1e-9), res.q
    b = solve_ik_batch(r, np.array([target]))
    assert b.success[0] and np.all(np.abs(b.q[0] - r.q_home) <= np.pi + 1e-9), b.q


def test_xarm7_cli_ik_stays_near_home(capsys):
    import json

    rc = main(["ik", "--robot", "xarm7", "--target", "0.4 0.1 0.2 0 1 0 0", "--json"])
    assert rc == 0
    q = np.array(json.loads(capsys.readouterr().out)["q"])
    assert abs(q[0]) <= np.pi


@pytest.mark.parametrize("batched", [False, True])
def test_full_turn_joints_stay_within_half_a_turn_of_the_seed(batched):
    r = load_robot("xarm7")
    full = (r.q_max - r.q_min) >= 2 * np.pi
    assert full.sum() == 4  # joints 1, 3, 5, 7 (±2π)
    rng = np.random.default_rng(31)
    n = 40
    targets = np.array([r.fk(q) for q in r.random_configuration(rng, n)])
    seeds = r.random_configuration(rng, n)
    # seeds at least π inside the limits, so an equivalent within π is always inside them
    seeds[:, full] = rng.uniform(r.q_min[full] + np.pi, r.q_max[full] - np.pi, (n, full.sum()))
    if batched:
        res = solve_ik_batch(r, targets, q0=seeds)
        ok, qs = res.success, res.q
    else:
        out = [solve_ik(r, t, q0=s0, rng=np.random.default_rng(i), time_budget=1e9,
                        max_restarts=50) for i, (t, s0) in enumerate(zip(targets, seeds))]
        ok, qs = np.array([o.success for o in out]), np.array([o.q for o in out])
    assert ok.mean() >= 0.9
    assert np.all(np.abs(qs - seeds)[:, full] <= np.pi + 1e-9)
    assert np.all((qs >= r.q_min) & (qs <= r.q_max))


def test_nearest_turn_keeps_the_pose_and_the_limits():
    r = load_robot("xarm7")
    full = (r.q_max - r.q_min) >= 2 * np.pi
    rng = np.random.default_rng(4)
    q = r.random_configuration(rng, 50)
    ref = r.random_configuration(rng, 50)
    out = nearest_turn(q, ref, r.q_min, r.q_max, full)
    assert np.all((out >= r.q_min - 1e-12) & (out <= r.q_max + 1e-12))
    k = (out - q) / (2 * np.pi)
    np.testing.assert_allclose(k, np.round(k), atol=1e-12)  # whole turns only
    np.testing.assert_array_equal(out[:, ~full], q[:, ~full])
    for a, b in zip(q[:5], out[:5]):
        np.testing.assert_allclose(r.fk(a), r.fk(b), atol=1e-9)


# ------------------------------------------------------------------------- approach batch
def test_pregrasp_pose_arrays_and_se3_agree():
    rng = np.random.default_rng(6)
    poses = np.concatenate([rng.normal(size=(5, 3)), quat.random_uniform(rng, 5)], axis=1)
    pre = pregrasp_pose(poses, 0.1)
    for p, q in zip(poses, pre):
        M = pin.XYZQUATToSE3(np.concatenate([p[:3], p[4:], p[3:4]]))
        Mp = pregrasp_pose(M, 0.1)
        np.testing.assert_allclose(q[:3], Mp.translation, atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(q[:3] - p[:3]), 0.1)
    with pytest.raises(InputError, match="offset"):
        pregrasp_pose(poses, -0.1)


def test_approach_waypoints_lie_on_the_straight_line_5_mm_apart():
    r = load_robot("panda")
    rng = np.random.default_rng(9)
    qs = r.random_configuration(rng, 60)
    grasps = np.array([r.fk(q) for q in qs])
    W = approach_waypoints(0.10)
    assert W == 19 and 0.10 / (W + 1) <= APPROACH_STEP
    res = solve_approach_batch(r, grasps, waypoints=W)
    assert res.q_path.shape == (60, W, r.nq) and res.reason.shape == (60,)
    assert res.success.sum() >= 30, dict(zip(*np.unique(res.reason, return_counts=True)))
    s = IKSettings()
    for i in np.flatnonzero(res.success):
        g = grasps[i]
        pre = pregrasp_pose(g, 0.10)
        chain = np.vstack([res.q_pregrasp[i], res.q_path[i], res.q_goal[i]])  # (W + 2, nq)
        pts = np.array([_pin_fk(r, q).translation for q in chain])
        # on the line from the pre-grasp to the grasp point, within the IK tolerance
        u = (g[:3] - pre[:3]) / 0.10
        rel = pts - pre[:3]
        off_line = np.linalg.norm(rel - np.outer(rel @ u, u), axis=1)
        assert off_line.max() <= s.pos_tol + 1e-9
        assert np.all(np.diff(rel @ u) > 0)  # in order, towards the grasp
        assert np.linalg.norm(np.diff(pts, axis=0), axis=1).max() <= APPROACH_STEP + 2 * s.pos_tol
        assert _errors(r, res.q_goal[i], g)[0] <= s.pos_tol
        assert _errors(r, res.q_pregrasp[i], pre)[1] <= s.rot_tol
        assert np.abs(np.diff(chain, axis=0)).max() <= s.max_joint_step
        assert np.abs(res.q_goal[i] - res.q_pregrasp[i]).max() <= s.max_joint_step
    bad = ~res.success
    assert np.all(np.isnan(res.q_goal[bad])) and np.all(res.reason[res.success] == "ok")
    assert all(r_ != "ok" for r_ in res.reason[bad])


def test_approach_batch_without_waypoints_and_out_of_reach():
    r = load_robot("panda")
    g = r.fk(r.q_home)
    res = solve_approach_batch(r, np.array([g, [2.0, 0, 0.5, 1, 0, 0, 0]]), pregrasp_offset=0.05)
    assert res.q_path is None
    assert res.success.tolist() == [True, False]
    assert res.reason[1] == "outside the robot's reach"
    assert _errors(r, res.q_pregrasp[0], pregrasp_pose(g, 0.05))[0] <= 1e-3
