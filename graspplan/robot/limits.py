"""Limits of the QP controller: each one linear inequalities ``G q̇ ≤ h`` on joint velocities.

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

      \\dot d = n^\\top (J_2(p_2) - J_1(p_1))\\,\\dot q \\ge -\\gamma \\frac{d - d_{min}}{\\Delta t}
      \\quad\\Longleftrightarrow\\quad
      -n^\\top (J_2 - J_1)\\,\\dot q \\le \\gamma \\frac{d - d_{min}}{\\Delta t}

  (``h = 0`` once ``d ≤ d_min``: the pair may not get closer). ``J_k(p) = J_v − [p − o_k]_× J_ω``
  is the Jacobian of the point ``p`` fixed to joint ``k`` (``J_v, J_ω`` the joint's
  LOCAL_WORLD_ALIGNED Jacobian at its origin ``o_k``; zero for the world). Rows of inactive
  pairs have ``h = ∞``. The distances come from a provider with
  ``distances(q, detection=...) -> list[PairDistance]`` (the scene's ``CollisionChecker``, or
  :class:`ConvexPairDistances` here).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple, Protocol

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from graspplan.errors import InputError

__all__ = [
    "Constraint",
    "ConfigurationLimit",
    "VelocityLimit",
    "AccelerationLimit",
    "CollisionAvoidanceLimit",
    "PairDistance",
    "DistanceProvider",
    "ConvexPairDistances",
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
    """``|q̇ − q̇_prev| ≤ a_max dt``, with ``a_max`` of shape (nv,); no bound without
    ``q̇_prev``."""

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


class PairDistance(NamedTuple):
    """The distance of one robot–environment or self pair (world frame, SI)."""

    distance: float
    """[m] signed distance (negative: penetration)."""
    point_robot: NDArray[np.float64]
    """Shape (3,): the nearest point on the robot link."""
    point_other: NDArray[np.float64]
    """Shape (3,): the nearest point on the other body."""
    normal: NDArray[np.float64]
    """Shape (3,): unit normal from the robot to the other body."""
    robot_link: str
    other: str
    joint_robot: int
    """Pinocchio joint id of the robot link (reduced model)."""
    joint_other: int
    """Pinocchio joint id of the other body (0: the world or the fixed base)."""


class DistanceProvider(Protocol):
    """Anything with the scene ``CollisionChecker``'s ``distances`` method."""

    def distances(self, q: NDArray, *, detection: float = 0.10) -> list[PairDistance]: ...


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
        self.last_pairs: list[PairDistance] = []
        """The pairs the last call used (nearest first)."""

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
        """``Constraint(G (max_pairs, nv), h (max_pairs,))``; ``data`` after
        ``computeJointJacobians(model, data, q)``."""
        G = np.zeros((self.dim, model.nv))
        h = np.full(self.dim, np.inf)
        pairs = self.provider.distances(q, detection=self.detection)
        if len(pairs) > self.dim:
            pairs = sorted(pairs, key=lambda p: p.distance)[: self.dim]
        self.last_pairs = pairs
        B = None if self.robot._base_se3 is None else self.robot.base_se3
        jac: dict[int, NDArray] = {}
        for i, pd in enumerate(pairs):
            n, p1, p2 = pd.normal, pd.point_robot, pd.point_other
            if B is not None:  # world -> base frame
                n, p1, p2 = B.rotation.T @ n, B.actInv(p1), B.actInv(p2)
            row = G[i]
            for joint, p, sign in ((pd.joint_robot, p1, 1.0), (pd.joint_other, p2, -1.0)):
                if joint == 0:
                    continue
                Jj = jac.get(joint)
                if Jj is None:
                    Jj = jac[joint] = pin.getJointJacobian(model, data, joint,
                                                           pin.LOCAL_WORLD_ALIGNED)
                # nᵀ J(p) = nᵀ J_v + (r × n)ᵀ J_ω with r = p − o_joint; G = −nᵀ(J₂ − J₁)
                r = p - data.oMi[joint].translation
                rxn = (r[1] * n[2] - r[2] * n[1], r[2] * n[0] - r[0] * n[2],
                       r[0] * n[1] - r[1] * n[0])
                row += sign * np.dot((n[0], n[1], n[2], *rxn), Jj)
            gap = pd.distance - self.d_min
            h[i] = self.gain * gap / dt if gap > 0 else 0.0
        return Constraint(G, h)


# --------------------------------------------------------------------------------------------
# A small distance provider over pin.GeometryModel + coal (until the scene's CollisionChecker)
# --------------------------------------------------------------------------------------------
def robot_collision_model(robot) -> pin.GeometryModel:
    """The robot's URDF collision geometry for its reduced model (meshes as convex hulls)."""
    import coal

    b = robot._built
    full, col = pin.buildModelsFromUrdf(str(b.urdf), package_dirs=robot.package_dirs,
                                        geometry_types=pin.GeometryType.COLLISION)
    if b.locked_ids:
        _, (col,) = pin.buildReducedModel(full, [col], list(b.locked_ids), b.q_full_ref)
    for g in col.geometryObjects:
        geo = g.geometry
        if isinstance(geo, coal.BVHModelBase):
            geo.buildConvexRepresentation(False)
            g.geometry = geo.convex  # conservative: the hull contains the mesh
    return col


def _bounding_sphere(geo) -> tuple[NDArray, float]:
    """A sphere (centre in the geometry's frame (3,), radius) containing ``geo``."""
    import coal

    if isinstance(geo, coal.Box):
        return np.zeros(3), float(np.linalg.norm(geo.halfSide))
    if isinstance(geo, coal.Sphere):
        return np.zeros(3), float(geo.radius)
    if isinstance(geo, (coal.Cylinder, coal.Capsule)):
        return np.zeros(3), float(math.hypot(geo.halfLength, geo.radius) + geo.radius)
    pts = np.asarray(geo.points()) if callable(getattr(geo, "points", None)) else None
    if pts is None:
        pts = np.array([geo.points(i) for i in range(geo.num_points)])
    c = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    return c, float(np.max(np.linalg.norm(pts - c, axis=1)))


class ConvexPairDistances:
    """Distances of robot–obstacle and self pairs with coal, for the collision limit.

    The robot's links are their convex hulls (conservative: a hull contains its mesh);
    obstacles are coal primitives fixed in the world, added to one ``pin.GeometryModel`` with
    the robot's links. A pair is evaluated (``pin.computeDistance``) only when a cheap lower
    bound — the link's bounding sphere against the obstacle's AABB, or two bounding spheres —
    is below the detection distance.

    Parameters
    ----------
    robot : Robot
        Its ``base`` is read on every call.
    obstacles : sequence of (name, coal.CollisionGeometry, pin.SE3)
        World-frame placements.
    self_collision : bool
        Add self pairs of links at least 3 joints apart along the chain.
    exclude : sequence of (str, str)
        ``(link-name prefix, obstacle name)`` pairs left out (e.g. the fingers and the
        grasped object).
    """

    def __init__(self, robot, obstacles: Sequence[tuple[str, object, pin.SE3]] = (), *,
                 self_collision: bool = True, exclude: Sequence[tuple[str, str]] = ()):
        self.robot = robot
        self.model = robot.model
        gm = robot_collision_model(robot)
        n_robot = len(gm.geometryObjects)
        gos = list(gm.geometryObjects)
        self.names = [g.name for g in gos]
        self.joints = [int(g.parentJoint) for g in gos]
        spheres = [_bounding_sphere(g.geometry) for g in gos]
        # bounding-sphere centres in their joint's frame, radii
        self._c_joint = np.array([g.placement.act(c) for g, (c, _) in zip(gos, spheres)])
        self._radii = np.array([r for _, r in spheres])
        self._world = []  # (name, geometry, world placement)
        for name, geo, M in obstacles:
            self._world.append((str(name), geo, pin.SE3(M)))
            gm.addGeometryObject(pin.GeometryObject(str(name), 0, pin.SE3(M), geo))
            self.names.append(str(name))
            self.joints.append(0)
        pairs = []
        for i in range(n_robot):
            if self.joints[i] == 0:
                continue
            for k, (name, _, _) in enumerate(self._world):
                if any(self.names[i].startswith(p) and name == o for p, o in exclude):
                    continue
                pairs.append((i, n_robot + k))
        self._n_env = len(pairs)
        if self_collision:
            for i in range(n_robot):
                for j in range(i + 1, n_robot):
                    if abs(self.joints[i] - self.joints[j]) >= 3:
                        pairs.append((i, j))
        for i, j in pairs:
            gm.addCollisionPair(pin.CollisionPair(i, j))
        self.geom_model = gm
        self.geom_data = pin.GeometryData(gm)
        self.data = robot.model.createData()
        pa = np.array(pairs, dtype=int).reshape(-1, 2)
        self._pa, self._pb = pa[:, 0], pa[:, 1]
        self._joint_list = sorted({self.joints[i] for i in range(n_robot)} - {0})
        slot = {j: s for s, j in enumerate(self._joint_list)}
        self._slot = np.array([slot.get(self.joints[i], -1) for i in range(n_robot)])
        self._mov = np.flatnonzero(self._slot >= 0)  # robot geometries on moving joints
        self._slot_mov = self._slot[self._mov]
        self._c_mov = self._c_joint[self._mov][:, :, None]  # (n_moving, 3, 1)
        self._c_fixed = self._c_joint.copy()  # the base-fixed ones stay in the base frame
        self._n_robot = n_robot
        self._base_key = None

    def _update_base(self) -> None:
        """Place the obstacles in the base frame (the model's frame) when the base moved."""
        base = self.robot.base
        if self._base_key is not None and np.array_equal(self._base_key, base):
            return
        B = self.robot.base_se3
        lo, hi = [], []
        for k, (_, geo, M) in enumerate(self._world):
            Mb = B.actInv(M)
            self.geom_model.geometryObjects[self._n_robot + k].placement = Mb
            geo.computeLocalAABB()
            a, b = np.array(geo.aabb_local.min_), np.array(geo.aabb_local.max_)
            corners = np.array([[(a, b)[c >> d & 1][d] for d in range(3)] for c in range(8)])
            pts = corners @ Mb.rotation.T + Mb.translation  # (8, 3)
            lo.append(pts.min(axis=0))
            hi.append(pts.max(axis=0))
        self.geom_data = pin.GeometryData(self.geom_model)
        self._env_lo = np.array(lo).reshape(-1, 3)
        self._env_hi = np.array(hi).reshape(-1, 3)
        self._base_key = np.array(base)

    def _centres(self) -> NDArray[np.float64]:
        """Bounding-sphere centres of the robot geometries in the base frame, (n_robot, 3)."""
        oMi = self.data.oMi
        H = np.array([oMi[j].homogeneous for j in self._joint_list])  # (nj, 4, 4)
        Hs = H[self._slot_mov]  # (n_moving, 4, 4)
        c = self._c_fixed.copy()
        c[self._mov] = (Hs[:, :3, :3] @ self._c_mov)[:, :, 0] + Hs[:, :3, 3]
        return c

    def candidates(self, q: NDArray, detection: float) -> NDArray[np.int64]:
        """Indices of the pairs whose lower bound is below ``detection`` (after FK at ``q``)."""
        self._update_base()
        pin.forwardKinematics(self.model, self.data, q)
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
        return np.flatnonzero(lb < detection)

    def distances(self, q: NDArray, *, detection: float = 0.10) -> list[PairDistance]:
        """The pairs within ``detection`` [m] at ``q`` (nq,), world frame."""
        q = np.asarray(q, dtype=float)
        near = self.candidates(q, detection)
        out: list[PairDistance] = []
        if not len(near):
            return out
        gm, gd = self.geom_model, self.geom_data
        pin.updateGeometryPlacements(self.model, self.data, gm, gd)
        B = None if self.robot._base_se3 is None else self.robot.base_se3
        for k in near:
            res = pin.computeDistance(gm, gd, int(k))
            d = res.min_distance
            if d >= detection:
                continue
            p1, p2 = res.getNearestPoint1(), res.getNearestPoint2()
            n = res.normal  # coal: from the first object (the robot link) to the second
            if B is not None:
                p1, p2, n = B.act(p1), B.act(p2), B.rotation @ n
            i, j = int(self._pa[k]), int(self._pb[k])
            out.append(PairDistance(float(d), np.array(p1), np.array(p2), np.array(n),
                                    self.names[i], self.names[j], self.joints[i],
                                    self.joints[j]))
        return out

    def is_free(self, q: NDArray) -> bool:
        """No pair in contact at ``q`` (nq,): a validity checker for the planner (coal's
        collision test, stopping at the first contact)."""
        self._update_base()
        q = np.asarray(q, dtype=float)
        pin.updateGeometryPlacements(self.model, self.data, self.geom_model, self.geom_data, q)
        return not pin.computeCollisions(self.geom_model, self.geom_data, True)
