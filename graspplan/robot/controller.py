r"""The QP resolved-rate controller: tasks and limits stacked into one persistent OSQP problem.

The cost is a sum of tasks (:mod:`graspplan.robot.tasks`: :class:`FrameTask` on the grasp
frame, :class:`PostureTask`) and a damping ``μ/2‖q̇‖²``; the constraints are limits
(:mod:`graspplan.robot.limits`): the box ones (configuration, velocity, optionally
acceleration) intersected into the identity rows, and dense rows for the collision-avoidance
velocity damper when one is given. The steps below are the default stack.

Every tick, at configuration ``q``:

1. Pinocchio forward kinematics and the grasp-frame Jacobian ``J`` (6, nv) in the LOCAL frame
   (rows ``[v; ω]`` in grasp-frame axes);
2. the SE(3) error by the log map, ``e = log6(M⁻¹ T_ref)`` (the grasp-frame twist that moves
   the frame ``M`` onto ``T_ref`` in unit time), and its exact Jacobian
   ``J_e = Jlog6(T_ref⁻¹ M) J`` (``ė = −J_e q̇`` for a fixed reference; pink's FrameTask uses
   the same);
3. the desired task velocity ``v* = K e + Jlog6(X⁻¹) Ad_X ν_ref`` (``ν_ref`` the reference
   twist as a body twist of the reference frame; the full adjoint of the error, see
   :mod:`graspplan.robot.tasks`);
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
a joint reference with its velocity as feed-forward); on a continuous joint ``q_post − q`` is
taken the short way round (in (−π, π]), and its position bounds are ±inf, so only the velocity
limit binds there. ``W`` weighs the translational and the
rotational block each isotropically, so for small errors (``Jlog6 ≈ I``) the cost is the same
as in LOCAL_WORLD_ALIGNED axes; :meth:`Robot.jacobian` gives that Jacobian. The damping μ keeps
``P`` positive definite at singular poses, so the step is always finite.

The constraint matrix is the identity (plus the collision rows, whose values change but not
their pattern); each tick updates ``P``'s upper triangle, ``c``, the bounds (and the collision
rows) of one OSQP problem and solves it warm-started from the previous tick. OSQP's status is
read every tick and returned in :attr:`ControlStep.status`: a solved or inaccurately solved
problem, or one stopped at ``max_iter``, gives its iterate (the caller sees the status); an
infeasible or otherwise failed problem, or a non-finite iterate, gives ``q̇ = 0`` (stop). The
solution is finally projected onto the box (OSQP is an ADMM solver: its iterate can sit
``eps`` outside), so the position and velocity limits hold exactly after integration.

The controller owns its ``pin.Data`` (:attr:`QPController.data`): the robot's own ``data``
(IK, FK) is never touched by a tick.

In a scene (a :class:`~graspplan.robot.collision.CollisionChecker`), add the collision limit::

    from graspplan.robot.limits import collision_limit, default_limits
    ctl = QPController(robot, dt, limits=default_limits(robot) + (collision_limit(checker),))
    st = ctl.step(q, T_ref, v_ref)  # st.min_distance: the nearest pair it saw [m]
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from math import isfinite, sqrt
from typing import NamedTuple

import numpy as np
import osqp
import pinocchio as pin
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from graspplan.errors import InputError
from graspplan.robot.limits import INF, ConfigurationLimit, VelocityLimit, write_unit_rows
from graspplan.robot.model import Robot
from graspplan.robot.tasks import FrameTask, PostureTask

__all__ = ["ControllerSettings", "ControlStep", "QPController", "STATUS_SOLVED",
           "STATUS_NOT_FINITE", "status_name"]

#: OSQP's ``status_val`` of a solved problem.
STATUS_SOLVED = 1
#: The ``status`` of a tick whose iterate was not finite (the robot was stopped).
STATUS_NOT_FINITE = -1000
#: Statuses whose iterate is used (projected onto the box): solved, solved inaccurate, the
#: iteration limit and the time limit. Any other status stops the robot for that tick.
_USABLE = (1, 2, 7, 8)
#: Primal infeasible (and its inaccurate variant).
_INFEASIBLE = (3, 4)
_TWO_PI = 2.0 * np.pi


def status_name(status: int) -> str:
    """OSQP's name of a ``status_val`` (``"solved"``, ``"maximum iterations reached"``, …)."""
    if status == STATUS_NOT_FINITE:
        return "non-finite iterate (stopped)"
    try:
        name = osqp.SolverStatus(status).name
    except ValueError:
        return f"unknown OSQP status {status}"
    return name.removeprefix("OSQP_").replace("_", " ").lower()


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
        if int(self.max_iter) < 1:
            raise InputError(f"max_iter must be >= 1, got {self.max_iter!r}")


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
    """OSQP's ``status_val`` (1: solved; 2, 7, 8: solved inaccurately, iteration or time limit —
    its projected iterate was used; any other: the robot was stopped; -1000: the iterate was
    not finite and the robot was stopped). See :func:`status_name`."""
    iterations: int
    """OSQP iterations of this tick."""
    tick_time: float
    """[s] wall time of FK + Jacobians + limits + QP update + solve."""
    min_distance: float = float("inf")
    """[m] the smallest pair distance the collision limit saw this tick (inf without one)."""

    @property
    def solved(self) -> bool:
        """OSQP solved this tick's problem to its tolerances."""
        return self.status == STATUS_SOLVED


class QPController:
    """Resolved-rate control of the grasp frame through one persistent OSQP problem.

    Parameters
    ----------
    robot : Robot
    dt : float
        [s] the control period (position limits are enforced over one period).
    settings : ControllerSettings, optional
    limits : sequence, optional
        The limits (:mod:`graspplan.robot.limits`); by default a :class:`ConfigurationLimit`
        and a :class:`VelocityLimit` from the robot's limits. Box limits (with
        ``compute_qp_bounds``) are intersected; the others (with ``dim`` and
        ``compute_qp_inequalities``, e.g. :class:`CollisionAvoidanceLimit`) add ``dim`` rows.

    Attributes
    ----------
    data : pinocchio.Data
        The controller's own workspace.
    frame_task : FrameTask
    posture_task : PostureTask

    Notes
    -----
    Poses and twists are in the robot's **base** frame (use :meth:`Robot.world_to_base`).
    """

    def __init__(self, robot: Robot, dt: float, settings: ControllerSettings | None = None,
                 *, limits: Sequence | None = None):
        if not (np.isfinite(dt) and dt > 0):
            raise InputError(f"dt must be a positive number of seconds, got {dt!r}")
        self.robot = robot
        self.model = robot.model
        self.data = robot.model.createData()
        self.dt = float(dt)
        self.settings = s = settings or ControllerSettings()
        n = robot.nv
        self.frame_task = FrameTask(robot.grasp_frame_id, s.position_weight,
                                    s.orientation_weight, s.gain)
        self.posture_task = PostureTask(robot.q_home, s.posture_weight, s.posture_gain)
        if limits is None:
            limits = (ConfigurationLimit(robot.q_min, robot.q_max), VelocityLimit(robot.v_max))
        self.limits = tuple(limits)
        self._box = [lim for lim in self.limits if hasattr(lim, "compute_qp_bounds")]
        self._rows = [lim for lim in self.limits if not hasattr(lim, "compute_qp_bounds")]
        kinds = [type(lim) for lim in self._box]
        self._default_box = kinds == [ConfigurationLimit, VelocityLimit]
        m = sum(int(lim.dim) for lim in self._rows)
        self._m = m
        # rows whose negative bounds push a pair back out (CollisionAvoidanceLimit.restore):
        # relaxed to 0 if that makes the problem infeasible (see step)
        relax = []
        for lim in self._rows:
            relax += [getattr(lim, "restore", 0.0) > 0] * int(lim.dim)
        self._relax = np.flatnonzero(relax) + n if any(relax) else None
        self._qd_prev = np.zeros(n)
        # The QP's cost as one least-squares matrix, so that P and c come out of one product:
        #   A = [ √W J_e | √W v*                                  ]   (6 rows, the frame task)
        #       [ s I    | (w_p / s) (q̇_post + k_p (q_post - q))  ]   (nv rows), s = √(μ + w_p)
        # AᵀA = [P | -c]: the posture rows carry the damping too ((μ + w_p) I and -w_p v_post).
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
        self._mq = np.empty(n)
        self._q_home = np.array(robot.q_home)
        cont = np.asarray(getattr(robot, "continuous", np.zeros(n, bool)), bool)
        self._cont = cont if cont.any() else None  # no position limit there (±inf)
        self._vmax = np.array(robot.v_max)
        self._neg_vmax = -self._vmax
        self._inv_dt = 1.0 / self.dt
        if self._default_box:
            cl, vl = self._box
            self._qmin_dt = np.array(cl.q_min) / self.dt
            self._qmax_dt = np.array(cl.q_max) / self.dt
            self._vmax = np.array(vl.v_max)
            self._neg_vmax = -self._vmax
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
        # constraints: [I; D] with D dense (m, nv): column j holds row j, then rows n..n+m-1
        self._Ax = np.zeros((n, 1 + m))
        self._Ax[:, 0] = 1.0
        if m:
            A = sp.csc_matrix(
                (np.ones(n * (1 + m)),
                 (np.concatenate([[j] + list(range(n, n + m)) for j in range(n)]),
                  np.repeat(np.arange(n), 1 + m))), shape=(n + m, n))
            A.sort_indices()
        else:
            A = sp.identity(n, format="csc")
        self._l = np.full(n + m, -INF)
        self._u = np.full(n + m, INF)
        # the box bounds are views into the bounds of the whole problem (no copy per tick)
        self._lo, self._hi = self._l[:n], self._u[:n]
        # each dense limit's columns in the constraint values (after the identity's column 0)
        # and its in-place writer (CollisionAvoidanceLimit.write_qp_rows), if any
        self._row_blocks = []
        r0 = 1
        for lim in self._rows:
            k = int(lim.dim)
            self._row_blocks.append((lim, getattr(lim, "write_qp_rows", None),
                                     self._Ax[:, r0:r0 + k], self._u[n + r0 - 1:n + r0 - 1 + k]))
            r0 += k
        self._qp = osqp.OSQP()
        opts = dict(
            verbose=False, eps_abs=s.eps_abs, eps_rel=s.eps_rel, max_iter=int(s.max_iter),
            warm_starting=True, polishing=False, check_termination=5,
            # the problem is small and well scaled (weights ~1, rad/s): skipping OSQP's Ruiz
            # scaling saves work on every matrix update without costing iterations; ρ adapts
            # every 25 iterations (fewer iterations per tick than OSQP's automatic interval)
            scaling=0, adaptive_rho=True, adaptive_rho_interval=25,
        )
        if m:
            # with the dense rows (unit-norm, see write_unit_rows) ρ adapts every 100
            # iterations: measured on benchmarks/controller.py's scene, median ~25 iterations
            # a tick (every 25: several times more; Ruiz scaling on top: ~5x more)
            opts.update(adaptive_rho_interval=100)
        self._qp.setup(P, np.zeros(n), A, self._l, self._u, **opts)
        if m:  # the first tick's values (pattern set above with ones)
            self._qp.update(Ax=self._Ax.ravel().copy())
        # osqp's Python wrapper spends ~25 µs per update+solve on bookkeeping (a derivative
        # cache and a namespace of the info struct); its extension object (``OSQP._solver``,
        # osqp 1.x) does the same work without it. Fall back to the public API if a future
        # osqp moves it.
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
        self.posture_task.weight, self.posture_task.gain = weight, gain
        if (weight, gain) == getattr(self, "_posture_default", None):
            self._posture = self._posture_default  # identity check on the hot path

    def reset(self) -> None:
        """Drop the warm start and the previous command (e.g. before an unrelated motion)."""
        n = self.robot.nv
        self._qp.warm_start(x=np.zeros(n), y=np.zeros(n + self._m))
        self._qd_prev = np.zeros(n)

    def _bounds(self, q: NDArray) -> tuple[NDArray, NDArray]:
        lo, hi, mq = self._lo, self._hi, self._mq  # preallocated (osqp copies its inputs)
        if self._default_box:
            np.multiply(q, -self._inv_dt, out=mq)
            np.maximum(np.add(mq, self._qmin_dt, out=lo), self._neg_vmax, out=lo)
            np.minimum(np.add(mq, self._qmax_dt, out=hi), self._vmax, out=hi)
        else:
            lo.fill(-INF)
            hi.fill(INF)
            for lim in self._box:
                a, b = lim.compute_qp_bounds(q, self.dt, self._qd_prev)
                np.maximum(lo, a, out=lo)
                np.minimum(hi, b, out=hi)
        np.minimum(lo, hi, out=lo)  # q a hair outside a limit: allow only moving back in
        return lo, hi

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
            Reference twist ``[v; ω]`` in base axes (linear velocity of the reference frame's
            origin).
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
        model, data = self.model, self.data
        q = np.asarray(q, dtype=float)
        pin.computeJointJacobians(model, data, q)
        ft = self.frame_task
        ft.T_ref = T_ref
        ft.v_ref = None if v_ref is None else np.asarray(v_ref, dtype=float)
        ft.compute_residual(model, data, self._J_cols, self._v_col)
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
        if self._cont is not None:  # a continuous joint is pulled the short way round
            pc = post[self._cont]
            post[self._cont] = pc - _TWO_PI * np.round(pc / _TWO_PI)
        post *= self._post_scale * self._post_kp
        if qd_posture is not None:
            post += self._post_scale * np.asarray(qd_posture, dtype=float)
        G = np.dot(self._A_cols.T, self._A)  # (nv, nv + 1) = [P | -c]
        Px = G.take(self._p_idx)  # upper triangle of P, CSC order
        c = np.negative(G[:, -1])  # (nv,)
        if self._default_box:  # inlined _bounds (the hot path)
            lo, hi, mq = self._lo, self._hi, self._mq
            np.multiply(q, -self._inv_dt, out=mq)
            np.maximum(np.add(mq, self._qmin_dt, out=lo), self._neg_vmax, out=lo)
            np.minimum(np.add(mq, self._qmax_dt, out=hi), self._vmax, out=hi)
            np.minimum(lo, hi, out=lo)
        else:
            lo, hi = self._bounds(q)
        n = len(lo)
        d_min = float("inf")
        ext = self._ext
        if self._m:
            l, u = self._l, self._u
            # (lo and hi are views of l and u; each limit's rows go into its own views of the
            # constraint values and of u, at unit norm: see write_unit_rows)
            for lim, write, Gt_k, h_k in self._row_blocks:
                if write is not None:  # the limit writes them in place
                    write(model, data, q, self.dt, Gt_k, h_k)
                else:
                    con = lim.compute_qp_inequalities(model, data, q, self.dt)
                    write_unit_rows(con.G, con.h, Gt_k, h_k)
                    np.clip(h_k, -1e29, INF, out=h_k)  # inactive: inf; keep l <= u for OSQP
                d_min = min(d_min, getattr(lim, "min_distance", d_min))
            Ax = self._Ax.ravel()
            if ext is not None:
                ext.update_data_vec(c, l, u)
                ext.update_data_mat(Px, None, Ax, None)
            else:  # pragma: no cover - public-API fallback
                self._qp.update(q=c, l=l, u=u, Px=Px, Ax=Ax)
        elif ext is not None:
            ext.update_data_vec(c, lo, hi)
            ext.update_data_mat(Px, None, None, None)
        else:  # pragma: no cover - public-API fallback
            self._qp.update(q=c, l=lo, u=hi, Px=Px)
        if ext is not None:
            ext.solve()
            x = ext.solution.x
            info = ext.info
        else:  # pragma: no cover - public-API fallback
            res = self._qp.solve(raise_error=False)
            x, info = res.x, res.info
        status_val = int(info.status_val)
        iters = int(info.iter)
        if status_val in _INFEASIBLE and self._relax is not None and ext is not None:
            u = self._u
            ur = u[self._relax]
            if (ur < 0).any():  # the push-back cannot be met: only forbid getting closer
                u[self._relax] = np.maximum(ur, 0.0)
                ext.update_data_vec(None, None, u)
                ext.solve()
                x, info = ext.solution.x, ext.info
                status_val = int(info.status_val)
                iters += int(info.iter)
        if x is None or not isfinite(x.dot(x)):  # never propagate a NaN or inf: stop instead
            x, status_val = np.zeros(n), STATUS_NOT_FINITE
        elif status_val not in _USABLE:  # infeasible, non-convex, unsolved: stop
            x = np.zeros(n)
        qdot = np.minimum(np.maximum(x, lo), hi)
        self._qd_prev = qdot
        tick = time.perf_counter() - t0
        # reporting, outside the timed tick
        e = ft.error
        d = T_ref.translation - ft.M.translation
        w = e[3:]
        return ControlStep(qdot, e, sqrt(d @ d), sqrt(w @ w), status_val, iters, tick,
                           d_min)
