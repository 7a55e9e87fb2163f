"""The QP resolved-rate controller: optimality, limits, singular poses, convergence."""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin
import pytest

from graspplan.errors import InputError
from graspplan.robot import load_robot
from graspplan.robot.collision import CollisionChecker
from graspplan.robot.controller import (
    STATUS_SOLVED,
    ControllerSettings,
    ControlStep,
    QPController,
    status_name,
)
from graspplan.robot.limits import (
    AccelerationLimit,
    CollisionAvoidanceLimit,
    ConfigurationLimit,
    Constraint,
    ConvexPairDistances,
    Limit,
    VelocityLimit,
)
from graspplan.robot.tasks import FrameTask, PostureTask
from graspplan.robot.trajectory import plan_segment
from graspplan.scene import Scene

DT = 0.002


def _error(robot, q, T_ref):
    """The SE(3) error log6(M(q)⁻¹ T_ref) from a fresh FK (not the controller's code)."""
    return pin.log6(robot.fk_se3(q).actInv(T_ref)).vector


def _moved(T, v_ref, h):
    """The reference moved for ``h`` seconds at the base-axes twist ``v_ref`` (origin velocity)."""
    return pin.SE3(pin.exp3(v_ref[3:] * h) @ T.rotation, T.translation + v_ref[:3] * h)


def _error_jacobian_fd(robot, q, T_ref, h=1e-6):
    """∂e/∂q by central finite differences, shape (6, nv)."""
    J = np.empty((6, robot.nv))
    for i in range(robot.nv):
        dq = np.zeros(robot.nq)
        dq[i] = h
        J[:, i] = (_error(robot, q + dq, T_ref) - _error(robot, q - dq, T_ref)) / (2 * h)
    return J


def _problem(robot, settings, q, T_ref, v_ref):
    """P, c, lo, hi built independently: the error Jacobian and the feed-forward (the rate of
    the error as the reference moves) by finite differences of the error."""
    s = settings
    e = _error(robot, q, T_ref)
    J = -_error_jacobian_fd(robot, q, T_ref)  # J_e with ∂e/∂q = −J_e
    h = 1e-6
    e_dot = (_error(robot, q, _moved(T_ref, v_ref, h))
             - _error(robot, q, _moved(T_ref, v_ref, -h))) / (2 * h)
    v_des = e_dot + s.gain * e
    W = np.diag([s.position_weight] * 3 + [s.orientation_weight] * 3)
    P = J.T @ W @ J + (s.damping + s.posture_weight) * np.eye(robot.nv)
    c = -J.T @ W @ v_des - s.posture_weight * s.posture_gain * (robot.q_home - q)
    lo = np.maximum(-robot.v_max, (robot.q_min - q) / DT)
    hi = np.minimum(robot.v_max, (robot.q_max - q) / DT)
    return P, c, lo, hi


def _check_kkt(P, c, lo, hi, x, tol):
    g = P @ x + c
    scale = max(1.0, np.abs(c).max())
    at_lo = x <= lo + 1e-4  # OSQP stops within its tolerance of an active bound
    at_hi = x >= hi - 1e-4
    free = ~(at_lo | at_hi)
    assert np.all(np.abs(g[free]) <= tol * scale), g[free]
    assert np.all(g[at_lo] >= -tol * scale)
    assert np.all(g[at_hi] <= tol * scale)


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_error_jacobian_matches_finite_differences(name):
    """Issue 12 item 11: FrameTask's J_e against finite differences of the error itself."""
    r = load_robot(name)
    task = FrameTask(r.grasp_frame_id)
    data = r.model.createData()
    rng = np.random.default_rng(3)
    for _ in range(10):
        q = r.random_configuration(rng)
        T_ref = r.fk_se3(r.clip(q + rng.normal(size=r.nq) * 0.5))
        task.set_target(T_ref)
        pin.computeJointJacobians(r.model, data, q)
        J_e = task.compute_jacobian(r.model, data)
        assert np.allclose(task.compute_error(r.model, data), _error(r, q, T_ref), atol=1e-12)
        np.testing.assert_allclose(-J_e, _error_jacobian_fd(r, q, T_ref), atol=1e-6)


def test_feedforward_is_the_rate_of_the_error():
    """The feed-forward (full adjoint) equals de/dt of a moving reference, by finite
    differences, also far from the reference (where the rotation-only form is wrong)."""
    r = load_robot("panda")
    task = FrameTask(r.grasp_frame_id)
    data = r.model.createData()
    rng = np.random.default_rng(4)
    worst_rot_only = 0.0
    for _ in range(10):
        q = r.random_configuration(rng)
        T_ref = r.fk_se3(r.random_configuration(rng))
        v_ref = rng.normal(size=6)
        pin.computeJointJacobians(r.model, data, q)
        M = pin.updateFramePlacement(r.model, data, r.grasp_frame_id)
        X = M.actInv(T_ref)
        task.set_target(T_ref, v_ref)
        A, b = np.empty((6, r.nv)), np.empty(6)
        task.gain = 0.0  # b is the feed-forward alone
        task.write_rows(r.model, data, q, A, b)
        h = 1e-6
        e_dot = (_error(r, q, _moved(T_ref, v_ref, h))
                 - _error(r, q, _moved(T_ref, v_ref, -h))) / (2 * h)
        np.testing.assert_allclose(b, e_dot, atol=1e-5)
        R = M.rotation.T  # the former rotation-only feed-forward
        ff = pin.Jlog6(X.inverse()) @ np.concatenate([R @ v_ref[:3], R @ v_ref[3:]])
        worst_rot_only = max(worst_rot_only, float(np.abs(ff - e_dot).max()))
    assert worst_rot_only > 1e-2  # the test can tell the two apart


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_step_solves_the_qp_and_respects_the_box(name):
    r = load_robot(name)
    s = ControllerSettings(orientation_weight=0.5)  # a non-uniform W exercises the weights
    ctl = QPController(r, DT, settings=s)
    rng = np.random.default_rng(0)
    for _ in range(30):
        q = r.random_configuration(rng)
        T_ref = r.fk_se3(r.random_configuration(rng))
        v_ref = rng.normal(size=6) * 0.2
        st = ctl.step(q, T_ref, v_ref)
        assert isinstance(st, ControlStep)
        P, c, lo, hi = _problem(r, s, q, T_ref, v_ref)
        assert np.all(st.qdot >= lo) and np.all(st.qdot <= hi)
        # the ADMM solution is optimal to OSQP's tolerance (relative to the data scale)
        _check_kkt(P, c, lo, hi, st.qdot, tol=1e-3)
        assert st.tick_time > 0 and st.iterations > 0


def test_position_limits_hold_after_integration():
    r = load_robot("panda")
    ctl = QPController(r, DT)
    q = r.q_min + 1e-4  # start next to the lower limits
    T_far = r.fk_se3(r.q_max - 0.1)
    for _ in range(50):
        st = ctl.step(q, T_far)
        q = q + st.qdot * DT
        assert np.all(q >= r.q_min - 1e-12) and np.all(q <= r.q_max + 1e-12)
        assert np.all(np.abs(st.qdot) <= r.v_max + 1e-12)


def test_singular_pose_stays_finite():
    r = load_robot("ur5")
    ctl = QPController(r, DT)
    q = np.zeros(r.nq)  # outstretched: the Jacobian loses rank
    assert np.linalg.matrix_rank(r.jacobian(q), tol=1e-6) < 6
    T = pin.SE3(np.eye(3), r.fk_se3(q).translation + np.array([0.5, 0.0, 0.0]))  # further out
    for _ in range(100):
        st = ctl.step(q, T)
        assert np.all(np.isfinite(st.qdot))
        q = q + st.qdot * DT
    assert np.all(np.isfinite(q))


@pytest.mark.parametrize("name", ["panda", "ur5", "xarm7"])
def test_regulation_converges_on_nearby_targets(name):
    r = load_robot(name)
    ctl = QPController(r, DT, settings=ControllerSettings(gain=100.0))
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = r.random_configuration(rng)
        q_goal = r.clip(q + rng.normal(size=r.nq) * 0.1)
        T = r.fk_se3(q_goal)
        for _ in range(2000):
            st = ctl.step(q, T, q_posture=q_goal)
            if st.position_error < 1e-4 and st.orientation_error < 1e-3:
                break
            q = r.clip(q + st.qdot * DT)
        assert st.position_error < 1e-4 and st.orientation_error < 1e-3


def test_joint_reference_tracking_arguments():
    r = load_robot("panda")
    ctl = QPController(r, DT)
    q = r.q_home.copy()
    st = ctl.step(q, r.fk_se3(q), np.zeros(6), q, np.full(r.nv, 0.1), 1.0, 50.0)
    # pose already on target: the joint feed-forward drives the motion
    assert np.all(np.isfinite(st.qdot)) and np.abs(st.qdot).max() > 0


def test_bad_settings():
    r = load_robot("panda")
    with pytest.raises(InputError):
        QPController(r, 0.0)
    with pytest.raises(InputError):
        ControllerSettings(gain=-1.0)
    with pytest.raises(InputError):
        ControllerSettings(damping=0.0, posture_weight=0.0)


# ---------------------------------------------------------------- limits, status, workspace
def _box_scene(r, rotation=(1.0, 0.0, 0.0, 0.0)):
    """A table and a box beside the hand at home: the scene's checker and the same bodies for
    the independent check."""
    pose = [0.35, 0.2, 0.55, *rotation]
    scene = Scene.from_dict({"table": 0.0, "box": [
        {"name": "box", "size": [0.2, 0.04, 0.3], "pose": pose}]})
    R = pin.Quaternion(rotation[0], *rotation[1:]).matrix()
    bodies = [("box", coal.Box(0.2, 0.04, 0.3), pin.SE3(R, np.array(pose[:3]))),
              ("table", coal.Box(2.0, 2.0, 0.1), pin.SE3(np.eye(3), np.array([0, 0, -0.05])))]
    return CollisionChecker(r, scene), bodies


def _damped(r, checker):
    """The default collision limit over ``checker`` and a controller with it and the box."""
    lim = CollisionAvoidanceLimit(r, ConvexPairDistances(checker))
    return lim, QPController(r, DT, limits=(ConfigurationLimit(r.q_min, r.q_max),
                                            VelocityLimit(r.v_max), lim))


def test_collision_limit_keeps_its_clearance_through_a_box(mesh_clearance):
    """A reference drawn straight through a box: the hand stops short of it, >= 1 cm away
    (measured with coal on the meshes), after moving as far as the box allows."""
    r = load_robot("panda")
    checker, obstacles = _box_scene(r)
    ref_check = mesh_clearance(r, obstacles)
    lim, ctl = _damped(r, checker)
    A = r.fk_se3(r.q_home)
    B = pin.SE3(A.rotation, A.translation + np.array([0.0, 0.4, 0.0]))  # through the box
    seg = plan_segment(A, B, r.cartesian_limits)
    straight = [seg.sample(t).pose.translation for t in np.linspace(0, seg.duration, 50)]
    hand = r.fk_se3(r.q_home)
    assert any(abs(p[1] - 0.2) < 0.02 and abs(p[0] - 0.35) < 0.1 for p in straight)
    q = r.q_home.copy()
    clearance = []
    for k in range(int((seg.duration + 0.5) / DT)):
        ref = seg.sample(k * DT)
        st = ctl.step(q, ref.pose, ref.twist)
        q = q + st.qdot * DT
        if k % 10 == 0:
            clearance.append(ref_check.distance(q))
    clearance.append(ref_check.distance(q))
    assert min(clearance) >= 0.01
    moved = r.fk_se3(q).translation - hand.translation
    assert moved[1] > 0.03  # it did move towards the box
    assert ref_check.distance(q) < 0.03  # and stopped near it, not far away


def test_collision_rows_are_the_distance_rate():
    """G q̇ = −ḋ: each row against the finite-difference rate of the pair's distance (a box in
    a generic orientation, so that no nearest features are parallel faces, where the distance
    has no derivative)."""
    r = load_robot("panda")
    quat = pin.Quaternion(pin.exp3(np.array([0.3, 0.2, 0.5])))
    checker, _ = _box_scene(r, (quat.w, quat.x, quat.y, quat.z))
    prov = ConvexPairDistances(checker)

    class ListOnly:  # the list path (PairDistance, world frame), as with the checker itself
        def distances(self, q, *, detection):
            return prov.distances(q, detection=detection)

    lim = CollisionAvoidanceLimit(r, ListOnly(), detection=0.2, max_pairs=4)
    data = r.model.createData()
    q = r.q_home + np.random.default_rng(5).normal(size=r.nq) * 0.05
    pin.computeJointJacobians(r.model, data, q)
    con = lim.compute_qp_inequalities(r.model, data, q, DT)
    pairs = lim.last_pairs
    assert 0 < len(pairs) <= 4 and con.G.shape == (4, r.nv)
    assert np.all(np.isinf(con.h[len(pairs):]))
    assert lim.min_distance == pytest.approx(min(p.distance for p in pairs))
    # the array fast path (ConvexPairDistances.distance_arrays) gives the same rows
    fast = CollisionAvoidanceLimit(r, prov, detection=0.2, max_pairs=4)
    con_fast = fast.compute_qp_inequalities(r.model, data, q, DT)

    def by_h(c):
        o = np.argsort(c.h)
        return c.G[o], c.h[o]

    for a, b in zip(by_h(con), by_h(con_fast)):
        np.testing.assert_allclose(a, b, atol=1e-12)
    rng = np.random.default_rng(0)
    for _ in range(3):
        v = rng.normal(size=r.nv)
        h = 1e-5

        def dist(qq, key):
            return next(p.distance for p in prov.distances(qq, detection=0.3)
                        if (p.robot_link, p.other) == key)

        for i, p in enumerate(pairs):
            key = (p.robot_link, p.other)
            d_dot = (dist(q + h * v, key) - dist(q - h * v, key)) / (2 * h)
            assert con.G[i] @ v == pytest.approx(-d_dot, abs=1e-4)


def test_osqp_status_is_reported():
    r = load_robot("panda")
    ctl = QPController(r, DT, settings=ControllerSettings(max_iter=1))
    T = r.fk_se3(r.clip(r.q_home + 0.3))
    st = ctl.step(r.q_home, T)
    assert st.status == 7 and not st.solved  # maximum iterations reached
    assert status_name(st.status) == "max iter reached"
    assert np.all(np.isfinite(st.qdot))  # its iterate, projected onto the box
    ok = QPController(r, DT).step(r.q_home, T)
    assert ok.status == STATUS_SOLVED and ok.solved


class _Contradiction(Limit):
    """A limit no velocity meets (q̇₀ <= -1 and -q̇₀ <= -1): OSQP reports infeasibility."""

    dim = 2

    def compute_qp_inequalities(self, model, data, q, dt, qd_prev=None):
        G = np.zeros((2, model.nv))
        G[0, 0], G[1, 0] = 1.0, -1.0
        return Constraint(G, np.array([-1.0, -1.0]))


def test_infeasible_problem_stops_the_robot():
    r = load_robot("panda")
    ctl = QPController(r, DT, limits=(ConfigurationLimit(r.q_min, r.q_max),
                                      VelocityLimit(r.v_max), _Contradiction()))
    st = ctl.step(r.q_home, r.fk_se3(r.clip(r.q_home + 0.3)))
    assert st.status == 3 and not st.solved  # primal infeasible
    assert "infeasible" in status_name(st.status)
    assert np.all(st.qdot == 0.0)


def test_acceleration_limit_bounds_the_change_of_velocity():
    r = load_robot("panda")
    ctl = QPController(r, DT, limits=(ConfigurationLimit(r.q_min, r.q_max),
                                      VelocityLimit(r.v_max), AccelerationLimit(r.a_max)))
    q, prev = r.q_home.copy(), np.zeros(r.nv)
    T = r.fk_se3(r.clip(r.q_home + 0.5))
    for _ in range(100):
        st = ctl.step(q, T)
        assert np.all(np.abs(st.qdot - prev) <= r.a_max * DT + 1e-9)
        prev = st.qdot
        q = q + st.qdot * DT
    assert np.abs(prev).max() > 0.1  # it accelerated


def test_controller_owns_its_pinocchio_data():
    r = load_robot("panda")
    ctl = QPController(r, DT)
    assert ctl.data is not r.data
    pin.forwardKinematics(r.model, r.data, r.q_home)
    before = r.data.oMi[7].homogeneous.copy()
    ctl.step(r.clip(r.q_home + 0.4), r.fk_se3(r.q_home))  # fk_se3 uses r.data too
    pin.forwardKinematics(r.model, r.data, r.q_home)
    ctl.step(r.clip(r.q_home - 0.4), r.fk_se3(r.q_home))
    assert np.allclose(r.data.oMi[7].homogeneous, before)


def test_tasks_objectives_match_the_controller_problem():
    """The tasks' Objective(H, c) summed (plus damping) is the problem the controller solves."""
    r = load_robot("panda")
    s = ControllerSettings(orientation_weight=0.5)
    ctl = QPController(r, DT, settings=s)
    q = r.clip(r.q_home + 0.2)
    T = r.fk_se3(r.q_home)
    st = ctl.step(q, T)
    data = r.model.createData()
    pin.computeJointJacobians(r.model, data, q)
    ft = FrameTask(r.grasp_frame_id, s.position_weight, s.orientation_weight, s.gain)
    ft.set_target(T)
    pt = PostureTask(r.q_home, s.posture_weight, s.posture_gain)
    o1, o2 = ft.compute_qp_objective(r.model, data, q), pt.compute_qp_objective(r.model, data, q)
    H = o1.H + o2.H + s.damping * np.eye(r.nv)
    c = o1.c + o2.c
    P, c_ref, lo, hi = _problem(r, s, q, T, np.zeros(6))
    np.testing.assert_allclose(H, P, atol=1e-6)
    np.testing.assert_allclose(c, c_ref, atol=1e-6)
    _check_kkt(H, c, lo, hi, st.qdot, tol=1e-3)
    box = ConfigurationLimit(r.q_min, r.q_max).compute_qp_inequalities(r.model, data, q, DT)
    assert np.all(box.G @ st.qdot <= box.h + 1e-9)


def test_reach_reports_unsolved_ticks():
    from graspplan.robot import reach

    r = load_robot("panda")
    target = r.fk(r.clip(r.q_home + 0.2))
    ok = reach(r, target, ik_check=False, settle_time=0.5)
    assert ok.unsolved_ticks == 0 and ok.last_unsolved_status is None
    bad = reach(r, target, ik_check=False, settle_time=0.5,
                settings=ControllerSettings(max_iter=1))
    assert bad.unsolved_ticks > 0
    assert bad.last_unsolved_status in ("max iter reached", "solved inaccurate")
    assert bad.to_dict()["unsolved_ticks"] == bad.unsolved_ticks
    if not bad.converged:
        assert "not solved by OSQP" in bad.reason


def test_convex_distances_cover_the_checker_pairs():
    """Along a motion (bounds reused between full passes), every pair the scene's checker finds
    within the detection distance on the meshes is found on the hulls, never farther."""
    r = load_robot("panda")
    checker, _ = _box_scene(r)
    fast = ConvexPairDistances(checker)
    q = r.q_home.copy()
    step = np.array([0.004, 0.002, -0.003, 0.003, 0.0, 0.002, 0.0])
    seen = 0
    for _ in range(120):
        q = r.clip(q + step)
        hull: dict = {}  # nearest per named pair (a link may have several geometries)
        for p in fast.distances(q, detection=0.1):
            key = (p.robot_link, p.other)
            hull[key] = min(hull.get(key, np.inf), p.distance)
        for p in checker.distances(q, detection=0.1):
            assert (p.robot_link, p.other) in hull
            assert hull[(p.robot_link, p.other)] <= p.distance + 1e-6  # a hull contains its mesh
            seen += 1
    assert seen > 100


# ------------------------------------------- the collision limit's fast path and its bounds
def _block_scene(r, dy=0.15):
    """The benchmark's scene: a table, a hammer-sized box and a block ``dy`` beside the hand."""
    p = r.fk_se3(r.q_home).translation
    scene = Scene.from_dict({"table": 0.0, "box": [
        {"name": "block", "size": [0.2, 0.04, 0.2],
         "pose": [p[0] + 0.04, p[1] + dy, p[2] - 0.06, 1, 0, 0, 0]},
        {"name": "hammer", "size": [0.25, 0.03, 0.03],
         "pose": [p[0], p[1] - 0.1, 0.015, 1, 0, 0, 0]}]})
    bodies = [("block", coal.Box(0.2, 0.04, 0.2),
               pin.SE3(np.eye(3), np.array([p[0] + 0.04, p[1] + dy, p[2] - 0.06]))),
              ("table", coal.Box(2.0, 2.0, 0.1), pin.SE3(np.eye(3), np.array([0, 0, -0.05])))]
    return CollisionChecker(r, scene), bodies


def test_collision_limit_holds_while_sliding_along_a_face(mesh_clearance):
    """The reference goes on through the block for 2 s after the hand meets it: the finger
    slides along the face. A damper that only forbids getting closer drifted inwards here (a
    single witness point per pair misses the edge that closes in), 2.3 mm in 0.8 s; with the
    push-back the clearance (coal on the meshes, independently) stays >= 1 cm throughout."""
    r = load_robot("panda")
    checker, bodies = _block_scene(r)
    ref_check = mesh_clearance(r, bodies)
    lim, ctl = _damped(r, checker)
    A = r.fk_se3(r.q_home)
    seg = plan_segment(A, pin.SE3(A.rotation, A.translation + np.array([0.0, 0.4, 0.0])),
                       r.cartesian_limits)
    q = r.q_home.copy()
    clearance, hull = [], []
    for k in range(int((seg.duration + 2.0) / DT)):
        ref = seg.sample(k * DT)
        st = ctl.step(q, ref.pose, ref.twist)
        assert st.solved
        q = q + st.qdot * DT
        hull.append(st.min_distance)
        if k % 25 == 0:
            clearance.append(ref_check.distance(q))
    assert min(clearance) >= 0.01
    assert min(hull) >= lim.d_min - 5e-4  # the hulls themselves held d_min
    assert ref_check.distance(q) < 0.02  # it pressed on to the block, not stopped far away


def test_written_rows_are_the_limit_rows_at_unit_norm():
    """The controller's in-place rows (write_qp_rows) are compute_qp_inequalities' rows, each
    scaled to unit norm with its bound; the rest inactive."""
    r = load_robot("panda")
    checker, _ = _block_scene(r, dy=0.06)
    q = r.q_home.copy()
    fast = ConvexPairDistances(checker)
    pairs = fast.distance_arrays(q, detection=0.2, max_pairs=8)

    class Frozen:  # the same pairs on both calls (GJK's witness points of parallel faces, or
        # in penetration, may differ between calls from its warm start)
        def distance_arrays(self, q, *, detection, max_pairs=None):
            return pairs

    lim = CollisionAvoidanceLimit(r, Frozen(), detection=0.2)
    data = r.model.createData()
    pin.computeJointJacobians(r.model, data, q)
    con = lim.compute_qp_inequalities(r.model, data, q, DT)
    Gt, h = np.full((r.nv, lim.dim), 7.0), np.full(lim.dim, 7.0)
    lim.write_qp_rows(r.model, data, q, DT, Gt, h)
    m = int(np.isfinite(con.h).sum())
    assert m >= 2
    norm = np.linalg.norm(con.G[:m], axis=1)
    moving = norm > 0
    expect = [(g / nm, hh / nm) for g, hh, nm in zip(con.G[:m][moving], con.h[:m][moving],
                                                    norm[moving])]
    written = [(Gt[:, i], h[i]) for i in range(m) if np.any(Gt[:, i] != 0)]
    assert len(written) == len(expect)  # (the pairs come in another order on a 2nd call)
    for g, hh in written:
        assert any(np.allclose(g, ge, atol=1e-12) and np.isclose(hh, he, rtol=1e-12)
                   for ge, he in expect)
    # a row the robot cannot move (link0 to the hammer): zero, its bound finite and within
    # OSQP's ±1e30 (and satisfied, as its h > 0 here)
    zero = [i for i in range(m) if not np.any(Gt[:, i] != 0)]
    assert len(zero) == int((~moving).sum()) and all(0 < h[i] < 1e30 for i in zero)
    # a second call with fewer pairs clears the rows it no longer writes
    few = pairs._replace(**{f: getattr(pairs, f)[:2] for f in pairs._fields})
    pairs = few
    lim.write_qp_rows(r.model, data, q, DT, Gt, h)
    assert np.all(Gt[:, 2:] == 0) and np.all(h[2:] == 1e30) and np.all(h[:2] < 1e30)
    assert np.all(Gt[:, m:] == 0) and np.all(h[m:] >= 1e30)


def test_push_back_that_cannot_be_met_is_relaxed_to_no_closer():
    """A pair inside d_min whose push-back speed the velocity box cannot give: the first
    problem is infeasible, the controller solves it again with 'no closer' and moves on."""
    r = load_robot("panda")
    checker, _ = _block_scene(r, dy=0.06)
    fast = ConvexPairDistances(checker)
    d0 = min(p.distance for p in fast.distances(r.q_home, detection=0.2))
    lim = CollisionAvoidanceLimit(r, fast, d_min=max(d0, 0.0) + 0.02, detection=0.2, restore=1e3)
    slow = r.v_max * 1e-3  # so slow that no push-back of 1e3 m/s is possible
    ctl = QPController(r, DT, limits=(ConfigurationLimit(r.q_min, r.q_max),
                                      VelocityLimit(slow), lim))
    A = r.fk_se3(r.q_home)
    T = pin.SE3(A.rotation, A.translation + [0.0, 0.1, 0.0])

    class Stiff(CollisionAvoidanceLimit):  # the same limit without the relaxation
        def relax(self, h):
            return False

    stiff_lim = Stiff(r, fast, d_min=lim.d_min, detection=0.2, restore=1e3)
    stiff = QPController(r, DT, limits=ctl.limits[:2] + (stiff_lim,))
    # without the relaxation: infeasible, the robot is stopped
    st = stiff.step(r.q_home, T)
    assert st.status == 3 and np.all(st.qdot == 0)
    st = ctl.step(r.q_home, T)
    assert st.status == STATUS_SOLVED  # the relaxed problem
    assert np.all(np.abs(st.qdot) <= slow + 1e-12)
    pin.computeJointJacobians(r.model, data := r.model.createData(), r.q_home)
    con = lim.compute_qp_inequalities(r.model, data, r.q_home, DT)
    inside = con.h < 0
    assert inside.any()  # pushing back was asked for ...
    # ... and 'no closer' holds (to 0.1 mm/s: OSQP's tolerance, and the penetration
    # witnesses of this fresh call differ a little from the controller's)
    assert np.all(con.G[inside] @ st.qdot <= 1e-4)
    act = np.isfinite(con.h) & ~inside
    assert np.all(con.G[act] @ st.qdot <= con.h[act] + 1e-4)


def _ball_distance(geo, M, ball, centre):
    """coal's distance from ``geo`` at ``M`` to ``ball`` at ``centre`` (3,)."""
    return coal.distance(geo, coal.Transform3s(M.rotation, M.translation), ball,
                         coal.Transform3s(np.eye(3), centre), coal.DistanceRequest(),
                         coal.DistanceResult())


def _vertex_positions(model, data, verts, q):
    """World positions of the vertices ``[(joint, (k, 3) in its frame)]`` at ``q``."""
    pin.forwardKinematics(model, data, q)
    return np.vstack([v @ data.oMi[j].rotation.T + data.oMi[j].translation
                      for j, v in verts if v is not None])


def test_link_hulls_contain_their_geometries():
    """The Panda's four finger boxes become one hull per finger: its distance to a body is
    never larger than the nearest box's (checked with coal on the boxes directly)."""
    r = load_robot("panda")
    checker, _ = _block_scene(r, dy=0.06)
    fast = ConvexPairDistances(checker)
    assert fast.names.count("panda_leftfinger") == 1
    assert checker.link_names.count("panda_leftfinger") == 4
    rng = np.random.default_rng(1)
    ball = coal.Sphere(0.01)
    src = checker.geom_model
    gd_src = pin.GeometryData(src)
    data = r.model.createData()
    for q in r.random_configuration(rng, 20):
        pin.forwardKinematics(r.model, data, q)
        pin.updateGeometryPlacements(r.model, data, src, gd_src)
        pin.updateGeometryPlacements(r.model, data, fast.geom_model, fast.geom_data)
        for link in ("panda_leftfinger", "panda_rightfinger"):
            hull_i = fast.names.index(link)
            boxes = [i for i, nm in enumerate(checker.link_names) if nm == link]
            centre = gd_src.oMg[boxes[0]].translation + rng.normal(size=3) * 0.05
            d_boxes = min(_ball_distance(src.geometryObjects[i].geometry, gd_src.oMg[i],
                                         ball, centre) for i in boxes)
            d_hull = _ball_distance(fast.geom_model.geometryObjects[hull_i].geometry,
                                    fast.geom_data.oMg[hull_i], ball, centre)
            assert d_hull <= d_boxes + 1e-9


def test_reach_weights_bound_every_point_motion():
    """Σ_j |Δq_j| r_j bounds how far any vertex of the robot's hulls moves between two
    configurations (the bound the coherence of the pair bounds rests on)."""
    from graspplan.robot.distances import _vertices

    for name in ("panda", "ur5", "kinova_jaco2"):
        r = load_robot(name)
        checker = CollisionChecker(r, Scene.from_dict({"table": 0.0}))
        fast = ConvexPairDistances(checker)
        gos = list(fast.geom_model.geometryObjects)[:fast._n_robot]
        verts = [(g.parentJoint, _vertices(g)) for g in gos]
        data = r.model.createData()
        rng = np.random.default_rng(2)

        for q in r.random_configuration(rng, 10):
            q2 = r.clip(q + rng.normal(size=r.nq) * 0.1)
            moved = np.linalg.norm(_vertex_positions(r.model, data, verts, q2)
                                   - _vertex_positions(r.model, data, verts, q), axis=1).max()
            bound = np.abs(pin.difference(r.model, q, q2)) @ fast._reach
            assert moved <= bound + 1e-9, name
