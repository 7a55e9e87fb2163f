"""Simulated kinematic execution of a reach: trajectory → QP controller → integrated joints.

From the start configuration (home, or ``q0``) the grasp frame follows a Ruckig reference to the
pre-grasp pose (backed off along the approach axis) and then to the grasp pose; the QP controller
tracks it at ``rate`` Hz and its joint velocities are integrated (``q += q̇ dt``). After the
reference ends the controller keeps regulating the goal until the grasp frame is within
``pos_tol`` / ``rot_tol`` (converged), until it stalls (an unreachable target: the robot has
stopped short of it) or until ``settle_time`` has passed.

An IK check runs first: when no configuration inside the limits reaches the target the report
says so, and the simulation still shows how close the robot gets and that it stops there.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from graspplan.errors import InputError
from graspplan.robot.controller import ControllerSettings, QPController
from graspplan.robot.ik import IKResult, check_target, solve_ik
from graspplan.robot.model import Robot, pose_to_se3, se3_to_pose
from graspplan.robot.trajectory import plan_approach

__all__ = ["ReachReport", "reach"]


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
            "ik": None if self.ik is None else self.ik.to_dict(),
        }
        if include_trajectory:
            d["ts"] = [_num(x) for x in self.ts]
            d["qs"] = [[_num(x) for x in row] for row in self.qs]
        return d


def _num(x: float) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def reach(
    robot: Robot,
    target_pose: ArrayLike,
    *,
    q0: ArrayLike | None = None,
    rate: float = 500.0,
    pregrasp_offset: float = 0.10,
    settings: ControllerSettings | None = None,
    pos_tol: float = 1e-3,
    rot_tol: float = math.radians(1.0),
    settle_time: float = 2.0,
    stall_speed: float = 1e-3,
    stall_time: float = 0.2,
    ik_check: bool = True,
    rng: np.random.Generator | None = None,
    record_every: int | None = None,
) -> ReachReport:
    """Simulate reaching ``target_pose`` with the grasp frame.

    Parameters
    ----------
    robot : Robot
    target_pose : array_like of shape (7,)
        ``[x y z qw qx qy qz]`` of the grasp frame in the world.
    q0 : array_like of shape (nq,), optional
        Start configuration (inside the limits); the home configuration by default.
    rate : float
        [Hz] control rate.
    pregrasp_offset : float
        [m] back-off of the pre-grasp pose along the grasp frame's approach axis (+z).
    settings : ControllerSettings, optional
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
    rng : numpy.random.Generator, optional
        For the IK check's restarts.
    record_every : int, optional
        Decimation of ``qs``; by default about 50 frames per second.

    Returns
    -------
    ReachReport
    """
    target = check_target(target_pose)
    if not (math.isfinite(rate) and rate > 0):
        raise InputError(f"rate must be a positive number of Hz, got {rate!r}")
    q = np.array(robot.q_home if q0 is None else robot.check_q(q0, what="q0", within_limits=True))
    dt = 1.0 / rate
    settings = settings or ControllerSettings()
    if settings.gain * dt > 1.0:
        raise InputError(f"controller gain {settings.gain:g}/s is unstable at {rate:g} Hz "
                         f"(gain * dt = {settings.gain * dt:.3g} > 1)")
    record_every = record_every or max(1, int(round(rate / 50.0)))

    ik = None
    if ik_check:
        ik = solve_ik(robot, target, q0=q, rng=rng or np.random.default_rng(0),
                      time_budget=0.05, pos_tol=pos_tol, rot_tol=rot_tol)

    T_goal = robot.world_to_base(pose_to_se3(target))  # base frame from here on
    start = robot.world_to_base(robot.fk_se3(q))
    traj = plan_approach(start, T_goal, robot.cartesian_limits, pregrasp_offset=pregrasp_offset)
    t_ref_end = traj.duration
    ctl = QPController(robot, dt, settings)
    v_max = np.asarray(robot.v_max)
    q_min, q_max = robot.q_min, robot.q_max

    n_max = int(math.ceil((t_ref_end + settle_time) / dt)) + 1
    tick_times = np.empty(n_max)
    qs, ts = [q.copy()], [0.0]
    peak = 0.0
    margin = robot.limit_margin(q)
    still = 0
    n_still = max(1, int(round(stall_time / dt)))
    speed = 0.0
    reason = ""
    converged = False
    k = 0
    while True:
        t = k * dt
        ref = traj.sample(t)
        after = t >= t_ref_end
        if after:
            st = ctl.step(q, T_goal)
        else:
            st = ctl.step(q, ref.pose, ref.twist)
        tick_times[k] = st.tick_time
        k += 1
        if after:
            # the error to the goal is the controller's error once the reference has ended
            if st.position_error <= pos_tol and st.orientation_error <= rot_tol:
                converged, reason = True, "converged"
                break
        qdot = st.qdot
        q = np.minimum(np.maximum(q + qdot * dt, q_min), q_max)
        speed = float(np.max(np.abs(qdot)))
        peak = max(peak, float(np.max(np.abs(qdot) / v_max)))
        margin = min(margin, robot.limit_margin(q))
        if k % record_every == 0:
            qs.append(q.copy())
            ts.append(k * dt)
        if after:
            still = still + 1 if speed < stall_speed else 0
            if still >= n_still:
                reason = (f"stalled short of the target: the robot stopped "
                          f"{st.position_error * 1e3:.1f} mm / "
                          f"{math.degrees(st.orientation_error):.1f} deg away")
                break
        if k >= n_max:
            reason = (f"not within {pos_tol * 1e3:g} mm / {math.degrees(rot_tol):g} deg "
                      f"{settle_time:g} s after the reference ended "
                      f"({st.position_error * 1e3:.1f} mm / "
                      f"{math.degrees(st.orientation_error):.1f} deg); stopped")
            break
    if ts[-1] != k * dt:
        qs.append(q.copy())
        ts.append(k * dt)
    if not converged and ik is not None and not ik.success:
        reason = f"target unreachable (IK: {ik.reason}); {reason}"
    M = robot.fk_se3(q)
    T_world = pose_to_se3(target)
    dp = float(np.linalg.norm(M.translation - T_world.translation))
    dr = float(np.linalg.norm(pin.log3(M.rotation.T @ T_world.rotation)))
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
        rate=float(rate),
        q_final=q,
        pose_final=se3_to_pose(M),
        qs=np.array(qs),
        ts=np.array(ts),
        ik=ik,
    )

