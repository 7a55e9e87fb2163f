"""Tasks of the QP controller: each one a weighted least-squares term over joint velocities.

A task contributes ``½‖A q̇ − b‖²`` to the cost, i.e. the QP objective ``Objective(H, c)`` with
``H = AᵀA`` and ``c = −Aᵀb`` (pink's ``Task.compute_qp_objective``, mink's ``Objective``). The
controller stacks the rows ``[A | b]`` of every task into one matrix and gets ``[H | −c]`` of
the whole cost from one product (:class:`~graspplan.robot.controller.QPController`).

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
* :class:`PostureTask`, the joints: ``q̇ = q̇_post + k_p (q_post − q)`` weighted by ``w``.
"""

from __future__ import annotations

from math import sqrt
from typing import NamedTuple

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

__all__ = ["Objective", "FrameTask", "PostureTask"]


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


class FrameTask:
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

    def compute_residual(self, model: pin.Model, data: pin.Data, A: NDArray, b: NDArray) -> None:
        """Write ``A = √W J_e`` (6, nv) and ``b = √W v*`` (6,) in place."""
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

    def compute_qp_objective(self, model: pin.Model, data: pin.Data) -> Objective:
        """``Objective(H = J_eᵀ W J_e, c = −J_eᵀ W v*)``."""
        A, b = np.empty((6, model.nv)), np.empty(6)
        self.compute_residual(model, data, A, b)
        return Objective(A.T @ A, -(A.T @ b))


class PostureTask:
    """Pull the joints towards a posture: ``q̇ = q̇_post + k_p (q_post − q)``, weight ``w``.

    Parameters
    ----------
    q_posture : array_like of shape (nq,)
    weight : float
        [cost / (rad/s)²].
    gain : float
        [1/s] ``k_p``.
    """

    def __init__(self, q_posture: ArrayLike, weight: float = 1e-3, gain: float = 1.0):
        self.q_posture = np.array(q_posture, dtype=float)
        self.qd_posture: NDArray[np.float64] | None = None
        self.weight = float(weight)
        self.gain = float(gain)
        self.dim = len(self.q_posture)

    def set_target(self, q_posture: ArrayLike, qd_posture: ArrayLike | None = None) -> None:
        """The posture (nq,) and, optionally, its velocity (nv,) as feed-forward."""
        self.q_posture = np.asarray(q_posture, dtype=float)
        self.qd_posture = None if qd_posture is None else np.asarray(qd_posture, dtype=float)

    def desired_velocity(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """``q̇_post + k_p (q_post − q)``, shape (nv,)."""
        v = self.gain * (self.q_posture - q)
        return v if self.qd_posture is None else v + self.qd_posture

    def compute_qp_objective(self, model: pin.Model, data: pin.Data,
                             q: ArrayLike) -> Objective:
        """``Objective(H = w I, c = −w (q̇_post + k_p (q_post − q)))``."""
        q = np.asarray(q, dtype=float)
        n = model.nv
        return Objective(self.weight * np.eye(n), -self.weight * self.desired_velocity(q))

    def compute_residual(self, q: NDArray, A: NDArray, b: NDArray) -> None:
        """Write ``A = √w I`` (nv, nv) and ``b = √w (q̇_post + k_p (q_post − q))`` in place."""
        s = sqrt(self.weight)
        A[:] = 0.0
        np.fill_diagonal(A, s)
        np.multiply(self.desired_velocity(q), s, out=b)
