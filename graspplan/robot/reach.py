"""Simulated kinematic execution of a reach: IK → Ruckig reference → QP controller → joints.

``reach(robot, target, options, **overrides)`` is :func:`plan_reach` (what to drive through)
then :func:`simulate` (the controller tracking it), with a :class:`ReachOptions`:

1. IK of the grasp pose (inside the joint limits) and of the pre-grasp pose (backed off
   ``pregrasp_offset`` along the grasp frame's approach axis +z, solved from the grasp solution
   so that both are on the same IK branch), and the straight approach's configurations between
   them (≤ 5 mm of hand travel apart) — or a selected candidate's own configurations, as the
   selector checked them (at its approach step).
2. The reference: a jerk-limited joint-space Ruckig segment from the start configuration (home
   or ``q0``) to the pre-grasp configuration, then a jerk-limited joint trajectory through the
   approach's configurations to the grasp (:func:`~graspplan.robot.trajectory.time_parametrize`:
   it passes through each of them exactly). (Joint space for the long move: it cannot drive
   the arm into a joint limit or across a singularity; through the approach's configurations
   for the approach: the gripper moves straight along its approach axis, through exactly the
   configurations that were checked.)
3. The QP controller (:class:`~graspplan.robot.controller.QPController`, with the caller's
   ``tasks`` and ``limits`` if given) tracks it at ``rate`` Hz — the pose of the reference
   (FK of the joint reference, with its joint velocity as posture feed-forward) — and its
   joint velocities are integrated (``q += q̇ dt``). After the reference ends the controller
   regulates the grasp pose until the grasp frame is within ``pos_tol`` / ``rot_tol``
   (converged), until the robot stalls, or until ``settle_time`` has passed.

Without the IK check (``ik_check=False``) the reference is Cartesian all the way. An
unreachable target (no IK solution) gives ``converged = False`` with the reason: the
reference then goes to the closest configuration the IK found and the robot stops there.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Any, NamedTuple

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from graspplan.errors import InputError
from graspplan.robot.controller import ControllerSettings, QPController, status_name
from graspplan.robot.ik import (
    MAX_JOINT_STEP,
    PREGRASP_OFFSET,
    IKResult,
    approach_waypoints,
    check_target,
    solve_approach_path,
    solve_ik,
)
from graspplan.robot.limits import Limit, default_limits
from graspplan.robot.robot import Robot, pose_to_se3, se3_to_pose
from graspplan.robot.tasks import Task
from graspplan.robot.trajectory import (
    CartesianSegment,
    JointSegment,
    JointTrajectory,
    plan_approach,
    plan_joint_segment,
    pregrasp_pose,
    time_parametrize,
)
from graspplan.robot.turns import whole_turns

__all__ = ["Phase", "ReachOptions", "ReachPlan", "ReachReport", "plan_reach", "reach",
           "simulate"]

_TWO_PI = 2.0 * np.pi

#: [rad] largest joint change between the pre-grasp and the grasp IK solutions for which the
#: straight Cartesian approach is used (beyond it the two are on different IK branches).
_MAX_APPROACH_JOINT = MAX_JOINT_STEP

#: Posture weight while a joint-space reference is tracked (the task weights are 1): the pose
#: reference is FK of the joint reference, so the two terms agree and this keeps the robot on
#: the reference's IK branch through near-singular stretches of a 6-DoF arm.
_JOINT_TRACKING_WEIGHT = 1.0


class ReachReport(NamedTuple):
    """The outcome of :func:`reach` (angles in rad, lengths in m, times in s)."""

    converged: bool
    """The grasp frame ended within ``pos_tol`` and ``rot_tol`` of the target."""
    reason: str
    """``"converged"`` or why not."""
    position_error: float
    """[m] final distance of the grasp frame to the target."""
    orientation_error: float
    """[rad] final rotation angle to the target."""
    duration: float
    """[s] simulated time until the run ended."""
    trajectory_duration: float
    """[s] duration of the Ruckig reference (pre-grasp and grasp segments)."""
    peak_velocity_ratio: float
    """max over ticks and joints of ``|q̇| / v_max`` (≤ 1)."""
    min_limit_margin: float
    """[rad or m] the smallest distance of any joint to its limits over the run (≥ 0)."""
    final_speed: float
    """[rad/s] max ``|q̇|`` of the last integrated tick; the run ends with a stop command."""
    ticks: int
    """Controller ticks run."""
    tick_time_median_us: float
    """[µs] median wall time of a controller tick (FK + Jacobian + QP update + solve)."""
    tick_time_p99_us: float
    """[µs] 99th percentile of the tick time."""
    rate: float
    """[Hz] control rate."""
    q_final: NDArray[np.float64]
    """Shape (nq,): the final configuration."""
    pose_final: NDArray[np.float64]
    """Shape (7,): the final grasp-frame pose ``[x y z qw qx qy qz]`` in the world."""
    qs: NDArray[np.float64]
    """Shape (n_frames, nq): configurations every ``record_every`` ticks (and the last)."""
    ts: NDArray[np.float64]
    """Shape (n_frames,): their times [s]."""
    ik: IKResult | None
    """The reachability check (None when skipped)."""
    approach: str
    """How the reference was built: ``"joint to pre-grasp, straight approach"`` (the default
    when both the target and the pre-grasp pose have IK solutions), ``"joint"``, ``"cartesian"``
    (``ik_check=False``), ``"joint (closest configuration)"`` (an unreachable target) or
    ``"none"`` (the motion was refused before it started)."""
    collision_free: bool | None = None
    """Whether the motion is certified collision-free against the scene's exact geometry
    (:mod:`graspplan.robot.certify`): the plan before it ran, and the executed motion tick by
    tick after (None: no scene)."""
    given_configurations: bool = False
    """Whether the pre-grasp / grasp configurations were given (a selected candidate) rather than
    solved here."""
    unsolved_ticks: int = 0
    """Controller ticks whose QP OSQP did not solve to its tolerances (``ControlStep.solved``
    false: an inaccurate or iteration-limited iterate was used, or the robot was stopped)."""
    last_unsolved_status: str | None = None
    """OSQP's status of the last such tick (:func:`~graspplan.robot.controller.status_name`)."""
    planner: str | None = None
    """The OMPL planner that found the move to the pre-grasp (None: the straight move was
    collision-free, or there was no scene)."""
    planning_time: float = 0.0
    """[s] the planner's time (0 when it did not run)."""
    path_length: float = math.nan
    """[rad] the planned path's length in joint space (nan: no planning)."""
    planned: bool = False
    """A path around the scene was planned and certified (``planner`` ran and succeeded)."""
    min_clearance: float = math.nan
    """[m] the smallest distance between a link and the environment (table, obstacles, the
    object for the links that are not fingers) along the executed trajectory, measured by the
    scene every ``clearance_every`` ticks (nan: no scene)."""

    def to_dict(self, *, include_trajectory: bool = False) -> dict:
        """A JSON-safe dict: plain floats and lists; a non-finite value would become ``None``."""
        d = {
            "converged": bool(self.converged),
            "reason": self.reason,
            "position_error": _num(self.position_error),
            "orientation_error": _num(self.orientation_error),
            "orientation_error_deg": _num(math.degrees(self.orientation_error)),
            "duration": _num(self.duration),
            "trajectory_duration": _num(self.trajectory_duration),
            "peak_velocity_ratio": _num(self.peak_velocity_ratio),
            "min_limit_margin": _num(self.min_limit_margin),
            "final_speed": _num(self.final_speed),
            "ticks": int(self.ticks),
            "tick_time_median_us": _num(self.tick_time_median_us),
            "tick_time_p99_us": _num(self.tick_time_p99_us),
            "rate": _num(self.rate),
            "q_final": [_num(x) for x in self.q_final],
            "pose_final": [_num(x) for x in self.pose_final],
            "approach": self.approach,
            "collision_free": self.collision_free,
            "given_configurations": bool(self.given_configurations),
            "unsolved_ticks": int(self.unsolved_ticks),
            "last_unsolved_status": self.last_unsolved_status,
            "planner": self.planner,
            "planning_time": _num(self.planning_time),
            "path_length": _num(self.path_length),
            "planned": bool(self.planned),
            "min_clearance": _num(self.min_clearance),
            "ik": None if self.ik is None else self.ik.to_dict(),
        }
        if include_trajectory:
            d["ts"] = [_num(x) for x in self.ts]
            d["qs"] = [[_num(x) for x in row] for row in self.qs]
        return d


def _num(x: float) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


@dataclass(frozen=True)
class ReachOptions:
    """How :func:`plan_reach` plans and :func:`simulate` runs a reach (SI units).

    ``reach(robot, target, rate=250.0)`` is ``reach(robot, target, ReachOptions(rate=250.0))``;
    :meth:`replace` changes fields by name, validated.

    Attributes
    ----------
    planner : str or None
        The OMPL planner used when the straight joint-space move to the pre-grasp collides
        (:data:`graspplan.robot.planning.PLANNERS`); None: no planning (a colliding move is
        refused).
    planning_time : float
        [s] the planner's time limit.
    collision_limit : bool
        With a checker: the controller's velocity damper on the nearest robot–environment and
        self pairs during the moves to the pre-grasp (the straight approach to the grasp, which
        the checker vetted, runs without it: there the fingers must come close to the object).
    clearance_every : int
        With a checker: the scene's clearance is measured every this many ticks (and at the
        last one).
    rate : float
        [Hz] control rate.
    pregrasp_offset : float
        [m] back-off of the pre-grasp pose along the grasp frame's approach axis (+z); a
        candidate's own offset is used for a candidate.
    settings : ControllerSettings or None
        Gains; ``gain * dt`` must not exceed 1.
    pos_tol, rot_tol : float
        [m], [rad] convergence thresholds.
    settle_time : float
        [s] regulation time allowed after the reference ends.
    stall_speed, stall_time : float
        The run stops as stalled when ``max |q̇| < stall_speed`` [rad/s] for ``stall_time`` [s]
        after the reference ended, short of the target.
    ik_check : bool
        Run :func:`~graspplan.robot.ik.solve_ik` first to tell an unreachable target.
    ik_time_budget, ik_max_restarts : float, int
        Limits of each IK solve (target and pre-grasp). The run is deterministic for a given
        ``rng`` when the restarts, not the wall-clock budget, end the searches.
    record_every : int or None
        Decimation of ``qs``; by default about 50 frames per second.
    reference_scale : float
        Fraction of the joint velocity / acceleration / jerk limits the joint-space reference
        uses, leaving the controller's feedback some headroom (the QP enforces the full limits).
    fingers : optional
        With a checker: the gripper opening of every collision check (``"open"``,
        ``"closed"``, a fraction or the gripper joints' values, validated against the URDF's
        limits); the checker's by default.
    """

    planner: str | None = "RRTConnect"
    planning_time: float = 1.0
    collision_limit: bool = True
    clearance_every: int = 10
    rate: float = 500.0
    pregrasp_offset: float = PREGRASP_OFFSET
    settings: ControllerSettings | None = None
    pos_tol: float = 1e-3
    rot_tol: float = math.radians(1.0)
    settle_time: float = 2.0
    stall_speed: float = 1e-2
    stall_time: float = 0.2
    ik_check: bool = True
    ik_time_budget: float = 0.05
    ik_max_restarts: int = 200
    record_every: int | None = None
    reference_scale: float = 0.8
    fingers: Any = None

    def __post_init__(self):
        if not (math.isfinite(self.pregrasp_offset) and self.pregrasp_offset >= 0):
            raise InputError(f"pregrasp_offset must be >= 0 m, got {self.pregrasp_offset!r}")
        if self.planner is not None:
            from graspplan.robot.planning import PLANNERS

            if self.planner not in PLANNERS:
                raise InputError(f"planner {self.planner!r} is not available; choose one of "
                                 f"{', '.join(PLANNERS)}")
        if not (math.isfinite(self.planning_time) and self.planning_time > 0):
            raise InputError(f"planning_time must be a positive number of seconds, got "
                             f"{self.planning_time!r}")
        if not (math.isfinite(self.rate) and self.rate > 0):
            raise InputError(f"rate must be a positive number of Hz, got {self.rate!r}")
        gain = self.controller_settings.gain
        if gain / self.rate > 1.0:
            raise InputError(f"controller gain {gain:g}/s is unstable at {self.rate:g} Hz "
                             f"(gain * dt = {gain / self.rate:.3g} > 1)")
        if not (0 < self.reference_scale <= 1):
            raise InputError(f"reference_scale must be in (0, 1], got {self.reference_scale!r}")

    @property
    def controller_settings(self) -> ControllerSettings:
        """``settings``, or the default :class:`ControllerSettings`."""
        return self.settings or ControllerSettings()

    def replace(self, **overrides) -> ReachOptions:
        """A copy with some fields changed; an unknown name is an :class:`InputError`."""
        names = [f.name for f in fields(self)]
        for k in overrides:
            if k not in names:
                raise InputError(f"unknown reach option {k!r}; the options are "
                                 f"{', '.join(names)}")
        return dataclasses.replace(self, **overrides)


class Phase(NamedTuple):
    """One phase of a reach's reference (base frame)."""

    segment: CartesianSegment | JointSegment | JointTrajectory
    """The reference: a Cartesian segment, or a joint-space one (a joint trajectory)."""
    posture: NDArray[np.float64] | None
    """Shape (nq,): the posture of a Cartesian phase (None for a joint phase, which tracks its
    joint reference)."""
    guarded: bool = True
    """A joint phase that runs with the collision limit (when there is one): the moves to the
    pre-grasp; not the approach, where the fingers come close to the object."""


class ReachPlan(NamedTuple):
    """What :func:`plan_reach` decided, and :func:`simulate` runs (base frame unless said)."""

    phases: tuple[Phase, ...]
    """The reference, phase after phase."""
    goal: pin.SE3
    """The grasp-frame pose regulated after the reference."""
    posture: NDArray[np.float64] | None
    """Shape (nq,): the posture of that regulation (the grasp configuration)."""
    reachable: bool
    """Whether the goal is the target (False: the closest configuration the IK found)."""
    approach: str
    """How the reference was built (:attr:`ReachReport.approach`)."""
    approach_qs: NDArray[np.float64] | None = None
    """Shape (k, nq): the straight approach's configurations, pre-grasp to grasp — a
    candidate's own (``q_pregrasp``, ``q_approach``, ``q_goal``) — which the approach phase
    passes through, each at one of its waypoint times."""
    q_start: NDArray[np.float64] | None = None
    """Shape (nq,): the start configuration."""
    target: NDArray[np.float64] | None = None
    """Shape (7,): the target grasp pose in the world."""
    ik: IKResult | None = None
    """The reachability check (None when skipped)."""
    given: bool = False
    """The pre-grasp / grasp configurations were given (a candidate) rather than solved."""
    checker: Any = None
    """The scene's collision checker (with the options' finger opening), or None."""
    planning: Any = None
    """The planner's :class:`~graspplan.robot.planning.PlanResult` (None: no planning)."""
    collision_free: bool | None = None
    """The plan is certified collision-free (None: no scene)."""
    refused: str | None = None
    """Why the motion is refused before it starts (None: it may run)."""
    options: ReachOptions | None = None
    """The options it was planned with (and runs with)."""

    @property
    def duration(self) -> float:
        """[s] the reference's duration."""
        return float(sum(p.segment.duration for p in self.phases))

    def phase_at(self, t: float) -> tuple[Phase, float]:
        """The phase at time ``t`` [s] of the reference and the time into it."""
        for ph in self.phases:
            if t <= ph.segment.duration or ph is self.phases[-1]:
                break
            t -= ph.segment.duration
        return ph, t

    def sample(self, robot: Robot, data: pin.Data, t: float):
        """``(T_ref, v_ref (6,), q_posture, qd_posture)`` at time ``t`` [s] of the plan."""
        ph, t = self.phase_at(t)
        seg = ph.segment
        if isinstance(seg, CartesianSegment):
            ref = seg.sample(t)
            return ref.pose, ref.twist, ph.posture, None
        jref = seg.sample(t)  # joint space: the reference pose is FK of the reference joints
        m, fid = robot.model, robot.grasp_frame_id
        pin.computeJointJacobians(m, data, jref.q)
        T_ref = pin.SE3(pin.updateFramePlacement(m, data, fid))
        J = pin.getFrameJacobian(m, data, fid, pin.LOCAL_WORLD_ALIGNED).reshape(6, -1)
        return T_ref, J @ jref.qd, jref.q, jref.qd


def reach(
    robot: Robot,
    target_pose: ArrayLike | None = None,
    options: ReachOptions | None = None,
    *,
    candidate=None,
    q_goal: ArrayLike | None = None,
    q_pregrasp: ArrayLike | None = None,
    checker=None,
    q0: ArrayLike | None = None,
    rng: np.random.Generator | None = None,
    tasks: Sequence[Task] | None = None,
    limits: Sequence[Limit] | None = None,
    **overrides,
) -> ReachReport:
    """Simulate reaching ``target_pose`` with the grasp frame: :func:`plan_reach`, then
    :func:`simulate`.

    Parameters
    ----------
    robot : Robot
    target_pose, candidate, q_goal, q_pregrasp, checker, q0, rng
        As in :func:`plan_reach`.
    options : ReachOptions, optional
    tasks, limits : sequence, optional
        As in :func:`simulate`.
    **overrides
        Fields of :class:`ReachOptions` (``rate=250.0``, ``planner=None``, …) on top of
        ``options``; an unknown name is an :class:`~graspplan.errors.InputError`.

    Returns
    -------
    ReachReport
    """
    opts = (options or ReachOptions()).replace(**overrides) if overrides else options
    plan = plan_reach(robot, target_pose, candidate=candidate, q_goal=q_goal,
                      q_pregrasp=q_pregrasp, checker=checker, q0=q0, rng=rng, options=opts)
    return simulate(robot, plan, tasks=tasks, limits=limits)


def plan_reach(
    robot: Robot,
    target_pose: ArrayLike | None = None,
    *,
    candidate=None,
    q_goal: ArrayLike | None = None,
    q_pregrasp: ArrayLike | None = None,
    checker=None,
    q0: ArrayLike | None = None,
    rng: np.random.Generator | None = None,
    options: ReachOptions | None = None,
) -> ReachPlan:
    """Plan a reach: IK (unless given), the reference, and its collision certificate.

    1. IK of the grasp pose (inside the joint limits) and of the pre-grasp pose (backed off
       ``pregrasp_offset`` along the grasp frame's approach axis +z, solved from the grasp
       solution so that both are on the same IK branch), and the straight approach's
       configurations between them — or a candidate's own.
    2. The reference: a jerk-limited joint-space Ruckig segment from the start configuration
       (home or ``q0``) to the pre-grasp configuration, then the approach: a jerk-limited joint
       trajectory through the approach's configurations (each ≤ the approach step of hand
       travel apart on the straight line), so the robot drives through exactly the
       configurations that were checked.
    3. With a ``checker``: both certified free (:mod:`graspplan.robot.certify`); a joint move
       that is not is replaced by a planned path (``options.planner``), or the reach is
       refused (:attr:`ReachPlan.refused`).

    Parameters
    ----------
    robot : Robot
    target_pose : array_like of shape (7,), optional
        ``[x y z qw qx qy qz]`` of the grasp frame in the world. Optional when ``candidate`` or
        ``q_goal`` is given (then the grasp frame at ``q_goal``).
    candidate : graspplan.selector.Candidate, optional
        A selected grasp: the robot drives to exactly its vetted ``q_pregrasp``, through its
        ``q_approach`` to its ``q_goal`` (what the selector checked, at the selector's approach
        step); its pose is the target and its pre-grasp offset is used.
    q_goal, q_pregrasp : array_like of shape (nq,), optional
        The grasp and pre-grasp configurations to drive to (instead of solving IK here). They
        must reach the target (and its pre-grasp pose) within ``pos_tol`` / ``rot_tol``.
    checker : graspplan.robot.collision.CollisionChecker, optional
        The scene: the move from the start to the pre-grasp configuration and the approach are
        certified collision-free before anything moves; a collision refuses the reach (the
        colliding pair is the reason) — unless the planner finds a way around. With a checker
        the controller keeps its collision limit on the moves to the pre-grasp, and the
        clearance of the executed trajectory is measured.
    q0 : array_like of shape (nq,), optional
        Start configuration (inside the limits); the home configuration by default.
    rng : numpy.random.Generator, optional
        For the IK's restarts and the planner's seed.
    options : ReachOptions, optional

    Returns
    -------
    ReachPlan
    """
    opts = options or ReachOptions()
    pregrasp_offset = opts.pregrasp_offset
    q_approach = None
    if candidate is not None:
        if q_goal is not None or q_pregrasp is not None:
            raise InputError("give either candidate or q_goal / q_pregrasp, not both")
        target_pose = candidate.grasp_pose if target_pose is None else target_pose
        q_goal, q_pregrasp = candidate.q_goal, candidate.q_pregrasp
        q_approach = candidate.q_approach
        pregrasp_offset = float(np.linalg.norm(np.asarray(candidate.grasp_pose[:3])
                                               - np.asarray(candidate.pregrasp_pose[:3])))
    given = q_goal is not None
    if q_pregrasp is not None and not given:
        raise InputError("q_pregrasp needs q_goal")
    if q_goal is not None:
        q_goal = robot.check_q(q_goal, what="q_goal", within_limits=True)
        if target_pose is None:
            target_pose = robot.fk(q_goal)
    elif target_pose is None:
        raise InputError("reach needs a target pose, a candidate or q_goal")
    target = check_target(target_pose)
    q = np.array(robot.q_home if q0 is None else robot.check_q(q0, what="q0", within_limits=True))
    rng = rng or np.random.default_rng(0)
    ik = None
    ik_limits: dict[str, Any] = {"time_budget": opts.ik_time_budget,
                                 "max_restarts": opts.ik_max_restarts,
                                 "pos_tol": opts.pos_tol, "rot_tol": opts.rot_tol}
    scale = opts.reference_scale
    if given:
        plan = _given_plan(robot, q, target, q_goal, q_pregrasp, q_approach, pregrasp_offset,
                           rng, ik_limits, scale)
    else:
        if opts.ik_check:
            ik = _solve_goal(robot, target, q, rng, ik_limits)
        plan = _plan(robot, q, target, ik, pregrasp_offset, rng, ik_limits, scale)
    plan = plan._replace(q_start=q, target=target, ik=ik, given=given, options=opts)
    if opts.fingers is not None:
        if checker is None:
            raise InputError("fingers: the gripper opening needs a checker (a scene)")
        checker = checker.with_fingers(opts.fingers)
    if checker is None:
        return plan
    seed = int(rng.integers(2**31 - 1))
    plan, planning, hit = _check_plan(robot, checker, plan, opts.planner, opts.planning_time,
                                      seed)
    return plan._replace(checker=checker, planning=planning, collision_free=hit is None,
                         refused=hit)


def simulate(robot: Robot, plan: ReachPlan, *, tasks: Sequence[Task] | None = None,
             limits: Sequence[Limit] | None = None) -> ReachReport:
    """Run a :class:`ReachPlan`: the QP controller tracks its reference, then regulates.

    The controller tracks the reference at ``options.rate`` Hz — the pose of the reference
    (FK of the joint reference in a joint phase, with its joint velocity as posture
    feed-forward) — and its joint velocities are integrated (``q += q̇ dt``). After the
    reference ends the controller regulates the grasp pose until the grasp frame is within
    ``pos_tol`` / ``rot_tol`` (converged), until the robot stalls, or until ``settle_time`` has
    passed. A refused plan gives its report without moving.

    Parameters
    ----------
    robot : Robot
    plan : ReachPlan
    tasks : sequence of Task, optional
        The controller's tasks; by default
        :func:`~graspplan.robot.controller.default_tasks` from ``options.settings``. They must
        include a :class:`~graspplan.robot.tasks.FrameTask` on the grasp frame and a
        :class:`~graspplan.robot.tasks.PostureTask` (the reference drives both).
    limits : sequence of Limit, optional
        The controller's limits; by default
        :func:`~graspplan.robot.limits.default_limits`. With a checker and
        ``options.collision_limit``, the moves to the pre-grasp add the collision limit.

    Returns
    -------
    ReachReport
    """
    opts = plan.options or ReachOptions()
    q, target, ik, given, checker = plan.q_start, plan.target, plan.ik, plan.given, plan.checker
    if q is None or target is None:
        raise InputError("simulate needs a plan from plan_reach")
    rate = float(opts.rate)
    if plan.refused is not None:
        return _refused(robot, q, target, rate, ik, plan.refused, given, plan.planning)
    collision_free = plan.collision_free
    dt = 1.0 / rate
    settings = opts.controller_settings
    limits = tuple(default_limits(robot) if limits is None else limits)
    ctl = QPController(robot, dt, tasks, limits, settings=settings)
    ft = ctl.frame_task
    if ft is None or ft.frame_id != robot.grasp_frame_id or ctl.posture_task is None:
        raise InputError("reach's tasks need a FrameTask on the grasp frame and a PostureTask")
    if ft.gain * dt > 1.0:
        raise InputError(f"frame task gain {ft.gain:g}/s is unstable at {rate:g} Hz "
                         f"(gain * dt = {ft.gain * dt:.3g} > 1)")
    track_gain = ft.gain
    guard = ctl  # the controller of the moves to the pre-grasp
    if checker is not None and opts.collision_limit:
        from graspplan.robot.limits import collision_limit as make_limit

        guard = QPController(robot, dt, ctl.tasks, limits + (make_limit(checker),),
                             settings=settings)
    pos_tol, rot_tol = opts.pos_tol, opts.rot_tol
    record_every = opts.record_every or max(1, int(round(rate / 50.0)))
    t_ref_end = plan.duration
    min_clearance = math.inf
    every = max(1, int(opts.clearance_every))
    ref_data = robot.model.createData()
    v_max = np.asarray(robot.v_max)
    q_min, q_max = robot.q_min, robot.q_max

    n_max = int(math.ceil((t_ref_end + opts.settle_time) / dt)) + 1
    tick_times = np.empty(n_max)
    executed = np.empty((n_max + 1, robot.nq))  # every tick's configuration
    executed[0] = q
    peak = 0.0
    margin = robot.limit_margin(q)
    still = 0
    n_still = max(1, int(round(opts.stall_time / dt)))
    speed = 0.0
    reason = ""
    converged = False
    unsolved, last_status = 0, None
    k = 0
    while True:
        t = k * dt
        after = t >= t_ref_end
        if after:
            st = ctl.step(q, plan.goal, None, plan.posture)
        else:
            T_ref, v_ref, q_post, qd_post = plan.sample(robot, ref_data, t)
            if qd_post is None:
                st = ctl.step(q, T_ref, v_ref, q_post)
            else:  # a joint-space phase: track the joint reference as closely as the pose
                c = guard if plan.phase_at(t)[0].guarded else ctl
                st = c.step(q, T_ref, v_ref, q_post, qd_post, _JOINT_TRACKING_WEIGHT,
                            track_gain)
        tick_times[k] = st.tick_time
        if not st.solved:
            unsolved += 1
            last_status = status_name(st.status)
        k += 1
        if (after and plan.reachable and st.position_error <= pos_tol
                and st.orientation_error <= rot_tol):
            converged, reason = True, "converged"
            break
        qdot = st.qdot
        q = np.minimum(np.maximum(q + qdot * dt, q_min), q_max)
        executed[k] = q
        speed = float(np.max(np.abs(qdot)))
        peak = max(peak, float(np.max(np.abs(qdot) / v_max)))
        margin = min(margin, robot.limit_margin(q))
        if checker is not None and k % every == 0:
            min_clearance = min(min_clearance, checker.check(q, distances=True).clearance)
        if after:
            still = still + 1 if speed < opts.stall_speed else 0
            if still >= n_still:
                reason = ("stalled short of the target: the robot stopped" if plan.reachable
                          else "the robot stopped at the closest configuration found")
                break
        if k >= n_max:
            reason = (f"not within {pos_tol * 1e3:g} mm / {math.degrees(rot_tol):g} deg "
                      f"{opts.settle_time:g} s after the reference ended; stopped")
            break
    executed[k] = q  # (a run that converged ends before the tick's integration)
    frames = np.arange(0, k + 1, record_every)  # the recorded ticks, and the last one
    if frames[-1] != k:
        frames = np.append(frames, k)
    if checker is not None:
        min_clearance = min(min_clearance, checker.check(q, distances=True).clearance)
        from graspplan.robot.certify import certifier_of, polyline

        # the executed motion itself, tick by tick (the controller's moves are straight
        # joint steps), certified against the exact geometry
        cert = certifier_of(checker).certify(polyline(executed[: k + 1]))
        if not cert.ok:
            collision_free = False
            reason = f"{reason}; the executed motion is not collision-free: {cert.reason}"
    M = robot.fk_se3(q)
    T_world = pose_to_se3(target)
    dp = float(np.linalg.norm(M.translation - T_world.translation))
    dr = float(np.linalg.norm(pin.log3(M.rotation.T @ T_world.rotation)))
    if not converged:
        reason = f"{reason}, {dp * 1e3:.1f} mm / {math.degrees(dr):.1f} deg from the target"
        if unsolved:
            reason = (f"{reason} ({unsolved} of {k} controller ticks not solved by OSQP, the "
                      f"last {last_status})")
        if ik is not None and not ik.success:
            reason = f"target unreachable (IK: {ik.reason}); {reason}"
    tt = tick_times[:k] * 1e6
    return ReachReport(
        converged=converged,
        reason=reason,
        position_error=dp,
        orientation_error=dr,
        duration=k * dt,
        trajectory_duration=t_ref_end,
        peak_velocity_ratio=peak,
        min_limit_margin=margin,
        final_speed=speed,
        ticks=k,
        tick_time_median_us=float(np.median(tt)),
        tick_time_p99_us=float(np.percentile(tt, 99)),
        rate=rate,
        q_final=q,
        pose_final=se3_to_pose(M),
        qs=executed[frames],
        ts=np.asarray(frames * dt, dtype=np.float64),
        ik=ik,
        approach=plan.approach,
        collision_free=collision_free,
        given_configurations=given,
        unsolved_ticks=unsolved,
        last_unsolved_status=last_status,
        **_planning_fields(plan.planning),
        min_clearance=min_clearance if checker is not None else math.nan,
    )


def _planning_fields(planning) -> dict:
    """The report's planning fields of a :class:`~graspplan.robot.planning.PlanResult`."""
    if planning is None:
        return {}
    return {"planner": planning.planner, "planning_time": float(planning.planning_time),
            "path_length": float(planning.length), "planned": bool(planning.success)}


#: [rad] a goal closer than this to a joint limit is solved again from other seeds: the
#: controller's configuration limit lets a joint approach its limit only asymptotically.
_GOAL_LIMIT_MARGIN = 1e-3
_GOAL_RETRIES = 4


def _solve_goal(robot: Robot, target: NDArray, q: NDArray, rng, ik_limits) -> IKResult:
    """IK of the grasp pose from ``q``, preferring a solution off the joint limits."""
    ik = solve_ik(robot, target, q0=q, rng=rng, **ik_limits)
    tries = 0
    while ik.success and robot.limit_margin(ik.q) < _GOAL_LIMIT_MARGIN and tries < _GOAL_RETRIES:
        tries += 1
        alt = solve_ik(robot, target, q0=robot.random_configuration(rng), rng=rng, **ik_limits)
        if alt.success and robot.limit_margin(alt.q) > robot.limit_margin(ik.q):
            ik = alt
    return ik


def _refused(robot: Robot, q: NDArray, target: NDArray, rate: float, ik, reason: str,
             given: bool, planning=None) -> ReachReport:
    """The report of a reach refused before it started: the robot stays at ``q`` (nq,)."""
    M = robot.fk_se3(q)
    T_world = pose_to_se3(target)
    dp = float(np.linalg.norm(M.translation - T_world.translation))
    dr = float(np.linalg.norm(pin.log3(M.rotation.T @ T_world.rotation)))
    return ReachReport(
        converged=False, reason=f"{reason}; the robot did not move", position_error=dp,
        orientation_error=dr, duration=0.0, trajectory_duration=0.0, peak_velocity_ratio=0.0,
        min_limit_margin=robot.limit_margin(q), final_speed=0.0, ticks=0,
        tick_time_median_us=float("nan"), tick_time_p99_us=float("nan"), rate=float(rate),
        q_final=q, pose_final=se3_to_pose(M), qs=q[None].copy(), ts=np.zeros(1), ik=ik,
        approach="none", collision_free=False, given_configurations=given,
        **_planning_fields(planning))


def _segment_motion(robot: Robot, seg: JointSegment | JointTrajectory):
    """A joint reference (a segment or a trajectory) as a motion to certify (within the
    robot's velocity and acceleration limits, which the reference keeps).
    """
    from graspplan.robot.certify import sampled_curve

    return sampled_curve(lambda t: seg.sample(t)[:2], 0.0, seg.duration, robot.v_max,
                         robot.a_max)


def _check_plan(robot, checker, plan: ReachPlan, planner, planning_time, seed):
    """Certify a plan free before it runs, planning around what blocks a joint move.

    The joint-space moves to the pre-grasp are certified (:mod:`graspplan.robot.certify`:
    conservative advancement on the exact geometry) along their Ruckig reference (what the
    controller tracks); one that is not is replaced by the certified, time-parametrised path of
    :func:`~graspplan.robot.planning.plan_motion` (when a ``planner`` is given). The approach is
    certified along its joint trajectory through the approach's configurations.

    Returns
    -------
    plan : ReachPlan
        With planned joint phases where the straight ones collided.
    planning : PlanResult or None
        The planner's outcome (None: no planning was needed).
    reason : str or None
        Why the motion is refused (None: it is collision-free).
    """
    from graspplan.robot.certify import certifier_of

    certifier = certifier_of(checker)
    phases = list(plan.phases)
    planning = None
    for i, ph in enumerate(phases):
        seg = ph.segment
        if not ph.guarded:  # the approach
            assert isinstance(seg, JointTrajectory)  # (a joint trajectory, _approach_plan)
            cert = certifier.certify(_segment_motion(robot, seg))
            if not cert.ok:
                return plan, planning, f"the straight approach collides: {cert.reason}"
            continue
        if not isinstance(seg, JointSegment):
            continue
        cert = certifier.certify(_segment_motion(robot, seg))
        if cert.ok:
            continue
        what = "the move to the pre-grasp" if i + 1 < len(phases) else "the joint move"
        if planner is None:
            return plan, None, f"{what} collides: {cert.reason} (planning is off)"
        from graspplan.robot.planning import plan_motion

        mp = plan_motion(robot, checker, seg.start, seg.goal, planner=planner,
                         time_limit=planning_time, seed=seed)
        planning = mp.result
        if not mp.result.success:
            return plan, planning, (f"{what} collides ({cert.reason}) and {planner} found no "
                                    f"way around: {mp.result.reason}")
        assert mp.trajectory is not None  # a successful plan has its trajectory
        phases[i] = Phase(mp.trajectory, ph.posture)
    return plan._replace(phases=tuple(phases)), planning, None


def _plan(robot, q, target, ik, pregrasp_offset, rng, ik_limits, scale) -> ReachPlan:
    """Choose the reference (see :func:`plan_reach`)."""
    T_goal = robot.world_to_base(pose_to_se3(target))
    limits = robot.cartesian_limits
    lims = (scale * robot.v_max, scale * robot.a_max, scale * robot.j_max)
    if ik is None:  # no IK: Cartesian all the way, redundancy pulled towards home
        start = robot.world_to_base(robot.fk_se3(q))
        traj = plan_approach(start, T_goal, limits, pregrasp_offset=pregrasp_offset)
        phases = tuple(Phase(seg, np.array(robot.q_home)) for seg in traj.segments)
        return ReachPlan(phases, T_goal, np.array(robot.q_home), True, "cartesian")
    if not ik.success:  # go to the closest configuration found and stop there
        seg = plan_joint_segment(q, ik.q, *lims, continuous=robot.continuous)
        goal = robot.world_to_base(robot.fk_se3(ik.q))
        return ReachPlan((Phase(seg, None),), goal, ik.q, False,
                         "joint (closest configuration)")
    q_goal = ik.q
    if pregrasp_offset > 0:
        pre_world = pregrasp_pose(pose_to_se3(target), pregrasp_offset)
        # a local descent from q_goal first: the pre-grasp configuration should be on the same
        # IK branch, so that the straight approach does not cross a joint limit
        pre = se3_to_pose(pre_world)
        pre_ik = solve_ik(robot, pre, q0=q_goal, rng=rng, **{**ik_limits, "max_restarts": 0})
        if not pre_ik.success:
            pre_ik = solve_ik(robot, pre, q0=q_goal, rng=rng, **ik_limits)
        qs = None
        if pre_ik.success and float(np.max(np.abs(pre_ik.q - q_goal))) <= _MAX_APPROACH_JOINT:
            # the straight line must stay on the branch too (no joint jumps along it)
            qs = _approach_configurations(robot, pre_ik.q, q_goal, target, pregrasp_offset)
        if qs is not None:
            return _approach_plan(robot, q, qs, T_goal, lims)
    seg = plan_joint_segment(q, q_goal, *lims, continuous=robot.continuous)
    return ReachPlan((Phase(seg, None),), T_goal, q_goal, True, "joint")


def _approach_plan(robot, q, qs, T_goal, lims) -> ReachPlan:
    """The joint move from ``q`` to the pre-grasp ``qs[0]``, then the approach through the
    configurations ``qs`` (k, nq) to the grasp ``qs[-1]``.

    The approach is one jerk-limited joint trajectory through the waypoints ``qs``
    (:func:`~graspplan.robot.trajectory.time_parametrize`, inside the joint limits): it passes
    through each of them exactly. On a continuous joint the whole approach is first moved by
    the whole turns that take the pre-grasp the short way from ``q`` (the same configurations).
    """
    qs = np.asarray(qs, dtype=float)
    c = robot.continuous
    if c.any():
        turns = np.where(c, _TWO_PI * whole_turns(qs[0] - q), 0.0)
        if turns.any():
            qs = qs + turns
    joint = plan_joint_segment(q, qs[0], *lims, continuous=c)
    approach = time_parametrize(qs, *lims, q_min=robot.q_min, q_max=robot.q_max)
    return ReachPlan((Phase(joint, None), Phase(approach, None, guarded=False)), T_goal,
                     qs[-1], True, "joint to pre-grasp, straight approach", qs)


def _approach_configurations(robot, q_pre, q_goal, target, offset):
    """The straight approach's configurations, pre-grasp to grasp, (k, nq), or None.

    :func:`~graspplan.robot.ik.solve_approach_path` solves the line's points ≤ 5 mm apart
    between the two end configurations (every point on their IK branch); None when it cannot.
    """
    n_way = approach_waypoints(offset)
    ok, path = solve_approach_path(robot, np.asarray(target, float)[None], q_pre[None],
                                   q_goal[None], waypoints=n_way, pregrasp_offset=offset)
    if not ok[0]:
        return None
    return np.vstack([q_pre[None], path[0], q_goal[None]])


def _given_plan(robot, q, target, q_goal, q_pre, q_approach, offset, rng, ik_limits,
                scale) -> ReachPlan:
    """The reference to given pre-grasp / grasp configurations (a selected candidate: also its
    approach configurations ``q_approach`` (W, nq), driven through as they are).
    """
    T_world = pose_to_se3(target)
    T_goal = robot.world_to_base(T_world)
    tol = (ik_limits["pos_tol"], ik_limits["rot_tol"])
    _check_reaches(robot, q_goal, T_world, tol, "q_goal", "the target")
    lims = (scale * robot.v_max, scale * robot.a_max, scale * robot.j_max)
    if offset <= 0:
        q_goal = robot.wrap(q_goal, q)  # the short way
        seg = plan_joint_segment(q, q_goal, *lims, continuous=robot.continuous)
        return ReachPlan((Phase(seg, None),), T_goal, q_goal, True, "joint", q_goal[None])
    pre_world = pregrasp_pose(T_world, offset)
    if q_pre is None:
        r = solve_ik(robot, se3_to_pose(pre_world), q0=q_goal, rng=rng,
                     **{**ik_limits, "max_restarts": 0})
        if not r.success:
            raise InputError("no pre-grasp configuration on q_goal's IK branch; give "
                             "q_pregrasp or set pregrasp_offset=0")
        q_pre = r.q
    else:
        q_pre = robot.check_q(q_pre, what="q_pregrasp", within_limits=True)
        _check_reaches(robot, q_pre, pre_world, tol, "q_pregrasp", "the pre-grasp pose")
    if q_approach is None:
        q_goal = robot.wrap(q_goal, q_pre)  # continuous joints: the short way from q_pre
        qs = _approach_configurations(robot, q_pre, q_goal, target, offset)
        if qs is None:
            raise InputError("the straight approach from q_pregrasp to q_goal leaves their "
                             "IK branch")
    else:  # the candidate's own, checked by the selector: driven through as they are
        qa = np.asarray(q_approach, dtype=float)
        if qa.ndim != 2 or qa.shape[1] != robot.nq or not np.isfinite(qa).all():
            raise InputError(f"q_approach: expected a finite array of shape (k, {robot.nq}), "
                             f"got {qa.shape}")
        qs = np.vstack([q_pre[None], qa, q_goal[None]])
    return _approach_plan(robot, q, qs, T_goal, lims)


def _check_reaches(robot, q, T_world: pin.SE3, tol, what: str, pose: str) -> None:
    M = robot.fk_se3(q)
    dp = float(np.linalg.norm(M.translation - T_world.translation))
    dr = float(np.linalg.norm(pin.log3(M.rotation.T @ T_world.rotation)))
    if dp > tol[0] or dr > tol[1]:
        raise InputError(f"{what} does not reach {pose}: {dp * 1e3:.1f} mm, "
                         f"{math.degrees(dr):.1f} deg away")
