"""The benchmark's own collision truth: coal on the URDF's original collision geometry.

Nothing here goes through ``graspplan.scene`` or ``graspplan.robot.collision`` /
``graspplan.robot.limits``. The full URDF is loaded with Pinocchio
(``pin.buildModelsFromUrdf(..., geometry_types=pin.GeometryType.COLLISION)``: meshes as
meshes, coal ``BVHModelOBBRSS``), the locked joints (the Panda's fingers) at the robot file's
values, and one ``GeometryModel`` holds the robot's geometry plus the scene as coal primitives
fixed to the universe:

- **self** pairs: every pair of robot geometries, minus the SRDF's disabled pairs, minus
  adjacent links (the same joint, or joined by one joint, directly or through joints without
  geometry, as in MoveIt);
- **table**: a 20 m x 20 m x 1 m box with its top at ``table`` against every geometry not
  fixed to the base (joint 0);
- **obstacles**: every robot geometry against every obstacle.

A configuration touches when ``pin.computeCollisions`` reports a pair (distance <= 0).

Dense path verification (:meth:`Truth.first_hit`): along a straight joint segment no point of a
link moves more than ``B = sum_j |dq_j| r_j``, where ``r_j`` (the reach of joint ``j``) bounds
the distance from joint ``j``'s origin to any vertex of the geometry it moves (the triangle
inequality along the chain: config-independent). The segment is checked at configurations no
more than ``step`` (1 mm) of that bound apart; a stretch is skipped only when it is *proven*
free: ``pin.computeCollisions`` with a security margin ``m`` (every pair > ``m`` apart) at its
start proves free the next ``m`` of motion (an obstacle does not move; a self pair moves
relative to itself by at most ``B`` when every moving joint between its links is on one chain,
as on these serial arms, else ``m / 2``). Where the margin test fails the checks are 1 mm
apart, so the result is at least as strict as checking every 1 mm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin

#: [m] the dense-check step: no link point moves more than this between two checks.
STEP = 1e-3
#: [m] security margins tried, largest first, to skip stretches proven free.
MARGINS = (0.08, 0.02, 0.005)


def _tf(R, p) -> pin.SE3:
    return pin.SE3(np.asarray(R, float), np.asarray(p, float))


def _quat_to_R(qw, qx, qy, qz) -> np.ndarray:
    return pin.Quaternion(float(qw), float(qx), float(qy), float(qz)).normalized().matrix()


def coal_shape(spec: dict):
    """A coal primitive from a scene-document shape ``{"kind", size / radius / length}``."""
    k = spec["kind"]
    if k == "box":
        return coal.Box(*map(float, spec["size"]))
    if k == "cylinder":
        return coal.Cylinder(float(spec["radius"]), float(spec["length"]))
    if k == "sphere":
        return coal.Sphere(float(spec["radius"]))
    if k == "capsule":
        return coal.Capsule(float(spec["radius"]), float(spec["length"]))
    raise ValueError(f"unsupported shape kind {k!r}")


def _vertices(geometry) -> np.ndarray:
    """The vertices (n, 3) of a coal geometry in its own frame (primitives: their corners)."""
    if isinstance(geometry, coal.Box):
        h = np.asarray(geometry.halfSide)
        return np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h
    if isinstance(geometry, coal.Sphere):
        return np.full((1, 3), 0.0) + geometry.radius * np.eye(3)[[0]]  # |v| = radius
    if isinstance(geometry, (coal.Cylinder, coal.Capsule)):
        r, h = geometry.radius, geometry.halfLength
        extra = r if isinstance(geometry, coal.Capsule) else 0.0
        return np.array([[r, 0.0, h + extra], [r, 0.0, -h - extra]])  # bounding radius
    v = np.asarray(geometry.vertices(), float)
    if v.ndim != 2 or v.shape[1] != 3 or len(v) == 0:
        raise ValueError(f"cannot read the vertices of {type(geometry).__name__}")
    return v


@dataclass
class Hit:
    """Where a verified path touches."""

    segment: int
    """Index of the path segment (or trajectory sample interval)."""
    s: float
    """Fraction along the segment."""
    q: np.ndarray
    pairs: list
    """``"link - obstacle"`` names of the touching pairs."""


class RobotTruth:
    """The robot side of the truth, built once per robot."""

    def __init__(self, robot):
        full, geom = pin.buildModelsFromUrdf(str(robot.urdf_path),
                                             package_dirs=robot.package_dirs,
                                             geometry_types=pin.GeometryType.COLLISION)
        self.robot, self.full, self.geom = robot, full, geom
        self.arm_joint = [full.getJointId(n) for n in robot.joint_names]
        self.arm_idx = np.array([full.joints[j].idx_q for j in self.arm_joint])
        if any(full.joints[j].nq != 1 for j in self.arm_joint):
            raise ValueError("the benchmark's check handles one-coordinate joints only")
        self.q_full = pin.neutral(full)
        for n, v in robot.spec.cfg.get("locked_joints", {}).items():
            self.q_full[full.joints[full.getJointId(n)].idx_q] = float(v)
        grip = robot.gripper
        if grip is not None:
            for n, v in zip(grip.joints, grip.open):
                self.q_full[full.joints[full.getJointId(n)].idx_q] = float(v)
        ng = len(geom.geometryObjects)
        self.n_robot = ng
        # self pairs: all, minus the SRDF's disabled pairs, minus adjacent links
        geom.addAllCollisionPairs()
        if robot.srdf_path is not None:
            pin.removeCollisionPairs(full, geom, str(robot.srdf_path))
        has_geom = {go.parentJoint for go in geom.geometryObjects}

        def geo_parent(j):  # the nearest ancestor joint carrying geometry (0: the base)
            p = full.parents[j]
            while p != 0 and p not in has_geom:
                p = full.parents[p]
            return p

        pairs = []
        for cp in geom.collisionPairs:
            a = geom.geometryObjects[cp.first].parentJoint
            b = geom.geometryObjects[cp.second].parentJoint
            if a == b or geo_parent(a) == b or geo_parent(b) == a:
                continue
            pairs.append((cp.first, cp.second))
        self.self_pairs = pairs
        # a self pair's relative motion is bounded by B (no 2 B) when every moving joint
        # between its links lies on one chain: one link's arm owner an ancestor of the other's
        arm = set(self.arm_joint)

        def owner(j):
            while j != 0 and j not in arm:
                j = full.parents[j]
            return j

        def ancestors(j):
            out = {j}
            while j != 0:
                j = full.parents[j]
                out.add(j)
            return out

        self.serial = all(
            owner(geom.geometryObjects[a].parentJoint)
            in ancestors(owner(geom.geometryObjects[b].parentJoint))
            or owner(geom.geometryObjects[b].parentJoint)
            in ancestors(owner(geom.geometryObjects[a].parentJoint))
            for a, b in pairs)
        self.names = [go.name for go in geom.geometryObjects]
        self.on_base = [go.parentJoint == 0 for go in geom.geometryObjects]
        self.reach = self._reach()

    def _reach(self) -> np.ndarray:
        """r_j (nq,) [m]: a bound on the distance from arm joint j's origin to any vertex of
        the geometry it moves, valid in every configuration.
        """
        full, geom = self.full, self.geom
        data = full.createData()
        pin.forwardKinematics(full, data, self.q_full)
        gdata = pin.GeometryData(geom)
        pin.updateGeometryPlacements(full, data, geom, gdata)
        arm = set(self.arm_joint)

        def arm_owner(j):  # the deepest arm joint that moves joint j (0: none)
            while j != 0 and j not in arm:
                j = full.parents[j]
            return j

        reach = np.zeros(len(self.arm_joint))
        for gi, go in enumerate(geom.geometryObjects):
            k = arm_owner(go.parentJoint)
            if k == 0:
                continue
            # the vertices in joint k's frame (fixed: only locked joints lie between)
            M = data.oMi[k].inverse() * gdata.oMg[gi]
            v = _vertices(go.geometry) @ M.rotation.T + M.translation
            rv = float(np.max(np.linalg.norm(v, axis=1)))
            # up the chain: r_j <= |o_{j+1} - o_j| + ... + |o_k - o_{k-1}| + |v|_k
            chain, j = rv, k
            while j != 0:
                if j in arm:
                    i = self.arm_joint.index(j)
                    reach[i] = max(reach[i], chain)
                chain += float(np.linalg.norm(full.jointPlacements[j].translation))
                j = full.parents[j]
        return reach

    def scene(self, doc: dict) -> Truth:
        """The truth for one scene document (``{"table": z, "box": [...], ...}``)."""
        return Truth(self, doc)


class Truth:
    """The exact check of one scene: robot geometry + the scene's primitives."""

    def __init__(self, rt: RobotTruth, doc: dict):
        self.rt = rt
        geom = pin.GeometryModel()
        for go in rt.geom.geometryObjects:
            geom.addGeometryObject(go.copy())
        env = []
        table = doc.get("table")
        if table is not None:
            env.append(("table", coal.Box(20.0, 20.0, 1.0),
                        _tf(np.eye(3), [0.0, 0.0, float(table) - 0.5]), True))
        for kind in ("box", "cylinder", "sphere", "capsule"):
            for i, item in enumerate(doc.get(kind, [])):
                p = item["pose"]
                env.append((item.get("name", f"{kind}[{i}]"),
                            coal_shape({"kind": kind, **item}),
                            _tf(_quat_to_R(*p[3:]), p[:3]), bool(item.get("support", False))))
        pairs = list(rt.self_pairs)
        for name, shape, M, support in env:
            gid = geom.addGeometryObject(pin.GeometryObject(name, 0, M, shape))
            for gi in range(rt.n_robot):
                if support and rt.on_base[gi]:
                    continue
                pairs.append((gi, gid))
        for a, b in pairs:
            geom.addCollisionPair(pin.CollisionPair(a, b))
        self.geom = geom
        self.names = [go.name for go in geom.geometryObjects]
        self.is_self = np.array([b < rt.n_robot for a, b in pairs])
        self.data = rt.full.createData()
        self.gdata = pin.GeometryData(geom)
        # one GeometryData per security margin
        self.margin_data = []
        for m in MARGINS:
            gd = pin.GeometryData(geom)
            for k in range(len(pairs)):
                gd.collisionRequests[k].security_margin = m
            self.margin_data.append(gd)
        self.checks = 0

    def _full(self, q) -> np.ndarray:
        qf = self.rt.q_full.copy()
        qf[self.rt.arm_idx] = q
        return qf

    def touches(self, q) -> bool:
        """Some pair is in contact (distance <= 0) at arm configuration ``q``."""
        self.checks += 1
        return bool(pin.computeCollisions(self.rt.full, self.data, self.geom, self.gdata,
                                          self._full(q), True))

    def free(self, q) -> bool:
        return not self.touches(q)

    def contacts(self, q) -> list[str]:
        """The names ``"a - b"`` of every touching pair at ``q``."""
        pin.computeCollisions(self.rt.full, self.data, self.geom, self.gdata, self._full(q),
                              False)
        out = []
        for k, cp in enumerate(self.geom.collisionPairs):
            if self.gdata.collisionResults[k].isCollision():
                out.append(f"{self.names[cp.first]} - {self.names[cp.second]}")
        return out

    def distance(self, q) -> float:
        """The smallest pair distance at ``q`` [m] (coal on the meshes; <= 0 in contact)."""
        pin.computeDistances(self.rt.full, self.data, self.geom, self.gdata, self._full(q))
        return float(min(r.min_distance for r in self.gdata.distanceResults))

    def _proven_free(self, q, first: int = 0) -> tuple[float, int]:
        """([m] a stretch of link-point motion from ``q`` proven free, the margin level that
        proved it); ``(0, len(MARGINS))`` when none did. Levels from ``first`` (coarsest 0).
        """
        qf = self._full(q)
        for k in range(first, len(MARGINS)):
            self.checks += 1
            if not pin.computeCollisions(self.rt.full, self.data, self.geom,
                                         self.margin_data[k], qf, True):
                # every pair > m apart: an obstacle stays, a self pair's relative motion is
                # at most B on a serial chain (2 B when both links move independently)
                return (MARGINS[k] if self.rt.serial else MARGINS[k] / 2), k
        return 0.0, len(MARGINS)

    def first_hit(self, path, step: float = STEP) -> Hit | None:
        """The first touching configuration along the polyline ``path`` (k, nq), or None.

        The polyline is walked by its link-point motion bound (``sum_j |dq_j| r_j`` per
        segment, additive along it): configurations are checked no more than ``step`` [m]
        apart, from the start to the end (both checked), except over stretches proven free
        (module docstring).
        """
        p = np.asarray(path, float)
        seg = np.sum(np.abs(np.diff(p, axis=0)) * self.rt.reach, axis=1)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        total = float(cum[-1])
        s, level = 0.0, len(MARGINS) - 1
        while True:
            i = min(int(np.searchsorted(cum, s, side="right")) - 1, len(seg) - 1)
            i = max(i, 0)
            f = 0.0 if seg.size == 0 or seg[i] <= 0 else (s - cum[i]) / seg[i]
            q = p[i] + f * (p[i + 1] - p[i]) if seg.size else p[0]
            ahead, k = self._proven_free(q, max(0, level - 1))
            if ahead <= 0.0:
                if self.touches(q):
                    return Hit(i, f, q, self.contacts(q))
                ahead = step
            level = k if k < len(MARGINS) else len(MARGINS) - 1
            if s >= total:
                return None
            s = min(s + max(ahead, step), total)


def segment_count(path, reach, step: float = STEP) -> int:
    """The number of checks a plain 1 mm grid would need on ``path`` (for the report)."""
    p = np.asarray(path, float)
    return int(sum(max(1, math.ceil(float(np.sum(np.abs(b - a) * reach)) / step))
                   for a, b in zip(p[:-1], p[1:])))
