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
        [m] the clearance to keep (≥ 1 cm in graspplan's reach).
    detection : float
        [m] pairs farther than this are inactive.
    max_pairs : int
        Rows of the limit (the nearest pairs are kept).
    """

    def __init__(self, robot, provider: DistanceProvider, *, gain: float = 0.5,
                 d_min: float = 0.01, detection: float = 0.10, max_pairs: int = 8):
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
        pairs = sorted(pairs, key=lambda p: p.distance)[: self.dim]
        self.last_pairs = pairs
        base = self.robot.base_se3
        Rt, t = base.rotation.T, base.translation
        for i, pd in enumerate(pairs):
            n = Rt @ pd.normal  # base axes
            p1 = Rt @ (pd.point_robot - t)
            p2 = Rt @ (pd.point_other - t)
            J1 = self.point_jacobian(model, data, pd.joint_robot, p1)
            J2 = self.point_jacobian(model, data, pd.joint_other, p2)
            G[i] = -np.dot(n, J2 - J1)  # ḋ = nᵀ(J₂ − J₁) q̇ ≥ −γ (d − d_min)/dt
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

    The robot's links are their convex hulls; obstacles are coal primitives fixed in the
    world. A pair is evaluated only when a cheap lower bound (link bounding sphere against the
    obstacle's world AABB, or two spheres) is below the detection distance.

    Parameters
    ----------
    robot : Robot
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
        import coal

        self._coal = coal
        self.robot = robot
        self.model = robot.model
        self.geom_model = robot_collision_model(robot)
        self.data = robot.model.createData()
        self.geom_data = pin.GeometryData(self.geom_model)
        gos = list(self.geom_model.geometryObjects)
        self.links = [g.name for g in gos]
        self.joints = np.array([g.parentJoint for g in gos])
        spheres = [_bounding_sphere(g.geometry) for g in gos]
        self._centres = np.array([c for c, _ in spheres])  # (n_geom, 3), geometry frame
        self._radii = np.array([r for _, r in spheres])
        self.obstacles = []
        for name, geo, M in obstacles:
            geo.computeLocalAABB()
            aabb = coal.computeBV(geo, coal.Transform3s(M.rotation, M.translation))
            self.obstacles.append((str(name), geo, pin.SE3(M), coal.Transform3s(
                M.rotation, M.translation), np.array(aabb.min_), np.array(aabb.max_)))
        env = []
        for i, g in enumerate(gos):
            if g.parentJoint == 0:
                continue
            for k, ob in enumerate(self.obstacles):
                if any(g.name.startswith(p) and ob[0] == o for p, o in exclude):
                    continue
                env.append((i, k))
        self._env = env
        self._env_i = np.array([i for i, _ in env], dtype=int)
        self._env_lo = np.array([self.obstacles[k][4] for _, k in env]).reshape(-1, 3)
        self._env_hi = np.array([self.obstacles[k][5] for _, k in env]).reshape(-1, 3)
        self_pairs = []
        if self_collision:
            for i in range(len(gos)):
                for j in range(i + 1, len(gos)):
                    if abs(int(self.joints[i]) - int(self.joints[j])) >= 3:
                        self_pairs.append((i, j))
        self._self = np.array(self_pairs, dtype=int).reshape(-1, 2)
        self._req = coal.DistanceRequest()
        self._res = coal.DistanceResult()

    def _world_geoms(self, q):
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateGeometryPlacements(self.model, self.data, self.geom_model, self.geom_data)
        base = self.robot.base_se3
        oMg = [base * M for M in self.geom_data.oMg]
        centres = np.array([M.act(c) for M, c in zip(oMg, self._centres)])
        return oMg, centres

    def _pair(self, geo1, T1, geo2, T2):
        res = self._res
        res.clear()
        d = self._coal.distance(geo1, T1, geo2, T2, self._req, res)
        p1 = np.array(res.getNearestPoint1())
        p2 = np.array(res.getNearestPoint2())
        nrm = np.array(res.normal)  # coal: from object 1 to object 2
        nn = np.linalg.norm(nrm)
        if nn > 0:
            nrm = nrm / nn
        else:  # pragma: no cover - touching exactly
            v = p2 - p1
            nrm = v / max(np.linalg.norm(v), 1e-12)
        return float(d), p1, p2, nrm

    def distances(self, q: NDArray, *, detection: float = 0.10) -> list[PairDistance]:
        """The pairs within ``detection`` [m] at ``q`` (nq,), world frame."""
        coal = self._coal
        oMg, centres = self._world_geoms(np.asarray(q, dtype=float))
        out: list[PairDistance] = []
        if len(self._env):
            c = centres[self._env_i]
            gap = np.linalg.norm(c - np.clip(c, self._env_lo, self._env_hi), axis=1)
            near = np.flatnonzero(gap - self._radii[self._env_i] < detection)
            for k in near:
                i, o = self._env[k]
                name, geo, _, T_o, _, _ = self.obstacles[o]
                M = oMg[i]
                d, p1, p2, nrm = self._pair(self.geom_model.geometryObjects[i].geometry,
                                            coal.Transform3s(M.rotation, M.translation),
                                            geo, T_o)
                if d < detection:
                    out.append(PairDistance(d, p1, p2, nrm, self.links[i], name,
                                            int(self.joints[i]), 0))
        if len(self._self):
            a, b = self._self[:, 0], self._self[:, 1]
            gap = (np.linalg.norm(centres[a] - centres[b], axis=1) - self._radii[a]
                   - self._radii[b])
            for k in np.flatnonzero(gap < detection):
                i, j = int(a[k]), int(b[k])
                Mi, Mj = oMg[i], oMg[j]
                gi = self.geom_model.geometryObjects[i].geometry
                gj = self.geom_model.geometryObjects[j].geometry
                d, p1, p2, nrm = self._pair(gi, coal.Transform3s(Mi.rotation, Mi.translation),
                                            gj, coal.Transform3s(Mj.rotation, Mj.translation))
                if d < detection:
                    out.append(PairDistance(d, p1, p2, nrm, self.links[i], self.links[j],
                                            int(self.joints[i]), int(self.joints[j])))
        return out

    def is_free(self, q: NDArray, margin: float = 0.0) -> bool:
        """No pair closer than ``margin`` [m] (a validity checker for the planner)."""
        return all(p.distance > margin for p in self.distances(q, detection=margin + 1e-9))
