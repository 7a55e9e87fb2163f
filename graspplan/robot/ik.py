r"""Inverse kinematics of the grasp frame: ONE damped-least-squares core, scalar and batched.

Every IK in graspplan (:func:`solve_ik` for one target on Pinocchio's kinematics,
:func:`solve_ik_batch`, :func:`solve_approach_batch` and :func:`solve_approach_path` for many
at once on the batched chain of :mod:`graspplan.robot.kinematics`, the reachability
scheduler's lanes) calls the one step :func:`ik_step` with the same constants
(:class:`IKSettings`), seeds its attempts in one order (:func:`attempt_seeds`), takes its
targets into the base frame one way (:func:`poses_in_base`) and prefilters the workspace one
way (:meth:`~graspplan.robot.kinematics.KinematicChain.within_reach`); one approach rule
(:func:`solve_approach_batch`) decides whether a grasp is reachable, for the selector and the
reachability study alike. The iteration:

.. math::

    e(q) = \begin{bmatrix} p_T - p(q) \\ \log_3\big(R_T R(q)^\top\big) \end{bmatrix}
    \in \mathbb{R}^6 \quad \text{(base axes, :func:`pose_error`)},

    \Delta q = J^\top \big(J J^\top + \lambda I_6\big)^{-1} e, \qquad
    \lambda = \lambda_0 + c\,\lVert e \rVert^2

with ``J`` the ``LOCAL_WORLD_ALIGNED`` grasp-frame Jacobian (the error-dependent damping of
Sugihara 2011 keeps the step finite at singular poses; :func:`dls_step`). A joint at a limit
that the step pushes further out is frozen and the step re-solved over the others; the step is
scaled to at most ``max_step`` per joint; a joint with a full turn (2π) of range or more that
leaves its range is turned back by 2π, any other is clamped. An attempt ends when the grasp
frame is within ``pos_tol`` / ``rot_tol``, after ``patience`` steps without a 10 % decrease
(:data:`STALL_FACTOR`) of ``dp / pos_tol + dr / rot_tol``, or after ``max_iter`` evaluations.

Joints with a range of 2π or more, continuous (unbounded, ``Robot.continuous``) joints included:
the solution is shifted by whole turns towards the seed (:func:`nearest_turn`), never a full turn
away from it when a nearer equivalent is inside the limits; a continuous joint's output angle is
always within π of the seed's.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, fields, replace
from typing import Any, NamedTuple

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray
from scipy.linalg.lapack import dposv

from graspplan import quaternion as quat
from graspplan.defaults import PREGRASP_OFFSET  # [m] the one default (re-exported here)
from graspplan.deprecation import renamed
from graspplan.errors import InputError, RobotConfigError
from graspplan.quaternion import check_unit
from graspplan.robot.kinematics import chain_of, full_turn_joints, log3
from graspplan.robot.robot import Robot, pose_to_se3
from graspplan.robot.turns import whole_turns

__all__ = [
    "PREGRASP_OFFSET",
    "MAX_JOINT_STEP",
    "APPROACH_STEP",
    "STALL_FACTOR",
    "IKSettings",
    "IKResult",
    "BatchIKResult",
    "ApproachIK",
    "SeedLibrary",
    "seed_library",
    "pose_error",
    "ik_cost",
    "dls_step",
    "LaneStep",
    "ik_step",
    "attempt_seeds",
    "poses_in_base",
    "waypoint_fractions",
    "same_branch",
    "nearest_turn",
    "pregrasp_pose",
    "approach_waypoints",
    "check_target",
    "solve_ik",
    "solve_ik_batch",
    "solve_approach_batch",
    "solve_approach_path",
]

#: [rad] largest joint change between the pre-grasp and the grasp solutions (one IK branch).
MAX_JOINT_STEP = 1.0
#: [m] largest hand travel between two straight-approach waypoints.
APPROACH_STEP = 0.005

#: An attempt stalls on a step that does not bring its cost below this fraction of the best.
STALL_FACTOR = 0.9

_TWO_PI = 2.0 * math.pi
_any = np.logical_or.reduce
_max = np.maximum.reduce
_DIAG = np.arange(6)
_LIBRARY_SIZE = 2048  # configurations of the seed library
_LIBRARY_RESTARTS = 4  # solve_ik's first restarts: the library's configurations nearest the target
_LIBRARY_SEED = 20240607
_ROT_WEIGHT = 0.25  # [m/rad]-ish weight of the orientation in the seed-library distance


@dataclass(frozen=True)
class IKSettings:
    """Every constant of the IK core (scalar and batched use the same).

    Parameters
    ----------
    max_iter : int
        Error evaluations per attempt.
    pos_tol, rot_tol : float
        Success thresholds [m] and [rad] (1 mm and 1° by default).
    damping : float
        Constant part λ₀ of the Levenberg–Marquardt damping.
    err_damping : float
        The error-dependent part c of the damping, λ = λ₀ + c‖e‖².
    max_step : float
        [rad] largest joint change per step (the step is scaled down to it).
    patience : int
        Steps without a 10 % cost decrease before an attempt is abandoned.
    max_joint_step : float
        [rad] largest joint change between pre-grasp and grasp (and between approach
        waypoints) solutions.
    pregrasp_offset : float
        [m] default pre-grasp back-off along the approach axis.
    """

    max_iter: int = 25
    pos_tol: float = 1e-3
    rot_tol: float = math.radians(1.0)
    damping: float = 1e-6
    err_damping: float = 0.005
    max_step: float = 1.5
    patience: int = 3
    max_joint_step: float = MAX_JOINT_STEP
    pregrasp_offset: float = PREGRASP_OFFSET

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name in ("max_iter", "patience"):
                if int(v) != v or v < 1:
                    raise InputError(f"IKSettings.{f.name} must be an integer >= 1, got {v!r}")
                object.__setattr__(self, f.name, int(v))
                continue
            v = float(v)
            low_ok = v >= 0 if f.name in ("damping", "err_damping", "pregrasp_offset") else v > 0
            if not (math.isfinite(v) and low_ok):
                raise InputError(f"IKSettings.{f.name} must be a finite number "
                                 f"{'>=' if f.name.endswith(('damping', 'offset')) else '>'} 0, "
                                 f"got {v!r}")
            object.__setattr__(self, f.name, v)


_DEFAULT = IKSettings()


# ============================================================================================
# The core: the error term, the step, whole turns
# ============================================================================================
def pose_error(R: NDArray, p: NDArray, R_target: NDArray, p_target: NDArray):
    """The IK error term of every IK in graspplan.

    Parameters
    ----------
    R, R_target : ndarray of shape (..., 3, 3)
        Grasp-frame and target rotations (base axes).
    p, p_target : ndarray of shape (..., 3)
        Grasp-frame and target positions [m].

    Returns
    -------
    e : ndarray of shape (..., 6)
        ``[p_T − p; log₃(R_T Rᵀ)]``: the twist (base axes) that moves the frame onto the target.
    dp : ndarray of shape (...)
        [m] position error ``|p_T − p|``.
    dr : ndarray of shape (...)
        [rad] rotation angle between the frame and the target.
    """
    d = p_target - p
    if d.ndim == 1:  # one pose: the same term through Pinocchio's log3 (less call overhead)
        w = pin.log3(np.dot(R_target, R.T))
        return np.concatenate((d, w)), math.hypot(d[0], d[1], d[2]), math.sqrt(w.dot(w))
    w, dr = log3(R_target @ np.swapaxes(R, -1, -2))
    dp = np.sqrt(np.einsum("...i,...i->...", d, d))
    return np.concatenate([d, w], axis=-1), dp, dr


def ik_cost(dp, dr, settings: IKSettings = _DEFAULT):
    """The cost an attempt must decrease: ``dp / pos_tol + dr / rot_tol``, shape of ``dp``."""
    return dp / settings.pos_tol + dr / settings.rot_tol


def _dls(J: NDArray, e: NDArray, lam: NDArray) -> NDArray:
    """``Jᵀ (J Jᵀ + λ I)⁻¹ e`` for a batch: J (m, 6, nq), e (m, 6), λ (m,) → (m, nq)."""
    Jt = J.transpose(0, 2, 1)
    A = J @ Jt  # (m, 6, 6)
    A[:, _DIAG, _DIAG] += lam[:, None]
    x = np.linalg.solve(A, e[:, :, None])  # (m, 6, 1)
    return (Jt @ x)[:, :, 0]


def dls_step(J: NDArray, e: NDArray, q: NDArray, q_min: NDArray, q_max: NDArray,
             full_turn: NDArray, settings: IKSettings = _DEFAULT) -> NDArray:
    """One damped-least-squares step of the IK core, for a batch.

    Parameters
    ----------
    J : ndarray of shape (m, 6, nq) or (6, nq)
        ``LOCAL_WORLD_ALIGNED`` grasp-frame Jacobians at ``q``.
    e : ndarray of shape (m, 6) or (6,)
        :func:`pose_error` at ``q``.
    q : ndarray of shape (m, nq) or (nq,)
    q_min, q_max : ndarray of shape (nq,)
    full_turn : ndarray of bool, shape (nq,)
        Joints turned back by 2π (not clamped) when they leave their range.
    settings : IKSettings

    Returns
    -------
    ndarray of shape (m, nq) or (nq,)
        The next configurations, inside the limits.
    """
    s = settings
    if q.ndim == 1:
        return _dls_step_one(J, e, q, q_min, q_max, full_turn, s)
    lam = s.damping + s.err_damping * np.einsum("ij,ij->i", e, e)
    dq = _dls(J, e, lam)
    qn = q + dq
    frozen = ((qn < q_min) & (q <= q_min)) | ((qn > q_max) & (q >= q_max))
    frozen &= ~full_turn
    rows = np.flatnonzero(frozen.any(axis=1))
    if rows.size:  # joints at a limit pushed further out: frozen, the step re-solved
        Jr = J[rows] * (~frozen[rows])[:, None, :]
        dq[rows] = _dls(Jr, e[rows], lam[rows])
    big = np.abs(dq).max(axis=1)
    dq *= np.where(big > s.max_step, s.max_step / np.maximum(big, 1e-300), 1.0)[:, None]
    q = q + dq
    if full_turn.any():
        q = np.where(full_turn & (q > q_max), q - _TWO_PI, q)
        q = np.where(full_turn & (q < q_min), q + _TWO_PI, q)
    return np.minimum(np.maximum(q, q_min), q_max)


def _dls_step_one(J, e, q, q_min, q_max, full_turn, s: IKSettings):
    """:func:`dls_step` for one configuration (the same operations, less call overhead)."""
    lam = s.damping + s.err_damping * e.dot(e)
    A = np.dot(J, J.T)  # (6, 6); np.dot has less overhead than @ on small arrays
    A.flat[::7] += lam
    dq = np.dot(J.T, dposv(A, e)[1])  # (nq,)
    qn = q + dq
    lo = qn < q_min
    hi = qn > q_max
    if _any(lo | hi):  # (ufunc reductions: no Python-level wrapper per call)
        frozen = ((lo & (q <= q_min)) | (hi & (q >= q_max))) & ~full_turn
        if _any(frozen):
            J = J.copy()
            J[:, frozen] = 0.0
            A = np.dot(J, J.T)
            A.flat[::7] += lam
            dq = np.dot(J.T, dposv(A, e)[1])
    big = _max(np.abs(dq))
    if big > s.max_step:
        dq *= s.max_step / big
    q = q + dq
    if _any(full_turn):
        q[full_turn & (q > q_max)] -= _TWO_PI
        q[full_turn & (q < q_min)] += _TWO_PI
    return np.minimum(np.maximum(q, q_min), q_max)


class LaneStep(NamedTuple):
    """The outcome of :func:`ik_step` for a batch of lanes.

    Shapes for ``m`` lanes; scalars and (nq,) for one lane.
    """

    converged: Any
    """Shape (m,), bool: within ``pos_tol`` / ``rot_tol`` at the evaluated ``q``."""
    done: Any
    """Shape (m,), bool: the attempt ends here (converged, stalled or out of iterations)."""
    q: Any
    """Shape (k, nq): the next configurations of the k lanes that go on (``~done``), in lane
    order (one lane: (nq,), the evaluated ``q`` when ``done``)."""
    position_error: Any
    """Shape (m,) [m] at the evaluated ``q``."""
    orientation_error: Any
    """Shape (m,) [rad] at the evaluated ``q``."""
    cost: Any
    """Shape (m,): :func:`ik_cost` at the evaluated ``q``."""
    prev: Any
    """Shape (m,): the last decreasing cost (a step must go below ``STALL_FACTOR`` × it)."""
    stall: Any
    """Shape (m,), int: steps without that decrease so far (carry it)."""
    error: Any = None
    """Shape (m, 6): the pose errors at the evaluated ``q``, when the step was deferred
    (``ik_step(..., defer=True)``: ``q`` is then None, and :func:`dls_step` on the lanes
    that go on gives their next configurations)."""


def ik_step(R: NDArray, p: NDArray, J: Any, q: NDArray, R_target: NDArray,
            p_target: NDArray, prev: Any, stall: Any, it: Any, q_min: NDArray,
            q_max: NDArray, full_turn: NDArray, settings: IKSettings = _DEFAULT, *,
            defer: bool = False) -> LaneStep:
    """One iteration of the IK core for a batch of independent lanes: THE step of every IK.

    The error and cost at ``q`` (:func:`pose_error`, :func:`ik_cost`), the end test of an
    attempt (converged; ``patience`` steps without going below :data:`STALL_FACTOR` of the
    last decreasing cost; iteration ``max_iter − 1``) and, for the lanes that go on, the
    damped-least-squares step (:func:`dls_step`). :func:`solve_ik` (one lane, Pinocchio's
    kinematics), :func:`solve_ik_batch`, :func:`solve_approach_batch`,
    :func:`solve_approach_path` and the reachability scheduler (lanes on the batched chain)
    all call it.

    Parameters
    ----------
    R : ndarray of shape (m, 3, 3) or (3, 3)
        Grasp-frame rotations at ``q`` (model base frame).
    p : ndarray of shape (m, 3) or (3,)
        Grasp-frame positions at ``q`` [m].
    J : ndarray of shape (m, 6, nq) or (6, nq), or None
        ``LOCAL_WORLD_ALIGNED`` Jacobians at ``q`` (None only when every lane is at its last
        iteration).
    q : ndarray of shape (m, nq) or (nq,)
    R_target, p_target : ndarray of shape (m, 3, 3) / (m, 3), or (3, 3) / (3,)
        The lanes' targets.
    prev, stall : ndarray of shape (m,), or scalars
        The carried stall state (``inf`` and ``0`` at an attempt's start).
    it : ndarray of int, shape (m,), or int
        Steps taken in the lane's current attempt.
    q_min, q_max : ndarray of shape (nq,)
    full_turn : ndarray of bool, shape (nq,)
    settings : IKSettings
    defer : bool
        A batch whose caller may end more lanes before stepping (the reachability scheduler:
        a query answered by another lane): return the errors instead of the step, which the
        caller takes with :func:`dls_step` for the lanes that go on.

    Returns
    -------
    LaneStep
    """
    s = settings
    e, dp, dr = pose_error(R, p, R_target, p_target)
    cost = ik_cost(dp, dr, s)
    conv = (dp <= s.pos_tol) & (dr <= s.rot_tol)
    worse = cost > STALL_FACTOR * prev
    stall = (stall + 1) * worse
    if q.ndim == 1:  # one lane (Python scalars: less call overhead)
        prev = prev if worse else cost
        done = bool(conv or stall >= s.patience or it >= s.max_iter - 1)
        if done:
            return LaneStep(bool(conv), True, q, dp, dr, cost, prev, stall)
        q_next = _dls_step_one(J, e, q, q_min, q_max, full_turn, s)
        return LaneStep(False, False, q_next, dp, dr, cost, prev, stall)
    prev = np.where(worse, prev, cost)
    done = conv | (stall >= s.patience) | (np.asarray(it) >= s.max_iter - 1)
    if defer:
        return LaneStep(conv, done, None, dp, dr, cost, prev, stall, e)
    go = ~done
    if not go.any():
        return LaneStep(conv, done, q[:0], dp, dr, cost, prev, stall)
    assert J is not None  # lanes go on: their Jacobians are needed
    if go.all():  # (no copies of the batch)
        q_next = dls_step(J, e, q, q_min, q_max, full_turn, s)
    else:
        q_next = dls_step(J[go], e[go], q[go], q_min, q_max, full_turn, s)
    return LaneStep(conv, done, q_next, dp, dr, cost, prev, stall)


def nearest_turn(q: NDArray, q_ref: NDArray, q_min: NDArray, q_max: NDArray,
                 full_turn: NDArray) -> NDArray:
    """Shift full-turn joints by whole turns to the equivalent nearest ``q_ref``, in the limits.

    Parameters
    ----------
    q, q_ref : ndarray of shape (..., nq)
        Configurations inside the limits, and the references (seeds).
    q_min, q_max : ndarray of shape (nq,)
    full_turn : ndarray of bool, shape (nq,)
        Revolute joints with a range >= 2π (the others are returned unchanged).

    Returns
    -------
    ndarray of shape (..., nq)
        The same poses; ``|q − q_ref| <= π`` on every full-turn joint whose equivalent that near
        is inside the limits.
    """
    q = np.asarray(q, float)
    if not full_turn.any():
        return q
    qs = q + _TWO_PI * whole_turns(q - np.asarray(q_ref, float))  # the one tie rule
    qs = np.where(qs > q_max + 1e-12, qs - _TWO_PI, qs)
    qs = np.where(qs < q_min - 1e-12, qs + _TWO_PI, qs)
    qs = np.minimum(np.maximum(qs, q_min), q_max)
    return np.where(full_turn, qs, q)


def pregrasp_pose(pose, pregrasp_offset: float = PREGRASP_OFFSET):
    """The grasp pose backed off by ``pregrasp_offset`` [m] along its own −z (against the
    approach).

    Parameters
    ----------
    pose : array_like of shape (..., 7) or pinocchio.SE3
        ``[x y z qw qx qy qz]`` grasp poses (or one ``SE3``).
    pregrasp_offset : float
        [m], >= 0.

    Returns
    -------
    ndarray of shape (..., 7), or pinocchio.SE3 for an SE3
    """
    if not (np.isfinite(pregrasp_offset) and pregrasp_offset >= 0):
        raise InputError(f"pregrasp pregrasp_offset must be >= 0 metres, got {pregrasp_offset!r}")
    if isinstance(pose, pin.SE3):
        return pose * pin.SE3(np.eye(3), np.array([0.0, 0.0, -float(pregrasp_offset)]))
    p = np.asarray(pose, float)
    z = quat.rotate(p[..., 3:], np.broadcast_to([0.0, 0.0, 1.0], p.shape[:-1] + (3,)))
    return np.concatenate([p[..., :3] - pregrasp_offset * z, p[..., 3:]], axis=-1)


def approach_waypoints(pregrasp_offset: float = PREGRASP_OFFSET,
                       max_travel: float = APPROACH_STEP) -> int:
    """Intermediate waypoints that keep the straight approach's steps <= ``max_travel`` [m]."""
    if not max_travel > 0:
        raise InputError(f"max_travel must be > 0 m, got {max_travel!r}")
    return max(int(math.ceil(pregrasp_offset / max_travel - 1e-9)) - 1, 0)


def check_target(target_pose: ArrayLike, *, what: str = "target") -> NDArray[np.float64]:
    """Validate a pose ``[x y z qw qx qy qz]`` (7,): finite, unit quaternion (1e-3).

    Returns
    -------
    ndarray of shape (7,), with the quaternion renormalised.
    """
    p = np.asarray(target_pose, dtype=float)
    if p.shape != (7,):
        raise InputError(f"{what}: expected a pose of 7 numbers [x y z qw qx qy qz], got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise InputError(f"{what}: NaN or inf in {p.tolist()}")
    return np.concatenate([p[:3], check_unit(p[3:], what=what)])


def _check_targets(targets: ArrayLike, what: str = "targets") -> NDArray:
    t = np.asarray(targets, float)
    if t.ndim != 2 or t.shape[1] != 7:
        raise InputError(f"{what}: expected poses of shape (n, 7) [x y z qw qx qy qz], "
                         f"got {t.shape}")
    if not np.all(np.isfinite(t)):
        raise InputError(f"{what}: NaN or inf")
    n = np.linalg.norm(t[:, 3:], axis=1)
    bad = np.flatnonzero(np.abs(n - 1.0) > quat.UNIT_TOLERANCE)
    if bad.size:
        raise InputError(f"{what}[{bad[0]}]: quaternion norm {n[bad[0]]:.6g} is not 1")
    return np.concatenate([t[:, :3], t[:, 3:] / n[:, None]], axis=1)


_FULL_TURN: dict[str, NDArray] = {}


def _full_turn(robot: Robot) -> NDArray:
    """The robot's full-turn joints, bool (nq,) (cached per robot file)."""
    key = str(robot.source)
    ft = _FULL_TURN.get(key)
    if ft is None:
        m = robot.model
        rev = np.zeros(robot.nq, bool)
        for j in range(1, m.njoints):
            jm = m.joints[j]
            if jm.nq == 1 and jm.shortname().replace("JointModel", "").startswith("R"):
                rev[jm.idx_q] = True
        ft = full_turn_joints(robot.q_min, robot.q_max, rev)
        ft.setflags(write=False)
        _FULL_TURN[key] = ft
    return ft


def _settings(settings: IKSettings | None, **overrides) -> IKSettings:
    s = _DEFAULT if settings is None else settings
    given = {k: v for k, v in overrides.items() if v is not None}
    return replace(s, **given) if given else s


# ============================================================================================
# Scalar IK (Pinocchio's kinematics)
# ============================================================================================
class IKResult(NamedTuple):
    """The outcome of :func:`solve_ik`."""

    success: bool
    """Whether ``q`` reaches the target within ``pos_tol`` and ``rot_tol``."""
    q: NDArray[np.float64]
    """Shape (nq,): the solution, or the best configuration found on failure (inside the limits)."""
    position_error: float
    """[m] distance between the grasp-frame origin at ``q`` and the target's."""
    orientation_error: float
    """[rad] rotation angle between the grasp frame at ``q`` and the target."""
    iterations: int
    """Damped least-squares steps taken, over every attempt."""
    restarts: int
    """Attempts started from a random configuration (0: the first seed succeeded)."""
    time: float
    """[s] wall-clock time spent."""
    reason: str
    """``"converged"`` or why no solution was found."""

    def to_dict(self) -> dict:
        """A JSON-safe dict (lists, floats, no NaN)."""
        return {
            "success": bool(self.success),
            "q": [float(x) for x in self.q],
            "position_error": float(self.position_error),
            "orientation_error": float(self.orientation_error),
            "orientation_error_deg": float(np.rad2deg(self.orientation_error)),
            "iterations": int(self.iterations),
            "restarts": int(self.restarts),
            "time": float(self.time),
            "reason": self.reason,
        }


def _library_seeds(robot: Robot, T: pin.SE3):
    """The seed library and the indices (1, k) of its :data:`_LIBRARY_RESTARTS`
    configurations nearest ``T`` (base frame); False when the robot has no batched chain
    (then the restarts after home are all random).
    """
    try:
        lib = seed_library(robot)
    except RobotConfigError:
        return False
    idx, _ = lib.nearest(T.rotation[None], T.translation[None], _LIBRARY_RESTARTS)
    return lib, idx


def solve_ik(
    robot: Robot,
    target_pose: ArrayLike,
    *,
    q0: ArrayLike | None = None,
    rng: np.random.Generator | None = None,
    time_budget: float = 0.01,
    max_restarts: int = 200,
    settings: IKSettings | None = None,
    max_iter: int | None = None,
    pos_tol: float | None = None,
    rot_tol: float | None = None,
    damping: float | None = None,
    max_step: float | None = None,
) -> IKResult:
    """A configuration inside the joint limits whose grasp frame reaches ``target_pose``.

    Runs the IK core (module docstring, :func:`ik_step`) on Pinocchio's kinematics from the
    seeds of :func:`attempt_seeds` — ``q0`` (when given), the home configuration, the seed
    library's 4 configurations nearest the target (:func:`seed_library`) — then from uniformly
    random configurations, until success, the time budget or the restart limit.

    Parameters
    ----------
    robot : Robot
    target_pose : array_like of shape (7,)
        ``[x y z qw qx qy qz]`` of the grasp frame in the world (the robot's :attr:`~Robot.base`
        applies).
    q0 : array_like of shape (nq,), optional
        The seed (clipped into the limits); the home configuration by default. Full-turn joints
        of the solution are the equivalents nearest it (:func:`nearest_turn`).
    rng : numpy.random.Generator, optional
        Source of the restart seeds; ``np.random.default_rng(0)`` when omitted.
    time_budget : float
        [s] wall-clock limit over every attempt; the solver stops at the first iteration past it.
    max_restarts : int
        Random restarts after the first attempt. Results are deterministic for a given ``rng``
        when this, not the time budget, is what ends the search.
    settings : IKSettings, optional
        The core's constants (``IKSettings()`` by default).
    max_iter, pos_tol, rot_tol, damping, max_step : optional
        Override the fields of ``settings`` of the same names (iterations per attempt,
        [m], [rad], λ₀, [rad]).

    Returns
    -------
    IKResult
    """
    t_start = time.perf_counter()
    s = _settings(settings, max_iter=max_iter, pos_tol=pos_tol, rot_tol=rot_tol,
                  damping=damping, max_step=max_step)
    target = check_target(target_pose)
    rng = np.random.default_rng(0) if rng is None else rng
    given = q0 is not None
    q_seed = robot.clip(robot.q_home if q0 is None else robot.check_q(q0, what="q0"))
    T = robot.world_to_base(pose_to_se3(target))  # target in the model's base frame
    ft = _full_turn(robot)
    deadline = t_start + time_budget
    best = (np.inf, q_seed, np.inf, np.inf)  # (cost, q, dp, dr)
    iterations = restarts = 0
    q = q_seed
    lib_seeds = None  # the seed library's configurations nearest the target (first restarts)
    while True:
        ok, att, n = _descend(robot, T.rotation, T.translation, q, deadline, s, ft)
        iterations += n
        if att[0] < best[0]:
            best = att
        if ok:
            _, q, dp, dr = att
            q = nearest_turn(q, q_seed, robot.q_min, robot.q_max, ft)
            return IKResult(True, q, dp, dr, iterations, restarts,
                            time.perf_counter() - t_start, "converged")
        if time.perf_counter() > deadline:
            reason = f"time budget {time_budget * 1e3:.3g} ms spent"
            break
        if restarts >= max_restarts:
            reason = f"{max_restarts} random restarts spent"
            break
        restarts += 1
        if given and restarts == 1:  # attempt_seeds' order: the seed, home, the library
            q = robot.clip(robot.q_home)
        elif restarts <= given + _LIBRARY_RESTARTS and lib_seeds is not False:
            if lib_seeds is None:
                lib_seeds = _library_seeds(robot, T)
            if lib_seeds is False:
                q = robot.random_configuration(rng)
            else:
                lib, idx = lib_seeds
                q = lib.q[idx[0, restarts - 1 - given]]  # attempt_seeds' rank, one lane
        else:
            q = robot.random_configuration(rng)
    _, q, dp, dr = best
    q = nearest_turn(q, q_seed, robot.q_min, robot.q_max, ft)
    return IKResult(
        False, q, dp, dr, iterations, restarts, time.perf_counter() - t_start,
        f"no configuration within {s.pos_tol * 1e3:.3g} mm / {np.rad2deg(s.rot_tol):.3g} deg "
        f"of the target inside the joint limits ({reason}; best {dp * 1e3:.1f} mm, "
        f"{np.rad2deg(dr):.1f} deg)",
    )


def _descend(robot, R_T, p_T, q, deadline, s: IKSettings, full_turn):
    """One attempt of the core (:func:`ik_step`, one lane) from ``q`` (nq,) towards
    ``(R_T, p_T)`` (model base frame) on Pinocchio's kinematics.

    Returns ``(success, (cost, q, dp, dr), steps)`` with the attempt's best configuration.
    """
    model, data, fid = robot.model, robot.data, robot.grasp_frame_id
    q_min, q_max = robot.q_min, robot.q_max
    lwa = pin.LOCAL_WORLD_ALIGNED
    best: tuple[Any, NDArray, Any, Any] = (np.inf, q, np.inf, np.inf)
    prev: Any = np.inf
    stall: Any = 0
    for it in range(s.max_iter):
        pin.computeJointJacobians(model, data, q)  # FK + joint Jacobians
        M = pin.updateFramePlacement(model, data, fid)
        J = pin.getFrameJacobian(model, data, fid, lwa).reshape(6, -1)  # (6,) for one joint
        st = ik_step(M.rotation, M.translation, J, q, R_T, p_T, prev, stall, it, q_min, q_max,
                     full_turn, s)
        if st.converged:
            return True, (st.cost, q, st.position_error, st.orientation_error), it
        if st.cost < best[0]:
            best = (st.cost, q, st.position_error, st.orientation_error)
        if st.done:
            return False, best, it
        q, prev, stall = st.q, st.prev, st.stall
        if time.perf_counter() > deadline:
            return False, best, it + 1
    return False, best, s.max_iter  # not reached: ik_step ends the attempt at max_iter - 1


# ============================================================================================
# Batched IK (the batched chain)
# ============================================================================================
class SeedLibrary:
    """A fixed library of configurations and their grasp-frame poses, for IK seeds.

    The home configuration and ``size − 1`` uniform configurations from a fixed seed; a target
    is seeded from the configurations whose grasp frame is nearest it in
    ``|Δp|² + w² (3 − tr(R_aᵀ R_b))`` (w = 0.25 m/rad).

    Parameters
    ----------
    robot : Robot
    size : int
    """

    def __init__(self, robot: Robot, size: int = _LIBRARY_SIZE):
        chain = chain_of(robot)
        rng = np.random.default_rng(_LIBRARY_SEED)
        lib = np.vstack([robot.q_home, robot.random_configuration(rng, size - 1)])
        R, p = chain.fk(lib)
        self.q = lib  #: (size, nq)
        self._feat = np.hstack([p, _ROT_WEIGHT * R.reshape(-1, 9)])  # (L, 12)
        self._norm = np.einsum("ij,ij->i", p, p) + 3 * _ROT_WEIGHT ** 2

    def nearest(self, R: NDArray, p: NDArray, k: int) -> tuple[NDArray, NDArray]:
        """The ``k`` library configurations nearest each pose (base frame), nearest first.

        Parameters
        ----------
        R : ndarray of shape (n, 3, 3)
        p : ndarray of shape (n, 3)
        k : int

        Returns
        -------
        index : ndarray of int, shape (n, k)
        d2 : ndarray of shape (n, k)
            Squared distances [m²].
        """
        feat = np.hstack([p, _ROT_WEIGHT * R.reshape(-1, 9)])
        norm = np.einsum("ij,ij->i", p, p) + 3 * _ROT_WEIGHT ** 2
        d2 = norm[:, None] + self._norm[None, :] - 2.0 * feat @ self._feat.T  # (n, L)
        k = max(min(k, d2.shape[1]), 1)
        part = np.argpartition(d2, k - 1, axis=1)[:, :k]
        dk = np.take_along_axis(d2, part, axis=1)
        order = np.argsort(dk, axis=1, kind="stable")
        return np.take_along_axis(part, order, axis=1), np.take_along_axis(dk, order, axis=1)


_LIBRARIES: dict[str, SeedLibrary] = {}


def seed_library(robot: Robot) -> SeedLibrary:
    """The robot's :class:`SeedLibrary`, built once per robot file and process."""
    key = str(robot.source)
    lib = _LIBRARIES.get(key)
    if lib is None:
        lib = SeedLibrary(robot)
        _LIBRARIES[key] = lib
    return lib


class BatchIKResult(NamedTuple):
    """The outcome of :func:`solve_ik_batch` (one row per target)."""

    success: NDArray
    """Shape (n,), bool: within ``pos_tol`` / ``rot_tol`` inside the limits."""
    q: NDArray
    """Shape (n, nq): the solutions, or the best configurations found (inside the limits)."""
    position_error: NDArray
    """Shape (n,) [m]."""
    orientation_error: NDArray
    """Shape (n,) [rad]."""
    iterations: NDArray
    """Shape (n,): damped least-squares steps over every attempt."""


class ApproachIK(NamedTuple):
    """The outcome of :func:`solve_approach_batch` (one row per grasp pose)."""

    success: NDArray
    """Shape (n,), bool: pre-grasp, approach waypoints and grasp solved on one IK branch."""
    q_pregrasp: NDArray
    """Shape (n, nq): the pre-grasp solutions (NaN rows where ``success`` is False)."""
    q_goal: NDArray
    """Shape (n, nq): the grasp solutions (NaN rows where ``success`` is False)."""
    q_path: NDArray | None
    """Shape (n, waypoints, nq): the approach waypoints' solutions, pre-grasp → grasp order
    (NaN rows where ``success`` is False); None when ``waypoints`` is 0."""
    reason: NDArray
    """Shape (n,), str: ``"ok"`` or why the candidate failed."""

    @property
    def q_grasp(self) -> NDArray:
        """Deprecated name of :attr:`q_goal` (0.1)."""
        warnings.warn("ApproachIK.q_grasp is now ApproachIK.q_goal", DeprecationWarning,
                      stacklevel=2)
        return self.q_goal


def _descend_batch(chain, R_T, p_T, q, s: IKSettings):
    """One attempt of the core (:func:`ik_step`) for every row: q (n, nq) towards
    (R_T (n, 3, 3), p_T (n, 3)).

    Returns ``(success (n,), q (n, nq), dp (n,), dr (n,), steps (n,))``: the converged
    configuration, else the attempt's best.
    """
    n = len(q)
    qa = np.array(q, float)  # the open rows' configurations (compacted as rows end)
    best_q = qa.copy()
    best_c = np.full(n, np.inf)
    best_dp = np.full(n, np.inf)
    best_dr = np.full(n, np.inf)
    ok = np.zeros(n, bool)
    steps = np.zeros(n, int)
    prev = np.full(n, np.inf)
    stall = np.zeros(n, int)
    act = np.arange(n)
    qmin, qmax, ft = chain.q_min, chain.q_max, chain.full_turn
    for it in range(s.max_iter):
        if it == s.max_iter - 1:  # the last evaluation: no step, no Jacobian
            (R, p), J = chain.fk(qa), None
        else:
            R, p, J = chain.fk(qa, jacobian=True)
        st = ik_step(R, p, J, qa, R_T, p_T, prev, stall, it, qmin, qmax, ft, s)
        conv = st.converged
        better = conv | (st.cost < best_c[act])
        b = act[better]
        best_c[b], best_q[b] = st.cost[better], qa[better]
        best_dp[b], best_dr[b] = st.position_error[better], st.orientation_error[better]
        ok[act[conv]] = True
        keep = ~st.done
        n_keep = int(np.count_nonzero(keep))
        if n_keep == 0:
            break
        qa, prev, stall = st.q, st.prev, st.stall
        if n_keep < len(keep):  # rows ended: compact the open ones
            act, R_T, p_T = act[keep], R_T[keep], p_T[keep]
            prev, stall = prev[keep], stall[keep]
        steps[act] += 1
    return ok, best_q, best_dp, best_dr, steps


def _seeds_for(robot: Robot, seeds, n: int) -> tuple[NDArray, bool]:
    """Seeds (n, nq) clipped into the limits, and whether they were given."""
    if seeds is None:
        return np.broadcast_to(robot.q_home, (n, robot.nq)).copy(), False
    q = np.asarray(seeds, float)
    if q.ndim == 1:
        q = np.broadcast_to(robot.check_q(q, what="seeds"), (n, robot.nq))
    if q.shape != (n, robot.nq):
        raise InputError(f"seeds: expected shape ({robot.nq},) or ({n}, {robot.nq}), "
                         f"got {q.shape}")
    if not np.all(np.isfinite(q)):
        raise InputError("seeds: NaN or inf")
    return robot.clip(q), True


def attempt_seeds(a: ArrayLike, first: NDArray, has_first: ArrayLike, home: NDArray,
                  library: NDArray, near: NDArray, library_start: ArrayLike = 0) -> NDArray:
    """The seed of attempt ``a`` of each lane: THE seed order of every batched IK.

    The lane's first seed (when it has one), the home configuration, then the seed library's
    configurations nearest the target, from rank ``library_start`` on (a lane whose first seed
    is the nearest library configuration starts the library at rank 1).

    Parameters
    ----------
    a : array_like of int, shape (m,)
        The attempt of each lane (0 first).
    first : ndarray of shape (m, nq)
        First seeds (rows where ``has_first`` is False are not read).
    has_first : array_like of bool, shape (m,)
    home : ndarray of shape (nq,)
    library : ndarray of shape (L, nq)
        The :class:`SeedLibrary` configurations.
    near : ndarray of int, shape (m, k)
        Each lane's library configurations, nearest first (:meth:`SeedLibrary.nearest`).
    library_start : array_like of int, shape (m,)

    Returns
    -------
    ndarray of shape (m, nq)
    """
    a = np.asarray(a, int)
    hf = np.broadcast_to(np.asarray(has_first, bool), a.shape)
    rank = np.clip(a - 1 - hf + np.asarray(library_start, int), 0, near.shape[1] - 1)
    q = library[near[np.arange(len(a)), rank]]
    is_first = hf & (a == 0)
    q[is_first] = first[is_first]
    q[a == hf.astype(int)] = home  # attempt 0 without a first seed, else attempt 1
    return q


def _seeds_of(robot, lib: SeedLibrary | None, near: NDArray | None, seeds: NDArray,
              given: bool, a: int, rows: NDArray) -> NDArray:
    """Seeds (m, nq) of attempt ``a`` for ``rows`` (:func:`attempt_seeds`)."""
    m = len(rows)
    if a <= int(given):  # the first seed or home: no library needed
        return seeds[rows].copy() if (given and a == 0) else np.tile(robot.q_home, (m, 1))
    assert lib is not None and near is not None  # built before the first library attempt
    return attempt_seeds(np.full(m, a), seeds[rows], given, robot.q_home, lib.q, near[rows])


class _SeedRounds:
    """The seeds of a batch's attempt rounds (:func:`attempt_seeds`' order): the library's
    nearest configurations are looked up once, for the rows still open when it is first
    needed.

    ``R_T`` (n, 3, 3), ``p_T`` (n, 3): the targets in the base frame; ``seeds`` (n, nq).
    """

    def __init__(self, robot, R_T: NDArray, p_T: NDArray, seeds: NDArray, given: bool,
                 attempts: int):
        self.robot, self.R_T, self.p_T, self.seeds = robot, R_T, p_T, seeds
        self.given, self.attempts = given, attempts
        self.lib: SeedLibrary | None = None
        self.near: NDArray | None = None

    def __call__(self, a: int, rows: NDArray) -> NDArray:
        """The seeds (len(rows), nq) of attempt ``a`` for ``rows``."""
        if a >= (2 if self.given else 1) and self.near is None:
            self.lib = seed_library(self.robot)
            self.near = np.zeros((len(self.seeds), self.attempts), int)
            self.near[rows], _ = self.lib.nearest(self.R_T[rows], self.p_T[rows], self.attempts)
        return _seeds_of(self.robot, self.lib, self.near, self.seeds, self.given, a, rows)


def poses_in_base(robot: Robot, poses_w: NDArray) -> tuple[NDArray, NDArray]:
    """World poses (n, 7) as model-base-frame rotations (n, 3, 3) and positions (n, 3).

    The one conversion of every batched IK's targets (the robot's :attr:`~Robot.base`).
    """
    pb = quat.compose_poses(quat.invert_pose(robot.base), poses_w)
    return quat.to_matrix(pb[:, 3:]), pb[:, :3]


def waypoint_fractions(waypoints: int) -> NDArray:
    """The straight approach's waypoints as fractions of the way pre-grasp → grasp, (W,)."""
    return np.arange(1, int(waypoints) + 1) / (int(waypoints) + 1)


def same_branch(q: NDArray, q_ref: NDArray, settings: IKSettings = _DEFAULT) -> NDArray:
    """Whether no joint moves more than ``max_joint_step`` from ``q_ref`` to ``q`` (one IK
    branch): the one test of the approach rule, q and q_ref (..., nq) → bool (...).
    """
    return np.abs(np.asarray(q) - np.asarray(q_ref)).max(axis=-1) <= settings.max_joint_step


def _check_attempts(attempts) -> int:
    if int(attempts) != attempts or attempts < 1:
        raise InputError(f"attempts must be an integer >= 1, got {attempts!r}")
    return int(attempts)


def solve_ik_batch(
    robot: Robot,
    targets: ArrayLike,
    *,
    q0: ArrayLike | None = None,
    settings: IKSettings | None = None,
    attempts: int = 6,
    seeds: ArrayLike | None = None,
) -> BatchIKResult:
    """IK for many targets at once: the core of :func:`solve_ik` on the batched chain.

    Deterministic: each target is tried from up to ``attempts`` seeds in turn — its seed, the
    home configuration, then the configurations of the robot's :class:`SeedLibrary` nearest the
    target (without ``q0``: home, then the library) — and no random restarts.

    Parameters
    ----------
    robot : Robot
    targets : array_like of shape (n, 7)
        Grasp-frame poses ``[x y z qw qx qy qz]`` in the world (the robot's base applies).
    q0 : array_like of shape (n, nq) or (nq,), optional
        The seed configurations (clipped into the limits); full-turn joints of each solution
        are the equivalents nearest its seed (home when omitted).
    settings : IKSettings, optional
    attempts : int
        Seeds per target.

    Returns
    -------
    BatchIKResult
    """
    s = _DEFAULT if settings is None else settings
    attempts = _check_attempts(attempts)
    poses = _check_targets(targets)
    n = len(poses)
    chain = chain_of(robot)
    q0 = renamed("solve_ik_batch", "seeds", seeds, "q0", q0)
    seeds_q, given = _seeds_for(robot, q0, n)
    R_T, p_T = poses_in_base(robot, poses)
    ok = np.zeros(n, bool)
    q = seeds_q.copy()
    dp = np.full(n, np.inf)
    dr = np.full(n, np.inf)
    best_c = np.full(n, np.inf)
    iters = np.zeros(n, int)
    seeds_for = _SeedRounds(robot, R_T, p_T, seeds_q, given, attempts)
    rows = np.arange(n)
    for a in range(attempts):
        if rows.size == 0:
            break
        q0 = seeds_for(a, rows)
        o, qa, dpa, dra, st = _descend_batch(chain, R_T[rows], p_T[rows], q0, s)
        iters[rows] += st
        c = np.where(o, -1.0, ik_cost(dpa, dra, s))
        better = c < best_c[rows]
        b = rows[better]
        q[b], dp[b], dr[b], best_c[b] = qa[better], dpa[better], dra[better], c[better]
        ok[rows[o]] = True
        rows = rows[~o]
    q = nearest_turn(q, seeds_q, chain.q_min, chain.q_max, chain.full_turn)
    return BatchIKResult(ok, q, dp, dr, iters)


def solve_approach_batch(
    robot: Robot,
    grasp_poses: ArrayLike,
    *,
    pregrasp_offset: float | None = None,
    q0: ArrayLike | None = None,
    waypoints: int = 0,
    settings: IKSettings | None = None,
    attempts: int = 6,
    q_seed: ArrayLike | None = None,
    offset: float | None = None,
) -> ApproachIK:
    """THE approach rule: pre-grasp, grasp and straight-approach IK of many grasp candidates.

    For each grasp pose: the pre-grasp pose (:func:`pregrasp_pose`, ``pregrasp_offset`` back
    along the
    approach) from up to ``attempts`` seeds in :func:`attempt_seeds`' order (``q0``, home,
    then the nearest :class:`SeedLibrary` configurations), and the grasp pose from each
    pre-grasp solution; an attempt succeeds when both are solved and no joint moves more than
    ``max_joint_step`` between them (one IK branch, :func:`same_branch`), otherwise the next
    seed is tried. Then the ``waypoints`` poses of the straight line between them by
    :func:`solve_approach_path` (seeded from the two ends; a failure there is final). The
    selector (:class:`~graspplan.selector.GraspSelector`, which solves the ends first and the
    approach only for the candidates whose ends are collision-free) and the reachability study
    apply this rule.

    Parameters
    ----------
    robot : Robot
    grasp_poses : array_like of shape (n, 7)
        Grasp-frame poses in the world.
    pregrasp_offset : float, optional
        [m] pre-grasp back-off (``settings.pregrasp_offset`` by default, 0.10 m).
    q0 : array_like of shape (nq,) or (n, nq), optional
        The first seeds of the pre-grasp IK (home by default); full-turn joints of the
        pre-grasp solution are the equivalents nearest it.
    waypoints : int
        Intermediate approach poses (0: none). ``approach_waypoints(pregrasp_offset)`` gives the
        number
        that keeps the hand travel between checks <= 5 mm.
    settings : IKSettings, optional
    attempts : int
        Pre-grasp seeds per candidate.

    Returns
    -------
    ApproachIK
    """
    s = _DEFAULT if settings is None else settings
    attempts = _check_attempts(attempts)
    pregrasp_offset = renamed("solve_approach_batch", "offset", offset, "pregrasp_offset",
                               pregrasp_offset)
    off = s.pregrasp_offset if pregrasp_offset is None else float(pregrasp_offset)
    if not (math.isfinite(off) and off >= 0):
        raise InputError(f"pregrasp_offset must be >= 0 m, got {pregrasp_offset!r}")
    if int(waypoints) != waypoints or waypoints < 0:
        raise InputError(f"waypoints must be an integer >= 0, got {waypoints!r}")
    W = int(waypoints)
    grasps = _check_targets(grasp_poses, "grasp_poses")
    n, nq = len(grasps), robot.nq
    chain = chain_of(robot)
    qmin, qmax, ft = chain.q_min, chain.q_max, chain.full_turn
    q0 = renamed("solve_approach_batch", "q_seed", q_seed, "q0", q0)
    seeds_q, given = _seeds_for(robot, q0, n)
    R_T, p_g = poses_in_base(robot, grasps)
    p_pre = p_g - off * R_T[:, :, 2]
    out_pre = np.full((n, nq), np.nan)
    out_g = np.full((n, nq), np.nan)
    ok = np.zeros(n, bool)
    stage = np.zeros(n, int)  # the furthest stage reached (for the reason)
    reasons = np.array(["no IK solution for the pre-grasp pose"] * n, dtype=object)
    inside = chain.within_reach(R_T, p_pre, p_g)  # never solvable outside
    reasons[~inside] = "outside the robot's reach"
    rows = np.flatnonzero(inside)
    seeds_for = _SeedRounds(robot, R_T, p_pre, seeds_q, given, attempts)
    for a in range(attempts):
        if rows.size == 0:
            break
        q0 = seeds_for(a, rows)
        o, q_pre, _, _, _ = _descend_batch(chain, R_T[rows], p_pre[rows], q0, s)
        li = np.flatnonzero(o)
        r = rows[li]
        q_pre = nearest_turn(q_pre[li], seeds_q[r], qmin, qmax, ft)
        ok_g, q_g, _, _, _ = _descend_batch(chain, R_T[r], p_g[r], q_pre, s)
        q_g = nearest_turn(q_g, q_pre, qmin, qmax, ft)
        branch = same_branch(q_g, q_pre, s)
        won = ok_g & branch
        ok[r[won]] = True
        out_pre[r[won]], out_g[r[won]] = q_pre[won], q_g[won]
        st = np.where(ok_g, 2, 1)  # 1: the grasp pose unsolved, 2: off the branch
        further = ~won & (st >= stage[r])
        lr = r[further]
        stage[lr] = st[further]
        reasons[lr] = np.where(st[further] == 2, "the straight approach would change IK branch",
                               "no IK solution for the grasp pose on the pre-grasp's branch")
        rows = rows[~ok[rows]]
    out_path = None
    if W:
        out_path = np.full((n, W, nq), np.nan)
        w = np.flatnonzero(ok)
        path_ok, path = solve_approach_path(robot, grasps[w], out_pre[w], out_g[w],
                                            waypoints=W, pregrasp_offset=off, settings=s)
        out_path[w[path_ok]] = path[path_ok]
        bad = w[~path_ok]
        ok[bad] = False
        out_pre[bad] = out_g[bad] = np.nan
        reasons[bad] = "the straight approach leaves the IK branch"
    reasons[ok] = "ok"
    return ApproachIK(ok, out_pre, out_g, out_path, reasons.astype(str))


def solve_approach_path(
    robot: Robot,
    grasp_poses: ArrayLike,
    q_pregrasp: ArrayLike,
    q_goal: ArrayLike,
    *,
    waypoints: int,
    pregrasp_offset: float | None = None,
    settings: IKSettings | None = None,
    offset: float | None = None,
) -> tuple[NDArray, NDArray]:
    """The straight approach's waypoints between solved pre-grasp and grasp configurations.

    The approach part of :func:`solve_approach_batch`'s rule: the ``waypoints`` poses evenly
    spaced on the line from each pre-grasp pose to its grasp pose
    (:func:`waypoint_fractions`) are solved all at once, each seeded by the joint-space
    interpolation of the two end solutions at its fraction of the way (so the waypoints stay
    on the ends' IK branch; full-turn joints end nearest that seed); an approach succeeds when
    every waypoint is solved and no joint moves more than ``max_joint_step`` between
    consecutive configurations (pre-grasp, waypoints, grasp; :func:`same_branch`).

    Parameters
    ----------
    robot : Robot
    grasp_poses : array_like of shape (n, 7)
        Grasp-frame poses in the world.
    q_pregrasp, q_goal : array_like of shape (n, nq)
        Solutions of the pre-grasp and grasp poses.
    waypoints : int
        Intermediate poses (``approach_waypoints(pregrasp_offset)`` keeps the steps <= 5 mm).
    pregrasp_offset : float, optional
        [m] pre-grasp back-off (``settings.pregrasp_offset`` by default).
    settings : IKSettings, optional

    Returns
    -------
    success : ndarray of bool, shape (n,)
    q_path : ndarray of shape (n, waypoints, nq)
        Pre-grasp → grasp order (NaN rows where ``success`` is False).
    """
    s = _DEFAULT if settings is None else settings
    pregrasp_offset = renamed("solve_approach_path", "offset", offset, "pregrasp_offset",
                               pregrasp_offset)
    off = s.pregrasp_offset if pregrasp_offset is None else float(pregrasp_offset)
    W = int(waypoints)
    grasps = _check_targets(grasp_poses, "grasp_poses")
    n, nq = len(grasps), robot.nq
    q_a = np.asarray(q_pregrasp, float).reshape(n, nq)
    q_b = np.asarray(q_goal, float).reshape(n, nq)
    if W == 0 or n == 0:
        return np.ones(n, bool), np.zeros((n, W, nq))
    chain = chain_of(robot)
    R_T, p_g = poses_in_base(robot, grasps)
    p_pre = p_g - off * R_T[:, :, 2]
    fr = waypoint_fractions(W)  # (W,)
    p_w = (p_pre[:, None] + fr[None, :, None] * (p_g - p_pre)[:, None]).reshape(n * W, 3)
    R_w = np.repeat(R_T, W, axis=0)
    seeds = (q_a[:, None] + fr[None, :, None] * (q_b - q_a)[:, None]).reshape(n * W, nq)
    ok, q, _, _, _ = _descend_batch(chain, R_w, p_w, seeds, s)
    q = nearest_turn(q, seeds, chain.q_min, chain.q_max, chain.full_turn).reshape(n, W, nq)
    chainq = np.concatenate([q_a[:, None], q, q_b[:, None]], axis=1)  # (n, W + 2, nq)
    steps_ok = same_branch(chainq[:, 1:], chainq[:, :-1], s).all(axis=1)
    success = ok.reshape(n, W).all(axis=1) & steps_ok
    q[~success] = np.nan
    return success, q
