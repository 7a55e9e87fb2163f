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
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from graspplan.errors import TrajectoryError
from graspplan.robot.ik import PREGRASP_OFFSET, pregrasp_pose
from graspplan.robot.model import CartesianLimits

__all__ = [
    "Reference",
    "JointReference",
    "JointSegment",
    "plan_joint_segment",
    "CartesianSegment",
    "CartesianTrajectory",
    "plan_segment",
    "plan_approach",
    "pregrasp_pose",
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


@dataclass(frozen=True)
class CartesianSegment:
    """One rest-to-rest Cartesian motion from ``start`` to ``goal`` (see the module docstring)."""

    start: pin.SE3
    goal: pin.SE3
    direction: NDArray[np.float64]  # (3,) unit vector u
    length: float  # [m] L
    axis: NDArray[np.float64]  # (3,) unit rotation axis a, in start-frame axes
    angle: float  # [rad] Θ
    trajectory: object  # ruckig.Trajectory with 2 DoFs (s, θ)

    @property
    def duration(self) -> float:
        """[s]"""
        return float(self.trajectory.duration)

    def sample(self, t: float) -> Reference:
        """The reference at time ``t`` [s] (clamped to ``[0, duration]``)."""
        t = min(max(float(t), 0.0), self.duration)
        pos, vel, acc = self.trajectory.at_time(t)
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
    traj = ruckig.Trajectory(2)
    try:
        result = otg.calculate(inp, traj)
    except (RuntimeError, ruckig.RuckigError) as e:  # invalid input
        raise TrajectoryError(f"ruckig failed: {e}", details={"input": str(inp)}) from None
    if result not in (ruckig.Result.Working, ruckig.Result.Finished):
        raise TrajectoryError(
            f"ruckig could not compute the segment: {result!r} (code {int(result)})",
            details={"result": int(result), "input": str(inp)},
        )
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
    trajectory: object  # ruckig.Trajectory with nq DoFs

    @property
    def duration(self) -> float:
        """[s]"""
        return float(self.trajectory.duration)

    def sample(self, t: float) -> JointReference:
        """The reference at time ``t`` [s] (clamped to ``[0, duration]``)."""
        t = min(max(float(t), 0.0), self.duration)
        pos, vel, acc = self.trajectory.at_time(t)
        return JointReference(np.array(pos), np.array(vel), np.array(acc))


def plan_joint_segment(
    q_start: NDArray[np.float64],
    q_goal: NDArray[np.float64],
    v_max: NDArray[np.float64],
    a_max: NDArray[np.float64],
    j_max: NDArray[np.float64],
) -> JointSegment:
    """A jerk-limited rest-to-rest joint trajectory (every array of shape (nq,)).

    The joints move in a straight line between two configurations inside the (box) limits and
    a rest-to-rest Ruckig profile does not overshoot, so the reference stays inside the limits.

    Raises
    ------
    TrajectoryError
        With Ruckig's result code and inputs in ``details``.
    """
    ruckig = _ruckig()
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
    traj = ruckig.Trajectory(n)
    try:
        result = otg.calculate(inp, traj)
    except (RuntimeError, ruckig.RuckigError) as e:  # invalid input
        raise TrajectoryError(f"ruckig failed: {e}", details={"input": str(inp)}) from None
    if result not in (ruckig.Result.Working, ruckig.Result.Finished):
        raise TrajectoryError(
            f"ruckig could not compute the joint segment: {result!r} (code {int(result)})",
            details={"result": int(result), "input": str(inp)},
        )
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

