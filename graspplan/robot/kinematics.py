"""Batched kinematics of the grasp frame (numpy), checked against Pinocchio when built.

The batched IK (:func:`graspplan.robot.ik.solve_ik_batch`, the reachability row solver) needs
the grasp frame's pose and Jacobian for hundreds of configurations per iteration. Pinocchio
evaluates one configuration per call; :class:`KinematicChain` evaluates a whole batch with a
handful of numpy calls per joint, from the constant joint placements and axes read off the
Pinocchio model. The result is exactly Pinocchio's kinematics (checked to 1e-9 at random
configurations when the chain is built).

Everything is in the robot model's **base frame** (the robot's :attr:`~Robot.base` does not
apply); Jacobians are Pinocchio's ``LOCAL_WORLD_ALIGNED`` (rows ``[v; ω]`` in base axes).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from graspplan.errors import RobotConfigError

__all__ = ["KinematicChain", "chain_of", "log3", "full_turn_joints"]

_TWO_PI = 2.0 * math.pi
_I1 = np.array([1, 2, 0])
_I2 = np.array([2, 0, 1])


def full_turn_joints(q_min: NDArray, q_max: NDArray, revolute: NDArray) -> NDArray:
    """Revolute joints whose range spans a full turn (2π) or more, bool (nq,).

    Such a joint reaches the same pose at ``q`` and ``q ± 2π`` whenever both are inside its
    limits, so an IK solution may be shifted by whole turns (towards the seed). A continuous
    joint (limits ``−inf … inf``) is one.
    """
    return np.asarray(revolute, bool) & ((np.asarray(q_max) - np.asarray(q_min))
                                         >= _TWO_PI - 1e-9)


def log3(R: NDArray) -> tuple[NDArray, NDArray]:
    """Rotation vectors and angles of rotation matrices (Pinocchio's ``log3``, batched).

    Parameters
    ----------
    R : ndarray of shape (..., 3, 3)

    Returns
    -------
    w : ndarray of shape (..., 3)
        The rotation vector (axis × angle), ``exp([w]ₓ) = R``.
    angle : ndarray of shape (...)
        ``|w|`` in [0, π] [rad].
    """
    R = np.asarray(R, float)
    lead = R.shape[:-2]
    R = R.reshape(-1, 3, 3)
    v = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]],
                 axis=1)  # 2 sin θ · axis
    s2 = np.sqrt(np.einsum("ij,ij->i", v, v))  # 2 sin θ
    c = 0.5 * (R[:, 0, 0] + R[:, 1, 1] + R[:, 2, 2] - 1.0)
    ang = np.arctan2(0.5 * s2, c)
    fac = np.where(s2 > 1e-9, ang / np.maximum(s2, 1e-300), 0.5)
    w = v * fac[:, None]
    far = c < -0.99  # near π the skew part is unreliable: the axis from the symmetric part
    if far.any():
        Rf = R[far]
        cf = c[far][:, None, None]
        # (R + Rᵀ) / 2 = c I + (1 − c) a aᵀ
        B = (0.5 * (Rf + Rf.transpose(0, 2, 1)) - cf * np.eye(3)) / (1.0 - cf)
        diag = np.einsum("nii->ni", B)
        j = np.argmax(diag, axis=1)
        rows = np.arange(len(j))
        axis = B[rows, :, j] / np.sqrt(np.maximum(diag[rows, j], 1e-300))[:, None]
        sgn = np.where(np.einsum("ij,ij->i", axis, v[far]) < 0, -1.0, 1.0)
        w[far] = axis * (sgn * ang[far])[:, None]
    return w.reshape(lead + (3,)), ang.reshape(lead)


class KinematicChain:
    """Forward kinematics and Jacobian of a robot's grasp frame for a batch of configurations.

    The serial chain of 1-DoF joints (revolute or prismatic, any axis) from the base to the
    grasp frame's parent joint is read off the Pinocchio model. Each joint's transform is
    ``cos(q) A + sin(q) B + C (+ q D)`` with constant 4 × 4 matrices.

    Parameters
    ----------
    robot : Robot

    Attributes
    ----------
    nq : int
    idx : ndarray of int, shape (n_joints,)
        The configuration index of each chain joint.
    joints : ndarray of int, shape (n_joints,)
        The Pinocchio joint id of each chain joint (base to grasp frame).
    revolute : ndarray of bool, shape (nq,)
        Revolute joints (the others are prismatic or not on the chain).
    full_turn : ndarray of bool, shape (nq,)
        Revolute joints with a range of 2π or more (:func:`full_turn_joints`).
    q_min, q_max : ndarray of shape (nq,)
    centre, radius : ndarray of shape (3,), float
        A guaranteed bound on where the grasp frame's parent-joint origin can be
        (:meth:`parent_origin`); ``radius`` is inf when no bound is known.

    Raises
    ------
    RobotConfigError
        When the chain is not made of 1-DoF joints, or its kinematics do not match Pinocchio's.
    """

    def __init__(self, robot):
        m, d = robot.model, robot.model.createData()
        frame = m.frames[robot.grasp_frame_id]
        chain, j = [], frame.parentJoint
        while j > 0:
            chain.append(j)
            j = m.parents[j]
        chain.reverse()
        if not chain or any(m.joints[j].nq != 1 for j in chain):
            raise RobotConfigError(f"{robot.name}: the batched kinematics need a chain of "
                                   "1-DoF joints from the base to the grasp frame")
        self.nq = robot.nq
        self.joints = np.array(chain, dtype=int)
        self.idx = np.array([m.joints[j].idx_q for j in chain])
        self.full = bool(np.array_equal(self.idx, np.arange(self.nq)))
        self.R0 = [np.array(m.jointPlacements[j].rotation) for j in chain]
        self.p0 = [np.array(m.jointPlacements[j].translation) for j in chain]
        # each joint's motion axis, measured: the joint frame moved by a small q
        axes, rev = [], []
        q = pin.neutral(m)
        for j in chain:
            i = m.joints[j].idx_q
            pin.forwardKinematics(m, d, q)
            M0 = pin.SE3(d.oMi[j])
            q1 = q.copy()
            q1[i] += 0.1
            pin.forwardKinematics(m, d, q1)
            rel = M0.actInv(d.oMi[j])
            w = pin.log3(rel.rotation) / 0.1
            if np.linalg.norm(w) > 0.5:
                axes.append(w / np.linalg.norm(w))
                rev.append(True)
            else:
                axes.append(rel.translation / np.linalg.norm(rel.translation))
                rev.append(False)
        self.axes = np.array(axes)  # (nj, 3)
        self.rev_mask = np.array(rev)
        nj = len(chain)
        A, B, C, D = (np.zeros((nj, 4, 4)) for _ in range(4))
        for i, (R0, p0, a) in enumerate(zip(self.R0, self.p0, self.axes)):
            K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
            aa = np.outer(a, a)
            if rev[i]:  # Rodrigues: Rot(a, t) = cos t (I − aaᵀ) + sin t [a]ₓ + aaᵀ
                A[i, :3, :3] = R0 @ (np.eye(3) - aa)
                B[i, :3, :3] = R0 @ K
                C[i, :3, :3] = R0 @ aa
            else:
                C[i, :3, :3] = R0
                D[i, :3, 3] = R0 @ a
            C[i, :3, 3] = p0
            C[i, 3, 3] = 1.0
        self._D = D if not all(rev) else None
        cols = [A.reshape(nj, 16), B.reshape(nj, 16), C.reshape(nj, 16)]
        if self._D is not None:
            cols.append(D.reshape(nj, 16))
        self._ABC = np.stack(cols, axis=1)  # (nj, 3 or 4, 16): [cos, sin, 1, (q)] → 4 × 4
        al = [int(np.argmax(np.abs(a))) for a in self.axes]
        aligned = all(abs(abs(a[k]) - 1) < 1e-12 for a, k in zip(self.axes, al))
        self._al = al if aligned else None
        self._sg = np.array([np.sign(a[k]) for a, k in zip(self.axes, al)])[:, None, None]
        self.Rf = np.array(frame.placement.rotation)
        self.pf = np.array(frame.placement.translation)
        self._TF = np.eye(4)
        self._TF[:3, :3], self._TF[:3, 3] = self.Rf, self.pf
        self.q_min = np.array(robot.q_min)
        self.q_max = np.array(robot.q_max)
        self.revolute = np.zeros(self.nq, bool)
        self.revolute[self.idx] = self.rev_mask
        self.full_turn = full_turn_joints(self.q_min, self.q_max, self.revolute)
        self._check(robot)
        self._reach_bound()

    def _check(self, robot) -> None:
        """The batched kinematics must match Pinocchio's (1e-9) at random configurations."""
        rng = np.random.default_rng(0)
        qs = np.vstack([robot.q_home, robot.random_configuration(rng, 8)])
        R, p, J = self.fk(qs, jacobian=True)
        m, d = robot.model, robot.model.createData()
        for n, q in enumerate(qs):
            Jp = pin.computeFrameJacobian(m, d, q, robot.grasp_frame_id,
                                          pin.LOCAL_WORLD_ALIGNED).reshape(6, -1)  # (6, nv)
            M = d.oMf[robot.grasp_frame_id]
            if not (np.allclose(R[n], M.rotation, atol=1e-9)
                    and np.allclose(p[n], M.translation, atol=1e-9)
                    and np.allclose(J[n], Jp, atol=1e-9)):
                raise RobotConfigError(f"{robot.name}: the batched kinematics do not match "
                                       "Pinocchio's")

    def _reach_bound(self) -> None:
        """A guaranteed bound on where the grasp frame's parent-joint origin can be.

        The first joint's origin ``o₁`` is fixed; the second joint's origin turns with joint 1
        on a circle (centre ``c``, radius ``ρ``) about joint 1's axis; each later origin is a
        rigid offset ``p0[i]`` away from the previous one. So
        ``|o_last − c| ≤ ρ + Σ_{i≥2} |p0[i]|`` (+ prismatic strokes).
        """
        o1 = self.p0[0]
        n = len(self.p0)
        rev = self.rev_mask
        self.centre, self.radius = o1, np.inf
        if n < 2 or not rev[0] or not rev[-1]:
            return  # (the last joint's origin is fixed by the target only if it is revolute)
        v = self.R0[0] @ self.p0[1]
        a = self.R0[0] @ self.axes[0]
        h = float(a @ v)
        self.centre = o1 + h * a
        rho = float(np.linalg.norm(v - h * a))
        lengths = sum(float(np.linalg.norm(p)) for p in self.p0[2:])
        stroke = sum(max(abs(self.q_min[self.idx[i]]), abs(self.q_max[self.idx[i]]))
                     for i in range(1, n) if not rev[i])
        self.radius = rho + lengths + stroke + 1e-6

    def parent_origin(self, R: NDArray, p: NDArray) -> NDArray:
        """The grasp frame's parent-joint origin for grasp-frame poses, base frame.

        Parameters
        ----------
        R : ndarray of shape (n, 3, 3)
        p : ndarray of shape (n, 3)

        Returns
        -------
        ndarray of shape (n, 3)
        """
        return p - (R @ self.Rf.T) @ self.pf

    def within_reach(self, R: NDArray, *positions: NDArray) -> NDArray:
        """The workspace prefilter of every batched IK: poses that may be reachable.

        Conservative: a pose whose parent-joint origin (:meth:`parent_origin`) is farther
        than ``radius`` from ``centre`` is never reachable; nothing reachable is removed.

        Parameters
        ----------
        R : ndarray of shape (n, 3, 3)
            Grasp-frame rotations (base frame), shared by the positions.
        *positions : ndarray of shape (n, 3)
            Grasp-frame positions (e.g. the grasp and the pre-grasp points) [m].

        Returns
        -------
        ndarray of bool, shape (n,)
            True where every position's pose passes.
        """
        ok = np.ones(len(R), bool)
        r2 = self.radius ** 2
        for p in positions:
            o = self.parent_origin(R, p) - self.centre
            ok &= np.einsum("ij,ij->i", o, o) <= r2
        return ok

    def _joint_transforms(self, q: NDArray) -> NDArray:
        """Each chain joint's transform from its parent's frame, shape (nj, n, 4, 4), for
        configurations ``q`` (n, nq).
        """
        t = q[:, self.idx].T  # (nj, n)
        nj, n = t.shape
        parts = [np.cos(t), np.sin(t), np.ones_like(t)]
        if self._D is not None:
            parts.append(t)
        return (np.stack(parts, axis=2) @ self._ABC).reshape(nj, n, 4, 4)

    def joint_frames(self, q: NDArray) -> NDArray:
        """Each chain joint's frame in the base frame (Pinocchio's ``oMi`` of :attr:`joints`).

        Parameters
        ----------
        q : ndarray of shape (n, nq)

        Returns
        -------
        ndarray of shape (n_joints, n, 4, 4)
            Homogeneous transforms.
        """
        T = self._joint_transforms(q)
        W = np.empty_like(T)
        W[0] = T[0]
        for i in range(1, len(T)):
            W[i] = W[i - 1] @ T[i]
        return W

    def fk(self, q: NDArray, *, jacobian: bool = False):
        """Grasp-frame rotation, position and (optionally) Jacobian, base frame.

        Parameters
        ----------
        q : ndarray of shape (n, nq)
        jacobian : bool

        Returns
        -------
        R : ndarray of shape (n, 3, 3)
        p : ndarray of shape (n, 3)
        J : ndarray of shape (n, 6, nq)
            Only with ``jacobian=True``: ``LOCAL_WORLD_ALIGNED``, rows ``[v; ω]``.
        """
        T = self._joint_transforms(q)
        nj, n = T.shape[:2]
        M = T[0]
        Ws = [M]
        for i in range(1, nj):
            M = M @ T[i]
            Ws.append(M)
        F = M @ self._TF
        RF, pF = F[:, :3, :3], F[:, :3, 3]
        if not jacobian:
            return RF, pF
        W = np.stack(Ws)  # (nj, n, 4, 4): each joint's frame
        if self._al is not None:  # axes along ±x, ±y or ±z of their joint frames
            Z = np.stack([W[j, :, :3, k] for j, k in enumerate(self._al)]) * self._sg
        else:
            Z = (W[:, :, :3, :3] @ self.axes[:, None, :, None])[..., 0]  # (nj, n, 3)
        r = pF[None] - W[:, :, :3, 3]
        lin = Z[..., _I1] * r[..., _I2] - Z[..., _I2] * r[..., _I1]  # Z × r
        if self._D is not None:
            rm = self.rev_mask[:, None, None]
            lin = np.where(rm, lin, Z)
            Z = Z * rm
        Jc = np.concatenate([lin, Z], axis=2).transpose(1, 2, 0)  # (n, 6, nj)
        if self.full:
            return RF, pF, np.ascontiguousarray(Jc)
        J = np.zeros((n, 6, self.nq))
        J[:, :, self.idx] = Jc
        return RF, pF, J


_CHAINS: dict[tuple, KinematicChain] = {}


def chain_of(robot) -> KinematicChain:
    """The robot's :class:`KinematicChain`, built once per robot file and process."""
    key = (str(robot.source), robot.grasp_frame_id, robot.nq)
    ch = _CHAINS.get(key)
    if ch is None:
        ch = KinematicChain(robot)
        _CHAINS[key] = ch
    return ch
