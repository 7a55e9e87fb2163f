"""Collision checking of a robot in a :class:`graspplan.scene.Scene` (Pinocchio + coal).

One :class:`CollisionChecker` is the planning scene that the selector, the planner, the controller
and reachability query alike (MoveIt's planning scene): the robot's URDF collision geometry (with
the gripper at the configuration the check needs), its self-collision pairs minus the SRDF's
disabled pairs, and the environment — a table top, obstacles and the grasped object.

What "free" means (issue 10, DESIGN.md "Scene and feasibility"):

- no self-collision (pairs of links on different joints, minus the SRDF's disabled pairs);
- no link touches the table (except the links fixed to the base, Pinocchio joint 0) or an obstacle;
- no link other than the fingers touches the object;
- the fingers may sink at most ``max_finger_penetration`` into the object (signed distance).

Speed: :meth:`CollisionChecker.is_free` runs in C++ end to end — forward kinematics, the geometry
placements, an axis-aligned bounding-box broadphase over the active pairs (Pinocchio's
``BroadPhaseManager_NaiveCollisionManager``: one AABB test per pair) and coal's narrowphase only for
the pairs whose boxes overlap, stopping at the first contact. The finger–object allowance is a
negative coal ``security_margin`` on those pairs (they count as colliding only when the shapes
overlap by more than the allowance). ``benchmarks/collision.py`` compares it with
``pin.computeCollisions`` on the same pairs.

Frames: the Pinocchio model lives in the robot's base frame; environment geometry is placed in it
through ``robot.base`` (re-read on every call). Every point and normal this module returns is in
the world frame.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import coal
import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from graspplan.errors import InputError, RobotConfigError, SceneError
from graspplan.robot.model import Robot, pose_to_se3
from graspplan.scene import Scene, Shape

__all__ = [
    "TABLE_NAME",
    "OBJECT_NAME",
    "CollisionReport",
    "PairDistance",
    "CollisionChecker",
    "read_disabled_pairs",
    "robot_collision_model",
    "shape_geometry",
]

#: The name of the table top in reasons ("panda_link5 hits table").
TABLE_NAME = "table"
#: How the grasped object is called in reasons ("panda_hand hits the object").
OBJECT_NAME = "the object"

_TABLE_SIDE = 20.0  # [m] the table box's extent in x and y (centred under the base)
_TABLE_THICKNESS = 1.0  # [m]

# pair kinds
_SELF, _TABLE, _OBSTACLE, _OBJECT, _FINGER = range(5)


class CollisionReport(NamedTuple):
    """The verdict of one check.

    Attributes
    ----------
    ok : bool
        No forbidden contact.
    reason : str or None
        Why not: "panda_link5 hits table", "panda_leftfinger sinks 11 mm into the object",
        "panda_link2 hits panda_link6", "panda_link7 hits shelf".
    pair : tuple of str or None
        The two names in the reason (link or geometry, environment shape).
    clearance : float
        [m] the smallest distance between a robot link and the environment (table, obstacles;
        the object for the links that are not fingers); ``inf`` when there is no such pair; only
        computed when asked (``distances=True``), else ``nan``.
    penetration : float
        [m] the deepest finger penetration into the object (>= 0); ``nan`` when not computed.
    index : int or None
        For a path: the index of the first failing configuration (None when ok / single).
    """

    ok: bool
    reason: str | None
    pair: tuple[str, str] | None
    clearance: float
    penetration: float
    index: int | None = None


class PairDistance(NamedTuple):
    """One pair within the detection distance (for a controller's collision limit).

    Attributes
    ----------
    distance : float
        [m] coal's signed distance (negative: penetrating).
    point_robot, point_other : ndarray of shape (3,)
        Witness points in the world frame.
    normal : ndarray of shape (3,)
        Unit normal in the world frame, from the robot link towards the other body.
    robot_link : str
    other : str
        A robot link (self pair), "table", an obstacle's name or "the object".
    joint_robot, joint_other : int
        Pinocchio joint ids (of ``robot.model``) the two bodies move with (0: fixed / world).
    """

    distance: float
    point_robot: NDArray[np.float64]
    point_other: NDArray[np.float64]
    normal: NDArray[np.float64]
    robot_link: str
    other: str
    joint_robot: int
    joint_other: int


# --------------------------------------------------------------------------------------------
# Building blocks
# --------------------------------------------------------------------------------------------
def read_disabled_pairs(srdf: str | Path) -> set[frozenset[str]]:
    """The ``<disable_collisions link1= link2=/>`` pairs of an SRDF, as frozensets of link names.

    Raises
    ------
    RobotConfigError
        When the file is unreadable or not XML.
    """
    try:
        root = ET.parse(str(srdf)).getroot()
    except (OSError, ET.ParseError) as e:
        raise RobotConfigError(f"{srdf}: cannot read the SRDF: {e}") from None
    pairs = set()
    for el in root.iter("disable_collisions"):
        a, b = el.get("link1"), el.get("link2")
        if not a or not b:
            raise RobotConfigError(f"{srdf}: disable_collisions needs link1 and link2")
        pairs.add(frozenset((a, b)))
    return pairs


_ROBOT_CACHE: dict[tuple, tuple[pin.Model, pin.GeometryModel]] = {}


def finger_values(robot: Robot, fingers: str | float | Sequence[float]) -> tuple[float, ...]:
    """The gripper joint values for ``fingers``: "open", "closed", a fraction (0 open … 1
    closed) or the values themselves."""
    g = robot.gripper
    if g is None or not g.joints:
        return ()
    if isinstance(fingers, str):
        if fingers not in ("open", "closed"):
            raise InputError(f"fingers: choose 'open', 'closed' or a fraction, got {fingers!r}")
        return g.open if fingers == "open" else g.closed
    if np.ndim(fingers) == 0:
        f = float(fingers)  # type: ignore[arg-type]
        if not 0.0 <= f <= 1.0:
            raise InputError(f"fingers: a fraction is in [0, 1] (0 open, 1 closed), got {f}")
        return tuple((1 - f) * o + f * c for o, c in zip(g.open, g.closed))
    vals = tuple(float(v) for v in fingers)  # type: ignore[union-attr]
    if len(vals) != len(g.joints):
        raise InputError(f"fingers: {len(g.joints)} values ({', '.join(g.joints)}), "
                         f"got {len(vals)}")
    return vals


def robot_collision_model(robot: Robot, fingers: str | float | Sequence[float] = "open"
                          ) -> tuple[pin.Model, pin.GeometryModel]:
    """The reduced kinematic model and its collision geometry (cached per robot file and
    finger configuration; do not modify the returned objects).

    The URDF's collision geometry reduced with the robot's locked joints, the gripper joints
    (``[gripper] joints``) locked at ``fingers``.
    """
    built = robot._built
    vals = finger_values(robot, fingers)
    key = (str(built.path), str(built.urdf), vals)
    hit = _ROBOT_CACHE.get(key)
    if hit is not None:
        return hit
    full, geom = pin.buildModelsFromUrdf(str(built.urdf), package_dirs=robot.package_dirs,
                                         geometry_types=pin.GeometryType.COLLISION)
    q_ref = np.array(built.q_full_ref, dtype=float)
    ids = list(built.locked_ids)
    if robot.gripper is not None:
        for jname, v in zip(robot.gripper.joints, vals):
            if not full.existJointName(jname):
                raise RobotConfigError(f"{built.path}: gripper joint {jname!r} not in the URDF")
            jid = full.getJointId(jname)
            q_ref[full.joints[jid].idx_q] = v
            if jid not in ids:
                raise RobotConfigError(
                    f"{built.path}: gripper joint {jname!r} must be in [locked_joints]")
    if ids:
        model, (geom,) = pin.buildReducedModel(full, [geom], ids, q_ref)
    else:
        model = full
    names = [model.names[i] for i in range(1, model.njoints)]
    if names != robot.joint_names:  # pragma: no cover - same reduction as Robot
        raise RobotConfigError(f"{built.path}: collision model joints {names} differ from "
                               f"the robot's {robot.joint_names}")
    _ROBOT_CACHE[key] = (model, geom)
    return model, geom


def shape_geometry(shape: Shape) -> coal.CollisionGeometry:
    """The coal geometry of a scene shape (centred at the shape's pose, axis along local z)."""
    if shape.kind == "box":
        return coal.Box(*map(float, shape.size))
    if shape.kind == "sphere":
        return coal.Sphere(float(shape.radius))
    if shape.kind == "cylinder":
        return coal.Cylinder(float(shape.radius), float(shape.length))
    if shape.kind == "capsule":
        return coal.Capsule(float(shape.radius), float(shape.length))
    if shape.kind == "mesh":
        try:
            mesh = coal.MeshLoader().load(str(shape.file), np.full(3, float(shape.scale)))
        except Exception as e:  # coal raises a bare RuntimeError / ValueError
            raise SceneError(f"{shape.name}.file: coal cannot read mesh {shape.file}: {e}") \
                from None
        if mesh.num_tris == 0:
            raise SceneError(f"{shape.name}.file: mesh {shape.file} has no triangles")
        return mesh
    raise SceneError(f"{shape.name}: unknown shape kind {shape.kind!r}")  # pragma: no cover


def _se3_to_transform(m: pin.SE3) -> coal.Transform3s:
    return coal.Transform3s(np.asarray(m.rotation), np.asarray(m.translation))


# --------------------------------------------------------------------------------------------
# The checker
# --------------------------------------------------------------------------------------------
class CollisionChecker:
    """The planning scene of one robot: collision checks with reasons, clearances, distances.

    Parameters
    ----------
    robot : Robot
        Its ``base`` is read on every call.
    scene : Scene
        Table, obstacles and the grasped object (world frame).
    fingers : {"open", "closed"} or float or sequence of float
        The gripper configuration of every check (a fraction: 0 open … 1 closed).
    max_finger_penetration : float
        [m] how deep a finger may sink into the object.

    Attributes
    ----------
    robot, scene
    model : pinocchio.Model
        The reduced kinematic model (same joints as ``robot.model``).
    geom_model : pinocchio.GeometryModel
        Robot + environment geometry with the active collision pairs.
    geom_data : pinocchio.GeometryData
    robot_geometries : int
        Geometry objects ``0 … robot_geometries - 1`` are the robot's; the others the scene's.
    link_names : list of str
        The link (or finger geometry) named in reasons, per geometry object.
    pair_kinds : ndarray of shape (n_pairs,)
        0 self, 1 table, 2 obstacle, 3 object (not a finger), 4 finger–object.
    disabled_pairs : set of frozenset
        The SRDF's disabled link pairs.
    """

    def __init__(self, robot: Robot, scene: Scene | None = None, *,
                 fingers: str | float | Sequence[float] = "open",
                 max_finger_penetration: float = 1e-3):
        if scene is None:
            scene = Scene()
        if not isinstance(scene, Scene):
            raise InputError(f"scene: expected a graspplan.scene.Scene, got {type(scene).__name__}")
        mfp = float(max_finger_penetration)
        if not (math.isfinite(mfp) and mfp >= 0):
            raise InputError(f"max_finger_penetration: must be >= 0 [m], got {mfp}")
        self.robot = robot
        self.scene = scene
        self.fingers = fingers
        self.max_finger_penetration = mfp
        model, rgeom = robot_collision_model(robot, fingers)
        self.model = model
        self.data = model.createData()
        gm = rgeom.copy()
        self.robot_geometries = n_r = len(gm.geometryObjects)
        self.disabled_pairs = (read_disabled_pairs(robot.srdf_path)
                               if robot.srdf_path is not None else set())
        self._check_link_names(model, gm)
        finger_geoms = self._finger_geometries(model, gm)

        # names in reasons: the link, or the geometry when fingers are named by geometry
        g_spec = robot.gripper
        by_geom = set(g_spec.finger_geometries) if g_spec is not None else set()
        self.link_names = [
            go.name if go.name in by_geom else model.frames[go.parentFrame].name
            for go in gm.geometryObjects
        ]
        self._is_finger = np.array([i in finger_geoms for i in range(n_r)], dtype=bool)

        # environment: table, obstacles, object (placed in the base frame by _sync_base)
        self._env_world: list[pin.SE3] = []
        env_names, env_kinds = [], []
        if scene.table is not None:
            box = coal.Box(_TABLE_SIDE, _TABLE_SIDE, _TABLE_THICKNESS)
            gm.addGeometryObject(pin.GeometryObject(TABLE_NAME, 0, 0, pin.SE3.Identity(), box))
            self._env_world.append(pin.SE3.Identity())  # set per base
            env_names.append(TABLE_NAME)
            env_kinds.append(_TABLE)
        for what, shapes, kind in (("obstacle", scene.obstacles, _OBSTACLE),
                                   ("object", scene.object, _OBJECT)):
            for s in shapes:
                geom = shape_geometry(s)
                name = f"{what}:{s.name}"
                gm.addGeometryObject(pin.GeometryObject(name, 0, 0, pin.SE3.Identity(), geom))
                self._env_world.append(pose_to_se3(s.pose))
                env_names.append(s.name if kind == _OBSTACLE else OBJECT_NAME)
                env_kinds.append(kind)
        self.link_names += env_names
        self._env_kinds = env_kinds

        # active pairs: environment pairs first (the reasons a user needs most), then self
        pairs: list[tuple[int, int, int]] = []
        gos = gm.geometryObjects
        for e, kind in enumerate(env_kinds):
            ge = n_r + e
            for i in range(n_r):
                if kind == _TABLE and gos[i].parentJoint == 0:
                    continue  # links fixed to the base may stand on the table
                k = _FINGER if (kind == _OBJECT and self._is_finger[i]) else kind
                pairs.append((i, ge, k))
        for i in range(n_r):
            for j in range(i + 1, n_r):
                a, b = gos[i], gos[j]
                if a.parentJoint == b.parentJoint:
                    continue  # welded together: their distance never changes
                la, lb = model.frames[a.parentFrame].name, model.frames[b.parentFrame].name
                if la == lb or frozenset((la, lb)) in self.disabled_pairs:
                    continue
                pairs.append((i, j, _SELF))
        for i, j, _ in pairs:
            gm.addCollisionPair(pin.CollisionPair(i, j))
        self.geom_model = gm
        self.geom_data = pin.GeometryData(gm)
        self.pair_kinds = np.array([k for _, _, k in pairs], dtype=int)
        self._pairs = [(i, j) for i, j, _ in pairs]
        self._finger_pairs = [p for p, (_, _, k) in enumerate(pairs) if k == _FINGER]
        self._env_pairs = [p for p, (_, _, k) in enumerate(pairs)
                           if k in (_TABLE, _OBSTACLE, _OBJECT)]
        for p in self._finger_pairs:
            self.geom_data.collisionRequests[p].security_margin = -mfp
        for req in self.geom_data.distanceRequests:
            req.enable_signed_distance = True
        # local bounding spheres (centre in the geometry frame, radius) for distances()
        centres, radii = [], []
        for go in gos:
            g = go.geometry
            g.computeLocalAABB()
            centres.append(np.asarray(g.aabb_center, dtype=float))
            radii.append(float(g.aabb_radius))
        self._centres = np.array(centres)
        self._radii = np.array(radii)
        self._broadphase = pin.BroadPhaseManager_NaiveCollisionManager(
            self.model, self.geom_model, self.geom_data)
        self._base_ref: object = None
        self._base_se3 = pin.SE3.Identity()
        self._sync_base()

    # ------------------------------------------------------------------------ construction
    def _check_link_names(self, model: pin.Model, gm: pin.GeometryModel) -> None:
        links = {f.name for f in model.frames if f.type == pin.FrameType.BODY}
        for pair in self.disabled_pairs:
            for name in pair:
                if name not in links:
                    raise RobotConfigError(
                        f"{self.robot.srdf_path}: disable_collisions names link {name!r}, "
                        f"which is not a link of {self.robot.urdf_path.name}"
                    )

    def _finger_geometries(self, model: pin.Model, gm: pin.GeometryModel) -> set[int]:
        g = self.robot.gripper
        if g is None:
            return set()
        links = {model.frames[go.parentFrame].name for go in gm.geometryObjects}
        geoms = {go.name for go in gm.geometryObjects}
        path = self.robot._built.path
        for name in g.finger_links:
            if name not in links:
                raise RobotConfigError(f"{path}: gripper.finger_links: {name!r} is not a link "
                                       f"with collision geometry; links: {sorted(links)}")
        for name in g.finger_geometries:
            if name not in geoms:
                raise RobotConfigError(f"{path}: gripper.finger_geometries: {name!r} is not a "
                                       f"collision geometry; geometries: {sorted(geoms)}")
        return {i for i, go in enumerate(gm.geometryObjects)
                if model.frames[go.parentFrame].name in g.finger_links
                or go.name in g.finger_geometries}

    def _sync_base(self) -> None:
        """Place the environment in the base frame when ``robot.base`` was replaced."""
        base = self.robot.base
        if base is self._base_ref:
            return
        T_wb = self.robot.base_se3
        T_bw = T_wb.inverse()
        gos = self.geom_model.geometryObjects
        n_r = self.robot_geometries
        for e, T_ws in enumerate(self._env_world):
            if self._env_kinds[e] == _TABLE:
                # a world-aligned box under the base, its top at z = table
                centre = np.array([T_wb.translation[0], T_wb.translation[1],
                                   self.scene.table - _TABLE_THICKNESS / 2])
                T_ws = pin.SE3(np.eye(3), centre)
            gos[n_r + e].placement = T_bw * T_ws
        self._base_se3 = T_wb
        self._base_ref = base

    # ------------------------------------------------------------------------ checks
    def _q(self, q: ArrayLike) -> NDArray[np.float64]:
        q = np.asarray(q, dtype=float)
        if q.shape != (self.model.nq,):
            self.robot.check_q(q)  # raises with the joint names
        return q

    def is_free(self, q: ArrayLike) -> bool:
        """Whether configuration ``q`` (nq,) has no forbidden contact (the fast path).

        C++ end to end: forward kinematics, an AABB broadphase over the active pairs, coal's
        narrowphase on the overlapping ones; stops at the first contact.
        """
        self._sync_base()
        return not pin.computeCollisions(self.model, self.data, self._broadphase,
                                         self._q(q), True)

    def _update(self, q: ArrayLike) -> None:
        self._sync_base()
        pin.forwardKinematics(self.model, self.data, self._q(q))
        pin.updateGeometryPlacements(self.model, self.data, self.geom_model, self.geom_data)

    def _first_contact(self) -> int | None:
        """The first active pair in contact (placements already updated), or None."""
        gm, gd = self.geom_model, self.geom_data
        for k in range(len(self._pairs)):
            if pin.computeCollision(gm, gd, k):
                return k
        return None

    def _pair_distance(self, k: int) -> coal.DistanceResult:
        return pin.computeDistance(self.geom_model, self.geom_data, k)

    def _reason(self, k: int) -> tuple[str, tuple[str, str]]:
        i, j = self._pairs[k]
        a, b = self.link_names[i], self.link_names[j]
        if self.pair_kinds[k] == _FINGER:
            depth = max(0.0, -float(self._pair_distance(k).min_distance))
            return f"{a} sinks {depth * 1e3:.0f} mm into {b}", (a, b)
        return f"{a} hits {b}", (a, b)

    def _penetration(self) -> float:
        depth = 0.0
        for k in self._finger_pairs:
            depth = max(depth, -float(self._pair_distance(k).min_distance))
        return depth

    def _clearance(self) -> float:
        c = math.inf
        for k in self._env_pairs:
            c = min(c, float(self._pair_distance(k).min_distance))
        return c

    def check(self, q: ArrayLike, *, distances: bool = False,
              penetration: bool = True) -> CollisionReport:
        """The verdict for configuration ``q`` (nq,), with the reason naming the links.

        Parameters
        ----------
        q : array_like of shape (nq,)
        distances : bool
            Also compute the clearance (smallest robot–environment distance, coal distances:
            slower) — without it ``clearance`` is ``nan``.
        penetration : bool
            Compute the deepest finger penetration (the fingers' few pairs); ``nan`` without.

        Returns
        -------
        CollisionReport
        """
        self._update(q)
        k = self._first_contact()
        pen = self._penetration() if penetration else math.nan
        clear = self._clearance() if distances else math.nan
        if k is None:
            return CollisionReport(True, None, None, clear, pen)
        reason, pair = self._reason(k)
        return CollisionReport(False, reason, pair, clear, pen)

    def check_many(self, qs: ArrayLike) -> tuple[NDArray[np.bool_], list[str | None]]:
        """:meth:`is_free` for each row of ``qs`` (n, nq), with the reasons of the failures.

        Returns
        -------
        free : ndarray of shape (n,), bool
        reasons : list of (str or None), length n
        """
        qs = np.atleast_2d(np.asarray(qs, dtype=float))
        free = np.array([self.is_free(q) for q in qs], dtype=bool)
        reasons: list[str | None] = [None] * len(qs)
        for i in np.flatnonzero(~free):
            reasons[i] = self.check(qs[i]).reason
        return free, reasons

    def check_path(self, qs: ArrayLike, *, distances: bool = False,
                   penetration: bool = True) -> CollisionReport:
        """The first failing configuration of a path ``qs`` (n, nq), or ok with the smallest
        clearance (``distances=True``) and the deepest finger penetration along it
        (``penetration=False``: not computed, ``nan`` — the verdict alone is faster)."""
        qs = np.atleast_2d(np.asarray(qs, dtype=float))
        for idx, q in enumerate(qs):
            if not self.is_free(q):
                r = self.check(q, distances=distances, penetration=penetration)
                return r._replace(index=idx)
        if not (penetration or distances):
            return CollisionReport(True, None, None, math.nan, math.nan)
        clear, pen = math.inf if distances else math.nan, 0.0
        for q in qs:
            self._update(q)
            pen = max(pen, self._penetration())
            if distances:
                clear = min(clear, self._clearance())
        return CollisionReport(True, None, None, clear, pen)

    def motion_steps(self, q_a: ArrayLike, q_b: ArrayLike, *, max_step: float = 0.005,
                     max_angle: float = 0.02) -> NDArray[np.float64]:
        """Configurations along the straight joint segment ``q_a → q_b`` (both included), dense
        enough that no joint moves more than ``max_angle`` [rad] and the grasp frame no more
        than ``max_step`` [m] between two of them.

        Returns
        -------
        ndarray of shape (k, nq), k >= 2
        """
        q_a, q_b = self._q(q_a), self._q(q_b)
        dq = q_b - q_a
        n = max(1, int(math.ceil(float(np.max(np.abs(dq))) / max_angle)))
        for _ in range(4):
            ts = np.linspace(0.0, 1.0, n + 1)
            qs = q_a + ts[:, None] * dq
            pts = np.array([self.robot.fk_se3(q).translation for q in qs])
            travel = float(np.max(np.linalg.norm(np.diff(pts, axis=0), axis=1)))
            if travel <= max_step:
                return qs
            n = int(math.ceil(n * travel / max_step * 1.1))
        return qs

    def check_motion(self, q_a: ArrayLike, q_b: ArrayLike, *, max_step: float = 0.005,
                     max_angle: float = 0.02) -> CollisionReport:
        """:meth:`check_path` on the dense straight joint segment ``q_a → q_b``
        (:meth:`motion_steps`)."""
        return self.check_path(self.motion_steps(q_a, q_b, max_step=max_step,
                                                 max_angle=max_angle))

    # ------------------------------------------------------------------------ distances
    def distances(self, q: ArrayLike, *, detection: float = 0.10,
                  include_fingers_object: bool = False) -> list[PairDistance]:
        """The active pairs closer than ``detection`` [m] at ``q`` (nq,) (coal distances).

        Pairs whose bounding spheres are farther apart than ``detection`` are skipped without
        a narrowphase; the table uses its plane. The finger–object pairs (which a grasp must
        close) are left out unless ``include_fingers_object``.

        Returns
        -------
        list of PairDistance
            World-frame witness points and normal (robot → other), sorted by distance.
        """
        self._update(q)
        gd = self.geom_data
        gos = self.geom_model.geometryObjects
        n_g = len(gos)
        centres = np.empty((n_g, 3))
        for g in range(n_g):
            centres[g] = gd.oMg[g].act(self._centres[g])
        out = []
        T = self._base_se3
        table_z = None
        for k, (i, j) in enumerate(self._pairs):
            kind = self.pair_kinds[k]
            if kind == _FINGER and not include_fingers_object:
                continue
            if kind == _TABLE:
                if table_z is None:
                    # the table top in the base frame: a plane through p with normal n
                    n_b = T.rotation.T @ np.array([0.0, 0.0, 1.0])
                    p_b = T.actInv(np.array([0.0, 0.0, self.scene.table]))
                    table_z = (n_b, p_b)
                n_b, p_b = table_z
                gap = float(n_b @ (centres[i] - p_b)) - self._radii[i]
            else:
                gap = float(np.linalg.norm(centres[i] - centres[j])) - self._radii[i] \
                    - self._radii[j]
            if gap > detection:
                continue
            res = self._pair_distance(k)
            d = float(res.min_distance)
            if d > detection:
                continue
            p1 = T.act(np.asarray(res.getNearestPoint1(), dtype=float))
            p2 = T.act(np.asarray(res.getNearestPoint2(), dtype=float))
            nrm = T.rotation @ np.asarray(res.normal, dtype=float)
            out.append(PairDistance(d, p1, p2, nrm, self.link_names[i], self.link_names[j],
                                    int(gos[i].parentJoint), int(gos[j].parentJoint)))
        out.sort(key=lambda p: p.distance)
        return out

    # ------------------------------------------------------------------------ reference
    def reference_collides(self, q: ArrayLike) -> bool:
        """Pinocchio's ``computeCollisions`` on the same pairs (no broadphase), the reference of
        :meth:`is_free` (True: some pair in contact)."""
        self._sync_base()
        return bool(pin.computeCollisions(self.model, self.data, self.geom_model,
                                          self.geom_data, self._q(q), True))

    def __repr__(self) -> str:
        return (f"CollisionChecker({self.robot.name!r}, pairs={len(self._pairs)}, "
                f"table={self.scene.table}, obstacles={len(self.scene.obstacles)}, "
                f"object={len(self.scene.object)}, fingers={self.fingers!r})")
