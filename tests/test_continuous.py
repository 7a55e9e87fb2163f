"""Continuous joints (the Kinova Jaco2's joints 1, 4 and 6) through the stack, and tool frames.

The reference is a forward kinematics written here from the URDF (numpy / scipy, the URDF's
joint origins and axes composed by hand), not the package's: IK and reach results are checked
against it.
"""

from __future__ import annotations

import math
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

from graspplan.errors import RobotConfigError
from graspplan.robot import load_robot
from graspplan.robot.description import angle_model, resolve_frame
from graspplan.robot.ik import solve_ik, solve_ik_batch
from graspplan.robot.planning import plan_path
from graspplan.robot.reach import reach
from graspplan.robot.trajectory import plan_joint_segment, short_way, time_parametrize

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

POS_TOL, ROT_TOL = 1e-3, math.radians(1.0)


# ----------------------------------------------------------------------- the test's own FK
def _origin(el) -> np.ndarray:
    T = np.eye(4)
    o = el.find("origin")
    if o is not None:
        xyz = [float(v) for v in o.get("xyz", "0 0 0").split()]
        rpy = [float(v) for v in o.get("rpy", "0 0 0").split()]
        T[:3, :3] = Rotation.from_euler("xyz", rpy).as_matrix()  # URDF: fixed axes X, Y, Z
        T[:3, 3] = xyz
    return T


class UrdfFK:
    """Grasp-frame FK of a robot file, from its URDF text and ``tool_to_grasp``."""

    def __init__(self, robot):
        root = ET.parse(robot.urdf_path).getroot()
        by_child = {j.find("child").get("link"): j for j in root.findall("joint")}
        cfg = tomllib.loads(robot.source.read_text())
        chain, link = [], cfg["tool_frame"]
        while link in by_child:
            chain.append(by_child[link])
            link = by_child[link].find("parent").get("link")
        self.chain = chain[::-1]
        self.names = [j.get("name") for j in self.chain if j.get("type") != "fixed"]
        self.types = {j.get("name"): j.get("type") for j in self.chain}
        t2g = cfg.get("tool_to_grasp", {})
        self.T_tg = np.eye(4)
        w, x, y, z = t2g.get("quat_wxyz", [1, 0, 0, 0])
        self.T_tg[:3, :3] = Rotation.from_quat([x, y, z, w]).as_matrix()
        self.T_tg[:3, 3] = t2g.get("position", [0, 0, 0])
        self.index = {n: robot.joint_names.index(n) for n in self.names}

    def __call__(self, q) -> np.ndarray:
        """The grasp frame (4, 4) at angles ``q`` (nq,)."""
        T = np.eye(4)
        for j in self.chain:
            T = T @ _origin(j)
            if j.get("type") in ("revolute", "continuous"):
                axis = np.array([float(v) for v in j.find("axis").get("xyz").split()])
                R = np.eye(4)
                R[:3, :3] = Rotation.from_rotvec(axis * q[self.index[j.get("name")]]).as_matrix()
                T = T @ R
        return T @ self.T_tg


def _pose(T) -> np.ndarray:
    x, y, z, w = Rotation.from_matrix(T[:3, :3]).as_quat()
    return np.concatenate([T[:3, 3], [w, x, y, z]])


def _err(T, pose) -> tuple[float, float]:
    """Position [m] and orientation [rad] distance of a pose (7,) from T (4, 4)."""
    w, x, y, z = pose[3:]
    R = Rotation.from_quat([x, y, z, w]).as_matrix()
    dr = Rotation.from_matrix(T[:3, :3].T @ R).magnitude()
    return float(np.linalg.norm(T[:3, 3] - pose[:3])), float(dr)


@pytest.fixture(scope="module")
def jaco():
    return load_robot("kinova_jaco2")


@pytest.fixture(scope="module")
def fk(jaco):
    return UrdfFK(jaco)


# ----------------------------------------------------------------------------- the model
def test_jaco_has_three_continuous_joints_one_angle_each(jaco, fk):
    assert jaco.nq == jaco.nv == jaco.model.nq == 6
    assert jaco.native_model.nq == 9  # Pinocchio's own: (cos, sin) for joints 1, 4, 6
    assert [fk.types[n] for n in jaco.joint_names] == [
        "continuous", "revolute", "revolute", "continuous", "revolute", "continuous"]
    assert jaco.continuous.tolist() == [True, False, False, True, False, True]
    assert np.all(np.isinf(jaco.q_min[jaco.continuous]))
    assert np.all(np.isinf(jaco.q_max[jaco.continuous]))
    assert np.all(np.isfinite(jaco.v_max))  # the velocity limit is kept


def test_package_fk_matches_the_urdf_composed_by_hand_at_any_angle(jaco, fk):
    rng = np.random.default_rng(0)
    for q in jaco.random_configuration(rng, 20):
        q[jaco.continuous] += rng.uniform(-20, 20, 3)  # any real angle in input
        dp, dr = _err(fk(q), jaco.fk(q))
        assert dp < 1e-9 and dr < 1e-9


def test_angle_model_equals_the_native_model(jaco):
    rng = np.random.default_rng(1)
    nat, ang = jaco.native_model, jaco.model
    dn, da = nat.createData(), ang.createData()
    for q in jaco.random_configuration(rng, 5):
        qp = jaco.to_pinocchio(q)
        assert np.allclose(qp[[0, 1]], [math.cos(q[0]), math.sin(q[0])])
        pin.framesForwardKinematics(nat, dn, qp)
        pin.framesForwardKinematics(ang, da, q)
        for i in range(nat.nframes):
            assert np.allclose(dn.oMf[i].homogeneous, da.oMf[i].homogeneous, atol=1e-12)
        Jn = pin.computeJointJacobians(nat, dn, qp)
        Ja = pin.computeJointJacobians(ang, da, q)
        assert np.allclose(Jn, Ja, atol=1e-12)
        v = rng.normal(size=6)
        assert np.allclose(pin.rnea(nat, dn, qp, v, v), pin.rnea(ang, da, q, v, v))
        # pin.integrate on the native model = adding the angle
        q2 = jaco.from_pinocchio(pin.integrate(nat, qp, v))
        assert np.allclose(q2, jaco.wrap(q + v), atol=1e-12)
        assert np.allclose(jaco.from_pinocchio(qp), jaco.wrap(q), atol=1e-12)


def test_random_configuration_clip_and_wrap(jaco):
    qs = jaco.random_configuration(np.random.default_rng(2), 2000)
    c = jaco.continuous
    assert np.all(qs[:, c] > -math.pi) and np.all(qs[:, c] <= math.pi)
    assert qs[:, c].min() < -3.0 and qs[:, c].max() > 3.0
    assert np.all((qs[:, ~c] >= jaco.q_min[~c]) & (qs[:, ~c] <= jaco.q_max[~c]))
    q = np.array([10.0, 9.0, 9.0, -10.0, 9.0, 7.0])
    qc = jaco.clip(q)
    assert np.array_equal(qc[c], q[c]) and np.array_equal(qc[~c], jaco.q_max[~c])
    w = jaco.wrap(q)
    assert np.allclose(np.cos(w - q), 1.0) and np.all(np.abs(w[c]) <= math.pi)
    assert np.array_equal(w[~c], q[~c])
    assert jaco.wrap([math.pi, 0, 0, -math.pi, 0, 0])[3] == pytest.approx(math.pi)
    ref = np.full(6, 3.0)
    w = jaco.wrap(q, ref)
    assert np.all(np.abs(w[c] - 3.0) <= math.pi) and np.allclose(np.cos(w - q), 1.0)


# ----------------------------------------------------------------------------------- IK
def test_ik_on_the_jaco_checked_with_the_urdf_fk(jaco, fk):
    rng = np.random.default_rng(3)
    qs = jaco.random_configuration(rng, 40)
    targets = np.array([_pose(fk(q)) for q in qs])
    for T in targets[:20]:
        res = solve_ik(jaco, T, rng=rng, time_budget=1e9)  # restarts end it, not time
        assert res.success
        dp, dr = _err(fk(res.q), T)
        assert dp <= POS_TOL and dr <= ROT_TOL
        # output angles of a continuous joint: the equivalent nearest the seed (home)
        assert np.all(np.abs(res.q - jaco.q_home)[jaco.continuous] <= math.pi + 1e-9)
    b = solve_ik_batch(jaco, targets)
    assert b.success.all()
    for q, T in zip(b.q, targets):
        dp, dr = _err(fk(q), T)
        assert dp <= POS_TOL and dr <= ROT_TOL
    assert np.all(np.abs(b.q - jaco.q_home)[:, jaco.continuous] <= math.pi + 1e-9)


def _past_pi_target(jaco, fk):
    """A seed with joint 6 at 2.9 rad and a target whose joint 6 is at 2.9 + 0.8 rad (past +π):
    the short way turns joint 6 by +0.8 rad (through π), the long way by 2π − 0.8."""
    q0 = np.array(jaco.q_home)
    q0[5] = 2.9
    q_goal = q0.copy()
    q_goal[5] = 2.9 + 0.8 - 2 * math.pi  # the same pose written in (−π, π]: −2.58
    return q0, q_goal, _pose(fk(q_goal))


def test_ik_past_pi_returns_the_angle_nearest_the_seed(jaco, fk):
    q0, q_goal, T = _past_pi_target(jaco, fk)
    res = solve_ik(jaco, T, q0=q0, rng=np.random.default_rng(0), max_restarts=0,
                   time_budget=1e9)
    assert res.success
    assert abs(res.q[5] - q0[5]) < 1.0  # 3.7, not −2.58
    assert _err(fk(res.q), T)[0] <= POS_TOL
    b = solve_ik_batch(jaco, T[None], q0=q0)
    assert b.success[0] and abs(b.q[0, 5] - q0[5]) < 1.0


def test_reach_past_pi_takes_the_short_way(jaco, fk):
    q0, q_goal, T = _past_pi_target(jaco, fk)
    for kw in ({}, {"q_goal": q_goal, "pregrasp_offset": 0.0}):
        rep = reach(jaco, T, q0=q0, rate=250.0, ik_time_budget=30.0, **kw)
        assert rep.converged, rep
        travel = np.abs(rep.qs[:, jaco.continuous] - q0[jaco.continuous]).max(axis=0)
        assert np.all(travel < math.pi), travel  # joints 1, 4, 6 each turn less than π
        assert abs(rep.qs[-1, 5] - q0[5]) < 1.0
        dp, dr = _err(fk(rep.q_final), T)
        assert dp <= 2 * POS_TOL and dr <= 2 * ROT_TOL


def test_reach_on_the_jaco_converges_and_checks_with_the_urdf_fk(jaco, fk):
    rng = np.random.default_rng(7)
    for _ in range(3):
        q = jaco.clip(jaco.q_home + rng.normal(size=6) * 0.5)
        T = _pose(fk(q))
        rep = reach(jaco, T, rate=250.0, rng=rng, ik_time_budget=30.0)
        assert rep.converged
        dp, dr = _err(fk(rep.q_final), T)
        assert dp <= 2 * POS_TOL and dr <= 2 * ROT_TOL
        assert np.all(np.abs(np.diff(rep.qs, axis=0)) / np.diff(rep.ts)[:, None]
                      <= jaco.v_max * (1 + 1e-9))


# ------------------------------------------------------------ trajectory and planning
def test_short_way_and_joint_segment():
    c = np.array([True, False])
    w = short_way([[3.0, 3.0], [-3.0, -3.0], [-2.0, -2.0]], c)
    assert np.allclose(w[:, 0], [3.0, 2 * math.pi - 3.0, 2 * math.pi - 2.0])
    assert np.allclose(w[:, 1], [3.0, -3.0, -2.0])
    lim = np.ones(2)
    seg = plan_joint_segment(np.array([3.0, 0.0]), np.array([-3.0, 0.1]), lim, lim * 4,
                             lim * 40, continuous=c)
    assert seg.goal[0] == pytest.approx(2 * math.pi - 3.0)
    ts = np.linspace(0, seg.duration, 50)
    q = np.array([seg.sample(t).q for t in ts])
    assert np.all(np.diff(q[:, 0]) >= -1e-12)  # +0.28 rad through π, not −6 rad
    traj = time_parametrize([[3.0, 0.0], [-3.0, 0.1]], lim, lim * 4, lim * 40, continuous=c)
    assert traj.duration < 2.0


def test_planning_crosses_pi_the_short_way(jaco):
    q0 = np.array(jaco.q_home)
    q0[0] = 3.0
    q1 = q0.copy()
    q1[0] = -3.0
    q1[5] += 0.3
    # a wall on joint 2 forces OMPL off the straight segment (try_straight=False as well)
    def valid(q):
        return not (abs(q[1] - q0[1]) < 0.02 and 0.1 < (q[5] - q0[5]) < 0.2)
    res = plan_path(jaco, q0, q1, valid, try_straight=False, seed=3, time_limit=2.0)
    assert res.success, res.reason
    assert res.path[-1, 0] == pytest.approx(2 * math.pi - 3.0)  # the goal's equivalent
    assert np.all(np.abs(res.path[:, 0] - 3.0) < math.pi)
    assert all(valid(q) for q in res.path)


# ----------------------------------------------------------------------- collisions
def test_collision_checks_take_angles(jaco):
    from graspplan.robot.collision import CollisionChecker
    from graspplan.scene import Scene

    chk = CollisionChecker(jaco, Scene(table=0.0))
    rng = np.random.default_rng(4)
    qs = jaco.random_configuration(rng, 60)
    for q in qs:
        q2 = q + 2 * math.pi * jaco.continuous * rng.integers(-2, 3, 6)
        assert chk.is_free(q) == chk.is_free(q2)
    assert chk.is_free(jaco.q_home)


# ----------------------------------------------------------------------------- frames
def test_z1_tool_frame_is_the_link_not_the_joint():
    z1 = load_robot("z1")
    m = z1.native_model
    names = [(f.name, f.type) for f in m.frames if f.name == "gripperStator"]
    assert len(names) == 2  # a link and the fixed joint above it
    fid = resolve_frame(z1.model, "gripperStator")
    assert z1.model.frames[fid].type == pin.FrameType.BODY
    assert z1.model.frames[z1.grasp_frame_id].parentFrame == fid
    assert z1.gripper.joints == ("jointGripper",)
    assert z1.gripper.open == (-0.8,) and z1.gripper.closed == (0.0,)


def test_resolve_frame_lists_the_candidates():
    m = load_robot("z1").model.copy()
    j6 = m.frames[m.getFrameId("joint6")]
    # Pinocchio keeps frame names unique per type: a sensor frame named like the joint frame
    m.addFrame(pin.Frame("joint6", j6.parentJoint, pin.SE3.Identity(),
                         pin.FrameType.SENSOR), False)
    with pytest.raises(RobotConfigError, match=r"'joint6' matches several frames: "
                       r"joint6 \(JOINT, frame \d+\), joint6 \(SENSOR, frame \d+\)"):
        resolve_frame(m, "joint6")
    with pytest.raises(RobotConfigError, match="not a frame of the model; links: .*link06"):
        resolve_frame(m, "nope")
    assert m.frames[resolve_frame(m, "link06")].type == pin.FrameType.BODY
    # an operational frame is found when no link has the name
    tcp = m.addFrame(pin.Frame("tcp", j6.parentJoint, pin.SE3.Identity(),
                               pin.FrameType.OP_FRAME), False)
    m.addFrame(pin.Frame("tcp", j6.parentJoint, pin.SE3.Identity(), pin.FrameType.SENSOR),
               False)
    assert resolve_frame(m, "tcp") == tcp


def _bad_file(tmp_path, tool_frame):
    text = (load_robot("z1").source.read_text()
            .replace('tool_frame = "gripperStator"', f'tool_frame = "{tool_frame}"')
            .replace('srdf = "z1.srdf"', ""))
    p = tmp_path / "bad.toml"
    p.write_text(text)
    return p


def test_bad_tool_frame_exits_2_listing_the_candidates(tmp_path, capsys):
    from graspplan.cli import main

    p = _bad_file(tmp_path, "gripper")
    assert main(["fk", "--robot", str(p), "--q", "0 0 0 0 0 0"]) == 2
    err = capsys.readouterr().err
    assert "tool_frame 'gripper' is not a frame" in err and "gripperStator" in err
    assert "Traceback" not in err
    p = _bad_file(tmp_path, "gripperStator")
    assert main(["fk", "--robot", str(p), "--q", "0 0 0 0 0 0"]) == 0


def test_controller_bounds_a_continuous_joint_by_velocity_only(jaco):
    from graspplan.robot.controller import QPController

    ctl = QPController(jaco, dt=0.002)
    q = np.array(jaco.q_home)
    q[0] = 50.0  # far outside any range: a continuous joint has none
    q[5] = jaco.q_home[5] + 2 * math.pi - 0.1  # posture: 0.1 rad away the short way
    T_ref = jaco.fk_se3(q)
    T_ref.translation = T_ref.translation + np.array([0.3, 0.0, 0.0])  # a far reference
    step = ctl.step(q, T_ref)
    assert np.all(np.isfinite(step.qdot))
    assert np.all(np.abs(step.qdot) <= jaco.v_max * (1 + 1e-6))
    assert np.max(np.abs(step.qdot) / jaco.v_max) > 0.99  # the velocity limit binds
    # the same command at every equivalent of the continuous joints: no position bound, and the
    # posture pull (towards home) taken the short way round
    q2 = jaco.wrap(q, jaco.q_home)
    assert not np.allclose(q2, q)
    for T in (T_ref, jaco.fk_se3(q)):
        a = ctl.step(q, T, posture_weight=1.0).qdot
        b = ctl.step(q2, T, posture_weight=1.0).qdot
        assert np.allclose(a, b, atol=1e-4), (a, b)  # (OSQP tolerance)


def test_collision_checker_agrees_with_coal_on_the_native_model(jaco):
    """The checker (angle model) against coal on Pinocchio's own (cos, sin) model."""
    from collision_oracle import Oracle

    from graspplan.robot.collision import CollisionChecker
    from graspplan.scene import Scene

    table = -0.05
    chk = CollisionChecker(jaco, Scene(table=table))
    oracle = Oracle(jaco, str(jaco.srdf_path))
    rng = np.random.default_rng(5)
    qs = jaco.random_configuration(rng, 150)
    qs[:, jaco.continuous] += 2 * math.pi * rng.integers(-3, 4, (150, 3))
    free = [chk.is_free(q) for q in qs]
    truth = [not oracle.problems(q, table=table) for q in qs]
    assert 10 < sum(free) < 140  # both kinds
    assert free == truth


@pytest.mark.parametrize("name", ["kinova_jaco2", "z1"])
def test_the_shipped_srdf_is_what_the_tool_computes(name):
    from graspplan.robot.description import ROBOTS_DIR
    from graspplan.tools import disabled_pairs as dp

    robot = load_robot(name)
    disabled = dp.compute_disabled_pairs(robot)  # 10 000 samples, seed 0
    assert dp.srdf_text(robot, disabled, samples=dp.DEFAULT_SAMPLES,
                        seed=dp.DEFAULT_SEED) == (ROBOTS_DIR / f"{name}.srdf").read_text()


# --------------------------------------------------------------------------- reachability
def test_reachability_on_the_jaco_fast_path_finds_what_the_plain_check_finds(jaco):
    from conftest import hammer_like_mixture

    from graspplan.learn.convert import from_mixture
    from graspplan.reachability import PlacementGrid, compute_reachability
    from graspplan.robot.kinematics import KinematicChain

    model = from_mixture(hammer_like_mixture(), obj="hammer",
                         names=["handle", "head-a", "head-b"])
    grid = PlacementGrid(region=(0.3, 0.9, -0.3, 0.3, 0.10), nx=3, ny=2, yaws=2)
    fast = compute_reachability(model, jaco, placements=grid, samples=3, executor="serial")
    plain = compute_reachability(model, jaco, placements=grid, samples=3, executor="serial",
                                 method="plain")
    assert 0 < fast.reachable.sum() < fast.reachable.size  # both kinds
    lost = plain.reachable & ~fast.reachable
    assert lost.sum() <= 1, np.argwhere(lost)
    # the workspace prefilter's bound holds at any angle of the continuous joints
    chain = KinematicChain(jaco)
    qs = jaco.random_configuration(np.random.default_rng(4), 3000)
    qs[:, jaco.continuous] *= 5.0
    R, p = chain.fk(qs)
    assert np.all(np.linalg.norm(chain.parent_origin(R, p) - chain.centre, axis=1)
                  <= chain.radius)


# --------------------------------------------------------------------------------- viewer
def test_viewer_places_the_jaco_from_angles(jaco):
    from graspplan.viz.meshcat import Scene

    q = np.array(jaco.q_home)
    q[[0, 3, 5]] = [3.0, -4.0, 9.0]  # continuous joints at any angle
    with Scene() as s:
        s.add_robot(jaco, q)
        viz = s._robot_viz
        nat = jaco.native_model
        d = nat.createData()
        pin.forwardKinematics(nat, d, jaco.to_pinocchio(q))  # Pinocchio's own model
        for name in jaco.joint_names:
            a = viz.data.oMi[viz.model.getJointId(name)]
            assert np.allclose(a.homogeneous, d.oMi[nat.getJointId(name)].homogeneous,
                               atol=1e-12)
        assert "MeshCat.Viewer" in s.static_html()


# ------------------------------------------------------------------------ command line
def test_cli_fk_ik_reach_on_the_jaco_in_angles(capsys, jaco, fk):
    import json

    from graspplan.cli import main

    q = jaco.clip(jaco.q_home + np.random.default_rng(11).normal(size=6) * 0.4)
    q_text = " ".join(f"{x:.10f}" for x in q + 2 * math.pi * jaco.continuous)  # any angle
    assert main(["fk", "--robot", "kinova_jaco2", "--q", q_text, "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["within_limits"] is True
    target = " ".join(f"{x:.10f}" for x in d["pose"])
    dp, dr = _err(fk(q), np.array(d["pose"]))
    assert dp < 1e-9 and dr < 1e-8
    assert main(["ik", "--robot", "kinova_jaco2", "--target", target, "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert len(d["q"]) == 6 and d["success"]
    assert _err(fk(np.array(d["q"])), _pose(fk(q)))[0] <= POS_TOL
    assert main(["reach", "--robot", "kinova_jaco2", "--target", target, "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["converged"] is True and len(d["q_final"]) == 6
    dp, dr = _err(fk(np.array(d["q_final"])), _pose(fk(q)))
    assert dp <= 2 * POS_TOL and dr <= 2 * ROT_TOL


def test_z1_jaw_open_and_closed_in_the_collision_model():
    from graspplan.robot.collision import finger_values, robot_collision_model

    z1 = load_robot("z1")
    assert finger_values(z1, "open") == (-0.8,) and finger_values(z1, "closed") == (0.0,)
    assert finger_values(z1, 0.5) == (-0.4,)
    placements = []
    for fingers in ("open", "closed"):
        model, geom = robot_collision_model(z1, fingers)
        data, gdata = model.createData(), pin.GeometryData(geom)
        pin.forwardKinematics(model, data, z1.q_home)
        pin.updateGeometryPlacements(model, data, geom, gdata)
        k = next(i for i, g in enumerate(geom.geometryObjects)
                 if model.frames[g.parentFrame].name == "gripperMover")
        placements.append(gdata.oMg[k])
    # the jaw turns by 0.8 rad about the stator's y axis between open and closed
    rel = placements[0].actInv(placements[1])
    assert np.linalg.norm(pin.log3(rel.rotation)) == pytest.approx(0.8, abs=1e-9)


def test_mesh_fingers_touching_a_primitive_object_are_reported_not_raised(jaco):
    """The Jaco2's fingers are meshes: coal has no negative margin for them, so they may not
    touch the object at all (a primitive here), and the check says so instead of raising."""
    from graspplan.robot.collision import CollisionChecker
    from graspplan.scene import Scene

    d = jaco.model.createData()
    pin.framesForwardKinematics(jaco.model, d, jaco.q_home)
    tip = d.oMf[jaco.model.getFrameId("j2s6s200_link_finger_tip_1")].translation
    for centre, hit in ((tip, True), (tip + [0.0, 0.0, 1.0], False)):
        scene = Scene().with_object([{"shape": "box", "size": [0.02, 0.02, 0.02]}],
                                    [*centre, 1.0, 0.0, 0.0, 0.0])
        chk = CollisionChecker(jaco, scene)
        rep = chk.check(jaco.q_home)
        assert rep.ok is not hit and chk.is_free(jaco.q_home) is not hit
        if hit:
            assert "finger" in rep.reason and "no finger contact allowed" in rep.reason


_TILTED = ('<?xml version="1.0"?><robot name="r"><link name="l0"/><link name="l1"/>'
           '<joint name="j0" type="continuous"><parent link="l0"/><child link="l1"/>'
           '<origin xyz="0 0 0.1"/><axis xyz="{axis}"/><limit velocity="2" effort="1"/>'
           '</joint></robot>')


@pytest.mark.parametrize("axis", ["0 0.6 0.8", "0.3 -0.4 0.5"])
def test_a_continuous_joint_about_a_tilted_axis_becomes_one_angle(axis):
    """An unaligned continuous joint (Pinocchio's RevoluteUnboundedUnaligned) becomes the
    revolute joint about the same axis: the same placements at every angle."""
    native = pin.buildModelFromXML(_TILTED.format(axis=axis))
    model = angle_model(native)
    assert model.nq == 1 and native.nq == 2
    dn, da = native.createData(), model.createData()
    for th in np.linspace(-7.0, 7.0, 15):
        pin.forwardKinematics(native, dn, np.array([np.cos(th), np.sin(th)]))
        pin.forwardKinematics(model, da, np.array([th]))
        np.testing.assert_allclose(da.oMi[1].homogeneous, dn.oMi[1].homogeneous, atol=1e-12)


def test_a_joint_with_a_zero_axis_is_refused_naming_it(tmp_path):
    from graspplan.errors import RobotConfigError
    from graspplan.robot.robot import load_robot

    urdf = tmp_path / "r.urdf"
    urdf.write_text(_TILTED.format(axis="0 0 0").replace(
        '<link name="l1"/>', '<link name="l1"><inertial><mass value="1"/><inertia ixx="1" '
        'ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>'))
    toml = tmp_path / "r.toml"
    toml.write_text(f'name = "r"\nurdf = "{urdf}"\ntool_frame = "l1"\nhome = [0.0]\n'
                    '[limits]\nacceleration = 1.0\njerk = 10.0\n')
    with pytest.raises(RobotConfigError, match="joint 'j0' of r.urdf has a zero axis"):
        load_robot(toml)
