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
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspplan.errors import InputError
from graspplan.robot.paths import densify, pieces
from graspplan.robot.robot import Robot
from graspplan.robot.turns import nearest_equivalent

if TYPE_CHECKING:
    from graspplan.robot.certify import Certificate
    from graspplan.robot.trajectory import JointTrajectory

__all__ = ["PLANNERS", "DEFAULT_FALLBACK", "PlanResult", "MotionPlan", "ClearanceValidity",
           "plan_path", "plan_motion", "path_length", "check_path_dense"]

#: OMPL geometric planners selectable by name (single-query, no optimisation objective needed).
#: The optimising ones (``*star``, AORRTC) use their whole time limit.
PLANNERS = ("RRTConnect", "RRT", "BKPIECE1", "LBKPIECE1", "KPIECE1", "PRM", "PRMstar", "RRTstar",
            "InformedRRTstar", "BITstar", "AORRTC")

#: [rad] the coarsest allowed motion-check resolution (issue 11: ≤ 0.02 rad).
MAX_RESOLUTION = 0.02
#: [rad] the tree planners' extension step (OMPL's ``range``): see :func:`plan_path`.
DEFAULT_STEP = 1.0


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
    solve_time: float = math.nan
    """[s] the planner's search (nan without planning)."""
    simplify_time: float = math.nan
    """[s] OMPL's path simplification (nan without)."""
    raw_path: NDArray[np.float64] | None = None
    """The planner's path before simplification (None without planning)."""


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
    p = np.atleast_2d(np.asarray(path, dtype=float))
    if len(p) < 2:
        return None if len(p) == 0 or is_valid(p[0]) else 0
    qs, seg = densify(p, pieces(np.linalg.norm(np.diff(p, axis=0), axis=1), resolution))
    for q, i in zip(qs, seg):
        if not is_valid(q):
            return int(i)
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


def _bounds(q_min: NDArray, q_max: NDArray, q_start: NDArray, q_goal: NDArray,
            continuous: NDArray) -> tuple[NDArray, NDArray]:
    """The planner's box (nq,) each: the joint limits; for a continuous joint (unbounded), its
    start-to-goal interval (the short way, :func:`~graspplan.robot.turns.nearest_equivalent`)
    widened by half a turn at each end: a finite box for the sampler, room to swing back past
    the start or beyond the goal (an OMPL real-vector bound rather than an SO2 subspace, so the
    path stays one continuous angle the trajectory and controller follow as is).
    """
    lo = np.where(continuous, np.minimum(q_start, q_goal) - math.pi, q_min)
    hi = np.where(continuous, np.maximum(q_start, q_goal) + math.pi, q_max)
    return lo, hi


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
    step: float | None = DEFAULT_STEP,
) -> PlanResult:
    """A collision-free joint path from ``q_start`` to ``q_goal`` (see the module docstring).

    Parameters
    ----------
    robot : Robot
        Its joint bounds define the state space.
    q_start, q_goal : array_like of shape (nq,)
        Inside the joint limits. A continuous joint's goal angle is taken at its equivalent
        nearest the start (the short way round, ``|goal − start| <= π``): the path ends there,
        at the same pose as ``q_goal``.
    is_valid : callable
        ``is_valid(q) -> bool`` for ``q`` of shape (nq,): the scene's check
        (``CollisionChecker.is_free``). It must not keep a reference to ``q``.
    planner : str
        One of :data:`PLANNERS`.
    time_limit : float
        [s] > 0, the budget of the whole call: the search, then the simplification in what
        is left of it (each simplification step starts only while time remains).
    resolution : float
        [rad] motion-check resolution, in (0, 0.02].
    simplify : bool
        Run OMPL's path simplifier on the solution.
    seed : int
        Seed of OMPL's random generators (> 0 is used as is; 0 is mapped to 1).
    try_straight : bool
        Return the straight segment when it is valid, without planning.
    step : float or None
        [rad] the tree planners' extension step (OMPL's ``range``, for the planners that
        have one); None: OMPL's default (a fifth of the space's extent, ~2.4 rad on the
        Panda). The default 1 rad solves more of the clutter benchmark's cages in less time
        (Panda 36 / 40 in 63 ms median instead of 35 / 40 in 132 ms; UR5 33 / 40 in 61 ms
        instead of 28 / 40 in 118 ms) and is no slower in the other families.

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
    if step is not None and not (isinstance(step, (int, float)) and math.isfinite(step)
                                 and step > 0):
        raise InputError(f"step must be a positive number of radians, got {step!r}")
    qa = robot.check_q(q_start, what="q_start", within_limits=True)
    qb = robot.check_q(q_goal, what="q_goal", within_limits=True)
    cont = getattr(robot, "continuous", np.zeros(robot.nq, bool))
    qb = nearest_equivalent(qb, qa, cont)
    lo, hi = _bounds(robot.q_min, robot.q_max, qa, qb, cont)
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
        bounds.setLow(i, float(lo[i]))
        bounds.setHigh(i, float(hi[i]))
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
            return bool(is_valid(buf))  # is_valid keeps no reference to it (documented)
        except Exception as e:  # noqa: BLE001 - re-raised after solve
            errors.append(e)
            return False

    ss.setStateValidityChecker(checker)
    si = ss.getSpaceInformation()
    si.setStateValidityCheckingResolution(resolution / space.getMaximumExtent())
    pl = _planner(og, si, planner)
    if step is not None and hasattr(pl, "setRange"):
        pl.setRange(float(step))
    ss.setPlanner(pl)
    start, goal = space.allocState(), space.allocState()
    for i in range(n):
        start[i] = float(qa[i])
        goal[i] = float(qb[i])
    ss.setStartAndGoalStates(start, goal)
    # the time limit, or at once after the validity checker raised (re-raised below)
    remaining = max(1e-3, float(time_limit) - (time.perf_counter() - t0))
    ptc = ob.plannerOrTerminationCondition(ob.timedPlannerTerminationCondition(remaining),
                                           ob.PlannerTerminationCondition(lambda: bool(errors)))
    t_solve = time.perf_counter()
    status = ss.solve(ptc)
    solve_time = time.perf_counter() - t_solve
    if errors:
        raise errors[0]
    exact = ss.haveExactSolutionPath()
    if not exact:
        return fail(f"no path found within {time_limit:.3g} s by {planner} "
                    f"(OMPL status: {status.asString()})")
    raw = _path_array(ss.getSolutionPath(), n)
    raw[0], raw[-1] = qa, qb
    sol = ss.getSolutionPath()
    t_simp = time.perf_counter()
    if simplify:
        ps = og.PathSimplifier(si)
        # shortcutting without a time cut inside a step (reproducible), bounded by the path:
        # rope shortcuts, partial (per-joint) shortcuts, then reduce the vertices; a step
        # starts only while the budget lasts. (The reduction alone costs ~20 ms less on the
        # clutter benchmark, but leaves paths 1.9x the straight length, not 1.16x; reducing
        # first as well, as before, cost 1.2-1.9x the time of this order on the benchmark's
        # families for paths no shorter: Panda shelf 1.14 against 1.10 the straight length,
        # table 1.13 / 1.09, UR5 under 1.25 / 1.22, cage 1.65 / 1.70.)
        steps = [ps.ropeShortcutPath, ps.partialShortcutPath, ps.reduceVertices]
        for simplification in steps:
            if time.perf_counter() - t0 >= time_limit:
                break
            simplification(sol)
        if errors:
            raise errors[0]
    simplify_time = time.perf_counter() - t_simp if simplify else math.nan
    path = _path_array(sol, n)
    path[0], path[-1] = qa, qb  # exact endpoints (OMPL states are doubles: bit-identical)
    return PlanResult(True, path, "planned", planner, time.perf_counter() - t0,
                      path_length(path), False, path_length(raw), solve_time, simplify_time,
                      raw)


class MotionPlan(NamedTuple):
    """The outcome of :func:`plan_motion`."""

    result: PlanResult
    """The planner's outcome (``result.success``, ``result.reason``, …). ``success`` means
    certified: the path and its trajectory are free against the exact geometry."""
    trajectory: JointTrajectory | None
    """The :class:`~graspplan.robot.trajectory.JointTrajectory` through ``result.path``
    (``sample(t) -> JointReference(q, qd, qdd)``, ``duration``); None on failure."""
    margin: float
    """[m] the clearance the validity check asks away from the start and the goal (it ramps
    down to contact-only within ``end_radius`` of them)."""
    certificate: Certificate | None = None
    """The certificate of the returned path (:mod:`graspplan.robot.certify`); None when no
    path was found."""
    times: dict[str, float] | None = None
    """[s] the parts of the call: ``plan`` (search), ``simplify``, ``certify``,
    ``parametrize`` (the blended corners' certificate within ``time_limit``) and ``total``."""


#: The share of ``plan_motion``'s time budget kept for the certificate.
_CERTIFY_SHARE = 0.2
#: The share of the search budget the first planner has while a fallback waits.
_FIRST_SHARE = 0.4
#: ``plan_motion``'s fallback planner: where RRTConnect has not found a path in its share,
#: LBKPIECE1 takes the rest (on the clutter benchmark's cages it solves what RRTConnect
#: misses: 16 / 16 of the hardest problems against 11 / 16, while RRTConnect is 10–70 %
#: faster on the other families).
DEFAULT_FALLBACK = "LBKPIECE1"


class ClearanceValidity:
    """The planner's validity check: free on the exact geometry, and at least ``margin`` [m]
    of clearance except near the ends.

    Within ``end_radius`` [rad] (joint-space distance) of the start or the goal the margin
    asked ramps down linearly to 0, in ``levels`` steps: a goal beside the object (every
    grasp) or a start on the table keeps contact-only checks around it, never for the whole
    path. A state away from the ends is first checked on the robot meshes' convex hulls, which
    contain them (clear there: clear), and only where they are not clear on the meshes themselves
    (:meth:`CollisionChecker.is_clear`: the meshes with coal's security margin); ``hulls=False``
    checks the meshes only. Either way, one or two C++ calls a state.
    """

    def __init__(self, checker, q_start: NDArray, q_goal: NDArray, margin: float,
                 end_radius: float = 0.25, levels: int = 4, *, hulls: bool = True):
        import pinocchio as pin

        self.checker = checker
        self.margin = float(margin)
        self.end_radius = float(end_radius)
        self.levels = int(levels)
        self._a = np.array(q_start, dtype=float)
        self._b = np.array(q_goal, dtype=float)
        self._al, self._bl = self._a.tolist(), self._b.tolist()
        checker.is_free(self._a)  # places the scene for the robot's base
        self._managers = [checker.margin_manager(self.margin * k / self.levels)
                          for k in range(self.levels + 1)]
        # the hulls first at the full margin only (nearly every state asked; the ramp's
        # levels see a few dozen states a plan, not worth a manager each)
        self._hull = checker.margin_manager(self.margin, hulls=True) if hulls else None
        self._collides = pin.computeCollisions
        self._model, self._data = checker.model, checker.data

    def _level(self, q: NDArray) -> int:
        if self.margin <= 0:
            return 0
        ql = q.tolist()  # math.dist on float lists: ~1 µs, a third of numpy's on 7 numbers
        d = min(math.dist(ql, self._al), math.dist(ql, self._bl))
        if d >= self.end_radius:
            return self.levels
        return int(math.floor(d / self.end_radius * self.levels))

    def margin_at(self, q: NDArray) -> float:
        """[m] the margin asked at ``q`` (nq,)."""
        return self.margin * self._level(q) / self.levels

    def __call__(self, q: NDArray) -> bool:
        """Whether ``q`` (nq,) is valid: :meth:`CollisionChecker.is_clear` at the margin asked
        there (away from the ends the hulls first: one or two C++ calls; ``q`` must be finite,
        of the robot's size).
        """
        level = self._level(q)
        if level == self.levels and self._hull is not None \
                and not self._collides(self._model, self._data, self._hull, q, True):
            return True  # clear of the hulls: clear of the meshes they contain
        return not self._collides(self._model, self._data, self._managers[level], q, True)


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
    end_radius: float = 0.25,
    fingers=None,
    blend: float = 0.9,
    fallback: str | None = DEFAULT_FALLBACK,
) -> MotionPlan:
    """Plan, certify and time-parametrise a collision-free joint motion in a scene.

    1. The validity check (:class:`ClearanceValidity`): free on the exact geometry, with at
       least ``margin`` [m] of clearance except within ``end_radius`` [rad] of the start and
       the goal (the controller's collision limit then has room).
    2. :func:`plan_path` (the straight segment when it is valid), then OMPL's simplification.
    3. The **certificate** (:class:`~graspplan.robot.certify.MotionCertifier`) of the path
       against the exact geometry: conservative advancement, no coarser than 2 mm of motion
       of any link point. A simplified path that fails it falls back to the planner's raw
       path; a raw path that fails is planned again at half the motion-check resolution while
       the budget lasts, else refused with the contact's reason.
    4. :func:`~graspplan.robot.trajectory.time_parametrize` at ``scale`` times the robot's
       velocity, acceleration and jerk limits; the blended corners (which leave the path's
       edges) are certified too, in what is left of ``time_limit``; when a corner fails or
       the budget runs out first, the trajectory stops at every waypoint (then it runs on
       the certified edges exactly).

    ``time_limit`` bounds 1–3 and the corners' certificate together (the rest-to-rest
    parametrisation after a corner is refused takes a few ms more); ``times`` reports each
    part.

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
    end_radius : float
        [rad] >= 0: the neighbourhood of the start and the goal where the margin ramps down.
    fingers : optional
        The gripper opening (as :class:`~graspplan.robot.collision.CollisionChecker`'s
        ``fingers``, validated against the URDF's limits); the checker's by default.
    blend : float
        In [0, 1]: the corner speed of the trajectory (:func:`~graspplan.robot.trajectory.
        time_parametrize`); 0 stops at every waypoint, on the certified edges exactly (no
        corner to certify).
    fallback : str or None
        A second planner of :data:`PLANNERS` (:data:`DEFAULT_FALLBACK`): ``planner`` searches
        in 40 % of the search budget, and where it finds no path the fallback searches in
        what is left (``result.planner`` names the one that found it); None: ``planner``
        alone, in the whole budget.

    Returns
    -------
    MotionPlan

    Raises
    ------
    InputError
        As :func:`plan_path`; a negative margin or end radius, a scale outside (0, 1], a
        finger opening outside the URDF's limits, an unknown fallback planner.
    """
    from graspplan.robot.certify import certifier_of, polyline
    from graspplan.robot.trajectory import time_parametrize

    t0 = time.perf_counter()
    if not (math.isfinite(margin) and margin >= 0):
        raise InputError(f"margin must be >= 0 metres, got {margin!r}")
    if not (math.isfinite(end_radius) and end_radius >= 0):
        raise InputError(f"end_radius must be >= 0 rad, got {end_radius!r}")
    if not (0 < scale <= 1):
        raise InputError(f"scale must be in (0, 1], got {scale!r}")
    if not (isinstance(time_limit, (int, float)) and math.isfinite(time_limit)
            and time_limit > 0):
        raise InputError(f"planning time must be a positive number of seconds, got "
                         f"{time_limit!r}")
    if fallback is not None and fallback not in PLANNERS:
        raise InputError(f"unknown fallback planner {fallback!r}; valid planners: "
                         f"{', '.join(PLANNERS)}")
    qa = robot.check_q(q_start, what="q_start", within_limits=True)
    qb = robot.check_q(q_goal, what="q_goal", within_limits=True)
    if fingers is not None:
        checker = checker.with_fingers(fingers)
    cont = getattr(robot, "continuous", np.zeros(robot.nq, bool))
    is_valid = ClearanceValidity(checker, qa, nearest_equivalent(qb, qa, cont), margin, end_radius)
    certifier = certifier_of(checker)
    times = {"plan": 0.0, "simplify": 0.0, "certify": 0.0, "parametrize": 0.0}
    cert = None
    res = None
    step = resolution
    queue = [planner] + ([fallback] if fallback is not None and fallback != planner else [])
    for attempt in range(4):
        left = time_limit - (time.perf_counter() - t0)
        if left <= 0:
            break
        # the search and the simplification in 80 % of what is left: the certificate's share;
        # the first planner in a share of that while a fallback waits
        budget = left * (1.0 - _CERTIFY_SHARE) * (_FIRST_SHARE if len(queue) > 1 else 1.0)
        res = plan_path(robot, qa, qb, is_valid, planner=queue[0], time_limit=budget,
                        resolution=step, seed=seed + attempt)
        if math.isfinite(res.solve_time):
            times["plan"] += res.solve_time
        else:
            times["plan"] += res.planning_time
        if math.isfinite(res.simplify_time):
            times["simplify"] += res.simplify_time
        if not res.success:
            if len(queue) > 1 and res.reason.startswith("no path found within"):
                queue.pop(0)  # the fallback searches in what is left
                continue
            break
        tc = time.perf_counter()
        left = max(1e-3, time_limit - (tc - t0))
        cert = certifier.certify(polyline(res.path), time_limit=left)
        if not cert.ok and res.raw_path is not None and not math.isnan(cert.at):  # a contact
            raw_cert = certifier.certify(polyline(res.raw_path),
                                         time_limit=max(1e-3, time_limit - (time.perf_counter()
                                                                            - t0)))
            if raw_cert.ok:  # the simplifier spliced in an uncertified shortcut
                res = res._replace(path=res.raw_path, length=path_length(res.raw_path),
                                   reason="planned (the simplified path was not certified)")
                cert = raw_cert
        times["certify"] += time.perf_counter() - tc
        if cert.ok:
            break
        step = step / 2  # the raw path touches between its checked states: look closer
    total = time.perf_counter() - t0
    assert res is not None or total >= time_limit
    if res is None:
        res = PlanResult(False, np.zeros((0, robot.nq)), f"no time left within {time_limit:g} s",
                         planner, total, math.nan)
    if not res.success or cert is None or not cert.ok:
        if not res.success and res.reason.startswith("no path found within"):
            status = res.reason.partition(" by ")[2]
            res = res._replace(reason=f"no path found within {time_limit:g} s (search, "
                                      f"simplification and certificate) by {status}")
        if res.success:
            why = cert.reason if cert is not None else "not certified"
            res = res._replace(success=False, path=np.zeros((0, robot.nq)), length=math.nan,
                               reason=f"the planned path is not certified free: {why}")
        times["total"] = time.perf_counter() - t0
        return MotionPlan(res._replace(planning_time=times["total"]), None, float(margin),
                          cert, times)
    tp = time.perf_counter()
    v, a, j = scale * robot.v_max, scale * robot.a_max, scale * robot.j_max
    traj = time_parametrize(res.path, v, a, j, q_min=robot.q_min, q_max=robot.q_max,
                            resolution=resolution, blend=blend,
                            continuous=getattr(robot, "continuous", None))
    # the blended corners' certificate in what is left of the budget; past it, or where a
    # corner fails, the trajectory stops at every waypoint (on the certified edges exactly)
    if blend > 0 and not _corners_certified(certifier, traj, v, a,
                                            deadline=t0 + float(time_limit)):
        traj = time_parametrize(res.path, v, a, j, q_min=robot.q_min, q_max=robot.q_max,
                                resolution=resolution, blend=0.0,
                                continuous=getattr(robot, "continuous", None))
    times["parametrize"] = time.perf_counter() - tp
    times["total"] = time.perf_counter() - t0
    return MotionPlan(res._replace(planning_time=times["total"] - times["parametrize"]), traj,
                      float(margin), cert, times)


def _corners_certified(certifier, traj, v_max, a_max, *, deadline: float = math.inf) -> bool:
    """Whether every segment of ``traj`` that leaves the path's straight edges (a blended
    corner) is certified free before ``deadline`` (a ``time.perf_counter()`` value; False
    when it passes first): one certificate of those segments together (their halving levels
    batched across segments).
    """
    from graspplan.robot.certify import sampled_curve
    from graspplan.robot.trajectory import is_straight

    b = traj.boundaries
    bent = tuple((float(b[i]), float(b[i + 1])) for i, seg in enumerate(traj.segments)
                 if not is_straight(seg) and b[i + 1] > b[i])
    if not bent:
        return True
    left = deadline - time.perf_counter()
    if left <= 0:
        return False
    curve = sampled_curve(lambda t: traj.sample(t)[:2], 0.0, traj.duration, v_max, a_max,
                          pieces=bent)
    return certifier.certify(curve, time_limit=left).ok


def _path_array(p, n: int) -> NDArray[np.float64]:
    """An OMPL ``PathGeometric`` as an array of shape (k, n)."""
    k = p.getStateCount()
    out = np.empty((k, n))
    for j in range(k):
        s = p.getState(j)
        for i in range(n):
            out[j, i] = s[i]
    return out
