"""Collision-free joint paths with OMPL, behind one small function.

:func:`plan_path` sets up OMPL (the ``ompl`` package, OMPL's official nanobind bindings, 2.x)
the way MoveIt's OMPL pipeline does for a fixed-base arm:

1. a ``RealVectorStateSpace`` with the robot's joint bounds;
2. the caller's ``is_valid(q) -> bool`` as the state validity checker (the scene's check,
   e.g. ``CollisionChecker.is_free``);
3. a motion-check resolution: OMPL's ``DiscreteMotionValidator`` checks a segment at states no
   more than ``resolution`` [rad] apart in the joint-space Euclidean norm, so no joint moves
   more than ``resolution`` between two checked states (the longest-valid-segment fraction is
   ``resolution / space.getMaximumExtent()``);
4. ``SimpleSetup`` with the planner chosen by name (:data:`PLANNERS`; RRTConnect by default),
   ``solve(time_limit)``, then OMPL's path simplifier (``simplifyMax``: reduce vertices,
   shortcutting, B-spline smoothing — each step re-checks its new motions).

Seeding: OMPL draws the seed of every random generator it creates from one seed generator;
:func:`plan_path` reseeds it (``ompl.util.RNG.setSeed``) before it builds the problem, and every
generator the problem uses (samplers, planner, simplifier) is created after that, so the same
problem and seed give the same path. The planner stops at its first solution, so a run that
finishes within its time limit is reproducible; a run cut by the time limit is not, and then
reports ``success=False``.

When the straight segment from start to goal is already valid (checked at the same
resolution) it is returned as it is, without planning (``PlanResult.straight``).

Time parametrisation of the returned path: :func:`graspplan.robot.trajectory.time_parametrize`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspplan.errors import InputError
from graspplan.robot.model import Robot

__all__ = ["PLANNERS", "PlanResult", "MotionPlan", "plan_path", "plan_motion", "path_length",
           "check_path_dense"]

#: OMPL geometric planners selectable by name (single-query, no optimisation objective needed).
#: The optimising ones (``*star``, AORRTC) use their whole time limit.
PLANNERS = ("RRTConnect", "RRT", "BKPIECE1", "LBKPIECE1", "KPIECE1", "PRM", "PRMstar", "RRTstar",
            "InformedRRTstar", "BITstar", "AORRTC")

#: [rad] the coarsest allowed motion-check resolution (issue 11: ≤ 0.02 rad).
MAX_RESOLUTION = 0.02


class PlanResult(NamedTuple):
    """The outcome of :func:`plan_path` (angles in rad, times in s)."""

    success: bool
    """A valid path from start to goal was found."""
    path: NDArray[np.float64]
    """Shape (k, nq): the waypoints, start first and goal last (k ≥ 2); shape (0, nq) on
    failure."""
    reason: str
    """``"straight segment is free"``, ``"planned"`` or why not."""
    planner: str
    """The OMPL planner's name."""
    planning_time: float
    """[s] wall time of the whole call: setup, solve and simplification."""
    length: float
    """[rad] joint-space length of ``path`` (sum of the Euclidean segment lengths); nan on
    failure."""
    straight: bool = False
    """The straight segment was valid and returned without planning."""
    raw_length: float = math.nan
    """[rad] length of the planner's path before simplification (nan without planning)."""


def path_length(path: ArrayLike) -> float:
    """The joint-space length of a polyline ``path`` of shape (k, nq) [rad]."""
    p = np.asarray(path, dtype=float)
    if len(p) < 2:
        return 0.0
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))


def check_path_dense(path: ArrayLike, is_valid: Callable[[NDArray], bool],
                     resolution: float = MAX_RESOLUTION) -> int | None:
    """The index of the first segment of ``path`` (k, nq) with an invalid state, or None.

    Every segment is checked at states no more than ``resolution`` [rad] apart (Euclidean),
    both ends included.
    """
    p = np.asarray(path, dtype=float)
    for i in range(len(p) - 1):
        a, b = p[i], p[i + 1]
        n = max(1, int(math.ceil(float(np.linalg.norm(b - a)) / resolution)))
        for s in np.linspace(0.0, 1.0, n + 1):
            if not is_valid(a + s * (b - a)):
                return i
    return None


def _ompl():
    try:
        from ompl import base as ob
        from ompl import geometric as og
        from ompl import util as ou
    except ImportError as e:  # pragma: no cover - a dependency
        raise ImportError("OMPL is required for planning; try 'pip install ompl'") from e
    return ob, og, ou


def _planner(og, si, name: str):
    if name not in PLANNERS:
        raise InputError(f"unknown planner {name!r}; valid planners: {', '.join(PLANNERS)}")
    cls = getattr(og, name, None)
    if cls is None:  # pragma: no cover - an OMPL build without it
        avail = [p for p in PLANNERS if hasattr(og, p)]
        raise InputError(f"planner {name!r} is not in this OMPL build; available: "
                         f"{', '.join(avail)}")
    return cls(si)


def plan_path(
    robot: Robot,
    q_start: ArrayLike,
    q_goal: ArrayLike,
    is_valid: Callable[[NDArray], bool],
    *,
    planner: str = "RRTConnect",
    time_limit: float = 1.0,
    resolution: float = MAX_RESOLUTION,
    simplify: bool = True,
    seed: int = 0,
    try_straight: bool = True,
) -> PlanResult:
    """A collision-free joint path from ``q_start`` to ``q_goal`` (see the module docstring).

    Parameters
    ----------
    robot : Robot
        Its joint bounds define the state space.
    q_start, q_goal : array_like of shape (nq,)
        Inside the joint limits.
    is_valid : callable
        ``is_valid(q) -> bool`` for ``q`` of shape (nq,): the scene's check
        (``CollisionChecker.is_free``). It must not keep a reference to ``q``.
    planner : str
        One of :data:`PLANNERS`.
    time_limit : float
        [s] > 0, the planner's budget (simplification runs after it, bounded by the path).
    resolution : float
        [rad] motion-check resolution, in (0, 0.02].
    simplify : bool
        Run OMPL's path simplifier on the solution.
    seed : int
        Seed of OMPL's random generators (> 0 is used as is; 0 is mapped to 1).
    try_straight : bool
        Return the straight segment when it is valid, without planning.

    Returns
    -------
    PlanResult
        ``success=False`` with a reason when the start or goal is invalid or no path was found
        within ``time_limit``.

    Raises
    ------
    InputError
        For an unknown planner name, a non-positive time limit, a resolution outside
        (0, 0.02] rad, or a start / goal of the wrong size or outside the joint limits.
    """
    t0 = time.perf_counter()
    if not (isinstance(time_limit, (int, float)) and math.isfinite(time_limit)
            and time_limit > 0):
        raise InputError(f"planning time must be a positive number of seconds, got "
                         f"{time_limit!r}")
    if not (math.isfinite(resolution) and 0 < resolution <= MAX_RESOLUTION):
        raise InputError(f"resolution must be in (0, {MAX_RESOLUTION}] rad, got {resolution!r}")
    if planner not in PLANNERS:
        raise InputError(f"unknown planner {planner!r}; valid planners: {', '.join(PLANNERS)}")
    qa = robot.check_q(q_start, what="q_start", within_limits=True)
    qb = robot.check_q(q_goal, what="q_goal", within_limits=True)
    n = robot.nq
    empty = np.zeros((0, n))

    def fail(reason: str) -> PlanResult:
        return PlanResult(False, empty, reason, planner, time.perf_counter() - t0, math.nan)

    if not is_valid(qa):
        return fail("the start configuration is not valid (in collision)")
    if not is_valid(qb):
        return fail("the goal configuration is not valid (in collision)")
    if try_straight and check_path_dense(np.stack([qa, qb]), is_valid, resolution) is None:
        path = np.stack([qa, qb])
        return PlanResult(True, path, "straight segment is free", planner,
                          time.perf_counter() - t0, path_length(path), True,
                          path_length(path))

    ob, og, ou = _ompl()
    ou.setLogLevel(ou.LogLevel.LOG_NONE)  # failures are reported in PlanResult.reason
    ou.RNG.setSeed(max(1, int(seed)))  # before any generator of this problem is created
    space = ob.RealVectorStateSpace(n)
    bounds = ob.RealVectorBounds(n)
    for i in range(n):
        bounds.setLow(i, float(robot.q_min[i]))
        bounds.setHigh(i, float(robot.q_max[i]))
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)
    errors: list[BaseException] = []
    buf = np.empty(n)

    def checker(state) -> bool:
        if errors:
            return False
        try:
            for i in range(n):
                buf[i] = state[i]
            return bool(is_valid(buf.copy()))
        except Exception as e:  # noqa: BLE001 - re-raised after solve
            errors.append(e)
            return False

    ss.setStateValidityChecker(checker)
    si = ss.getSpaceInformation()
    si.setStateValidityCheckingResolution(resolution / space.getMaximumExtent())
    ss.setPlanner(_planner(og, si, planner))
    start, goal = space.allocState(), space.allocState()
    for i in range(n):
        start[i] = float(qa[i])
        goal[i] = float(qb[i])
    ss.setStartAndGoalStates(start, goal)
    # the time limit, or at once after the validity checker raised (re-raised below)
    ptc = ob.plannerOrTerminationCondition(ob.timedPlannerTerminationCondition(float(time_limit)),
                                           ob.PlannerTerminationCondition(lambda: bool(errors)))
    status = ss.solve(ptc)
    if errors:
        raise errors[0]
    exact = ss.haveExactSolutionPath()
    if not exact:
        return fail(f"no path found within {time_limit:g} s by {planner} "
                    f"(OMPL status: {status.asString()})")
    raw = _path_array(ss.getSolutionPath(), n)
    sol = ss.getSolutionPath()
    if simplify:
        ps = og.PathSimplifier(si)
        # shortcutting without a time cut (reproducible), bounded by the path: reduce the
        # vertices, rope shortcuts, partial (per-joint) shortcuts, then reduce again
        ps.reduceVertices(sol)
        ps.ropeShortcutPath(sol)
        ps.partialShortcutPath(sol)
        ps.reduceVertices(sol)
        if errors:
            raise errors[0]
    path = _path_array(sol, n)
    path[0], path[-1] = qa, qb  # exact endpoints (OMPL states are doubles: bit-identical)
    return PlanResult(True, path, "planned", planner, time.perf_counter() - t0,
                      path_length(path), False, path_length(raw))


class MotionPlan(NamedTuple):
    """The outcome of :func:`plan_motion`."""

    result: PlanResult
    """The planner's outcome (``result.success``, ``result.reason``, …)."""
    trajectory: object | None
    """The :class:`~graspplan.robot.trajectory.JointTrajectory` through ``result.path``
    (``sample(t) -> JointReference(q, qd, qdd)``, ``duration``); None on failure."""
    margin: float
    """[m] the clearance the validity check asked (0: contact only, when the start or the goal
    is closer than the requested margin to something)."""


def plan_motion(
    robot: Robot,
    checker,
    q_start: ArrayLike,
    q_goal: ArrayLike,
    *,
    planner: str = "RRTConnect",
    time_limit: float = 1.0,
    seed: int = 0,
    margin: float = 0.01,
    scale: float = 0.8,
    resolution: float = MAX_RESOLUTION,
) -> MotionPlan:
    """Plan and time-parametrise a collision-free joint motion in a scene (for ``reach``).

    1. The validity check: at least ``margin`` [m] of clearance on the convex hulls
       (:meth:`~graspplan.robot.limits.ConvexPairDistances.is_clear` over ``checker``), so that
       the controller's collision limit has room; when the start or the goal is closer than
       that to something (a goal near the object, a start on the table), the scene's
       contact check ``checker.is_free`` instead.
    2. :func:`plan_path` (the straight segment when it is valid).
    3. :func:`~graspplan.robot.trajectory.time_parametrize` at ``scale`` times the robot's
       velocity, acceleration and jerk limits (headroom for the controller's feedback),
       checked against the same validity function and the joint limits.

    Parameters
    ----------
    robot : Robot
    checker : CollisionChecker
        The scene (:class:`graspplan.robot.collision.CollisionChecker`).
    q_start, q_goal : array_like of shape (nq,)
    planner, time_limit, seed, resolution
        As :func:`plan_path`.
    margin : float
        [m] >= 0.
    scale : float
        In (0, 1].

    Returns
    -------
    MotionPlan

    Raises
    ------
    InputError
        As :func:`plan_path`; a negative margin or a scale outside (0, 1].
    """
    from graspplan.robot.limits import ConvexPairDistances
    from graspplan.robot.trajectory import time_parametrize

    if not (math.isfinite(margin) and margin >= 0):
        raise InputError(f"margin must be >= 0 metres, got {margin!r}")
    if not (0 < scale <= 1):
        raise InputError(f"scale must be in (0, 1], got {scale!r}")
    qa = robot.check_q(q_start, what="q_start", within_limits=True)
    qb = robot.check_q(q_goal, what="q_goal", within_limits=True)
    is_valid = checker.is_free
    used = 0.0
    if margin > 0:
        fast = ConvexPairDistances(checker)

        def clear(q):
            return fast.is_clear(q, margin)

        if clear(qa) and clear(qb):
            is_valid, used = clear, float(margin)
    res = plan_path(robot, qa, qb, is_valid, planner=planner, time_limit=time_limit,
                    resolution=resolution, seed=seed)
    if not res.success:
        return MotionPlan(res, None, used)
    traj = time_parametrize(res.path, scale * robot.v_max, scale * robot.a_max,
                            scale * robot.j_max, is_valid=is_valid, q_min=robot.q_min,
                            q_max=robot.q_max, resolution=resolution)
    return MotionPlan(res, traj, used)


def _path_array(p, n: int) -> NDArray[np.float64]:
    """An OMPL ``PathGeometric`` as an array of shape (k, n)."""
    k = p.getStateCount()
    out = np.empty((k, n))
    for j in range(k):
        s = p.getState(j)
        for i in range(n):
            out[j, i] = s[i]
    return out
