"""An independent collision check for the tests: coal directly on the URDF's collision geometry.

Nothing here goes through ``graspplan.scene`` or ``graspplan.robot.collision``: the full URDF
(fingers at their open values) is loaded with Pinocchio, the self pairs minus the SRDF's disabled
pairs are checked by Pinocchio's ``computeCollisions``, and each link's geometry is tested
against a table box and the object's primitives with ``coal.collide`` / ``coal.distance``.
"""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin

from graspplan import quaternion as Q

#: [m] finger penetration into the object accepted (feasibility: at most 1 mm), plus a tolerance
#: for the two implementations' different GJK/EPA settings.
MAX_FINGER_PENETRATION = 1e-3 + 2e-4


def _tf(pose) -> coal.Transform3s:
    T = coal.Transform3s()
    T.setRotation(Q.to_matrix(np.asarray(pose[3:], float)))
    T.setTranslation(np.asarray(pose[:3], float))
    return T


def box(size, position):
    """A world-aligned coal box of ``size`` (3,) at ``position`` (3,), with its transform."""
    return coal.Box(*map(float, size)), _tf([*position, 1, 0, 0, 0])


def object_shapes(geometry, object_pose):
    """(coal shape, world Transform3s) of a model file's geometry at ``object_pose``."""
    out = []
    for g in geometry or []:
        if g["shape"] == "box":
            s = coal.Box(*map(float, g["size"]))
        elif g["shape"] == "cylinder":
            s = coal.Cylinder(float(g["radius"]), float(g["length"]))
        elif g["shape"] == "sphere":
            s = coal.Sphere(float(g["radius"]))
        else:
            raise ValueError(g["shape"])
        pose = Q.compose_poses(np.asarray(object_pose, float),
                               np.asarray(g.get("pose", [0, 0, 0, 1, 0, 0, 0]), float))
        out.append((s, _tf(pose)))
    return out


class Oracle:
    """Feasibility of a configuration of a graspplan robot, checked independently."""

    def __init__(self, robot, srdf: str | None):
        full, geom = pin.buildModelsFromUrdf(str(robot.urdf_path),
                                             package_dirs=robot.package_dirs,
                                             geometry_types=pin.GeometryType.COLLISION)
        self.full, self.geom = full, geom
        geom.addAllCollisionPairs()
        if srdf:
            pin.removeCollisionPairs(full, geom, srdf)
        self.data = full.createData()
        self.gdata = pin.GeometryData(geom)
        self.robot = robot
        self.arm_idx = [full.joints[full.getJointId(n)].idx_q for n in robot.joint_names]
        # a continuous joint: Pinocchio's (cos θ, sin θ) pair from the robot's one angle θ
        self.cont = [(i, full.joints[full.getJointId(n)].idx_q)
                     for i, n in enumerate(robot.joint_names)
                     if full.joints[full.getJointId(n)].nq == 2]
        self.q_full = pin.neutral(full)
        for n, v in robot.spec.cfg.get("locked_joints", {}).items():
            self.q_full[full.joints[full.getJointId(n)].idx_q] = float(v)
        grip = robot.gripper
        finger_joints = set() if grip is None else {full.getJointId(n) for n in grip.joints}
        if grip is not None:
            for n, v in zip(grip.joints, grip.open):
                self.q_full[full.joints[full.getJointId(n)].idx_q] = v
        self.finger = np.array([g.parentJoint in finger_joints for g in geom.geometryObjects])
        self.base = np.array([g.parentJoint == 0 for g in geom.geometryObjects])

    def placements(self, q):
        qf = self.q_full.copy()
        qf[self.arm_idx] = q
        for i, k in self.cont:
            qf[k:k + 2] = np.cos(q[i]), np.sin(q[i])
        pin.forwardKinematics(self.full, self.data, qf)
        pin.updateGeometryPlacements(self.full, self.data, self.geom, self.gdata)
        return qf

    def problems(self, q, *, table=None, objects=(), obstacles=(), base_pose=None):
        """The list of what is wrong at arm configuration ``q`` (empty: feasible).

        ``objects`` (the grasped object: the fingers may sink 1 mm into it) and ``obstacles``
        (nothing may touch them) are ``(coal shape, world Transform3s)`` pairs.
        """
        qf = self.placements(q)
        out = []
        if pin.computeCollisions(self.full, self.data, self.geom, self.gdata, qf, False):
            for k, cp in enumerate(self.geom.collisionPairs):
                if self.gdata.collisionResults[k].isCollision():
                    a = self.geom.geometryObjects[cp.first].name
                    b = self.geom.geometryObjects[cp.second].name
                    out.append(f"self: {a} - {b}")
        base = np.eye(4) if base_pose is None else Q.pose_to_matrix(base_pose)
        env = []
        if table is not None:
            env.append(("table", coal.Box(20.0, 20.0, 1.0),
                        _tf([0, 0, table - 0.5, 1, 0, 0, 0]), True))
        env += [(f"object[{i}]", s, T, False) for i, (s, T) in enumerate(objects)]
        env += [(f"obstacle[{i}]", s, T, None) for i, (s, T) in enumerate(obstacles)]
        req = coal.CollisionRequest()
        dreq = coal.DistanceRequest()
        for i, go in enumerate(self.geom.geometryObjects):
            M = self.gdata.oMg[i]
            T = coal.Transform3s()
            T.setRotation(base[:3, :3] @ M.rotation)
            T.setTranslation(base[:3, :3] @ M.translation + base[:3, 3])
            for name, shape, Te, is_table in env:
                if is_table and self.base[i]:
                    continue
                if is_table is False and self.finger[i]:
                    res = coal.DistanceResult()
                    d = coal.distance(go.geometry, T, shape, Te, dreq, res)
                    if d < -MAX_FINGER_PENETRATION:
                        out.append(f"{go.name} sinks {-d * 1e3:.2f} mm into {name}")
                    continue
                res = coal.CollisionResult()
                if coal.collide(go.geometry, T, shape, Te, req, res):
                    out.append(f"{go.name} hits {name}")
        return out

    def clearance(self, q, *, table=None, objects=(), obstacles=(), base_pose=None) -> float:
        """The smallest link–environment distance at arm configuration ``q`` [m].

        Each link's URDF collision geometry (meshes as meshes) against the table box (links
        not fixed to the base), the object's shapes (links other than the fingers: the
        finger joints' links and the robot file's ``finger_geometries``) and the obstacles
        (every link), with ``coal.distance``.
        """
        grip = self.robot.gripper
        named = set() if grip is None else set(grip.finger_geometries)
        finger = self.finger | np.array([g.name in named for g in self.geom.geometryObjects])
        self.placements(q)
        base = np.eye(4) if base_pose is None else Q.pose_to_matrix(base_pose)
        env = []
        if table is not None:
            env.append((coal.Box(20.0, 20.0, 1.0), _tf([0, 0, table - 0.5, 1, 0, 0, 0]), True))
        env += [(s, T, False) for s, T in objects]
        env += [(s, T, None) for s, T in obstacles]
        best = np.inf
        for i, go in enumerate(self.geom.geometryObjects):
            M = self.gdata.oMg[i]
            T = coal.Transform3s()
            T.setRotation(base[:3, :3] @ M.rotation)
            T.setTranslation(base[:3, :3] @ M.translation + base[:3, 3])
            for shape, Te, is_table in env:
                if (is_table and self.base[i]) or (is_table is False and finger[i]):
                    continue
                res = coal.DistanceResult()
                best = min(best, coal.distance(go.geometry, T, shape, Te,
                                               coal.DistanceRequest(), res))
        return float(best)


# --------------------------------------------------------------------------------------------
# Link-level exact distances and the adjacency rule (tests/test_collision_safety.py)
# --------------------------------------------------------------------------------------------
def urdf_adjacent_links(urdf_path) -> set[frozenset[str]]:
    """The pairs of links with collision geometry joined by a URDF joint, directly or through
    links without collision geometry (MoveIt's adjacency), read from the URDF's XML.
    """
    import xml.etree.ElementTree as ET

    root = ET.parse(str(urdf_path)).getroot()
    has_geom = {ln.get("name"): ln.find("collision") is not None for ln in root.findall("link")}
    nbrs: dict[str, set[str]] = {n: set() for n in has_geom}
    for j in root.findall("joint"):
        p, c = j.find("parent").get("link"), j.find("child").get("link")
        nbrs.setdefault(p, set()).add(c)
        nbrs.setdefault(c, set()).add(p)
    out = set()
    for a, geo in has_geom.items():
        if not geo:
            continue
        seen, todo = {a}, [a]
        while todo:  # walk through the links without geometry
            n = todo.pop()
            for m in nbrs.get(n, ()):
                if m in seen:
                    continue
                seen.add(m)
                if has_geom.get(m):
                    out.add(frozenset((a, m)))
                else:
                    todo.append(m)
    return out


class LinkOracle(Oracle):
    """:class:`Oracle` with link-level exact distances, and the self pairs of the design's
    rule: the SRDF's disabled pairs, adjacent links (:func:`urdf_adjacent_links`) and bodies
    welded to one joint left out.

    Link names are graspplan's: the URDF link of each collision geometry, or the geometry's
    own name for the robot file's ``finger_geometries`` (the UR5's two box fingers).
    """

    def __init__(self, robot, srdf: str | None):
        super().__init__(robot, srdf)
        geom, full = self.geom, self.full
        grip = robot.gripper
        by_geom = set() if grip is None else set(grip.finger_geometries)
        gos = geom.geometryObjects
        self.link_of = [g.name if g.name in by_geom else full.frames[g.parentFrame].name
                        for g in gos]
        self.urdf_link = [full.frames[g.parentFrame].name for g in gos]
        self.links = sorted(set(self.link_of))
        self.moving = [i for i, g in enumerate(gos) if g.parentJoint != 0]
        adjacent = urdf_adjacent_links(robot.urdf_path)
        keep = []
        for cp in geom.collisionPairs:
            a, b = gos[cp.first], gos[cp.second]
            la, lb = self.urdf_link[cp.first], self.urdf_link[cp.second]
            if a.parentJoint == b.parentJoint or la == lb or frozenset((la, lb)) in adjacent:
                continue
            keep.append(cp)
        geom.removeAllCollisionPairs()
        for cp in keep:
            geom.addCollisionPair(cp)
        self.gdata = pin.GeometryData(geom)

    def transform(self, i: int) -> coal.Transform3s:
        """The world placement of geometry ``i`` (after :meth:`placements`)."""
        M = self.gdata.oMg[i]
        return coal.Transform3s(M.rotation, M.translation)

    def link_distance(self, link: str, shape, T: coal.Transform3s) -> float:
        """coal's distance [m] between ``link``'s original geometry (every piece; meshes as
        meshes) and ``shape`` at ``T``, at the last :meth:`placements`.
        """
        best = np.inf
        for i, go in enumerate(self.geom.geometryObjects):
            if self.link_of[i] != link:
                continue
            res = coal.DistanceResult()
            best = min(best, coal.distance(go.geometry, self.transform(i), shape, T,
                                           coal.DistanceRequest(), res))
        return float(best)

    def link_link_distance(self, la: str, lb: str) -> float:
        """coal's distance [m] between two links' original geometries."""
        gos = self.geom.geometryObjects
        ia = [i for i in range(len(gos)) if self.link_of[i] == la]
        ib = [i for i in range(len(gos)) if self.link_of[i] == lb]
        best = np.inf
        for i in ia:
            for j in ib:
                res = coal.DistanceResult()
                best = min(best, coal.distance(gos[i].geometry, self.transform(i),
                                               gos[j].geometry, self.transform(j),
                                               coal.DistanceRequest(), res))
        return float(best)

    def contacts(self, q, *, table=None, obstacles=()) -> list[str]:
        """What touches at arm configuration ``q``: self pairs (see the class) and every link
        against the obstacles, every link not fixed to the base against the table.
        """
        return self.problems(q, table=table, obstacles=obstacles)
