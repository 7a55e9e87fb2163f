r"""Limits of the QP controller: each one linear inequalities ``G q̇ ≤ h`` on joint velocities.

A limit gives ``Constraint(G, h)`` (mink's ``Limit.compute_qp_inequalities``, pink's
``Limit``); the controller only stacks them. The box limits (configuration, velocity,
acceleration) also give their bounds ``lo ≤ q̇ ≤ hi`` directly (``compute_qp_bounds``), which
the controller intersects into the identity rows of its one OSQP problem; the collision limit
adds dense rows.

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

  (``h = 0`` once ``d ≤ d_min``: the pair may not get closer). ``J_k(p) = J_v − [p − o_k]_× J_ω``
  is the Jacobian of the point ``p`` fixed to joint ``k`` (``J_v, J_ω`` the joint's
  LOCAL_WORLD_ALIGNED Jacobian at its origin ``o_k``; zero for the world). Rows of inactive
  pairs have ``h = ∞``. The distances come from a provider with
  ``distances(q, detection=...) -> list[PairDistance]``: the scene's ``CollisionChecker``
  itself (exact, on the meshes; ~0.7 ms a call) or :class:`ConvexPairDistances` over it (the
  same pairs on convex hulls with a vectorised broadphase; tens of µs, for a control tick).
"""

from __future__ import annotations

import math
from typing import NamedTuple, Protocol

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from graspplan.errors import InputError
from graspplan.robot.collision import PairDistance

__all__ = [
    "Constraint",
    "ConfigurationLimit",
    "VelocityLimit",
    "AccelerationLimit",
    "CollisionAvoidanceLimit",
    "PairDistance",
    "DistanceProvider",
    "ConvexPairDistances",
    "default_limits",
    "collision_limit",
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


class ConfigurationLimit:
    """``(q_min − q)/dt ≤ q̇ ≤ (q_max − q)/dt``, with ``q_min, q_max`` of shape (nq,)."""

    def __init__(self, q_min: ArrayLike, q_max: ArrayLike):
        self.q_min = np.array(q_min, dtype=float)
        self.q_max = np.array(q_max, dtype=float)

    def compute_qp_bounds(self, q: NDArray, dt: float, qd_prev: NDArray | None = None):
        """``(lo, hi)``, each of shape (nv,)."""
        return (self.q_min - q) / dt, (self.q_max - q) / dt

    def compute_qp_inequalities(self, model, data, q: ArrayLike, dt: float,
                                qd_prev=None) -> Constraint:
        """``Constraint(G (2nv, nv), h (2nv,))`` (``model`` and ``data`` are not used)."""
        return _box_constraint(*self.compute_qp_bounds(np.asarray(q, float), dt))


class VelocityLimit:
    """``|q̇| ≤ v_max``, with ``v_max`` of shape (nv,)."""

    def __init__(self, v_max: ArrayLike):
        self.v_max = np.array(v_max, dtype=float)

    def compute_qp_bounds(self, q: NDArray, dt: float, qd_prev: NDArray | None = None):
        """``(lo, hi)``, each of shape (nv,)."""
        return -self.v_max, self.v_max

    def compute_qp_inequalities(self, model, data, q: ArrayLike, dt: float,
                                qd_prev=None) -> Constraint:
        """``Constraint(G (2nv, nv), h (2nv,))`` (``model`` and ``data`` are not used)."""
        return _box_constraint(*self.compute_qp_bounds(np.asarray(q, float), dt))


class AccelerationLimit:
    """``|q̇ − q̇_prev| ≤ a_max dt``, with ``a_max`` of shape (nv,).

    No bound without ``q̇_prev``.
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


class DistanceProvider(Protocol):
    """Anything with the scene ``CollisionChecker``'s ``distances`` method."""

    def distances(self, q: NDArray, *, detection: float = 0.10) -> list[PairDistance]:
        """The pairs within ``detection`` [m] at ``q``."""
        ...


class CollisionAvoidanceLimit:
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
    """

    def __init__(self, robot, provider: DistanceProvider, *, gain: float = 0.5,
                 d_min: float = 0.012, detection: float = 0.10, max_pairs: int = 8):
        if not (0 < gain <= 1):
            raise InputError(f"collision gain must be in (0, 1], got {gain!r}")
        if not (math.isfinite(d_min) and d_min >= 0 and detection > d_min):
            raise InputError(f"need 0 <= d_min < detection, got d_min={d_min!r}, "
                             f"detection={detection!r}")
        if int(max_pairs) < 1:
            raise InputError(f"max_pairs must be >= 1, got {max_pairs!r}")
        self.robot = robot
        self.provider = provider
        self.gain = float(gain)
        self.d_min = float(d_min)
        self.detection = float(detection)
        self.dim = int(max_pairs)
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
        Jj = pin.getJointJacobian(model, data, joint, pin.LOCAL_WORLD_ALIGNED)  # (6, nv)
        r = p - data.oMi[joint].translation
        return Jj[:3] - np.dot(pin.skew(r), Jj[3:])

    def compute_qp_inequalities(self, model: pin.Model, data: pin.Data, q: NDArray,
                                dt: float, qd_prev=None) -> Constraint:
        """``Constraint(G (max_pairs, nv), h (max_pairs,))``.

        ``data`` after ``computeJointJacobians(model, data, q)``.
        """
        G = np.zeros((self.dim, model.nv))
        h = np.full(self.dim, np.inf)
        arrays = getattr(self.provider, "distance_arrays", None)
        if arrays is not None:  # the fast path: arrays in the base frame, no tuples
            d, p1, p2, n, j1, j2 = arrays(q, detection=self.detection)
            if len(d) > self.dim:
                keep = np.argsort(d)[: self.dim]
                d, p1, p2, n, j1, j2 = d[keep], p1[keep], p2[keep], n[keep], j1[keep], j2[keep]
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
            B = None if self.robot._base_se3 is None else self.robot.base_se3
            if B is not None and len(d):  # world -> base frame
                Rt, t = B.rotation.T, B.translation
                n, p1, p2 = n @ Rt.T, (p1 - t) @ Rt.T, (p2 - t) @ Rt.T
        # (every pair is kept: dropping a finger box whose normal repeats a nearer box's, which
        # would save ADMM iterations, let the clearance dip 2 mm below d_min when measured)
        m = len(d)
        self.min_distance = float(d.min()) if m else math.inf
        if not m:
            return Constraint(G, h)
        # nᵀ ṗ for a point p of the body of joint j: with the WORLD-frame joint Jacobian data.J
        # (6, nv; spatial velocity [v; ω] at the origin), ṗ = v + ω × p, so nᵀ ṗ =
        # [n; p × n]ᵀ J over the columns that move joint j (its supports). G = −nᵀ(J₂ − J₁).
        masks = self._masks(model)
        w = np.empty((m, 6))
        W = np.zeros((2 * m, 6))  # robot side rows, then the other side's
        for pts, off, sign in ((p1, 0, 1.0), (p2, m, -1.0)):
            w[:, :3] = n
            w[:, 3] = pts[:, 1] * n[:, 2] - pts[:, 2] * n[:, 1]
            w[:, 4] = pts[:, 2] * n[:, 0] - pts[:, 0] * n[:, 2]
            w[:, 5] = pts[:, 0] * n[:, 1] - pts[:, 1] * n[:, 0]
            W[off:off + m] = sign * w
        rows = np.dot(W, data.J)  # (2m, nv)
        rows *= masks[np.concatenate([j1, j2])]  # only the columns that move each body
        G[:m] = rows[:m] + rows[m:]
        gap = d - self.d_min
        h[:m] = np.where(gap > 0, self.gain * gap / dt, 0.0)
        return Constraint(G, h)


# --------------------------------------------------------------------------------------------
# A fast distance provider over the scene's CollisionChecker (convex hulls, vectorised culling)
# --------------------------------------------------------------------------------------------
def _bounding_sphere(geo) -> tuple[NDArray, float]:
    """A sphere (centre in the geometry's frame (3,), radius) containing ``geo``."""
    geo.computeLocalAABB()
    return np.asarray(geo.aabb_center, dtype=float), float(geo.aabb_radius)


#: ``CollisionChecker.pair_kinds`` of the finger–object pairs (a grasp must close them).
_FINGER_OBJECT = 4


class ConvexPairDistances:
    """The :class:`~graspplan.robot.collision.CollisionChecker`'s pairs, fast enough for a tick.

    The same pairs as the checker (its SRDF-disabled and welded pairs left out, the
    finger–object pairs too) on a copy of its geometry model in which the robot's meshes are
    replaced by their convex hulls: conservative (a hull contains its mesh, so a hull
    distance is never larger than the mesh distance) and a GJK call of ~1 µs instead of a
    BVH traversal. A pair is evaluated (``pin.computeDistance``) only when a lower bound —
    bounding spheres, or a sphere against an environment body's AABB — computed for every pair
    at once in numpy is below the detection distance.

    Parameters
    ----------
    checker : CollisionChecker
        The planning scene (robot, table, obstacles, object); its robot's ``base`` is read on
        every call.
    """

    #: [m] how far the robot may move before the bounds are recomputed (see candidates).
    SLACK = 0.02

    def __init__(self, checker):
        self.checker = checker
        self.robot = checker.robot
        self.model = checker.model
        self.data = checker.model.createData()
        gm = checker.geom_model.copy()
        n_r = checker.robot_geometries
        for g in list(gm.geometryObjects)[:n_r]:
            geo = g.geometry
            if hasattr(geo, "buildConvexRepresentation"):  # a mesh: its hull
                geo.buildConvexRepresentation(False)
                g.geometry = geo.convex
        keep = np.flatnonzero(np.asarray(checker.pair_kinds) != _FINGER_OBJECT)
        pairs = [(int(gm.collisionPairs[int(k)].first), int(gm.collisionPairs[int(k)].second))
                 for k in keep]
        gm.removeAllCollisionPairs()
        for i, j in pairs:
            gm.addCollisionPair(pin.CollisionPair(i, j))
        self.geom_model = gm
        self.geom_data = pin.GeometryData(gm)
        gos = list(gm.geometryObjects)
        self.names = list(checker.link_names)
        self.joints = [int(g.parentJoint) for g in gos]
        spheres = [_bounding_sphere(g.geometry) for g in gos[:n_r]]
        # bounding-sphere centres in their joint's frame, radii
        self._c_joint = np.array([g.placement.act(c) for g, (c, _) in zip(gos, spheres)])
        self._radii = np.array([r for _, r in spheres])
        pa = np.array(pairs, dtype=int).reshape(-1, 2)
        env = pa[:, 1] >= n_r  # robot–environment pairs (the robot geometry comes first)
        order = np.concatenate([np.flatnonzero(env), np.flatnonzero(~env)])
        self._order = order  # pair indices: environment pairs first, then self pairs
        self._pos = np.argsort(order)  # pair index -> position in the bound arrays
        self._pa, self._pb = pa[order, 0], pa[order, 1]
        self._n_env = int(env.sum())
        self._pa_of, self._pb_of = pa[:, 0].tolist(), pa[:, 1].tolist()  # by pair index
        jarr = np.array(self.joints, dtype=int)
        self._ja, self._jb = jarr[pa[:, 0]], jarr[pa[:, 1]]  # joints by pair index
        self._joint_list = sorted({self.joints[i] for i in range(n_r)} - {0})
        slot = {j: s for s, j in enumerate(self._joint_list)}
        self._slot = np.array([slot.get(self.joints[i], -1) for i in range(n_r)])
        self._mov = np.flatnonzero(self._slot >= 0)  # robot geometries on moving joints
        self._slot_mov = self._slot[self._mov]
        self._c_mov = self._c_joint[self._mov][:, :, None]  # (n_moving, 3, 1)
        self._c_fixed = self._c_joint.copy()  # the base-fixed ones stay in the base frame
        self._n_robot = n_r
        self._base_ref: object = None
        self._margin: float | None = None
        # temporal coherence of the bounds (see candidates): an upper bound of the distance
        # from any joint axis to any point of the robot, the pair weights (2: self pair)
        m = self.model
        self._span = float(sum(np.linalg.norm(m.jointPlacements[j].translation)
                               for j in range(1, m.njoints))
                           + np.max(np.linalg.norm(self._c_joint, axis=1) + self._radii))
        self._both = np.where(np.arange(len(self._pa)) < self._n_env, 1.0, 2.0)
        self._lb: NDArray | None = None
        self._q_last = np.zeros(m.nq)
        self._travel = 0.0

    def _update_base(self) -> None:
        """Place the environment in the base frame (the model's frame) when the base moved."""
        base = self.robot.base
        if base is self._base_ref:
            return
        self._lb = None
        self.checker.is_free(self.robot.q_home)  # the checker places its scene for this base
        src = self.checker.geom_model.geometryObjects
        gos = self.geom_model.geometryObjects
        lo, hi = [], []
        for e in range(self._n_robot, len(gos)):
            Mb = pin.SE3(src[e].placement)
            gos[e].placement = Mb
            geo = gos[e].geometry
            geo.computeLocalAABB()
            a, b = np.array(geo.aabb_local.min_), np.array(geo.aabb_local.max_)
            corners = np.array([[(a, b)[c >> d & 1][d] for d in range(3)] for c in range(8)])
            pts = corners @ Mb.rotation.T + Mb.translation  # (8, 3)
            lo.append(pts.min(axis=0))
            hi.append(pts.max(axis=0))
        self._env_lo = np.array(lo).reshape(-1, 3)
        self._env_hi = np.array(hi).reshape(-1, 3)
        self._base_ref = base

    def _centres(self) -> NDArray[np.float64]:
        """Bounding-sphere centres of the robot geometries in the base frame, (n_robot, 3)."""
        oMi = self.data.oMi
        H = np.array([oMi[j].homogeneous for j in self._joint_list])  # (nj, 4, 4)
        Hs = H[self._slot_mov]  # (n_moving, 4, 4)
        c = self._c_fixed.copy()
        c[self._mov] = (Hs[:, :3, :3] @ self._c_mov)[:, :, 0] + Hs[:, :3, 3]
        return c

    def candidates(self, q: NDArray, detection: float) -> NDArray[np.int64]:
        """Pair indices (of :attr:`geom_model`) whose lower bound is below ``detection``.

        Temporal coherence: the bounds of the last full pass stay valid, lowered by how far
        any point of the robot may have moved since (the joint travel ``Σ‖Δq‖₁`` times the
        arm's span; twice for a self pair), until that reaches ``SLACK``; a pair whose exact
        distance was computed since has that distance as its bound.
        """
        base_moved = self.robot.base is not self._base_ref
        self._update_base()
        pin.forwardKinematics(self.model, self.data, q)
        if self._lb is not None and not base_moved:
            self._travel += float(np.abs(q - self._q_last).sum()) * self._span
            self._q_last = q.copy()
            if self._travel < self.SLACK:
                return self._order[self._lb - self._travel * self._both < detection]
        c = self._centres()
        a, b = self._pa, self._pb
        lb = np.empty(len(a))
        ne = self._n_env
        if ne:
            ca = c[a[:ne]]
            k = b[:ne] - self._n_robot
            v = ca - np.minimum(np.maximum(ca, self._env_lo[k]), self._env_hi[k])
            lb[:ne] = np.sqrt((v * v).sum(axis=1)) - self._radii[a[:ne]]
        if len(a) > ne:
            sa, sb = a[ne:], b[ne:]
            v = c[sa] - c[sb]
            lb[ne:] = np.sqrt((v * v).sum(axis=1)) - self._radii[sa] - self._radii[sb]
        self._lb, self._q_last, self._travel = lb, q.copy(), 0.0
        return self._order[lb < detection]

    def distances(self, q: ArrayLike, *, detection: float = 0.10) -> list[PairDistance]:
        """The pairs within ``detection`` [m] at ``q`` (nq,), world frame.

        As ``CollisionChecker.distances``, on the hulls; not sorted.
        """
        q = np.asarray(q, dtype=float)
        near = self.candidates(q, detection)
        out: list[PairDistance] = []
        if not len(near):
            return out
        gm, gd = self.geom_model, self.geom_data
        pin.updateGeometryPlacements(self.model, self.data, gm, gd)
        B = None if self.robot._base_se3 is None else self.robot.base_se3
        near = near.tolist()
        every = []
        for k in near:
            res = pin.computeDistance(gm, gd, k)
            d = res.min_distance
            every.append(d)
            if d >= detection:
                continue
            p1, p2 = res.getNearestPoint1(), res.getNearestPoint2()  # fresh arrays
            n = res.normal.copy()  # a view into the result; from the robot link to the other
            if B is not None:
                p1, p2, n = B.act(p1), B.act(p2), B.rotation @ n
            i, j = self._pa_of[k], self._pb_of[k]
            out.append(PairDistance(d, p1, p2, n, self.names[i], self.names[j],
                                    self.joints[i], self.joints[j]))
        self._tighten(near, every)
        return out

    def _tighten(self, pairs: list, dists: list) -> None:
        """Raise the bounds of just-computed pairs to their exact distances.

        A distance moves no faster than the points, so ``d − travel·span`` stays a lower bound.
        """
        if self._lb is None or not pairs:
            return
        pos = self._pos[pairs]
        self._lb[pos] = np.maximum(self._lb[pos],
                                   np.asarray(dists) + self._travel * self._both[pos])

    def distance_arrays(self, q: ArrayLike, *, detection: float = 0.10):
        """The pairs within ``detection`` [m] at ``q`` (nq,) as base-frame arrays.

        In the robot's **base** frame (the controller's), for
        :class:`CollisionAvoidanceLimit`'s fast path.

        Returns
        -------
        d : ndarray of shape (m,)
        point_robot, point_other, normal : ndarray of shape (m, 3)
        joint_robot, joint_other : ndarray of shape (m,), int
        """
        q = np.asarray(q, dtype=float)
        near = self.candidates(q, detection).tolist()
        ds, p1, p2, n, idx, every = [], [], [], [], [], []
        if near:
            gm, gd = self.geom_model, self.geom_data
            pin.updateGeometryPlacements(self.model, self.data, gm, gd)
            for pk in near:
                res = pin.computeDistance(gm, gd, pk)
                d = res.min_distance
                every.append(d)
                if d < detection:
                    ds.append(d)
                    p1.append(res.getNearestPoint1())
                    p2.append(res.getNearestPoint2())
                    n.append(res.normal.copy())
                    idx.append(pk)
        self._tighten(near, every)
        if not ds:
            z = np.zeros((0, 3))
            return np.zeros(0), z, z, z, np.zeros(0, int), np.zeros(0, int)
        return (np.array(ds), np.array(p1), np.array(p2), np.array(n), self._ja[idx],
                self._jb[idx])

    def is_clear(self, q: ArrayLike, margin: float = 0.01) -> bool:
        """No pair closer than ``margin`` [m] at ``q`` (nq,), on the hulls.

        A validity checker for a planner that leaves the collision limit room.

        coal's collision test with a security margin on every pair, in C++ (Pinocchio's
        ``computeCollisions``), stopping at the first pair within the margin.
        """
        self._update_base()
        gd = self.geom_data
        if margin != self._margin:
            for req in gd.collisionRequests:
                req.security_margin = float(margin)
            self._margin = margin
        pin.updateGeometryPlacements(self.model, self.data, self.geom_model, gd,
                                     np.asarray(q, dtype=float))
        return not pin.computeCollisions(self.geom_model, gd, True)


def default_limits(robot) -> tuple:
    """The controller's default limits: ``(ConfigurationLimit, VelocityLimit)`` of ``robot``."""
    return (ConfigurationLimit(robot.q_min, robot.q_max), VelocityLimit(robot.v_max))


def collision_limit(checker, *, gain: float = 0.5, d_min: float = 0.012,
                    detection: float = 0.10, max_pairs: int = 8) -> CollisionAvoidanceLimit:
    """The collision limit for a scene.

    The damper over :class:`ConvexPairDistances` of ``checker`` (a
    :class:`~graspplan.robot.collision.CollisionChecker`).

    Use it as ``QPController(robot, dt, limits=default_limits(robot) +
    (collision_limit(checker),))``.
    """
    return CollisionAvoidanceLimit(checker.robot, ConvexPairDistances(checker), gain=gain,
                                   d_min=d_min, detection=detection, max_pairs=max_pairs)
