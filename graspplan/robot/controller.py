r"""The QP resolved-rate controller: one persistent, warm-started OSQP problem per robot.

Every tick, at configuration ``q``:

1. Pinocchio forward kinematics and the grasp-frame Jacobian ``J`` (6, nv) in the LOCAL frame
   (rows ``[v; ω]`` in grasp-frame axes);
2. the SE(3) error by the log map, ``e = log6(M⁻¹ T_ref)`` (the grasp-frame twist that moves
   the frame ``M`` onto ``T_ref`` in unit time), and its exact Jacobian
   ``J_e = Jlog6(T_ref⁻¹ M) J`` (``ė = −J_e q̇`` for a fixed reference; pink's FrameTask uses
   the same);
3. the desired task velocity ``v* = Jlog6 · v_ref + K e`` (``v_ref`` is given in base axes
   and rotated into the grasp frame);
4. the QP over joint velocities ``q̇`` (nv,):

.. math::

    \min_{\dot q}\; \tfrac12 \lVert J_e\dot q - v^*\rVert_W^2
        + \tfrac{\mu}{2}\lVert\dot q\rVert^2
        + \tfrac{w_p}{2}\lVert\dot q - k_p (q_{post} - q)\rVert^2

    \text{s.t.}\quad \max\!\big(-\dot q_{max}, \tfrac{q_{min}-q}{\Delta t}\big)
        \le \dot q \le
        \min\!\big(\dot q_{max}, \tfrac{q_{max}-q}{\Delta t}\big)

i.e. ``P = J_eᵀWJ_e + (μ + w_p) I`` and ``c = -(J_eᵀW v* + w_p k_p (q_post - q))``; the posture
``q_post`` is the home configuration unless the caller passes another (e.g. an IK solution, or
a joint reference with its velocity as feed-forward). ``W`` weighs the translational and the
rotational block each isotropically, so for small errors (``Jlog6 ≈ I``) the cost is the same
as in LOCAL_WORLD_ALIGNED axes; :meth:`Robot.jacobian` gives that Jacobian. The damping μ keeps
``P`` positive definite at singular poses, so the step is always finite.

The constraint matrix is the identity and never changes; each tick updates ``P``'s upper
triangle, ``c`` and the bounds of one OSQP problem and solves it warm-started from the previous
tick. The solution is finally projected onto the box (OSQP is an ADMM solver: its iterate can
sit ``eps`` outside), so the position and velocity limits hold exactly after integration.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from math import isfinite, sqrt
from typing import NamedTuple

import numpy as np
import osqp
import pinocchio as pin
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from graspplan.errors import InputError
from graspplan.robot.model import Robot

__all__ = ["ControllerSettings", "ControlStep", "QPController"]


@dataclass(frozen=True)
class ControllerSettings:
    """Gains and weights of :class:`QPController` (SI units)."""

    gain: float = 50.0  # [1/s] feedback on the SE(3) error; gain * dt <= 1
    position_weight: float = 1.0  # [cost] / [m/s]^2
    orientation_weight: float = 1.0  # [cost] / [rad/s]^2
    damping: float = 1e-4  # [cost] / [rad/s]^2, keeps P positive definite
    posture_weight: float = 1e-3  # [cost] / [rad/s]^2
    posture_gain: float = 1.0  # [1/s] pull towards the home configuration
    eps_abs: float = 1e-5  # OSQP tolerances: its defaults (1e-3) are too loose here
    eps_rel: float = 1e-5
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
        # The QP's cost as one least-squares matrix, so that P and c come out of one product:
        #   A = [ √W J_e      | √W v*                              ]   (6 rows)
        #       [ s I         | (w_p / s) (q̇_post + k_p (q_post - q)) ]   (nv rows), s = √(μ + w_p)
        # AᵀA = [P | -c] (the damping and posture rows add (μ + w_p) I and -w_p v_post).
        self._A = np.zeros((6 + n, n + 1))
        self._J_cols = self._A[:6, :-1]  # views into A
        self._v_col = self._A[:6, -1]
        self._post_col = self._A[6:, -1]
        self._A_cols = self._A[:, :-1]
        # the (w_p, k_p) the posture rows currently hold (none yet)
        self._posture: tuple[float, float] | tuple[None, None] = (None, None)
        self._set_posture_rows(s.posture_weight, s.posture_gain)
        self._posture_default: tuple[float, float] = (s.posture_weight, s.posture_gain)
        self._posture = self._posture_default
        self._lo, self._hi, self._mq = np.empty(n), np.empty(n), np.empty(n)
        self._q_home = np.array(robot.q_home)
        self._vmax = np.array(robot.v_max)
        self._neg_vmax = -self._vmax
        self._inv_dt = 1.0 / self.dt
        self._qmin_dt = np.array(robot.q_min) / self.dt
        self._qmax_dt = np.array(robot.q_max) / self.dt
        # upper triangle of P in CSC order: column j holds rows 0..j
        rows: list[int] = []
        cols: list[int] = []
        for j in range(n):
            rows.extend(range(j + 1))
            cols.extend([j] * (j + 1))
        rows_a, cols_a = np.array(rows), np.array(cols)
        self._p_idx = rows_a * (n + 1) + cols_a  # flat indices into G (nv, nv + 1)
        P = sp.csc_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
        P.sort_indices()
        A = sp.identity(n, format="csc")
        self._qp = osqp.OSQP()
        self._qp.setup(
            P, np.zeros(n), A, -np.asarray(robot.v_max), np.asarray(robot.v_max),
            verbose=False, eps_abs=s.eps_abs, eps_rel=s.eps_rel, max_iter=int(s.max_iter),
            warm_starting=True, polishing=False, check_termination=5,
            # the problem is small and well scaled (weights ~1, rad/s): skipping OSQP's Ruiz
            # scaling saves work on every matrix update without costing iterations; ρ adapts
            # every 25 iterations (fewer iterations per tick than OSQP's automatic interval)
            scaling=0, adaptive_rho=True, adaptive_rho_interval=25,
        )
        # osqp's Python wrapper spends ~25 µs per update+solve on bookkeeping (a derivative
        # cache and a namespace of the info struct); the extension object does the same work
        # without it. Fall back to the public API if a future osqp moves it.
        self._ext = getattr(self._qp, "_solver", None)
        if self._ext is not None and not all(
            hasattr(self._ext, a) for a in ("update_data_vec", "update_data_mat", "solve")
        ):
            self._ext = None

    def _set_posture_rows(self, weight: float, gain: float) -> None:
        """Write the damping / posture rows of the least-squares matrix for ``(w_p, k_p)``."""
        if self._posture == (weight, gain):
            return
        sr = sqrt(self.settings.damping + weight)
        np.fill_diagonal(self._A[6:, :-1], sr)
        self._post_scale = weight / sr  # (w_p / s)
        self._post_kp = gain
        self._posture = (weight, gain)
        if (weight, gain) == getattr(self, "_posture_default", None):
            self._posture = self._posture_default  # identity check on the hot path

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
        # LOCAL frame throughout (see the module docstring)
        J = pin.getFrameJacobian(model, data, fid, pin.LOCAL)  # (6, nv)
        X = M.actInv(T_ref)
        e = pin.log6(X).vector  # (6,) SE(3) error in grasp-frame axes
        Jl = pin.Jlog6(X.inverse())  # (6, 6): e changes by -Jl J q̇ (exact log-map Jacobian)
        self._J_cols[:] = np.dot(Jl, J)  # (np.dot: less overhead than @ on small arrays)
        if v_ref is None:
            np.multiply(e, self._gain, out=self._v_col)
        else:  # base-axes twist -> grasp-frame axes, through the same log-map Jacobian
            v_ref = np.asarray(v_ref, dtype=float)
            Rt = M.rotation.T
            v_loc = np.concatenate([Rt @ v_ref[:3], Rt @ v_ref[3:]])
            np.multiply(e, self._gain, out=self._v_col)
            self._v_col += Jl @ v_loc
        if self._sw is not None:
            self._A[:6] *= self._sw_col
        if posture_weight is None and posture_gain is None:
            if self._posture is not self._posture_default:
                self._set_posture_rows(*self._posture_default)
        else:
            st = self.settings
            self._set_posture_rows(
                st.posture_weight if posture_weight is None else float(posture_weight),
                st.posture_gain if posture_gain is None else float(posture_gain),
            )
        post = self._post_col  # (w_p / s) (q̇_post + k_p (q_post - q))
        np.subtract(self._q_home if q_posture is None else q_posture, q, out=post)
        post *= self._post_scale * self._post_kp
        if qd_posture is not None:
            post += self._post_scale * np.asarray(qd_posture, dtype=float)
        G = np.dot(self._A_cols.T, self._A)  # (nv, nv + 1) = [P | -c]
        Px = G.take(self._p_idx)  # upper triangle of P, CSC order
        c = np.negative(G[:, -1])  # (nv,)
        lo, hi, mq = self._lo, self._hi, self._mq  # preallocated (osqp copies its inputs)
        np.multiply(q, -self._inv_dt, out=mq)
        np.maximum(np.add(mq, self._qmin_dt, out=lo), self._neg_vmax, out=lo)
        np.minimum(np.add(mq, self._qmax_dt, out=hi), self._vmax, out=hi)
        np.minimum(lo, hi, out=lo)  # q a hair outside a limit: allow only moving back in
        ext = self._ext
        if ext is not None:
            ext.update_data_vec(c, lo, hi)
            ext.update_data_mat(Px, None, None, None)
            ext.solve()
            x = ext.solution.x
        else:  # pragma: no cover - public-API fallback
            self._qp.update(q=c, l=lo, u=hi, Px=Px)
            res = self._qp.solve(raise_error=False)
            x = res.x
        finite = x is not None and isfinite(x.dot(x))
        if not finite:  # never propagate a NaN or inf: stop instead
            x = np.zeros(r.nv)
        qdot = np.minimum(np.maximum(x, lo), hi)
        tick = time.perf_counter() - t0
        # reporting, outside the timed tick
        info = ext.info if ext is not None else res.info
        status_val = info.status_val if finite else -1000
        iters = info.iter
        d = T_ref.translation - M.translation
        w = e[3:]
        return ControlStep(qdot, e, sqrt(d @ d), sqrt(w @ w), status_val, iters, tick)
