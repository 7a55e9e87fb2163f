"""The QP resolved-rate controller: optimality, limits, singular poses, convergence."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from graspplan.errors import InputError
from graspplan.robot import load_robot
from graspplan.robot.controller import ControllerSettings, ControlStep, QPController

DT = 0.002


def _problem(robot, settings, q, T_ref, v_ref):
    """P, c, lo, hi built independently from the world-aligned Jacobian (module docstring)."""
    s = settings
    M = robot.fk_se3(q)
    R = M.rotation
    J_wa = robot.jacobian(q)  # LOCAL_WORLD_ALIGNED
    J_local = np.vstack([R.T @ J_wa[:3], R.T @ J_wa[3:]])
    X = M.actInv(T_ref)
    e = pin.log6(X).vector
    Jl = pin.Jlog6(X.inverse())
    J = Jl @ J_local  # the Jacobian of -e
    v_des = Jl @ np.concatenate([R.T @ v_ref[:3], R.T @ v_ref[3:]]) + s.gain * e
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
def test_step_solves_the_qp_and_respects_the_box(name):
    r = load_robot(name)
    s = ControllerSettings(orientation_weight=0.5)  # a non-uniform W exercises the weights
    ctl = QPController(r, DT, s)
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
    ctl = QPController(r, DT, ControllerSettings(gain=100.0))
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
