r"""The QP resolved-rate controller: tasks and limits stacked into one persistent OSQP problem.

``QPController(robot, dt, tasks, limits)``. The cost is a sum of tasks (the
:class:`~graspplan.robot.tasks.Task` protocol: by default a :class:`FrameTask` on the grasp
frame and a :class:`PostureTask`) and a damping ``μ/2‖q̇‖²``; each task writes its rows
``[A_k | b_k]`` into the block of one least-squares matrix the controller hands it, and
``[P | −c]`` comes out of one product. The constraints are limits (the
:class:`~graspplan.robot.limits.Limit` protocol, :mod:`graspplan.robot.limits`): each one
intersects its box into the bounds of the identity rows (configuration, velocity, optionally
acceleration) and writes its dense rows (``dim`` of them: the collision-avoidance velocity
damper when one is given) into its block of the constraint matrix. The steps below are the
default stack.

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

The constraint matrix is the identity (plus the limits' dense rows, whose values change but not
their pattern); each tick updates ``P``'s upper triangle, ``c``, the bounds (and the dense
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

Tasks and limits of your own subclass :class:`~graspplan.robot.tasks.Task` and
:class:`~graspplan.robot.limits.Limit` (``examples/08_custom_limit.py``)::

    ctl = QPController(robot, dt, default_tasks(robot) + (my_task,),
                       default_limits(robot) + (my_limit,))
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from math import inf, isfinite, sqrt
from typing import NamedTuple

import numpy as np
import osqp
import pinocchio as pin
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from graspplan.errors import InputError
from graspplan.robot.limits import INF, Limit, default_limits
from graspplan.robot.robot import Robot
from graspplan.robot.tasks import FrameTask, PostureTask, Task

__all__ = ["ControllerSettings", "ControlStep", "QPController", "STATUS_SOLVED",
           "STATUS_NOT_FINITE", "default_tasks", "status_name"]

#: OSQP's ``status_val`` of a solved problem.
STATUS_SOLVED = 1
#: The ``status`` of a tick whose iterate was not finite (the robot was stopped).
STATUS_NOT_FINITE = -1000
#: Statuses whose iterate is used (projected onto the box): solved, solved inaccurate, the
#: iteration limit and the time limit. Any other status stops the robot for that tick.
_USABLE = (1, 2, 7, 8)
#: Primal infeasible (and its inaccurate variant).
_INFEASIBLE = (3, 4)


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
    """Gains and weights of :class:`QPController` (SI units).

    ``gain`` to ``posture_gain`` (but ``damping``) shape the default tasks
    (:func:`default_tasks`); ``damping`` and the OSQP settings apply to any tasks.
    """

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


def default_tasks(robot: Robot, settings: ControllerSettings | None = None) -> tuple[Task, ...]:
    """The controller's default tasks: ``(FrameTask, PostureTask)`` of ``robot``.

    The grasp frame's pose (weights and gain from ``settings``) and the home configuration
    (``posture_weight``, ``posture_gain``; continuous joints the short way round).
    """
    s = settings or ControllerSettings()
    return (FrameTask(robot.grasp_frame_id, s.position_weight, s.orientation_weight, s.gain),
            PostureTask(robot.q_home, s.posture_weight, s.posture_gain,
                        continuous=robot.continuous))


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
    """Resolved-rate control through one persistent OSQP problem of tasks and limits.

    Parameters
    ----------
    robot : Robot
    dt : float
        [s] the control period (position limits are enforced over one period).
    tasks : sequence of Task, optional
        The cost's terms (:class:`~graspplan.robot.tasks.Task`); by default
        :func:`default_tasks` (the grasp frame's pose and the home posture, from
        ``settings``). :meth:`step`'s pose reference drives the first :class:`FrameTask`, its
        posture arguments the first :class:`PostureTask`.
    limits : sequence of Limit, optional
        The constraints (:class:`~graspplan.robot.limits.Limit`); by default
        :func:`~graspplan.robot.limits.default_limits` (a :class:`ConfigurationLimit` and a
        :class:`VelocityLimit` from the robot's limits).
    settings : ControllerSettings, optional
        The damping and OSQP's settings (and the default tasks' weights and gains).

    Attributes
    ----------
    data : pinocchio.Data
        The controller's own workspace.
    tasks, limits : tuple
    frame_task : FrameTask or None
    posture_task : PostureTask or None

    Notes
    -----
    Poses and twists are in the robot's **base** frame (use :meth:`Robot.world_to_base`).
    """

    def __init__(self, robot: Robot, dt: float, tasks: Sequence[Task] | None = None,
                 limits: Sequence[Limit] | None = None, *,
                 settings: ControllerSettings | None = None):
        if not (np.isfinite(dt) and dt > 0):
            raise InputError(f"dt must be a positive number of seconds, got {dt!r}")
        if isinstance(tasks, ControllerSettings):
            raise InputError("QPController(robot, dt, tasks, limits): pass the settings as "
                             "settings=...")
        self.robot = robot
        self.model = robot.model
        self.data = robot.model.createData()
        self.dt = float(dt)
        self.settings = s = settings or ControllerSettings()
        n = robot.nv
        self.tasks = tuple(default_tasks(robot, s) if tasks is None else tasks)
        self.limits = tuple(default_limits(robot) if limits is None else limits)
        for i, task in enumerate(self.tasks):
            if not isinstance(task, Task):
                raise InputError(f"tasks[{i}] ({type(task).__name__}) is not a "
                                 "graspplan.robot.tasks.Task (subclass it)")
        for i, lim in enumerate(self.limits):
            if not isinstance(lim, Limit):
                raise InputError(f"limits[{i}] ({type(lim).__name__}) is not a "
                                 "graspplan.robot.limits.Limit (subclass it)")
        self.frame_task = next((t for t in self.tasks if isinstance(t, FrameTask)), None)
        self.posture_task = next((t for t in self.tasks if isinstance(t, PostureTask)), None)
        # The QP's cost as one least-squares matrix, so that P and c come out of one product:
        #   A = [ A_k     | b_k ]   (each task's dim rows, in order)
        #       [ √μ I    | 0   ]   (nv rows, the damping: written once)
        # AᵀA = [P | -c].
        dims = [int(t.dim) for t in self.tasks]
        r = sum(dims)
        self._A = np.zeros((r + n, n + 1))
        np.fill_diagonal(self._A[r:, :-1], sqrt(s.damping))
        self._A_cols = self._A[:, :-1]
        self._task_blocks = []
        r0 = 0
        for task, k in zip(self.tasks, dims):
            self._task_blocks.append((task, self._A[r0:r0 + k, :-1], self._A[r0:r0 + k, -1]))
            r0 += k
        self._rows = [lim for lim in self.limits if int(lim.dim) > 0]
        # the boxes that change with q (or the last command), written every tick, on top of
        # the constant ones, written once (e.g. the velocity limit)
        self._varying = [lim for lim in self.limits if not lim.constant_box]
        self._lo0, self._hi0 = np.full(n, -INF), np.full(n, INF)
        for lim in self.limits:
            if lim.constant_box:
                lim.write_qp_bounds(robot.q_home, self.dt, None, self._lo0, self._hi0)
        m = sum(int(lim.dim) for lim in self._rows)
        self._m = m
        self._qd_prev = np.zeros(n)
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
        # each dense limit's block: its columns of the constraint values (after the
        # identity's column 0) and its bounds in u
        self._row_blocks = []
        r0 = 1
        for lim in self._rows:
            k = int(lim.dim)
            self._row_blocks.append((lim, self._Ax[:, r0:r0 + k],
                                     self._u[n + r0 - 1:n + r0 - 1 + k]))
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

    def reset(self) -> None:
        """Drop the warm start and the previous command (e.g. before an unrelated motion)."""
        n = self.robot.nv
        self._qp.warm_start(x=np.zeros(n), y=np.zeros(n + self._m))
        self._qd_prev = np.zeros(n)

    def step(
        self,
        q: ArrayLike,
        T_ref: pin.SE3 | None = None,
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
        T_ref : pinocchio.SE3, optional
            Reference grasp-frame pose in the base frame (the frame task's target; None: the
            target it has).
        v_ref : array_like of shape (6,), optional
            Reference twist ``[v; ω]`` in base axes (linear velocity of the reference frame's
            origin).
        q_posture : array_like of shape (nq,), optional
            The posture the redundancy is pulled towards this tick; the posture task's own
            target (the home configuration by default) otherwise.
        qd_posture : array_like of shape (nv,), optional
            Feed-forward joint velocity of the posture term (a joint-space reference), so that
            the term reads ``w_p/2 ‖q̇ − (q̇_post + k_p (q_post − q))‖²``.
        posture_weight, posture_gain : float, optional
            Override the posture task's weight / gain for this tick (to track a joint-space
            reference closely).

        Returns
        -------
        ControlStep
        """
        ft = self.frame_task
        if T_ref is not None:
            if ft is None:
                raise InputError("step(T_ref=...): the controller has no FrameTask")
            ft.T_ref = T_ref
            ft.v_ref = None if v_ref is None else np.asarray(v_ref, dtype=float)
        pt = self.posture_task
        if pt is not None:
            pt.override(q_posture, qd_posture, posture_weight, posture_gain)
        elif not (q_posture is None and qd_posture is None and posture_weight is None
                  and posture_gain is None):
            raise InputError("step(q_posture=...): the controller has no PostureTask")
        return self.solve(q)

    def solve(self, q: ArrayLike) -> ControlStep:
        """One tick with the tasks' current targets: the joint velocity at ``q`` (nq,).

        Returns
        -------
        ControlStep
            Its error fields are the first :class:`FrameTask`'s (NaN without one).
        """
        t0 = time.perf_counter()
        model, data, dt = self.model, self.data, self.dt
        q = np.asarray(q, dtype=float)
        pin.computeJointJacobians(model, data, q)
        for task, A_k, b_k in self._task_blocks:  # each task's rows into its block
            task.write_rows(model, data, q, A_k, b_k)
        G = np.dot(self._A_cols.T, self._A)  # (nv, nv + 1) = [P | -c]
        Px = G.take(self._p_idx)  # upper triangle of P, CSC order
        c = np.negative(G[:, -1])  # (nv,)
        lo, hi = self._lo, self._hi  # views of the problem's bounds l, u
        np.copyto(lo, self._lo0)  # the constant boxes
        np.copyto(hi, self._hi0)
        qd_prev = self._qd_prev
        for lim in self._varying:  # each other limit's box, intersected
            lim.write_qp_bounds(q, dt, qd_prev, lo, hi)
        np.minimum(lo, hi, out=lo)  # q a hair outside a limit: allow only moving back in
        n = len(lo)
        d_min = inf
        ext = self._ext
        if self._m:
            l, u = self._l, self._u
            for lim, Gt_k, h_k in self._row_blocks:  # each limit's dense rows, in its block
                lim.write_qp_rows(model, data, q, dt, Gt_k, h_k)
                if lim.min_distance < d_min:
                    d_min = lim.min_distance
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
        if ext is not None:  # (the body of _solve_qp: the hot path)
            ext.solve()
            x, info = ext.solution.x, ext.info
            status_val, iters = int(info.status_val), int(info.iter)
        else:  # pragma: no cover - public-API fallback
            x, status_val, iters = self._solve_qp()
        if status_val in _INFEASIBLE and self._m:
            # a limit may loosen its rows (the collision limit: a push-back that cannot be
            # met becomes "no closer"); then once more
            relaxed = False
            for lim, _, h_k in self._row_blocks:
                relaxed = lim.relax(h_k) or relaxed
            if relaxed:
                if ext is not None:
                    ext.update_data_vec(None, None, self._u)
                else:  # pragma: no cover - public-API fallback
                    self._qp.update(u=self._u)
                x, status_val, more = self._solve_qp()
                iters += more
        if x is None or not isfinite(x.dot(x)):  # never propagate a NaN or inf: stop instead
            x, status_val = np.zeros(n), STATUS_NOT_FINITE
        elif status_val not in _USABLE:  # infeasible, non-convex, unsolved: stop
            x = np.zeros(n)
        qdot = np.minimum(np.maximum(x, lo), hi)
        self._qd_prev = qdot
        tick = time.perf_counter() - t0
        # reporting, outside the timed tick
        ft = self.frame_task
        if ft is None:
            nan = float("nan")
            return ControlStep(qdot, np.full(6, nan), nan, nan, status_val, iters, tick, d_min)
        e = ft.error
        d = ft.T_ref.translation - ft.M.translation
        w = e[3:]
        return ControlStep(qdot, e, sqrt(d @ d), sqrt(w @ w), status_val, iters, tick,
                           d_min)

    def _solve_qp(self) -> tuple:
        """OSQP's ``(x, status_val, iterations)`` of the problem as updated."""
        ext = self._ext
        if ext is not None:
            ext.solve()
            info = ext.info
            return ext.solution.x, int(info.status_val), int(info.iter)
        res = self._qp.solve(raise_error=False)  # pragma: no cover - public-API fallback
        return res.x, int(res.info.status_val), int(res.info.iter)  # pragma: no cover
