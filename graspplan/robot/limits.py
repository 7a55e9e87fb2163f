r"""Limits of the QP controller: each one linear inequalities ``G q̇ ≤ h`` on joint velocities.

Every limit implements the :class:`Limit` protocol (mink's and pink's ``Limit``): it gives
``Constraint(G, h)`` (:meth:`Limit.compute_qp_inequalities`), and it writes itself into the
block of the controller's one OSQP problem that the controller hands it:

* bounds on ``q̇`` itself (a box ``lo ≤ q̇ ≤ hi``), intersected into the identity rows
  (:meth:`Limit.write_qp_bounds`: the configuration, velocity and acceleration limits);
* ``dim`` dense rows (:meth:`Limit.write_qp_rows`: the collision limit; by default the rows of
  ``compute_qp_inequalities`` at unit norm, :func:`write_unit_rows`).

A limit of your own subclasses :class:`Limit` (``examples/08_custom_limit.py``: a joint speed
cap); if the QP turns infeasible the controller asks each limit to :meth:`Limit.relax` its
rows once.

* :class:`ConfigurationLimit`: ``(q_min − q)/dt ≤ q̇ ≤ (q_max − q)/dt`` — the position limits
  hold after one period of integration.
* :class:`VelocityLimit`: ``|q̇| ≤ v_max``.
* :class:`AccelerationLimit`: ``|q̇ − q̇_prev| ≤ a_max dt`` (``q̇_prev`` the last command).
* :class:`CollisionAvoidanceLimit`: the velocity damper of mink's ``CollisionAvoidanceLimit``
  and Faverjon & Tournassoud: for each robot–environment or self pair at distance
  ``d < detection``, with the nearest points ``p₁`` (on the robot) and ``p₂`` and the unit
  normal ``n`` from ``p₁`` to ``p₂``,

  .. math::

      \dot d = n^\top (J_2(p_2) - J_1(p_1))\,\dot q \ge -\gamma \frac{d - d_{min}}{\Delta t}
      \quad\Longleftrightarrow\quad
      -n^\top (J_2 - J_1)\,\dot q \le \gamma \frac{d - d_{min}}{\Delta t}

  Below ``d_min`` the bound turns negative, pushing the pair back out, but at most at
  ``restore`` [m/s]: one witness point per pair does not see every feature of a face that
  slides along a face (the first-order rate of the witness is zero while an edge of the same
  body closes in), so a damper that only forbids getting closer (``h = 0`` once
  ``d ≤ d_min``, as mink's) drifts inwards — measured on ``benchmarks/controller.py``'s
  scene: 2.3 mm below ``d_min`` in 0.8 s of sliding, and more the longer it slides. If the
  push-back makes the problem infeasible, the controller solves it once more with those
  bounds at 0 (no closer). ``J_k(p) = J_v − [p − o_k]_× J_ω``
  is the Jacobian of the point ``p`` fixed to joint ``k`` (``J_v, J_ω`` the joint's
  LOCAL_WORLD_ALIGNED Jacobian at its origin ``o_k``; zero for the world). Rows of inactive
  pairs have ``h = ∞``. The distances come from a provider with
  ``distances(q, detection=...) -> list[PairDistance]``: the scene's ``CollisionChecker``
  itself (exact, on the meshes; ~0.7 ms a call) or :class:`ConvexPairDistances` over it (the
  same pairs on convex hulls with a vectorised broadphase; tens of µs, for a control tick).
"""

from __future__ import annotations

import abc
import math
from typing import NamedTuple, Protocol

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from graspplan.errors import InputError
from graspplan.robot.collision import PairDistance
from graspplan.robot.distances import ConvexPairDistances, PairArrays

__all__ = [
    "Constraint",
    "Limit",
    "ConfigurationLimit",
    "VelocityLimit",
    "AccelerationLimit",
    "CollisionAvoidanceLimit",
    "PairDistance",
    "PairArrays",
    "DistanceProvider",
    "ConvexPairDistances",
    "default_limits",
    "collision_limit",
    "write_unit_rows",
]

#: OSQP's infinity (its Python interface clips larger bounds to it).
INF = 1e30


class Constraint(NamedTuple):
    """Linear inequalities ``G x ≤ h`` over the joint velocities ``x`` (nv,)."""

    G: NDArray[np.float64]
    """Shape (m, nv)."""
    h: NDArray[np.float64]
    """Shape (m,); ``inf`` for a row that is not active."""


def _box_constraint(lo: NDArray, hi: NDArray) -> Constraint:
    n = len(lo)
    return Constraint(np.vstack([np.eye(n), -np.eye(n)]), np.concatenate([hi, -lo]))


class Limit(abc.ABC):
    """The protocol of a controller limit: linear inequalities ``G q̇ ≤ h`` (module docstring).

    Subclasses implement :meth:`compute_qp_inequalities` and override :meth:`write_qp_bounds`
    (a box on ``q̇``) or set ``dim`` (dense rows, written by :meth:`write_qp_rows`).

    Attributes
    ----------
    dim : int
        The dense rows the limit writes (0: a box only).
    min_distance : float
        [m] the smallest distance the limit measured at its last call (inf: it measures none),
        reported in ``ControlStep.min_distance``.
    constant_box : bool
        The box depends on neither ``q`` nor ``qd_prev`` (only on ``dt``, which is fixed):
        the controller writes it once, not every tick.
    """

    dim: int = 0
    min_distance: float = math.inf
    constant_box: bool = False

    @abc.abstractmethod
    def compute_qp_inequalities(self, model: pin.Model, data: pin.Data, q: NDArray, dt: float,
                                qd_prev: NDArray | None = None) -> Constraint:
        """``Constraint(G (m, nv), h (m,))`` at ``q`` (nq,) over the period ``dt`` [s];
        ``qd_prev`` (nv,) the last command.
        """

    def write_qp_bounds(self, q: NDArray, dt: float, qd_prev: NDArray | None, lo: NDArray,
                        hi: NDArray) -> None:
        """Intersect the limit's box ``lo ≤ q̇ ≤ hi`` into ``lo``, ``hi`` (nv,) in place (the
        controller's bounds of its identity rows); by default none.
        """
        return None

    def write_qp_rows(self, model: pin.Model, data: pin.Data, q: NDArray, dt: float,
                      Gt: NDArray, h: NDArray) -> None:
        """Write the ``dim`` dense rows, transposed and at unit norm, into ``Gt`` (nv, dim) and
        ``h`` (dim,); an inactive row gets ``h = INF``. By default the rows of
        :meth:`compute_qp_inequalities` (which must then have ``dim`` rows).
        """
        con = self.compute_qp_inequalities(model, data, q, dt)
        write_unit_rows(con.G, con.h, Gt, h)
        np.clip(h, -1e29, INF, out=h)  # inactive: inf; keep l <= u for OSQP

    def relax(self, h: NDArray) -> bool:
        """Loosen the bounds ``h`` (dim,) of the rows written last, in place, after the QP
        turned out infeasible; whether anything changed (by default nothing: False).
        """
        return False


class ConfigurationLimit(Limit):
    """``(q_min − q)/dt ≤ q̇ ≤ (q_max − q)/dt``, with ``q_min, q_max`` of shape (nq,)."""

    def __init__(self, q_min: ArrayLike, q_max: ArrayLike):
        self.q_min = np.array(q_min, dtype=float)
        self.q_max = np.array(q_max, dtype=float)
        self._dt = math.nan  # the period of the cached q_min / dt, q_max / dt
        n = len(self.q_min)
        self._mq, self._t = np.empty(n), np.empty(n)

    def compute_qp_bounds(self, q: NDArray, dt: float, qd_prev: NDArray | None = None):
        """``(lo, hi)``, each of shape (nv,)."""
        return (self.q_min - q) / dt, (self.q_max - q) / dt

    def compute_qp_inequalities(self, model, data, q: ArrayLike, dt: float,
                                qd_prev=None) -> Constraint:
        """``Constraint(G (2nv, nv), h (2nv,))`` (``model`` and ``data`` are not used)."""
        return _box_constraint(*self.compute_qp_bounds(np.asarray(q, float), dt))

    def write_qp_bounds(self, q: NDArray, dt: float, qd_prev: NDArray | None, lo: NDArray,
                        hi: NDArray) -> None:
        """Intersect ``(q_min − q)/dt ≤ q̇ ≤ (q_max − q)/dt`` into ``lo``, ``hi`` (nv,)."""
        if dt != self._dt:
            self._dt, self._inv_dt = dt, 1.0 / dt
            self._lo_dt, self._hi_dt = self.q_min / dt, self.q_max / dt
        mq, t = self._mq, self._t
        np.multiply(q, -self._inv_dt, out=mq)
        np.maximum(lo, np.add(mq, self._lo_dt, out=t), out=lo)
        np.minimum(hi, np.add(mq, self._hi_dt, out=t), out=hi)


class VelocityLimit(Limit):
    """``|q̇| ≤ v_max``, with ``v_max`` of shape (nv,)."""

    constant_box = True

    def __init__(self, v_max: ArrayLike):
        self.v_max = np.array(v_max, dtype=float)
        self._neg = -self.v_max

    def compute_qp_bounds(self, q: NDArray, dt: float, qd_prev: NDArray | None = None):
        """``(lo, hi)``, each of shape (nv,)."""
        return -self.v_max, self.v_max

    def compute_qp_inequalities(self, model, data, q: ArrayLike, dt: float,
                                qd_prev=None) -> Constraint:
        """``Constraint(G (2nv, nv), h (2nv,))`` (``model`` and ``data`` are not used)."""
        return _box_constraint(*self.compute_qp_bounds(np.asarray(q, float), dt))

    def write_qp_bounds(self, q: NDArray, dt: float, qd_prev: NDArray | None, lo: NDArray,
                        hi: NDArray) -> None:
        """Intersect ``−v_max ≤ q̇ ≤ v_max`` into ``lo``, ``hi`` (nv,)."""
        np.maximum(lo, self._neg, out=lo)
        np.minimum(hi, self.v_max, out=hi)


class AccelerationLimit(Limit):
    """``|q̇ − q̇_prev| ≤ a_max dt``, with ``a_max`` of shape (nv,); no bound without
    ``q̇_prev``.
    """

    def __init__(self, a_max: ArrayLike):
        self.a_max = np.array(a_max, dtype=float)

    def compute_qp_bounds(self, q: NDArray, dt: float, qd_prev: NDArray | None = None):
        """``(lo, hi)``, each of shape (nv,)."""
        if qd_prev is None:
            inf = np.full(len(self.a_max), np.inf)
            return -inf, inf
        step = self.a_max * dt
        return qd_prev - step, qd_prev + step

    def compute_qp_inequalities(self, model, data, q: ArrayLike, dt: float,
                                qd_prev=None) -> Constraint:
        """``Constraint(G (2nv, nv), h (2nv,))`` (``model`` and ``data`` are not used)."""
        return _box_constraint(*self.compute_qp_bounds(np.asarray(q, float), dt, qd_prev))

    def write_qp_bounds(self, q: NDArray, dt: float, qd_prev: NDArray | None, lo: NDArray,
                        hi: NDArray) -> None:
        """Intersect ``q̇_prev − a_max dt ≤ q̇ ≤ q̇_prev + a_max dt`` into ``lo``, ``hi``."""
        a, b = self.compute_qp_bounds(q, dt, qd_prev)
        np.maximum(lo, a, out=lo)
        np.minimum(hi, b, out=hi)


class DistanceProvider(Protocol):
    """Anything with the scene ``CollisionChecker``'s ``distances`` method."""

    def distances(self, q: NDArray, *, detection: float = 0.10) -> list[PairDistance]:
        """The pairs within ``detection`` [m] at configuration ``q`` (nq,)."""
        ...


class CollisionAvoidanceLimit(Limit):
    """The velocity damper on the nearest pairs (module docstring).

    Parameters
    ----------
    robot : Robot
        Its base pose maps the world-frame distances into the controller's base frame.
    provider : DistanceProvider
        ``provider.distances(q, detection=...)``.
    gain : float
        γ in (0, 1]: the fraction of the remaining gap ``d − d_min`` that may close per tick.
    d_min : float
        [m] the distance the damper lets a pair approach (asymptotically); the default keeps
        1 cm with 2 mm to spare for the linearisation over one tick.
    detection : float
        [m] pairs farther than this are inactive.
    max_pairs : int
        Rows of the limit (the nearest pairs are kept).
    restore : float
        [m/s] the fastest a pair closer than ``d_min`` is pushed back out (0: only kept from
        getting closer).
    """

    def __init__(self, robot, provider: DistanceProvider, *, gain: float = 0.5,
                 d_min: float = 0.012, detection: float = 0.10, max_pairs: int = 8,
                 restore: float = 0.02):
        if not (0 < gain <= 1):
            raise InputError(f"collision gain must be in (0, 1], got {gain!r}")
        if not (math.isfinite(d_min) and d_min >= 0 and detection > d_min):
            raise InputError(f"need 0 <= d_min < detection, got d_min={d_min!r}, "
                             f"detection={detection!r}")
        if int(max_pairs) < 1:
            raise InputError(f"max_pairs must be >= 1, got {max_pairs!r}")
        if not (math.isfinite(restore) and restore >= 0):
            raise InputError(f"restore must be a speed >= 0 [m/s], got {restore!r}")
        self.robot = robot
        self.restore = float(restore)
        self.provider = provider
        self.gain = float(gain)
        self.d_min = float(d_min)
        self.detection = float(detection)
        self.dim = int(max_pairs)
        self._h_inactive = np.full(self.dim, np.inf)
        self.last_pairs: list[PairDistance] | None = []
        """The pairs the last call used (None with a provider's ``distance_arrays``)."""
        self.min_distance = math.inf
        """[m] the nearest pair distance of the last call (inf: none within detection)."""

    def _masks(self, model: pin.Model) -> NDArray[np.float64]:
        """(njoints, nv): 1 on the velocity columns of the joints supporting each joint."""
        if getattr(self, "_mask_model", None) is not model:
            M = np.zeros((model.njoints, model.nv))
            for j in range(1, model.njoints):
                for s in model.supports[j]:
                    if s > 0:
                        jm = model.joints[s]
                        M[j, jm.idx_v:jm.idx_v + jm.nv] = 1.0
            self._mask, self._mask_model = M, model
        return self._mask

    def point_jacobian(self, model: pin.Model, data: pin.Data, joint: int,
                       p: NDArray) -> NDArray[np.float64]:
        """The (3, nv) Jacobian of the point ``p`` (base frame, (3,)) fixed to ``joint``."""
        if joint == 0:
            return np.zeros((3, model.nv))
        Jj = pin.getJointJacobian(model, data, joint, pin.LOCAL_WORLD_ALIGNED)
        Jj = Jj.reshape(6, -1)  # (6, nv): Pinocchio returns one column as a vector
        r = p - data.oMi[joint].translation
        return Jj[:3] - np.dot(pin.skew(r), Jj[3:])

    def compute_qp_inequalities(self, model: pin.Model, data: pin.Data, q: NDArray,
                                dt: float, qd_prev=None) -> Constraint:
        """``Constraint(G (max_pairs, nv), h (max_pairs,))``; ``data`` after
        ``computeJointJacobians(model, data, q)``.
        """
        G = np.zeros((self.dim, model.nv))
        h = self._h_inactive.copy()
        rows = self.active_rows(model, data, q, dt)
        if rows is not None:
            m = len(rows[1])
            G[:m], h[:m] = rows
        return Constraint(G, h)

    def relax(self, h: NDArray) -> bool:
        """Push-back bounds (``h < 0``, a pair inside ``d_min``) the QP cannot meet become
        "no closer" (``h = 0``); whether there were any (never with ``restore = 0``).
        """
        if self.restore <= 0 or not (h < 0).any():
            return False
        np.maximum(h, 0.0, out=h)
        return True

    def write_qp_rows(self, model: pin.Model, data: pin.Data, q: NDArray, dt: float,
                      Gt: NDArray, h: NDArray) -> None:
        """The controller's fast path: the rows of :meth:`compute_qp_inequalities` at unit
        norm (:func:`write_unit_rows`) written transposed into its buffers ``Gt``
        (nv, max_pairs) and ``h`` (max_pairs,), the rows of no pair inactive.
        """
        rows = self.active_rows(model, data, q, dt)
        m = 0 if rows is None else len(rows[1])
        Gt[:, m:] = 0.0
        h[m:] = INF
        if rows is not None:
            write_unit_rows(rows[0], rows[1], Gt, h)

    def active_rows(self, model: pin.Model, data: pin.Data, q: NDArray,
                    dt: float) -> tuple[NDArray, NDArray] | None:
        """The rows of the pairs within the detection distance, nearest ``max_pairs``:
        ``(G (m, nv), h (m,))``, or None when there is none; sets :attr:`min_distance`.
        """
        arrays = getattr(self.provider, "distance_arrays", None)
        if arrays is not None:  # the fast path: arrays in the base frame, no tuples
            d, p1, n, j1, j2, _ = arrays(q, detection=self.detection, max_pairs=self.dim)
            if len(d) > self.dim:
                keep = np.argsort(d)[: self.dim]
                d, p1, n, j1, j2 = d[keep], p1[keep], n[keep], j1[keep], j2[keep]
            p2 = None  # (made for the self pairs below)
            self.last_pairs = None
        else:
            pairs = self.provider.distances(q, detection=self.detection)
            if len(pairs) > self.dim:
                pairs = sorted(pairs, key=lambda p: p.distance)[: self.dim]
            self.last_pairs = pairs
            d = np.array([p.distance for p in pairs])
            n = np.array([p.normal for p in pairs]).reshape(-1, 3)
            p1 = np.array([p.point_robot for p in pairs]).reshape(-1, 3)
            p2 = np.array([p.point_other for p in pairs]).reshape(-1, 3)
            j1 = np.array([p.joint_robot for p in pairs], dtype=int)
            j2 = np.array([p.joint_other for p in pairs], dtype=int)
            B = None if self.robot.base_is_identity else self.robot.base_se3
            if B is not None and len(d):  # world -> base frame
                Rt, t = B.rotation.T, B.translation
                n, p1, p2 = n @ Rt.T, (p1 - t) @ Rt.T, (p2 - t) @ Rt.T
        if not len(d):
            self.min_distance = math.inf
            return None
        self.min_distance = float(np.minimum.reduce(d))
        # nᵀ ṗ for a point p of the body of joint j: with the WORLD-frame joint Jacobian data.J
        # (6, nv; spatial velocity [v; ω] at the origin), ṗ = v + ω × p, so nᵀ ṗ =
        # [n; p × n]ᵀ J over the columns that move joint j (its supports). G = −nᵀ(J₂ − J₁):
        # the robot side's rows minus the other side's (zero for the environment, joint 0).
        masks = self._masks(model)
        J = data.J
        G = _lever_rows(n, p1, J)
        G *= masks[j1]
        if j2.any():  # self pairs: minus the other link's side
            other = np.flatnonzero(j2)
            n_o = n[other]
            p_o = p1[other] + d[other, None] * n_o if p2 is None else p2[other]
            G[other] -= _lever_rows(n_o, p_o, J) * masks[j2[other]]
        gap = d - self.d_min
        h = np.maximum(np.multiply(gap, self.gain / dt, out=gap), -self.restore, out=gap)
        return G, h


def write_unit_rows(G: NDArray, h: NDArray, Gt: NDArray, h_out: NDArray) -> None:
    """Write the rows ``G q̇ ≤ h`` ((m, nv), (m,)) scaled to unit norm (``G/‖G‖ ≤ h/‖G‖``,
    the same feasible set), transposed, into ``Gt[:, :m]`` ((nv, ≥ m)) and ``h_out[:m]``.

    So the QP controller's OSQP problem sees dense rows of one scale next to the identity and
    needs no Ruiz scaling: measured on ``benchmarks/controller.py``'s scene, median ~100 -> ~20
    OSQP iterations a tick at the same tolerances (also dropping the rows no velocity in the
    box can violate gave no fewer iterations). The 1e-24 keeps a row the robot cannot move
    (``G = 0``) finite: its bound is then ``h`` times at most 1e12 — satisfied if ``h ≥ 0``,
    infeasible if ``h < 0``, as before the scaling.
    """
    m = len(h)
    scale = np.divide(1.0, np.sqrt((G * G).sum(axis=1) + 1e-24))  # (m,)
    Gt[:, :m] = (G * scale[:, None]).T
    np.multiply(h, scale, out=h_out[:m])


#: The Levi-Civita symbol as a (9, 3) matrix: ``(p ⊗ n).ravel() @ _LEVI = p × n``.
_LEVI = np.zeros((3, 3, 3))
_LEVI[0, 1, 2] = _LEVI[1, 2, 0] = _LEVI[2, 0, 1] = 1.0
_LEVI[0, 2, 1] = _LEVI[2, 1, 0] = _LEVI[1, 0, 2] = -1.0
_LEVI = np.ascontiguousarray(_LEVI.reshape(3, 9).T)


def _lever_rows(n: NDArray, p: NDArray, J: NDArray) -> NDArray[np.float64]:
    """``nᵀ J_v + (p × n)ᵀ J_ω``: (m, nv) for normals and points (m, 3) and a WORLD joint
    Jacobian ``J = [J_v; J_ω]`` (6, nv) (the cross products as one product with the
    Levi-Civita symbol: fewer numpy calls on these small arrays).
    """
    pn = np.multiply(p[:, :, None], n[:, None, :]).reshape(len(p), 9)
    return np.dot(n, J[:3]) + np.dot(pn, np.dot(_LEVI, J[3:]))


def default_limits(robot) -> tuple:
    """The controller's default limits: ``(ConfigurationLimit, VelocityLimit)`` of ``robot``."""
    return (ConfigurationLimit(robot.q_min, robot.q_max), VelocityLimit(robot.v_max))


def collision_limit(checker, *, gain: float = 0.5, d_min: float = 0.012,
                    detection: float = 0.10, max_pairs: int = 8,
                    restore: float = 0.02) -> CollisionAvoidanceLimit:
    """The collision limit for a scene: the damper over :class:`ConvexPairDistances` of
    ``checker`` (a :class:`~graspplan.robot.collision.CollisionChecker`).

    Use it as ``QPController(robot, dt, limits=default_limits(robot) +
    (collision_limit(checker),))``.
    """
    return CollisionAvoidanceLimit(checker.robot, ConvexPairDistances(checker), gain=gain,
                                   d_min=d_min, detection=detection, max_pairs=max_pairs,
                                   restore=restore)
