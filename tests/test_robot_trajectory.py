"""Ruckig references: endpoints, velocity / acceleration / jerk limits, pre-grasp pose."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from graspplan.errors import InputError, TrajectoryError
from graspplan.robot import CartesianLimits, load_robot
from graspplan.robot.trajectory import (
    plan_approach,
    plan_joint_segment,
    plan_segment,
    pregrasp_pose,
    time_parametrize,
)

SLACK = 1.0 + 1e-6


def _samples(duration, n=600):
    return np.linspace(0.0, duration, n)


def _jerk(acc, ts):
    return np.diff(acc, axis=0) / np.diff(ts)[:, None]


@pytest.mark.parametrize("seed", range(5))
def test_cartesian_segment_within_limits(seed):
    r = load_robot("panda")
    rng = np.random.default_rng(seed)
    A = r.fk_se3(r.random_configuration(rng))
    B = r.fk_se3(r.random_configuration(rng))
    lim = r.cartesian_limits
    seg = plan_segment(A, B, lim)
    assert seg.sample(0.0).pose.isApprox(A, 1e-9)
    end = seg.sample(seg.duration)
    assert end.pose.isApprox(B, 1e-9)
    assert np.allclose(end.twist, 0.0, atol=1e-9)
    ts = _samples(seg.duration)
    refs = [seg.sample(t) for t in ts]
    path = np.array([ref.path for ref in refs])  # (n, 2, 3)
    vmax = [lim.linear_velocity, lim.angular_velocity]
    amax = [lim.linear_acceleration, lim.angular_acceleration]
    jmax = [lim.linear_jerk, lim.angular_jerk]
    for k in range(2):
        assert np.all(np.abs(path[:, k, 1]) <= vmax[k] * SLACK)
        assert np.all(np.abs(path[:, k, 2]) <= amax[k] * SLACK)
        # jerk by finite differences of the acceleration (exact except across a switch)
        jerk = np.abs(_jerk(path[:, k, 2:3], ts))
        assert np.all(jerk <= jmax[k] * 1.01 + 1e-9)
    # the translational speed and angular speed of the pose match the path's
    for ref in refs:
        assert np.linalg.norm(ref.twist[:3]) <= lim.linear_velocity * SLACK
        assert np.linalg.norm(ref.twist[3:]) <= lim.angular_velocity * SLACK
    # the position moves on the straight line A -> B
    d = B.translation - A.translation
    for ref in refs[::50]:
        off = ref.pose.translation - A.translation
        assert np.linalg.norm(np.cross(off, d)) <= 1e-9 * max(1.0, np.linalg.norm(d) ** 2)


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_joint_segment_within_limits(name):
    r = load_robot(name)
    rng = np.random.default_rng(7)
    for _ in range(3):
        qa, qb = r.random_configuration(rng), r.random_configuration(rng)
        seg = plan_joint_segment(qa, qb, r.v_max, r.a_max, r.j_max)
        np.testing.assert_allclose(seg.sample(0).q, qa, atol=1e-12)
        np.testing.assert_allclose(seg.sample(seg.duration).q, qb, atol=1e-9)
        ts = _samples(seg.duration, 2000)
        s = [seg.sample(t) for t in ts]
        q = np.array([x.q for x in s])
        qd = np.array([x.qd for x in s])
        qdd = np.array([x.qdd for x in s])
        assert np.all(q >= r.q_min - 1e-9) and np.all(q <= r.q_max + 1e-9)
        assert np.all(np.abs(qd) <= r.v_max * SLACK)
        assert np.all(np.abs(qdd) <= r.a_max * SLACK)
        assert np.all(np.abs(_jerk(qdd, ts)) <= r.j_max * 1.01 + 1e-9)


def test_approach_goes_through_the_pregrasp_pose():
    r = load_robot("panda")
    rng = np.random.default_rng(8)
    A = r.fk_se3(r.q_home)
    G = r.fk_se3(r.random_configuration(rng))
    traj = plan_approach(A, G, r.cartesian_limits, pregrasp_offset=0.1)
    assert len(traj.segments) == 2
    t_pre = traj.boundaries[1]
    pre = traj.sample(t_pre).pose
    # backed off 0.10 m along the grasp frame's approach axis (+z): pre = G - 0.1 z
    np.testing.assert_allclose(pre.translation, G.translation - 0.1 * G.rotation[:, 2],
                               atol=1e-9)
    np.testing.assert_allclose(pre.rotation, G.rotation, atol=1e-9)
    assert traj.sample(traj.duration + 1.0).pose.isApprox(G, 1e-9)
    # the approach itself is a pure translation along +z of the grasp frame
    mid = traj.sample(t_pre + 0.5 * traj.segments[1].duration)
    v = mid.twist[:3]
    assert np.allclose(np.cross(v, G.rotation[:, 2]), 0.0, atol=1e-9) and v @ G.rotation[:, 2] > 0
    assert len(plan_approach(A, G, r.cartesian_limits, pregrasp_offset=0.0).segments) == 1


def test_pregrasp_pose_offset_validation():
    with pytest.raises(InputError):
        pregrasp_pose(pin.SE3.Identity(), -0.1)


def test_ruckig_failure_raises_with_its_result_code():
    q = np.zeros(2)
    with pytest.raises(TrajectoryError) as e:
        plan_joint_segment(q, q + 1.0, np.array([1.0, -1.0]), np.ones(2), np.ones(2))
    assert e.value.details is not None


def test_cartesian_limits_validation():
    with pytest.raises(InputError):
        CartesianLimits(linear_velocity=0.0)


# ---------------------------------------------------------------- time parametrisation of paths
def _gentle_path(r, rng, k):
    """A path of ``k`` waypoints with corners of less than 90° (so the corners are blended)."""
    step = rng.normal(size=r.nq) * 0.3
    return np.array([r.clip(r.q_home + i * step + rng.normal(size=r.nq) * 0.08)
                     for i in range(k)])


@pytest.mark.parametrize("seed", range(4))
def test_time_parametrized_path_within_limits_at_every_tick(seed):
    """Velocity, acceleration and jerk by finite differences of the sampled positions."""
    r = load_robot("panda")
    rng = np.random.default_rng(seed)
    path = _gentle_path(r, rng, 2 + seed)
    traj = time_parametrize(path, r.v_max, r.a_max, r.j_max, q_min=r.q_min, q_max=r.q_max)
    dt = 1e-3
    ts = np.arange(0.0, traj.duration + 5 * dt, dt)  # a few ticks at rest after the end
    q = traj.sample_many(ts)[0]
    v = np.diff(q, axis=0) / dt
    a = np.diff(v, axis=0) / dt
    j = np.diff(a, axis=0) / dt
    assert np.all(np.abs(v) <= r.v_max * SLACK + 1e-9)
    assert np.all(np.abs(a) <= r.a_max * SLACK + 1e-6)
    assert np.all(np.abs(j) <= r.j_max * SLACK + 1e-3)
    assert np.all(q >= r.q_min - 1e-9) and np.all(q <= r.q_max + 1e-9)
    # through the waypoints, from rest to rest
    for w, t in zip(traj.waypoints, traj.boundaries):
        assert np.allclose(traj.sample(t).q, w, atol=1e-9)
    for t in (0.0, traj.duration):
        s = traj.sample(t)
        assert np.allclose(s.qd, 0.0, atol=1e-9) and np.allclose(s.qdd, 0.0, atol=1e-9)


def test_blending_corners_is_faster_than_stopping_at_them():
    r = load_robot("panda")
    path = _gentle_path(r, np.random.default_rng(0), 5)
    blended = time_parametrize(path, r.v_max, r.a_max, r.j_max)
    stopped = time_parametrize(path, r.v_max, r.a_max, r.j_max, blend=0.0)
    assert np.any(blended.velocities[1:-1] != 0.0)
    assert np.all(stopped.velocities == 0.0)
    assert blended.duration < 0.95 * stopped.duration


def _distance_to_polyline(q, path):
    best = np.inf
    for a, b in zip(path[:-1], path[1:]):
        d = b - a
        s = np.clip((q - a) @ d / (d @ d), 0.0, 1.0)
        best = min(best, float(np.linalg.norm(q - (a + s * d))))
    return best


def test_validity_check_pulls_the_trajectory_onto_the_checked_edges():
    """With ``is_valid`` accepting only states within 1 mrad of the path's edges, every
    sample of the result is on the edges (corners slowed down, down to rest-to-rest)."""
    r = load_robot("panda")
    path = _gentle_path(r, np.random.default_rng(1), 4)
    free = time_parametrize(path, r.v_max, r.a_max, r.j_max)
    ts = np.linspace(0.0, free.duration, 400)
    assert max(_distance_to_polyline(q, path) for q in free.sample_many(ts)[0]) > 1e-2

    def on_edges(q):
        return _distance_to_polyline(q, path) <= 1e-3

    traj = time_parametrize(path, r.v_max, r.a_max, r.j_max, is_valid=on_edges)
    ts = np.arange(0.0, traj.duration, 0.002)
    assert all(on_edges(q) for q in traj.sample_many(ts)[0])


def test_time_parametrize_bad_inputs():
    r = load_robot("panda")
    with pytest.raises(InputError):
        time_parametrize(np.zeros((1, r.nq)), r.v_max, r.a_max, r.j_max)
    with pytest.raises(InputError):
        time_parametrize(np.zeros((2, r.nq)), -r.v_max, r.a_max, r.j_max)
    # a checker that rejects every bent sample: rest at every corner, on the edges
    path = _gentle_path(r, np.random.default_rng(2), 4)
    traj = time_parametrize(path, r.v_max, r.a_max, r.j_max, is_valid=lambda q: False)
    assert np.all(traj.velocities == 0.0)
