"""Robot models from robots/*.toml: registry, FK, Jacobian, limits, base pose."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import graspplan.robot as gr
from graspplan.errors import InputError, RobotConfigError, UnknownRobotError
from graspplan.robot import available_robots, load_robot, pose_to_se3, se3_to_pose

ROBOTS = available_robots()


def test_all_names_resolve():
    for name in gr.__all__:
        assert hasattr(gr, name), name


def test_registry_sorted_and_has_the_three_arms():
    assert ROBOTS == sorted(ROBOTS)
    assert {"kinova_jaco2", "panda", "ur5", "xarm7", "z1"} <= set(ROBOTS)


@pytest.mark.parametrize("name", ROBOTS)
def test_every_entry_loads(name):
    r = load_robot(name)
    assert r.name == name
    assert r.nq == r.nv == len(r.joint_names)
    for a in (r.q_min, r.q_max, r.v_max, r.a_max, r.j_max, r.q_home):
        assert a.shape == (r.nq,)
        assert np.all(np.isfinite(a) | r.continuous)  # a continuous joint: -inf … inf
        assert not a.flags.writeable
    assert np.all(np.isinf(r.q_min[r.continuous]) & np.isinf(r.q_max[r.continuous]))
    assert np.all(np.isfinite(r.v_max))
    assert np.all(r.v_max > 0) and np.all(r.a_max > 0) and np.all(r.j_max > 0)
    assert np.all((r.q_home >= r.q_min) & (r.q_home <= r.q_max))
    pose = r.fk(r.q_home)
    assert pose.shape == (7,) and np.all(np.isfinite(pose))
    assert np.isclose(np.linalg.norm(pose[3:]), 1.0)
    assert r.model.existFrame(r.tool_frame)
    assert r.model.nq == r.model.nv == r.nq  # one angle per joint (continuous ones too)
    q_pin = r.to_pinocchio(r.q_home)
    assert q_pin.shape == (r.native_model.nq,)
    assert np.allclose(r.from_pinocchio(q_pin), r.wrap(r.q_home), atol=1e-12)


def test_panda_is_seven_dof_with_fingers_locked():
    r = load_robot("panda")
    assert r.nq == 7
    assert not any("finger" in n for n in r.joint_names)
    assert r.tool_frame == "panda_hand_tcp"
    assert r.gripper is not None and len(r.gripper.joints) == 2


def test_load_is_cached_but_data_is_per_robot():
    a, b = load_robot("panda"), load_robot("panda")
    assert a.spec is b.spec
    assert a.data is not b.data


def test_unknown_robot_lists_the_available_ones():
    with pytest.raises(UnknownRobotError) as e:
        load_robot("no-such-robot")
    for name in ROBOTS:
        assert name in str(e.value)
    assert isinstance(e.value, InputError)


def test_load_by_path():
    from graspplan.robot.description import ROBOTS_DIR

    assert load_robot(ROBOTS_DIR / "ur5.toml").name == "ur5"
    with pytest.raises(RobotConfigError):
        load_robot("/nonexistent/robot.toml")


def test_bad_robot_file(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text('name = "bad"\nurdf = "panda_description/urdf/panda.urdf"\n')
    with pytest.raises(RobotConfigError, match="tool_frame"):
        load_robot(p)
    p.write_text('name = "bad"\nurdf = "panda_description/urdf/panda.urdf"\n'
                 'tool_frame = "nope"\nhome = [0, 0, 0, -1, 0, 1, 0]\n'
                 '[locked_joints]\npanda_finger_joint1 = 0.0\npanda_finger_joint2 = 0.0\n')
    with pytest.raises(RobotConfigError, match="nope"):
        load_robot(p)


@pytest.mark.parametrize("name", ROBOTS)
def test_fk_is_tool_frame_times_tool_to_grasp(name):
    r = load_robot(name)
    q = r.random_configuration(np.random.default_rng(1))
    pin.framesForwardKinematics(r.model, r.data, q)
    tool = r.data.oMf[r.tool_frame_id]
    expected = tool * pose_to_se3(r.tool_to_grasp)
    assert r.fk_se3(q).isApprox(expected, 1e-12)


def test_panda_grasp_frame_convention():
    """Approach +z points out of the palm, +y along the finger closing axis (finger joint 1)."""
    r = load_robot("panda")
    M = r.fk_se3(r.q_home)
    hand = r.model.getFrameId("panda_hand")
    pin.framesForwardKinematics(r.model, r.data, r.q_home)
    H = r.data.oMf[hand]
    np.testing.assert_allclose(M.translation, H.act(np.array([0, 0, 0.1034])), atol=1e-12)
    np.testing.assert_allclose(M.rotation[:, 2], H.rotation[:, 2], atol=1e-12)
    np.testing.assert_allclose(M.rotation[:, 1], H.rotation[:, 1], atol=1e-12)


def test_pose_conversion_roundtrip():
    from graspplan.quaternion import random_uniform

    rng = np.random.default_rng(2)
    for quat in random_uniform(rng, 20):
        M = pin.SE3(pin.Quaternion(*np.roll(quat, -1)).matrix(), rng.normal(size=3))
        p = se3_to_pose(M)
        assert p[3] >= 0
        assert pose_to_se3(p).isApprox(M, 1e-12)


@pytest.mark.parametrize("name", ROBOTS)
def test_jacobian_matches_finite_differences(name):
    """J (LOCAL_WORLD_ALIGNED): v = d p / dt, ω from d R / dt, both in world axes."""
    r = load_robot(name)
    rng = np.random.default_rng(3)
    h = 1e-7
    for _ in range(5):
        q = r.random_configuration(rng)
        J = r.jacobian(q)
        M0 = r.fk_se3(q)
        for i in range(r.nv):
            dq = np.zeros(r.nv)
            dq[i] = h
            M1 = r.fk_se3(q + dq)
            v = (M1.translation - M0.translation) / h
            w = M0.rotation @ pin.log3(M0.rotation.T @ M1.rotation) / h
            np.testing.assert_allclose(J[:3, i], v, atol=1e-5)
            np.testing.assert_allclose(J[3:, i], w, atol=1e-5)


def test_base_pose_moves_fk_and_rotates_the_jacobian():
    r = load_robot("panda")
    q = r.random_configuration(np.random.default_rng(4))
    p0, J0 = r.fk(q), r.jacobian(q)
    base = np.array([0.3, -0.2, 0.1, np.cos(0.4), 0.0, 0.0, np.sin(0.4)])  # 0.8 rad about z
    moved = r.at_base(base)
    B = pose_to_se3(base)
    assert pose_to_se3(moved.fk(q)).isApprox(B * pose_to_se3(p0), 1e-12)
    J = moved.jacobian(q)
    np.testing.assert_allclose(J[:3], B.rotation @ J0[:3], atol=1e-12)
    np.testing.assert_allclose(J[3:], B.rotation @ J0[3:], atol=1e-12)
    # the original did not move: a robot shared by several callers never moves under one
    np.testing.assert_array_equal(r.base, [0, 0, 0, 1, 0, 0, 0])
    np.testing.assert_allclose(r.fk(q), p0, atol=0)
    assert moved.model is r.model and moved.spec is r.spec and moved.data is not r.data
    with pytest.raises(InputError, match="base"):
        r.at_base([0, 0, 0, 2, 0, 0, 0])
    with pytest.warns(DeprecationWarning, match="at_base"):
        r.base = base  # the 0.2 setter still works, with a warning
    np.testing.assert_allclose(r.fk(q), moved.fk(q), atol=1e-12)


def test_each_thread_has_its_own_workspace():
    import threading

    r = load_robot("panda")
    seen = []
    t = threading.Thread(target=lambda: seen.append(r.data))
    t.start()
    t.join()
    assert seen[0] is not r.data and r.data is r.data


def test_limits_helpers():
    r = load_robot("panda")
    rng = np.random.default_rng(5)
    qs = r.random_configuration(rng, 100)
    assert qs.shape == (100, 7)
    assert np.all((qs >= r.q_min) & (qs <= r.q_max))
    far = r.q_max + 1.0
    np.testing.assert_array_equal(r.clip(far), r.q_max)
    assert r.limit_margin(r.q_home) > 0
    assert r.limit_margin(far) < 0
    with pytest.raises(InputError, match="7 joints"):
        r.check_q([0.0, 1.0])
    with pytest.raises(InputError, match="panda_joint4"):
        r.check_q(np.zeros(7), within_limits=True)
    with pytest.raises(InputError, match="NaN"):
        r.check_q([np.nan] * 7)


def test_visual_model_for_the_viewer():
    r = load_robot("xarm7")
    vis = r.visual_model
    assert vis.ngeoms > 0
    assert r.package_dirs and r.urdf_path.is_file()
