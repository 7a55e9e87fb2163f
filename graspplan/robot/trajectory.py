"""Jerk-limited Cartesian references from Ruckig, state to state only.

A segment moves the grasp frame from rest at pose ``A`` to rest at pose ``B`` along

* the straight line ``p(t) = p_A + s(t) u`` (``u`` the unit vector from ``p_A`` to ``p_B``), and
* the geodesic ``R(t) = R_A exp(θ(t) [a]×)`` (``a`` the axis and ``Θ`` the angle of ``R_Aᵀ R_B``),

where ``s(t) ∈ [0, L]`` and ``θ(t) ∈ [0, Θ]`` are the two degrees of freedom of one
time-synchronised Ruckig trajectory with the robot's Cartesian limits (``[cartesian]`` in its TOML
file). Because the path is parameterised by arc length and angle, the linear speed ``|ṡ|`` and
the angular speed ``|θ̇|`` (and their derivatives) are bounded exactly, not per axis.

Why Cartesian and not joint space: the last segment, pre-grasp → grasp, must be a straight
approach along the grasp frame's +z; the QP controller that tracks the reference enforces the
joint position and velocity limits itself.

Ruckig's community edition computes trajectories with intermediate waypoints on a remote
server; graspplan never sets ``intermediate_positions``: every segment is state to state.

Time parametrisation of a planned joint path (:func:`time_parametrize`): chained Ruckig
segments, one per edge of the path, each from ``(w_i, v_i, 0)`` to ``(w_{i+1}, v_{i+1}, 0)``
with a non-zero velocity ``v_i`` at the interior waypoints (along the bisector of the corner,
slower the sharper the corner) and zero acceleration there, so position, velocity and
acceleration are continuous and every sample is inside the velocity, acceleration and jerk
limits exactly (Ruckig's guarantee, per segment). With non-zero corner velocities a segment
bends away from the straight edge that the planner checked; the result is therefore checked
densely against the same validity function (and the joint limits, from Ruckig's position
extrema) and the corner velocities next to an invalid sample are halved — after a few
halvings set to zero, where the segment is rest to rest along the straight edge exactly (one
Ruckig DoF along the edge, with the joint limits mapped onto it).

Why chained Ruckig and not TOPP-RA (``benchmarks/planning.py`` measures both on the same 30
planned Panda paths, at the robot's full limits): TOPP-RA (``toppra``, velocity and
acceleration constraints along a cubic spline through the waypoints) gives 14 % shorter
motions (median 1.14 s against 1.31 s) in a similar time (20 ms against 29 ms, the latter
including the collision checks of the bent corners), but its acceleration is piecewise constant
on its grid, so its jerk is not limited: sampled at 500 Hz it reached 1.36 ``j_max``, at 5 kHz
11.8 ``j_max`` (it grows with the sampling rate), and its spline leaves the straight edges the
planner checked, so it would need its own collision check and a jerk-aware re-timing on top.
The chained Ruckig trajectory meets all three limits by construction (0.96 ``j_max`` at 500 Hz,
1.00 at 5 kHz) and is checked against the scene as it is built.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from graspplan.errors import InputError, TrajectoryError
from graspplan.robot.description import CartesianLimits
from graspplan.robot.ik import PREGRASP_OFFSET, pregrasp_pose
from graspplan.robot.turns import short_way

__all__ = [
    "is_straight",
    "Reference",
    "short_way",
    "JointReference",
    "JointSegment",
    "plan_joint_segment",
    "CartesianSegment",
    "CartesianTrajectory",
    "plan_segment",
    "plan_approach",
    "pregrasp_pose",
    "JointTrajectory",
    "time_parametrize",
]


class Reference(NamedTuple):
    """A sample of a Cartesian reference."""

    pose: pin.SE3
    """The reference grasp-frame pose."""
    twist: NDArray[np.float64]
    """Shape (6,): ``[v; ω]`` in the same (base) axes as the pose."""
    path: NDArray[np.float64]
    """Shape (2, 3): ``[[s, ṡ, s̈], [θ, θ̇, θ̈]]`` of the segment's two Ruckig DoFs."""


def _ruckig():
    try:
        import ruckig
    except ImportError as e:  # pragma: no cover - a dependency
        raise ImportError("ruckig is required for trajectories; try 'pip install ruckig'") from e
    return ruckig


def _calculate(ruckig, otg, inp, traj, what: str = "path segment"):
    """``traj`` (a ``ruckig.Trajectory``) computed by ruckig for input ``inp``, and returned.

    Raises
    ------
    TrajectoryError
        When ruckig refuses the input or cannot compute it (the input in its details).
    """
    try:
        result = otg.calculate(inp, traj)
    except (RuntimeError, ruckig.RuckigError) as e:  # invalid input
        raise TrajectoryError(f"ruckig failed: {e}", details={"input": str(inp)}) from None
    if result not in (ruckig.Result.Working, ruckig.Result.Finished):
        raise TrajectoryError(
            f"ruckig could not compute the {what}: {result!r} (code {int(result)})",
            details={"result": int(result), "input": str(inp)},
        )
    return traj


def _duration(segment) -> float:
    return float(segment.trajectory.duration)


def _state_at(trajectory, t: float):
    """A ruckig trajectory's (position, velocity, acceleration) at ``t`` clamped to it."""
    return trajectory.at_time(min(max(float(t), 0.0), float(trajectory.duration)))


@dataclass(frozen=True)
class CartesianSegment:
    """One rest-to-rest Cartesian motion from ``start`` to ``goal`` (see the module docstring)."""

    start: pin.SE3
    goal: pin.SE3
    direction: NDArray[np.float64]  # (3,) unit vector u
    length: float  # [m] L
    axis: NDArray[np.float64]  # (3,) unit rotation axis a, in start-frame axes
    angle: float  # [rad] Θ
    trajectory: Any  # ruckig.Trajectory with 2 DoFs (s, θ)

    duration = property(_duration, doc="The duration [s].")

    def sample(self, t: float) -> Reference:
        """The reference at time ``t`` [s] (clamped to ``[0, duration]``)."""
        pos, vel, acc = _state_at(self.trajectory, t)
        s, th = pos
        R0 = self.start.rotation
        p = self.start.translation + s * self.direction
        R = R0 @ pin.exp3(th * self.axis)
        w_axis = R0 @ self.axis  # the rotation axis in base axes (fixed along the geodesic)
        twist = np.concatenate([vel[0] * self.direction, vel[1] * w_axis])
        path = np.array([[s, vel[0], acc[0]], [th, vel[1], acc[1]]])
        return Reference(pin.SE3(R, p), twist, path)


@dataclass(frozen=True)
class CartesianTrajectory:
    """Segments played one after the other."""

    segments: tuple[CartesianSegment, ...]

    @property
    def duration(self) -> float:
        """[s] total duration."""
        return float(sum(s.duration for s in self.segments))

    @property
    def boundaries(self) -> NDArray[np.float64]:
        """Shape (n_segments + 1,): the start time of each segment and the end time."""
        return np.concatenate([[0.0], np.cumsum([s.duration for s in self.segments])])

    def sample(self, t: float) -> Reference:
        """The reference at time ``t`` [s]; the final pose at rest after the end."""
        for seg in self.segments:
            if t <= seg.duration:
                return seg.sample(t)
            t -= seg.duration
        return self.segments[-1].sample(self.segments[-1].duration)


def plan_segment(start: pin.SE3, goal: pin.SE3, limits: CartesianLimits) -> CartesianSegment:
    """A jerk-limited rest-to-rest segment from ``start`` to ``goal``.

    Raises
    ------
    TrajectoryError
        With Ruckig's result code and inputs in ``details``.
    """
    ruckig = _ruckig()
    d = goal.translation - start.translation
    L = float(np.linalg.norm(d))
    u = d / L if L > 1e-12 else np.array([1.0, 0.0, 0.0])
    rv = pin.log3(start.rotation.T @ goal.rotation)  # (3,) in start-frame axes
    th = float(np.linalg.norm(rv))
    a = rv / th if th > 1e-12 else np.array([0.0, 0.0, 1.0])
    otg = ruckig.Ruckig(2)  # offline calculation: no control period, no waypoints
    inp = ruckig.InputParameter(2)
    inp.current_position = [0.0, 0.0]
    inp.current_velocity = [0.0, 0.0]
    inp.current_acceleration = [0.0, 0.0]
    inp.target_position = [L, th]
    inp.target_velocity = [0.0, 0.0]
    inp.target_acceleration = [0.0, 0.0]
    inp.max_velocity = [limits.linear_velocity, limits.angular_velocity]
    inp.max_acceleration = [limits.linear_acceleration, limits.angular_acceleration]
    inp.max_jerk = [limits.linear_jerk, limits.angular_jerk]
    traj = _calculate(ruckig, otg, inp, ruckig.Trajectory(2), "segment")
    return CartesianSegment(pin.SE3(start), pin.SE3(goal), u, L, a, th, traj)


class JointReference(NamedTuple):
    """A sample of a joint-space reference."""

    q: NDArray[np.float64]
    """Shape (nq,): position [rad]."""
    qd: NDArray[np.float64]
    """Shape (nq,): velocity [rad/s]."""
    qdd: NDArray[np.float64]
    """Shape (nq,): acceleration [rad/s²]."""


@dataclass(frozen=True)
class JointSegment:
    """A rest-to-rest joint-space motion, time-synchronised over the joints."""

    start: NDArray[np.float64]  # (nq,)
    goal: NDArray[np.float64]  # (nq,)
    trajectory: Any  # ruckig.Trajectory with nq DoFs

    duration = property(_duration, doc="The duration [s].")

    def sample(self, t: float) -> JointReference:
        """The reference at time ``t`` [s] (clamped to ``[0, duration]``)."""
        pos, vel, acc = _state_at(self.trajectory, t)
        return JointReference(np.array(pos), np.array(vel), np.array(acc))


def plan_joint_segment(
    q_start: NDArray[np.float64],
    q_goal: NDArray[np.float64],
    v_max: NDArray[np.float64],
    a_max: NDArray[np.float64],
    j_max: NDArray[np.float64],
    *,
    continuous: ArrayLike | None = None,
) -> JointSegment:
    """A jerk-limited rest-to-rest joint trajectory (every array of shape (nq,)).

    The joints move in a straight line between two configurations inside the (box) limits and
    a rest-to-rest Ruckig profile does not overshoot, so the reference stays inside the limits.
    ``continuous`` (bool (nq,), ``Robot.continuous``): those joints' goal angles are taken at
    the equivalent nearest the start (:func:`short_way`), so they turn at most half a turn; the
    segment's ``goal`` is that equivalent.

    Raises
    ------
    TrajectoryError
        With Ruckig's result code and inputs in ``details``.
    """
    ruckig = _ruckig()
    q_goal = short_way(np.stack([q_start, q_goal]), continuous)[1]
    n = len(q_start)
    otg = ruckig.Ruckig(n)
    inp = ruckig.InputParameter(n)
    inp.current_position = [float(x) for x in q_start]
    inp.current_velocity = [0.0] * n
    inp.current_acceleration = [0.0] * n
    inp.target_position = [float(x) for x in q_goal]
    inp.target_velocity = [0.0] * n
    inp.target_acceleration = [0.0] * n
    inp.max_velocity = [float(x) for x in v_max]
    inp.max_acceleration = [float(x) for x in a_max]
    inp.max_jerk = [float(x) for x in j_max]
    traj = _calculate(ruckig, otg, inp, ruckig.Trajectory(n), "joint segment")
    return JointSegment(np.array(q_start, float), np.array(q_goal, float), traj)


def plan_approach(
    start: pin.SE3, grasp: pin.SE3, limits: CartesianLimits, *,
    pregrasp_offset: float = PREGRASP_OFFSET
) -> CartesianTrajectory:
    """Current pose → pre-grasp (backed off ``pregrasp_offset`` along +z) → grasp, both at rest.

    Parameters
    ----------
    start, grasp : pinocchio.SE3
        Grasp-frame poses in the base frame.
    limits : CartesianLimits
    pregrasp_offset : float
        [m]; 0 gives a single segment.

    Returns
    -------
    CartesianTrajectory
    """
    if pregrasp_offset == 0:
        return CartesianTrajectory((plan_segment(start, grasp, limits),))
    pre = pregrasp_pose(grasp, pregrasp_offset)
    return CartesianTrajectory((plan_segment(start, pre, limits), plan_segment(pre, grasp, limits)))



# --------------------------------------------------------------------------------------------
# Time parametrisation of a joint path (see the module docstring)
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class JointTrajectory:
    """A joint trajectory through the waypoints of a path, one Ruckig segment per edge.

    ``sample(t) -> JointReference(q, qd, qdd)``; before 0 the start and after ``duration`` the
    goal, at rest.
    """

    waypoints: NDArray[np.float64]  # (k, nq)
    velocities: NDArray[np.float64]  # (k, nq): the velocity at each waypoint (0 at the ends)
    segments: tuple  # k - 1 segments (ruckig.Trajectory, or rest to rest on the edge)
    boundaries: NDArray[np.float64]  # (k,): the time of each waypoint [s]

    @property
    def duration(self) -> float:
        """[s]"""
        return float(self.boundaries[-1])

    def sample(self, t: float) -> JointReference:
        """The reference at time ``t`` [s] (clamped to ``[0, duration]``)."""
        t = min(max(float(t), 0.0), self.duration)
        i = int(np.searchsorted(self.boundaries, t, side="right")) - 1
        i = min(max(i, 0), len(self.segments) - 1)
        pos, vel, acc = self.segments[i].at_time(t - float(self.boundaries[i]))
        return JointReference(np.array(pos), np.array(vel), np.array(acc))

    def sample_many(self, ts: NDArray[np.float64]):
        """``(q, qd, qdd)``, each of shape (len(ts), nq), at the times ``ts`` [s]."""
        out = [self.sample(t) for t in np.asarray(ts, dtype=float)]
        return (np.array([o.q for o in out]), np.array([o.qd for o in out]),
                np.array([o.qdd for o in out]))


def _corner_velocities(w: NDArray, v_max: NDArray, a_max: NDArray, blend: float) -> NDArray:
    """Velocities (k, n) at the waypoints ``w`` (k, n).

    Along the bisector ``b`` of the corner, zero at the ends and at turns of 90° or more; the
    speed is ``blend · cos(turn) · min(s_v, s_a)`` with ``s_v`` the speed at which the first
    joint reaches its velocity limit and ``s_a = sqrt(a · L)`` (``a`` the acceleration along
    ``b`` at which the first joint reaches its limit, ``L`` the shorter adjacent edge): a speed
    that can be reached and shed over the edges without overshooting them much.
    """
    k, n = w.shape
    v = np.zeros((k, n))
    d = np.diff(w, axis=0)  # (k-1, n)
    L = np.linalg.norm(d, axis=1)  # (k-1,)
    for i in range(1, k - 1):
        if L[i - 1] < 1e-9 or L[i] < 1e-9:
            continue
        u_in, u_out = d[i - 1] / L[i - 1], d[i] / L[i]
        cos = float(u_in @ u_out)
        if cos <= 0.0:  # a turn of 90° or more: stop at the corner
            continue
        b = u_in + u_out
        b /= np.linalg.norm(b)
        big = np.abs(b) > 1e-12
        s_v = float(np.min(v_max[big] / np.abs(b[big])))  # speed along b at a joint's v_max
        a_path = float(np.min(a_max[big] / np.abs(b[big])))
        s_a = math.sqrt(a_path * min(L[i - 1], L[i]))  # reachable from rest over the edge
        v[i] = blend * cos * min(s_v, s_a) * b
    return v


class _StraightSegment:
    """Rest to rest along the straight edge ``a + s(t) u``: one Ruckig DoF ``s ∈ [0, L]``.

    The path parameter's limits are the largest that keep every joint inside its own
    (``v_s = min_j v_max_j / |u_j|``, and so on), so the joints stay on the edge exactly.
    (Ruckig's phase synchronisation would do the same in nq DoFs, but it falls back to time
    synchronisation, off the edge, for some inputs.)
    """

    def __init__(self, ruckig, a, b, v_max, a_max, j_max):
        d = b - a
        self.length = L = float(np.linalg.norm(d))
        self.a, self.u = a, d / L
        big = np.abs(self.u) > 1e-12
        au = np.abs(self.u[big])
        otg = ruckig.Ruckig(1)
        inp = ruckig.InputParameter(1)
        inp.current_position, inp.target_position = [0.0], [L]
        inp.current_velocity = inp.current_acceleration = [0.0]
        inp.target_velocity = inp.target_acceleration = [0.0]
        inp.max_velocity = [float(np.min(v_max[big] / au))]
        inp.max_acceleration = [float(np.min(a_max[big] / au))]
        inp.max_jerk = [float(np.min(j_max[big] / au))]
        self.traj = ruckig.Trajectory(1)
        _calculate(ruckig, otg, inp, self.traj)
        self.duration = self.traj.duration

    def at_time(self, t: float):
        (s,), (sd,), (sdd,) = self.traj.at_time(t)
        return (self.a + s * self.u).tolist(), (sd * self.u).tolist(), (sdd * self.u).tolist()


def is_straight(segment) -> bool:
    """Whether a segment of a :class:`JointTrajectory` runs on its straight edge exactly (rest
    to rest).
    """
    return isinstance(segment, _StraightSegment)


def _ruckig_segment(ruckig, a, b, va, vb, v_max, a_max, j_max):
    if not (np.any(va) or np.any(vb)):  # rest to rest: the straight edge exactly
        return _StraightSegment(ruckig, a, b, v_max, a_max, j_max)
    n = len(a)
    otg = ruckig.Ruckig(n)
    inp = ruckig.InputParameter(n)
    inp.current_position = [float(x) for x in a]
    inp.current_velocity = [float(x) for x in va]
    inp.current_acceleration = [0.0] * n
    inp.target_position = [float(x) for x in b]
    inp.target_velocity = [float(x) for x in vb]
    inp.target_acceleration = [0.0] * n
    inp.max_velocity = [float(x) for x in v_max]
    inp.max_acceleration = [float(x) for x in a_max]
    inp.max_jerk = [float(x) for x in j_max]
    traj = ruckig.Trajectory(n)
    _calculate(ruckig, otg, inp, traj)
    return traj


def _segment_ok(traj, is_valid, q_min, q_max, dt_check: float) -> bool:
    if isinstance(traj, _StraightSegment):  # on the edge between two valid waypoints
        return True
    if q_min is not None:
        ext = traj.position_extrema
        lo = np.array([e.min for e in ext])
        hi = np.array([e.max for e in ext])
        if np.any(lo < q_min - 1e-9) or np.any(hi > q_max + 1e-9):
            return False
    if is_valid is None:
        return True
    T = float(traj.duration)
    m = max(1, int(math.ceil(T / dt_check)))
    for t in np.linspace(0.0, T, m + 1)[1:-1]:  # the ends are waypoints of a valid path
        if not is_valid(np.array(traj.at_time(float(t))[0])):
            return False
    return True


def time_parametrize(
    path,
    v_max,
    a_max,
    j_max,
    *,
    is_valid=None,
    q_min=None,
    q_max=None,
    resolution: float = 0.02,
    blend: float = 0.9,
    max_halvings: int = 3,
    continuous=None,
) -> JointTrajectory:
    """A jerk-limited trajectory through the waypoints of a joint path (module docstring).

    Parameters
    ----------
    path : array_like of shape (k, nq)
        Waypoints (k ≥ 2), e.g. ``PlanResult.path``; consecutive duplicates are dropped.
    v_max, a_max, j_max : array_like of shape (nq,)
        Velocity [rad/s], acceleration [rad/s²] and jerk [rad/s³] limits (e.g. the robot's,
        scaled by the caller to leave the controller headroom).
    is_valid : callable, optional
        ``is_valid(q) -> bool``: the trajectory is sampled at least every ``resolution`` [rad]
        of joint travel and the corner velocities are reduced until every sample is valid.
        The straight edges of ``path`` themselves are taken as valid (the planner checked
        them at its motion-check resolution).
    q_min, q_max : array_like of shape (nq,), optional
        Joint limits the trajectory must stay inside (checked on Ruckig's position extrema).
    resolution : float
        [rad] the check spacing (Euclidean joint distance between two checked samples).
    blend : float
        In [0, 1]: the corner speed as a fraction of the fastest feasible one (0: rest at
        every waypoint, straight edges).
    max_halvings : int
        Halvings of a corner velocity before it is set to zero.
    continuous : array_like of bool, shape (nq,), optional
        Continuous joints (``Robot.continuous``): their waypoints are first moved by whole
        turns to the short way round (:func:`short_way`).

    Returns
    -------
    JointTrajectory

    Raises
    ------
    InputError
        For a path of the wrong shape or non-positive limits.
    TrajectoryError
        When Ruckig fails (its result code and inputs in ``details``).
    """
    ruckig = _ruckig()
    w = np.asarray(path, dtype=float)
    if w.ndim != 2 or len(w) < 2 or not np.all(np.isfinite(w)):
        raise InputError(f"path must be a finite array of shape (k >= 2, nq), got {w.shape}")
    w = short_way(w, continuous)
    keep = np.concatenate([[True], np.linalg.norm(np.diff(w, axis=0), axis=1) > 1e-12])
    w = w[keep]
    if len(w) == 1:
        w = np.vstack([w, w])
    n = w.shape[1]
    lim = [np.broadcast_to(np.asarray(x, dtype=float), (n,)) for x in (v_max, a_max, j_max)]
    for name, x in zip(("v_max", "a_max", "j_max"), lim):
        if not np.all(np.isfinite(x) & (x > 0)):
            raise InputError(f"{name} must be positive and finite, got {x.tolist()}")
    if not (0.0 <= blend <= 1.0):
        raise InputError(f"blend must be in [0, 1], got {blend!r}")
    vm, am, jm = lim
    qlo = None if q_min is None else np.asarray(q_min, dtype=float)
    qhi = None if q_max is None else np.asarray(q_max, dtype=float)
    dt_check = resolution / float(np.linalg.norm(vm))  # |Δq| ≤ |q̇|·dt ≤ |v_max|·dt
    vel = _corner_velocities(w, vm, am, blend)
    halvings = np.zeros(len(w), dtype=int)
    segs: list = [None] * (len(w) - 1)
    todo = set(range(len(w) - 1))
    while todo:
        bad = []
        for i in sorted(todo):
            segs[i] = _ruckig_segment(ruckig, w[i], w[i + 1], vel[i], vel[i + 1], vm, am, jm)
            if not _segment_ok(segs[i], is_valid, qlo, qhi, dt_check):
                bad.append(i)
        todo = set()
        for i in bad:  # slow down at both ends of the segment, then recompute its neighbours
            for j in (i, i + 1):
                if np.any(vel[j]):
                    halvings[j] += 1
                    vel[j] = 0.0 if halvings[j] > max_halvings else vel[j] * 0.5
                    todo.update(x for x in (j - 1, j) if 0 <= x < len(w) - 1)
    durations = [float(s.duration) for s in segs]
    bounds = np.concatenate([[0.0], np.cumsum(durations)])
    return JointTrajectory(w, vel, tuple(segs), bounds)
