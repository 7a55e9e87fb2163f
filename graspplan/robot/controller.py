"""The QP resolved-rate controller: one persistent, warm-started OSQP problem per robot.

Every tick, at configuration ``q``:

1. Pinocchio forward kinematics and the grasp-frame Jacobian ``J`` (6, nv) in the LOCAL frame
   (rows ``[v; ω]`` in grasp-frame axes);
2. the SE(3) error by the log map, ``e = log6(M⁻¹ T_ref)`` (the grasp-frame twist that moves
   the frame ``M`` onto ``T_ref`` in unit time);
3. the desired twist ``v* = v_ref + K e`` (``v_ref`` given in base axes, rotated into the grasp
   frame);
4. the QP over joint velocities ``q̇`` (nv,):

.. math::

    \\min_{\\dot q}\\; \\tfrac12 \\lVert J\\dot q - v^*\\rVert_W^2
        + \\tfrac{\\mu}{2}\\lVert\\dot q\\rVert^2
        + \\tfrac{w_p}{2}\\lVert\\dot q - k_p (q_{post} - q)\\rVert^2

    \\text{s.t.}\\quad \\max\\!\\big(-\\dot q_{max}, \\tfrac{q_{min}-q}{\\Delta t}\\big)
        \\le \\dot q \\le
        \\min\\!\\big(\\dot q_{max}, \\tfrac{q_{max}-q}{\\Delta t}\\big)

i.e. ``P = JᵀWJ + (μ + w_p) I`` and ``c = -(JᵀW v* + w_p k_p (q_post - q))``; the posture
``q_post`` is the home configuration unless the caller passes another (e.g. an IK solution).
``W`` weighs the translational and the rotational block each isotropically, so the cost is the
same in LOCAL and in LOCAL_WORLD_ALIGNED axes (a rotation of both blocks leaves it unchanged);
LOCAL saves rotating the error and the Jacobian. The damping μ keeps ``P`` positive definite at
singular poses, so the step is always finite.

The constraint matrix is the identity and never changes; each tick updates ``P``'s upper
triangle, ``c`` and the bounds of one OSQP problem and solves it warm-started from the previous
tick. The solution is finally projected onto the box (OSQP is an ADMM solver: its iterate can
sit ``eps`` outside), so the position and velocity limits hold exactly after integration.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from math import sqrt
from typing import NamedTuple

import numpy as np
import osqp
import pinocchio as pin
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from graspplan.errors import InputError
from graspplan.robot.model import Robot

__all__ = ["ControllerSettings", "ControlStep", "QPController", "se3_error"]


@dataclass(frozen=True)
class ControllerSettings:
    """Gains and weights of :class:`QPController` (SI units)."""

    gain: float = 50.0  # [1/s] feedback on the SE(3) error; gain * dt <= 1
    position_weight: float = 1.0  # [cost] / [m/s]^2
    orientation_weight: float = 1.0  # [cost] / [rad/s]^2
    damping: float = 1e-4  # [cost] / [rad/s]^2, keeps P positive definite
    posture_weight: float = 1e-3  # [cost] / [rad/s]^2
    posture_gain: float = 1.0  # [1/s] pull towards the home configuration
    eps_abs: float = 1e-6  # OSQP tolerances (its defaults, 1e-3, are too loose here)
    eps_rel: float = 1e-6
    max_iter: int = 400  # OSQP iterations per tick

    def __post_init__(self):
        for k, v in self.__dict__.items():
            if not (np.isfinite(v) and v >= 0):
                raise InputError(f"controller setting {k} must be >= 0, got {v!r}")
        if self.damping + self.posture_weight <= 0:
            raise InputError("damping + posture_weight must be > 0 (singular poses)")


class ControlStep(NamedTuple):
    """One controller tick."""

    qdot: NDArray[np.float64]
    """Shape (nv,): the commanded joint velocity [rad/s], inside the velocity and position box."""
    error: NDArray[np.float64]
    """Shape (6,): the SE(3) error ``log6(M⁻¹ T_ref) = [v; ω]`` in grasp-frame axes."""
    position_error: float
    """[m] distance from the grasp frame to the reference."""
    orientation_error: float
    """[rad] rotation angle from the grasp frame to the reference."""
    status: int
    """OSQP's ``status_val`` (1: solved; otherwise its projected iterate was used; -1000: the
    iterate was not finite and the robot was stopped)."""
    iterations: int
    """OSQP iterations of this tick."""
    tick_time: float
    """[s] wall time of FK + Jacobian + QP update + solve."""


def se3_error(M: pin.SE3, T: pin.SE3) -> tuple[NDArray[np.float64], float, float]:
    """The error from ``M`` to ``T``: ``(Ad_R log6(M⁻¹T) (6,), position [m], angle [rad])``."""
    e = pin.log6(M.actInv(T)).vector
    R = M.rotation
    d = T.translation - M.translation
    w = e[3:]
    return (np.concatenate([R @ e[:3], R @ w]), float(np.sqrt(d @ d)), float(np.sqrt(w @ w)))


class QPController:
    """Resolved-rate control of the grasp frame through one persistent OSQP problem.

    Parameters
    ----------
    robot : Robot
        Its own ``pin.Data`` is used as workspace.
    dt : float
        [s] the control period (position limits are enforced over one period).
    settings : ControllerSettings, optional

    Notes
    -----
    Poses and twists are in the robot's **base** frame (use :meth:`Robot.world_to_base`).
    """

    def __init__(self, robot: Robot, dt: float, settings: ControllerSettings | None = None):
        if not (np.isfinite(dt) and dt > 0):
            raise InputError(f"dt must be a positive number of seconds, got {dt!r}")
        self.robot = robot
        self.dt = float(dt)
        self.settings = s = settings or ControllerSettings()
        n = robot.nv
        sw = np.sqrt([s.position_weight] * 3 + [s.orientation_weight] * 3)  # (6,) √W
        self._sw = None if np.all(sw == 1.0) else sw
        self._sw_col = sw[:, None]
        self._gain = float(s.gain)
        self._Jv = np.empty((6, n + 1))  # [√W J | √W v*] workspace
        self._pc = s.posture_weight * s.posture_gain
        self._q_home = np.array(robot.q_home)
        self._pc_home = self._pc * self._q_home
        self._vmax = np.array(robot.v_max)
        self._neg_vmax = -self._vmax
        self._inv_dt = 1.0 / self.dt
        self._qmin_dt = np.array(robot.q_min) / self.dt
        self._qmax_dt = np.array(robot.q_max) / self.dt
        # upper triangle of P in CSC order: column j holds rows 0..j
        rows, cols = [], []
        for j in range(n):
            rows.extend(range(j + 1))
            cols.extend([j] * (j + 1))
        rows_a, cols_a = np.array(rows), np.array(cols)
        self._p_idx = rows_a * (n + 1) + cols_a  # flat indices into G (nv, nv + 1)
        self._p_diag = (rows_a == cols_a).astype(float)  # diagonal entries of Px
        self._p_reg = self._p_diag * (s.damping + s.posture_weight)
        P = sp.csc_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
        P.sort_indices()
        A = sp.identity(n, format="csc")
        self._qp = osqp.OSQP()
        self._qp.setup(
            P, np.zeros(n), A, -np.asarray(robot.v_max), np.asarray(robot.v_max),
            verbose=False, eps_abs=s.eps_abs, eps_rel=s.eps_rel, max_iter=int(s.max_iter),
            warm_starting=True, polishing=False, check_termination=5, adaptive_rho=True,
        )
        # osqp's Python wrapper spends ~25 µs per update+solve on bookkeeping (a derivative
        # cache and a namespace of the info struct); the extension object does the same work
        # without it. Fall back to the public API if a future osqp moves it.
        self._ext = getattr(self._qp, "_solver", None)
        if self._ext is not None and not all(
            hasattr(self._ext, a) for a in ("update_data_vec", "update_data_mat", "solve")
        ):
            self._ext = None

    def reset(self) -> None:
        """Drop the warm start (e.g. before an unrelated motion)."""
        n = self.robot.nv
        self._qp.warm_start(x=np.zeros(n), y=np.zeros(n))

    def step(
        self,
        q: ArrayLike,
        T_ref: pin.SE3,
        v_ref: ArrayLike | None = None,
        q_posture: ArrayLike | None = None,
        qd_posture: ArrayLike | None = None,
        posture_weight: float | None = None,
        posture_gain: float | None = None,
    ) -> ControlStep:
        """One tick: the joint velocity that tracks ``T_ref`` with feed-forward ``v_ref``.

        Parameters
        ----------
        q : array_like of shape (nq,)
            Current configuration (inside the limits).
        T_ref : pinocchio.SE3
            Reference grasp-frame pose in the base frame.
        v_ref : array_like of shape (6,), optional
            Reference twist ``[v; ω]`` in base axes (linear velocity of the grasp-frame origin).
        q_posture : array_like of shape (nq,), optional
            The posture the redundancy is pulled towards; the home configuration by default.
        qd_posture : array_like of shape (nv,), optional
            Feed-forward joint velocity of the posture term (a joint-space reference), so that
            the term reads ``w_p/2 ‖q̇ − (q̇_post + k_p (q_post − q))‖²``.
        posture_weight, posture_gain : float, optional
            Override ``settings.posture_weight`` / ``settings.posture_gain`` for this tick (to
            track a joint-space reference closely).

        Returns
        -------
        ControlStep
        """
        t0 = time.perf_counter()
        r = self.robot
        model, data, fid = r.model, r.data, r.grasp_frame_id
        q = np.asarray(q, dtype=float)
        pin.computeJointJacobians(model, data, q)
        M = pin.updateFramePlacement(model, data, fid)
        # LOCAL frame throughout: the weighted cost is invariant to rotating both blocks, so this
        # is the LOCAL_WORLD_ALIGNED problem without rotating the error and the Jacobian
        J = pin.getFrameJacobian(model, data, fid, pin.LOCAL)  # (6, nv)
        e = pin.log6(M.actInv(T_ref)).vector  # (6,) SE(3) error in grasp-frame axes
        if v_ref is None:
            v_des = self._gain * e
        else:  # base-axes twist -> grasp-frame axes
            v_ref = np.asarray(v_ref, dtype=float)
            Rt = M.rotation.T
            v_des = np.concatenate([Rt @ v_ref[:3], Rt @ v_ref[3:]]) + self._gain * e  # (6,)
        if self._sw is not None:  # √W J and √W v*
            J = J * self._sw_col
            v_des = v_des * self._sw
        Jv = self._Jv
        Jv[:, :-1] = J
        Jv[:, -1] = v_des
        G = J.T @ Jv  # (nv, nv + 1) = [JᵀWJ | JᵀWv*]
        Px = G.take(self._p_idx)  # upper triangle of JᵀWJ, CSC order
        if posture_weight is None and posture_gain is None and qd_posture is None:
            Px += self._p_reg  # + (μ + w_p) on the diagonal
            pc_post = self._pc_home if q_posture is None else self._pc * np.asarray(q_posture)
            c = q * self._pc - pc_post - G[:, -1]  # (nv,)
        else:
            st = self.settings
            wp = st.posture_weight if posture_weight is None else float(posture_weight)
            kp = st.posture_gain if posture_gain is None else float(posture_gain)
            Px += self._p_diag * (st.damping + wp)
            q_post = self._q_home if q_posture is None else np.asarray(q_posture, dtype=float)
            c = (wp * kp) * (q - q_post) - G[:, -1]
            if qd_posture is not None:
                c -= wp * np.asarray(qd_posture, dtype=float)
        qd = q * self._inv_dt
        lo = np.maximum(self._neg_vmax, self._qmin_dt - qd)
        hi = np.minimum(self._vmax, self._qmax_dt - qd)
        lo = np.minimum(lo, hi)  # q a hair outside a limit: allow only moving back in
        ext = self._ext
        if ext is not None:
            ext.update_data_vec(c, lo, hi)
            ext.update_data_mat(Px, None, None, None)
            ext.solve()
            x = ext.solution.x
            info = ext.info
            status_val, iters = info.status_val, info.iter
        else:  # pragma: no cover - public-API fallback
            self._qp.update(q=c, l=lo, u=hi, Px=Px)
            res = self._qp.solve(raise_error=False)
            x, status_val, iters = res.x, res.info.status_val, res.info.iter
        if x is None or not np.all(np.isfinite(x)):  # never propagate a NaN: stop instead
            x = np.zeros(r.nv)
            status_val = -1000
        qdot = np.minimum(np.maximum(x, lo), hi)
        d = T_ref.translation - M.translation
        w = e[3:]
        tick = time.perf_counter() - t0
        return ControlStep(qdot, e, sqrt(d @ d), sqrt(w @ w), status_val, iters, tick)
