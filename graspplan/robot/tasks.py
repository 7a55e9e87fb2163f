"""Tasks of the QP controller: each one a weighted least-squares term over joint velocities.

A task (:class:`Task`, the protocol every task implements, as mink's and pink's ``Task``)
contributes ``½‖A q̇ − b‖²`` to the cost, i.e. the QP objective ``Objective(H, c)`` with
``H = AᵀA`` and ``c = −Aᵀb`` (pink's ``Task.compute_qp_objective``, mink's ``Objective``). The
controller hands each task its block of ``dim`` rows of one matrix ``[A | b]``; the task writes
its rows there (:meth:`Task.write_rows`) and the controller gets ``[H | −c]`` of the whole cost
from one product (:class:`~graspplan.robot.controller.QPController`).

Every method reads a ``pin.Data`` on which ``pin.computeJointJacobians(model, data, q)`` has
been run at the current configuration ``q`` (joint placements and joint Jacobians).

Conventions (all in the robot's **base** frame):

* :class:`FrameTask`, the grasp-frame pose. The error is ``e = log6(M⁻¹ T_ref)`` (6,), the
  grasp-frame twist ``[v; ω]`` that moves ``M`` onto ``T_ref`` in unit time, in grasp-frame
  axes. Its Jacobian ``J_e = Jlog6(T_ref⁻¹ M) J`` (J the grasp-frame Jacobian in the LOCAL
  frame) is defined by ``∂e/∂q = −J_e`` (for a fixed reference; pink's FrameTask uses the
  same). With the reference moving at the twist ``ν`` (base axes, the linear part the velocity
  of the reference frame's origin), ``de/dt = Jlog6(X) ν_T − J_e q̇`` with ``X = M⁻¹ T_ref``
  and ``ν_T`` the reference's body twist (``ν`` rotated into the reference frame's axes);
  since ``Jlog6(X) = Jlog6(X⁻¹) Ad_X``, the feed-forward is
  ``Jlog6(X⁻¹) Ad_X ν_T`` — the full adjoint of the error, not only its rotation. The task asks
  ``J_e q̇ = v* = K e + Jlog6(X) ν_T`` (``K`` the gain), weighted by ``W = diag(w_p I₃, w_o I₃)``.
* :class:`PostureTask`, the joints: ``q̇ = q̇_post + k_p (q_post − q)`` weighted by ``w``; on a
  continuous joint ``q_post − q`` is taken the short way round (in (−π, π]).

A task of your own subclasses :class:`Task`: set ``dim`` and write ``A`` (dim, nv) and ``b``
(dim,) in :meth:`Task.write_rows`::

    class JointCentering(Task):
        def __init__(self, q_mid, weight):
            self.dim, self.q_mid, self.s = len(q_mid), np.asarray(q_mid), weight ** 0.5

        def write_rows(self, model, data, q, A, b):
            A[:] = self.s * np.eye(self.dim)
            b[:] = self.s * (self.q_mid - q)
"""

from __future__ import annotations

import abc
from math import sqrt
from typing import NamedTuple

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from graspplan.robot.turns import wrap_difference

__all__ = ["Objective", "Task", "FrameTask", "PostureTask"]

_NO_OVERRIDE = (None, None, None, None)


class Objective(NamedTuple):
    """A quadratic cost ``½ xᵀ H x + cᵀ x`` over the joint velocities ``x`` (nv,)."""

    H: NDArray[np.float64]
    """Shape (nv, nv): symmetric positive semi-definite."""
    c: NDArray[np.float64]
    """Shape (nv,)."""

    def value(self, x: ArrayLike) -> float:
        """The cost at ``x`` of shape (nv,)."""
        x = np.asarray(x, dtype=float)
        return float(0.5 * x @ self.H @ x + self.c @ x)


class Task(abc.ABC):
    """The protocol of a controller task: ``dim`` rows ``[A | b]`` of the cost ``½‖A q̇ − b‖²``.

    Attributes
    ----------
    dim : int
        The task's rows (``A`` is (dim, nv)); fixed for the task's lifetime.
    """

    dim: int

    @abc.abstractmethod
    def write_rows(self, model: pin.Model, data: pin.Data, q: NDArray, A: NDArray,
                   b: NDArray) -> None:
        """Write the task's rows at ``q`` (nq,) in place: ``A`` (dim, nv) and ``b`` (dim,).

        ``A`` and ``b`` are views into the controller's matrix, the same ones every tick, so a
        task may leave rows that do not change as they are; ``data`` has
        ``computeJointJacobians`` at ``q``.
        """

    def compute_qp_objective(self, model: pin.Model, data: pin.Data,
                             q: ArrayLike) -> Objective:
        """``Objective(H = AᵀA, c = −Aᵀb)`` of the rows at ``q`` (nq,) (fresh arrays)."""
        A, b = np.zeros((self.dim, model.nv)), np.zeros(self.dim)
        self.write_rows(model, data, np.asarray(q, dtype=float), A, b)
        return Objective(A.T @ A, -(A.T @ b))


class FrameTask(Task):
    """Track a pose (and twist) of one frame, by default the robot's grasp frame.

    Parameters
    ----------
    frame_id : int
        The Pinocchio frame (``robot.grasp_frame_id``).
    position_weight, orientation_weight : float
        ``W``'s blocks [cost / (m/s)²], [cost / (rad/s)²].
    gain : float
        [1/s] the feedback ``K`` on the error.
    """

    dim = 6

    def __init__(self, frame_id: int, position_weight: float = 1.0,
                 orientation_weight: float = 1.0, gain: float = 50.0):
        self.frame_id = int(frame_id)
        self.gain = float(gain)
        self.sqrt_weight = np.sqrt([float(position_weight)] * 3 + [float(orientation_weight)] * 3)
        self._unit = bool(np.all(self.sqrt_weight == 1.0))
        self._sw_col = self.sqrt_weight[:, None]
        self.T_ref = pin.SE3.Identity()
        self.v_ref: NDArray[np.float64] | None = None
        # what the last compute_* call found (read by the controller for reporting)
        self.M = pin.SE3.Identity()
        self.error = np.zeros(6)

    def set_target(self, T_ref: pin.SE3, v_ref: ArrayLike | None = None) -> None:
        """Reference pose (base frame) and, optionally, its twist ``[v; ω]`` (base axes)."""
        self.T_ref = T_ref
        self.v_ref = None if v_ref is None else np.asarray(v_ref, dtype=float)

    def _terms(self, model: pin.Model, data: pin.Data):
        M = pin.updateFramePlacement(model, data, self.frame_id)
        X = M.actInv(self.T_ref)  # M⁻¹ T_ref
        e = pin.log6(X).vector  # (6,)
        Jl = pin.Jlog6(X.inverse())  # (6, 6)
        self.M, self.error = M, e
        return M, X, e, Jl

    def compute_error(self, model: pin.Model, data: pin.Data) -> NDArray[np.float64]:
        """The error ``e = log6(M⁻¹ T_ref)``, shape (6,)."""
        return self._terms(model, data)[2]

    def compute_jacobian(self, model: pin.Model, data: pin.Data) -> NDArray[np.float64]:
        """``J_e`` of shape (6, nv), with ``∂e/∂q = −J_e`` (see the module docstring)."""
        Jl = self._terms(model, data)[3]
        J = pin.getFrameJacobian(model, data, self.frame_id, pin.LOCAL).reshape(6, -1)  # (6, nv)
        return np.dot(Jl, J)

    def feedforward(self, X: pin.SE3, Jl: NDArray, T_ref: pin.SE3) -> NDArray[np.float64]:
        """``Jlog6(X⁻¹) Ad_X ν_T`` (6,): the rate of the error due to the moving reference."""
        v = self.v_ref
        assert v is not None  # called only with a feed-forward twist set
        # the body twist of the reference [Rᵀ v; Rᵀ ω], as the rows (vᵀ R; ωᵀ R)
        nu_T = np.dot(v.reshape(2, 3), T_ref.rotation).ravel()
        return np.dot(Jl, np.dot(X.action, nu_T))

    def write_rows(self, model: pin.Model, data: pin.Data, q: NDArray, A: NDArray,
                   b: NDArray) -> None:
        """Write ``A = √W J_e`` (6, nv) and ``b = √W v*`` (6,) in place (``q`` is not read:
        ``data`` holds the kinematics at ``q``).
        """
        fid = self.frame_id  # (the body of _terms, inlined: this is the controller's hot path)
        M = pin.updateFramePlacement(model, data, fid)
        X = M.actInv(self.T_ref)  # M⁻¹ T_ref
        e = pin.log6(X).vector  # (6,)
        Jl = pin.Jlog6(X.inverse())  # (6, 6)
        self.M, self.error = M, e
        J = pin.getFrameJacobian(model, data, fid, pin.LOCAL).reshape(6, -1)  # (6,): one joint
        A[:] = np.dot(Jl, J)  # (np.dot: less overhead than @ on small arrays)
        np.multiply(e, self.gain, out=b)
        if self.v_ref is not None:
            b += self.feedforward(X, Jl, self.T_ref)
        if not self._unit:
            A *= self._sw_col
            b *= self.sqrt_weight


class PostureTask(Task):
    """Pull the joints towards a posture: ``q̇ = q̇_post + k_p (q_post − q)``, weight ``w``.

    Parameters
    ----------
    q_posture : array_like of shape (nq,)
    weight : float
        [cost / (rad/s)²].
    gain : float
        [1/s] ``k_p``.
    continuous : array_like of bool, shape (nq,), optional
        The continuous joints (``Robot.continuous``): pulled the short way round.

    Notes
    -----
    :meth:`override` replaces the target, weight or gain for the ticks until the next call
    (the controller's ``step(q_posture=..., posture_weight=...)``); the task's own values
    (:meth:`set_target`, ``weight``, ``gain``) are kept for when the override ends.
    """

    def __init__(self, q_posture: ArrayLike, weight: float = 1e-3, gain: float = 1.0,
                 continuous: ArrayLike | None = None):
        self.q_posture = np.array(q_posture, dtype=float)
        self.qd_posture: NDArray[np.float64] | None = None
        self.weight = float(weight)
        self.gain = float(gain)
        self.dim = len(self.q_posture)
        cont = np.zeros(self.dim, bool) if continuous is None else np.asarray(continuous, bool)
        self._cont = cont if cont.any() else None
        self._over: tuple = _NO_OVERRIDE  # (q, qd, weight, gain) of the override
        self._rows_for: NDArray | None = None  # the A block last written, and at which weight
        self._rows_weight = -1.0
        self._sw = 0.0

    def set_target(self, q_posture: ArrayLike, qd_posture: ArrayLike | None = None) -> None:
        """The posture (nq,) and, optionally, its velocity (nv,) as feed-forward."""
        self.q_posture = np.asarray(q_posture, dtype=float)
        self.qd_posture = None if qd_posture is None else np.asarray(qd_posture, dtype=float)

    def override(self, q_posture: ArrayLike | None = None, qd_posture: ArrayLike | None = None,
                 weight: float | None = None, gain: float | None = None) -> None:
        """Replace, until the next call, the target (nq,) with its velocity (nv,), the weight or
        the gain; None: the task's own (a target given without a velocity has none).
        ``override()`` ends every override.
        """
        if q_posture is None and qd_posture is None and weight is None and gain is None:
            self._over = _NO_OVERRIDE
            return
        self._over = (None if q_posture is None else np.asarray(q_posture, dtype=float),
                      None if qd_posture is None else np.asarray(qd_posture, dtype=float),
                      None if weight is None else float(weight),
                      None if gain is None else float(gain))

    def effective(self) -> tuple:
        """``(q_posture (nq,), qd_posture (nv,) or None, weight, gain)`` in force."""
        q, qd, w, k = self._over
        if q is None:
            q, qd = self.q_posture, self.qd_posture if qd is None else qd
        return q, qd, self.weight if w is None else w, self.gain if k is None else k

    def desired_velocity(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """``q̇_post + k_p (q_post − q)`` in force, shape (nv,)."""
        q_post, qd, _, k = self.effective()
        d = np.subtract(q_post, q)
        if self._cont is not None:
            d[self._cont] = wrap_difference(d[self._cont])
        v = k * d
        return v if qd is None else v + qd

    def write_rows(self, model: pin.Model, data: pin.Data, q: NDArray, A: NDArray,
                   b: NDArray) -> None:
        """Write ``A = √w I`` (nv, nv) and ``b = √w (q̇_post + k_p (q_post − q))`` in place
        (``A`` only when it or the weight changed).
        """
        q_post, qd, w, k = self._over
        if q_post is None:
            q_post = self.q_posture
            if qd is None:
                qd = self.qd_posture
        if w is None:
            w = self.weight
        if k is None:
            k = self.gain
        if A is not self._rows_for or w != self._rows_weight:
            self._sw = sw = sqrt(w)
            A[:] = 0.0
            np.fill_diagonal(A, sw)
            self._rows_for, self._rows_weight = A, w
        sw = self._sw
        np.subtract(q_post, q, out=b)
        cont = self._cont
        if cont is not None:  # a continuous joint is pulled the short way round
            b[cont] = wrap_difference(b[cont])
        b *= sw * k
        if qd is not None:
            b += sw * qd
