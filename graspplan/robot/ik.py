"""Inverse kinematics of the grasp frame: damped least squares with random restarts.

Each attempt runs Levenberg–Marquardt steps on the SE(3) error

.. math::

    e(q) = \\log_6\\big(M(q)^{-1} T\\big) \\in \\mathbb{R}^6, \\qquad
    J_e = -J_{\\log_6}\\big(T^{-1} M(q)\\big)\\, J_{\\text{local}}(q),

    \\Delta q = -J_e^\\top \\big(J_e J_e^\\top + \\lambda I_6\\big)^{-1} e,
    \\qquad \\lambda = \\lambda_0 + \\tfrac12 \\lVert e \\rVert^2

(the error-dependent damping of Sugihara 2011 keeps the step finite at singular poses), clamped
into the joint limits after every step. An attempt that stalls or runs out of iterations is
restarted from a uniformly random configuration inside the limits, until success, the time
budget or the restart limit. Randomness only comes from the ``rng`` argument.
"""

from __future__ import annotations

import time
from math import sqrt
from typing import NamedTuple

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray
from scipy.linalg.lapack import dposv

from graspplan.errors import InputError
from graspplan.quaternion import check_unit
from graspplan.robot.model import Robot, pose_to_se3

__all__ = ["IKResult", "solve_ik", "check_target"]

_PATIENCE = 3  # steps without a 10 % cost decrease before an attempt is abandoned
_TWO_PI = 2.0 * np.pi
_ERR_DAMPING = 0.005  # the error-dependent part of the damping, λ = λ₀ + c‖e‖²


class IKResult(NamedTuple):
    """The outcome of :func:`solve_ik`."""

    success: bool
    """Whether ``q`` reaches the target within ``pos_tol`` and ``rot_tol``."""
    q: NDArray[np.float64]
    """Shape (nq,): the solution, or the best configuration found on failure (inside the limits)."""
    position_error: float
    """[m] distance between the grasp-frame origin at ``q`` and the target's."""
    orientation_error: float
    """[rad] rotation angle between the grasp frame at ``q`` and the target."""
    iterations: int
    """Damped least-squares steps taken, over every attempt."""
    restarts: int
    """Attempts started from a random configuration (0: the first seed succeeded)."""
    time: float
    """[s] wall-clock time spent."""
    reason: str
    """``"converged"`` or why no solution was found."""

    def to_dict(self) -> dict:
        """A JSON-safe dict (lists, floats, no NaN)."""
        return {
            "success": bool(self.success),
            "q": [float(x) for x in self.q],
            "position_error": float(self.position_error),
            "orientation_error": float(self.orientation_error),
            "orientation_error_deg": float(np.rad2deg(self.orientation_error)),
            "iterations": int(self.iterations),
            "restarts": int(self.restarts),
            "time": float(self.time),
            "reason": self.reason,
        }


def check_target(target_pose: ArrayLike, *, what: str = "target") -> NDArray[np.float64]:
    """Validate a pose ``[x y z qw qx qy qz]`` (7,): finite, unit quaternion (1e-3).

    Returns
    -------
    ndarray of shape (7,), with the quaternion renormalised.
    """
    p = np.asarray(target_pose, dtype=float)
    if p.shape != (7,):
        raise InputError(f"{what}: expected a pose of 7 numbers [x y z qw qx qy qz], got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise InputError(f"{what}: NaN or inf in {p.tolist()}")
    return np.concatenate([p[:3], check_unit(p[3:], what=what)])


def solve_ik(
    robot: Robot,
    target_pose: ArrayLike,
    *,
    q0: ArrayLike | None = None,
    rng: np.random.Generator | None = None,
    time_budget: float = 0.01,
    max_restarts: int = 200,
    max_iter: int = 25,
    pos_tol: float = 1e-3,
    rot_tol: float = float(np.deg2rad(1.0)),
    damping: float = 1e-6,
    max_step: float = 1.5,
) -> IKResult:
    """A configuration inside the joint limits whose grasp frame reaches ``target_pose``.

    Parameters
    ----------
    robot : Robot
    target_pose : array_like of shape (7,)
        ``[x y z qw qx qy qz]`` of the grasp frame in the world (the robot's :attr:`~Robot.base`
        applies).
    q0 : array_like of shape (nq,), optional
        The first seed (clipped into the limits); the home configuration by default.
    rng : numpy.random.Generator, optional
        Source of the restart seeds; ``np.random.default_rng(0)`` when omitted.
    time_budget : float
        [s] wall-clock limit over every attempt; the solver stops at the first iteration past it.
    max_restarts : int
        Random restarts after the first attempt. Results are deterministic for a given ``rng``
        when this, not the time budget, is what ends the search.
    max_iter : int
        Steps per attempt.
    pos_tol, rot_tol : float
        Success thresholds [m] and [rad] (1 mm and 1° by default).
    damping : float
        Constant part λ₀ of the Levenberg–Marquardt damping.
    max_step : float
        [rad] largest joint change per step (the step is scaled down to it).

    Returns
    -------
    IKResult
    """
    t_start = time.perf_counter()
    target = check_target(target_pose)
    rng = np.random.default_rng(0) if rng is None else rng
    q = robot.clip(robot.q_home if q0 is None else robot.check_q(q0, what="q0"))
    T = robot.world_to_base(pose_to_se3(target))  # target in the model's base frame
    deadline = t_start + time_budget
    best = (np.inf, q, np.inf, np.inf)  # (cost, q, dp, dr)
    iterations = restarts = 0
    while True:
        ok, att, n = _descend(robot, T, q, deadline, max_iter, pos_tol, rot_tol, damping, max_step)
        iterations += n
        if att[0] < best[0]:
            best = att
        if ok:
            _, q, dp, dr = att
            return IKResult(True, q, dp, dr, iterations, restarts,
                            time.perf_counter() - t_start, "converged")
        if time.perf_counter() > deadline:
            reason = f"time budget {time_budget * 1e3:.3g} ms spent"
            break
        if restarts >= max_restarts:
            reason = f"{max_restarts} random restarts spent"
            break
        restarts += 1
        q = robot.random_configuration(rng)
    _, q, dp, dr = best
    return IKResult(
        False, q, dp, dr, iterations, restarts, time.perf_counter() - t_start,
        f"no configuration within {pos_tol * 1e3:.3g} mm / {np.rad2deg(rot_tol):.3g} deg of the "
        f"target inside the joint limits ({reason}; best {dp * 1e3:.1f} mm, "
        f"{np.rad2deg(dr):.1f} deg)",
    )


def _descend(robot, T, q, deadline, max_iter, pos_tol, rot_tol, damping, max_step):
    """One damped least-squares attempt from ``q`` (nq,) towards ``T`` (model base frame).

    Returns ``(success, (cost, q, dp, dr), steps)`` with the attempt's best configuration.
    """
    model, data, fid = robot.model, robot.data, robot.grasp_frame_id
    q_min, q_max = robot.q_min, robot.q_max
    wrap = (q_max - q_min) >= _TWO_PI - 1e-6  # revolute joints with a full turn of range
    wrap = wrap if wrap.any() else None
    Tinv = T.inverse()
    pT = T.translation
    local = pin.LOCAL
    best = (np.inf, q, np.inf, np.inf)
    prev_cost = np.inf
    stall = 0
    steps = 0
    for _ in range(max_iter):
        pin.computeJointJacobians(model, data, q)  # FK + joint Jacobians
        M = pin.updateFramePlacement(model, data, fid)
        e = pin.log6(M.actInv(T)).vector  # (6,) SE(3) error in the grasp frame
        d = pT - M.translation
        dp = sqrt(d.dot(d))
        w = e[3:]
        dr = sqrt(w.dot(w))  # the angular part of log6 is log3 of the relative rotation
        cost = dp / pos_tol + dr / rot_tol
        if cost < best[0]:
            best = (cost, q, dp, dr)
        if dp <= pos_tol and dr <= rot_tol:
            return True, best, steps
        # abandon an attempt that no longer makes progress
        if cost > 0.9 * prev_cost:
            stall += 1
            if stall >= _PATIENCE:
                break
        else:
            stall = 0
            prev_cost = cost
        steps += 1
        # J_e = -Jlog6(T^-1 M) J_local; Je below is -J_e, so dq = Je^T (Je Je^T + λI)^-1 e
        Je = np.dot(pin.Jlog6(Tinv * M), pin.getFrameJacobian(model, data, fid, local))
        lam = damping + _ERR_DAMPING * e.dot(e)
        A = np.dot(Je, Je.T)  # (6, 6); np.dot has less overhead than @ on small arrays
        A.flat[::7] += lam
        dq = np.dot(Je.T, dposv(A, e)[1])  # (nv,)
        qn = q + dq
        lo = qn < q_min
        hi = qn > q_max
        if lo.any() or hi.any():
            # limit-aware step: joints at a limit that the step pushes further out are frozen
            # and the step re-solved over the others
            frozen = (lo & (q <= q_min)) | (hi & (q >= q_max))
            if frozen.any():
                Je[:, frozen] = 0.0
                A = np.dot(Je, Je.T)
                A.flat[::7] += lam
                dq = np.dot(Je.T, dposv(A, e)[1])
        big = max(dq.max(), -dq.min())
        if big > max_step:
            dq *= max_step / big
        q = q + dq
        if wrap is not None:  # a full-turn joint can always be wrapped back into its range
            q[wrap] = q_min[wrap] + np.mod(q[wrap] - q_min[wrap], _TWO_PI)
        q = np.minimum(np.maximum(q, q_min), q_max)
        if time.perf_counter() > deadline:
            break
    return False, best, steps
