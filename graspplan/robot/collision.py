"""Collision checking of a robot in a :class:`graspplan.scene.Scene` (Pinocchio + coal).

One :class:`CollisionChecker` is the planning scene that the selector, the planner, the controller
and reachability query alike (MoveIt's planning scene): the robot's URDF collision geometry (with
the gripper at the configuration the check needs), its self-collision pairs minus the SRDF's
disabled pairs, and the environment — a table top, obstacles and the grasped object.

What "free" means (the feasibility rule of the grasp selector, :mod:`graspplan.selector`):

- no self-collision (pairs of links on different joints, minus the SRDF's disabled pairs);
- no link touches the table (except the links fixed to the base, Pinocchio joint 0, which may
  also touch obstacles marked ``support``) or an obstacle;
- no link other than the fingers touches the object;
- the fingers may sink at most ``max_finger_penetration`` into the object (signed distance; an
  object given as a mesh may not touch them at all: coal has no negative margin for meshes).

Speed: :meth:`CollisionChecker.is_free` runs in C++ end to end — forward kinematics, the geometry
placements, an axis-aligned bounding-box broadphase over the active pairs (Pinocchio's
``BroadPhaseManager_NaiveCollisionManager``: one AABB test per pair) and coal's narrowphase only for
the pairs whose boxes overlap, stopping at the first contact (environment objects first). The
finger–object allowance is a negative coal ``security_margin`` on those pairs (they count as
colliding only when the shapes overlap by more than the allowance). ``benchmarks/collision.py``
compares it with ``pin.computeCollisions`` on the same pairs. :meth:`CollisionChecker.check`
names the pair (bounding-sphere bounds in numpy pick the candidates);
:meth:`CollisionChecker.distances` works on the links' convex hulls; :meth:`set_object` /
:meth:`set_object_pose` move the object without a rebuild, and no answer depends on the
queries before it (GJK is not warm-started), so a checker re-used across requests answers as a
fresh one.

Clearance (``distances=True``, :meth:`~CollisionChecker.path_clearance`) is exact — the
smallest coal distance between a link's **mesh** and the environment — and computed with two
lower bounds that skip most mesh distances: bounding spheres (for a path, every configuration's
at once from the batched kinematics) and the links' convex hulls (a hull contains its mesh, so
its distance is never larger: a GJK call instead of a BVH traversal). A pair's mesh distance is
computed only when both bounds are below the smallest distance found so far along the path.

Frames: the Pinocchio model lives in the robot's base frame; environment geometry is placed in it
through ``robot.base`` (re-read on every call). Every point and normal this module returns is in
the world frame.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace
from typing import NamedTuple

import coal
import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from graspplan import quaternion as quat
from graspplan.errors import InputError, RobotConfigError
from graspplan.robot.geometry import (
    box_corners,
    cold_start,
    finger_values,
    local_vertices,
    read_disabled_pairs,
    robot_collision_model,
    robot_hulls,
    self_pair_exclusions,
    shape_geometry,
)
from graspplan.robot.geometry import disabled_pairs as _srdf_pairs
from graspplan.robot.paths import densify
from graspplan.robot.robot import Robot, pose_to_se3
from graspplan.scene import Scene, Shape, check_pose

__all__ = [
    "TABLE_NAME",
    "OBJECT_NAME",
    "CollisionReport",
    "PairDistance",
    "CollisionChecker",
    "read_disabled_pairs",
    "finger_values",
    "robot_collision_model",
    "shape_geometry",
    "box_corners",
    "local_vertices",
]

#: The name of the table top in reasons ("panda_link5 hits table").
TABLE_NAME = "table"
#: How the grasped object is called in reasons ("panda_hand hits the object").
OBJECT_NAME = "the object"

_TABLE_SIDE = 20.0  # [m] the table box's extent in x and y (centred under the base)
_TABLE_THICKNESS = 1.0  # [m]
#: [m] how far below the best clearance so far a pair's convex-hull distance must be for its
#: mesh distance to be computed (a hull distance never exceeds the mesh's; the slack covers
#: GJK's tolerance, coal's default ``gjk_tolerance`` being 1e-6)
_HULL_SLACK = 1e-5
#: [m] how much lower the batched kinematics' bounding-sphere gaps are made than computed (the
#: batched and Pinocchio's kinematics agree to ~1e-15 m: a bound stays a bound)
_GAP_SLACK = 1e-9

# pair kinds
_SELF, _TABLE, _OBSTACLE, _OBJECT, _FINGER = range(5)
#: The kind of a finger–object pair in :attr:`CollisionChecker.pair_kinds` (its contact is
#: allowed up to the fingers' soft margin).
FINGER_PAIR = _FINGER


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
    index: int | None = None  # type: ignore[assignment]  # shadows tuple.index (a field)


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
# The checker's helpers
# --------------------------------------------------------------------------------------------
def _sphere_box_gaps(gaps: NDArray, centres: NDArray, radii: NDArray, R: NDArray, t: NDArray,
                     env: NDArray, lo: NDArray, hi: NDArray) -> NDArray:
    """Robot–environment pair gaps tightened by the environment bodies' boxes.

    Parameters
    ----------
    gaps : ndarray of shape (m, n)
        The pairs' bounding-sphere gaps at ``n`` configurations (lower bounds of their signed
        distances).
    centres : ndarray of shape (m, n, 3)
        The robot geometries' bounding-sphere centres (base frame).
    radii : ndarray of shape (m,)
    R, t : ndarray of shape (n_env, 3, 3), (n_env, 3)
        The environment geometries' frames (base frame).
    env : ndarray of int, shape (m,)
        Each pair's environment geometry.
    lo, hi : ndarray of shape (m, 1, 3)
        Its local axis-aligned bounding box.

    Returns
    -------
    ndarray of shape (m, n)
        Where the sphere is clear of the box, the larger of its distance to the box and the
        sphere gap (both lower bounds of the distance); elsewhere the sphere gap (a sphere
        overlapping a box bounds no penetration depth).
    """
    local = (centres - t[env][:, None, :]) @ R[env]  # Rᵀ (c − t), the bodies' frames
    v = local - np.minimum(np.maximum(local, lo), hi)
    box = np.sqrt(np.einsum("mni,mni->mn", v, v)) - radii[:, None]
    return np.where(box > 0.0, np.maximum(box, gaps), gaps)


def _same_but_pose(a: Shape, b: Shape) -> bool:
    """Whether two shapes differ at most in their poses."""
    return {**a.to_dict(), "pose": None} == {**b.to_dict(), "pose": None}


def _pose_delta(new_pose: NDArray, old_pose: NDArray) -> NDArray:
    """The world transform (7,) taking a body at ``old_pose`` to ``new_pose``."""
    return quat.compose_poses(new_pose, quat.invert_pose(old_pose))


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
        self._robot = robot
        self._scene0 = scene  # as given; the object moves with set_object_pose
        self._scene: Scene | None = scene
        self._object_pose = scene.object_pose
        self.fingers = fingers
        self.max_finger_penetration = mfp
        model, rgeom = robot_collision_model(robot, fingers)
        self.model = model
        self.data = model.createData()
        gm = rgeom.copy()
        self.robot_geometries = n_r = len(gm.geometryObjects)
        self.disabled_pairs = (_srdf_pairs(robot.srdf_path)
                               if robot.srdf_path is not None else set())
        self._check_link_names(model, gm)
        excluded = self_pair_exclusions(robot)  # the SRDF's and the adjacent links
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
        env_names: list[str] = []
        env_kinds: list[int] = []
        supports: list[bool] = []  # the links fixed to the base may touch it
        if scene.table is not None:
            box = coal.Box(_TABLE_SIDE, _TABLE_SIDE, _TABLE_THICKNESS)
            gm.addGeometryObject(pin.GeometryObject(TABLE_NAME, 0, 0, pin.SE3.Identity(), box))
            self._env_world.append(pin.SE3.Identity())  # set per base
            env_names.append(TABLE_NAME)
            env_kinds.append(_TABLE)
            supports.append(True)
        for what, shapes, kind in (("obstacle", scene.obstacles, _OBSTACLE),
                                   ("object", scene.object, _OBJECT)):
            for s in shapes:
                geom = shape_geometry(s)
                name = f"{what}:{s.name}"
                gm.addGeometryObject(pin.GeometryObject(name, 0, 0, pin.SE3.Identity(), geom))
                self._env_world.append(pose_to_se3(s.pose))
                env_names.append(s.name if kind == _OBSTACLE else OBJECT_NAME)
                env_kinds.append(kind)
                supports.append(s.support)
        self.link_names += env_names
        self._env_kinds = env_kinds
        self._object_env = [e for e, k in enumerate(env_kinds) if k == _OBJECT]
        if scene.object_pose is not None:  # the object's shapes in the object frame
            T_ow = pose_to_se3(scene.object_pose).inverse()
            self._object_local = [T_ow * self._env_world[e] for e in self._object_env]

        # active pairs: environment pairs first (the reasons a user needs most), then self
        pairs: list[tuple[int, int, int]] = []
        gos = gm.geometryObjects
        for e, kind in enumerate(env_kinds):
            ge = n_r + e
            for i in range(n_r):
                if supports[e] and gos[i].parentJoint == 0:
                    continue  # links fixed to the base may stand on the table / a pedestal
                k = _FINGER if (kind == _OBJECT and self._is_finger[i]) else kind
                pairs.append((i, ge, k))
        for i in range(n_r):
            for j in range(i + 1, n_r):
                a, b = gos[i], gos[j]
                if a.parentJoint == b.parentJoint:
                    continue  # welded together: their distance never changes
                la, lb = model.frames[a.parentFrame].name, model.frames[b.parentFrame].name
                if la == lb or frozenset((la, lb)) in excluded:
                    continue
                pairs.append((i, j, _SELF))
        for i, j, _ in pairs:
            gm.addCollisionPair(pin.CollisionPair(i, j))
        self.geom_model = gm
        self.geom_data = pin.GeometryData(gm)
        cold_start(self.geom_data)
        self.pair_kinds = np.array([k for _, _, k in pairs], dtype=int)
        self.pairs = [(i, j) for i, j, _ in pairs]
        self._pi = np.array([i for i, _, _ in pairs], dtype=int)
        self._pj = np.array([j for _, j, _ in pairs], dtype=int)
        self._table_pair = self.pair_kinds == _TABLE
        self._finger_pairs = [p for p, (_, _, k) in enumerate(pairs) if k == _FINGER]
        self._finger_arr = np.array(self._finger_pairs, dtype=int)
        self._env_pairs = np.array([p for p, (_, _, k) in enumerate(pairs)
                                    if k in (_TABLE, _OBSTACLE, _OBJECT)], dtype=int)
        # the pairs whose robot side is a mesh: their convex-hull distance (a GJK call, ~9x
        # cheaper than the mesh's BVH traversal) bounds the mesh distance from below
        self.hull_bounded = np.array([isinstance(gos[i].geometry, coal.BVHModelBase)
                                     for i, _, _ in pairs], dtype=bool)
        # coal has no negative security margin for meshes (BVH): a mesh finger (the Jaco2's,
        # the Z1's jaws) or a mesh object may not touch at all (and a mesh's penetration depth
        # is not measured)
        self._strict_fingers = {p for p in self._finger_pairs
                                if any(isinstance(gos[g].geometry, coal.BVHModelBase)
                                       for g in self.pairs[p])}
        self.soft_finger_pairs = [p for p in self._finger_pairs if p not in self._strict_fingers]
        for p in self.soft_finger_pairs:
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
        self.sphere_radii = np.array(radii)
        # the environment's boxes (local AABBs) and the robot-environment pairs they bound
        # (not the table's: its plane bounds them)
        self._re_idx = np.array([k for k, (_, j, _) in enumerate(pairs) if j >= n_r], dtype=int)
        self._self_idx = np.array([k for k, (_, j, _) in enumerate(pairs) if j < n_r], dtype=int)
        self._b_idx = np.array([k for k, (i, j, kind) in enumerate(pairs)
                                if j >= n_r and kind != _TABLE], dtype=int)
        self._b_rob = np.array([pairs[k][0] for k in self._b_idx], dtype=int)
        self._b_env = np.array([pairs[k][1] - n_r for k in self._b_idx], dtype=int)
        boxes = [gos[n_r + int(e)].geometry.aabb_local for e in self._b_env]  # local AABBs
        self._b_lo = np.array([np.asarray(b.min_, dtype=float) for b in boxes]).reshape(-1, 1, 3)
        self._b_hi = np.array([np.asarray(b.max_, dtype=float) for b in boxes]).reshape(-1, 1, 3)
        self._env_frames_at: tuple | None = None  # (env version, R, t), see _env_frames
        self.world_centres = np.zeros((len(gos), 3))  # base frame; the scene's set per base
        # for _gaps: robot bounding-sphere centres in their joint's frame, pair radii, table rows
        self._geom_joint = np.array([gos[g].parentJoint for g in range(n_r)], dtype=int)
        self._c_joint = np.array([gos[g].placement.act(self._centres[g]) for g in range(n_r)])
        self._r_pair = self.sphere_radii[self._pi] + self.sphere_radii[self._pj]
        self._t_idx = np.flatnonzero(self._table_pair)
        self._t_geom = self._pi[self._t_idx]
        self._t_r = self.sphere_radii[self._t_geom]
        self._table_plane = (np.array([0.0, 0.0, 1.0]), np.zeros(3))
        # is_free's broadphase runs on a copy with the environment's geometry first: the
        # manager walks the objects in order, and the contacts met first (table, object) end
        # a colliding check early (~25 % faster, free or not, than the robot-first order)
        n_e = len(gos) - n_r
        order = [*range(n_r, len(gos)), *range(n_r)]  # broadphase index -> geom_model index
        self._bp_index = np.argsort(order)  # geom_model index -> broadphase index
        bm = pin.GeometryModel()
        for g in order:
            bm.addGeometryObject(gos[g].copy())
        for i, j in self.pairs:
            a, b = int(self._bp_index[i]), int(self._bp_index[j])
            bm.addCollisionPair(pin.CollisionPair(min(a, b), max(a, b)))
        self._bp_model = bm
        self._bp_data = pin.GeometryData(bm)
        cold_start(self._bp_data)
        for p in self.soft_finger_pairs:
            self._bp_data.collisionRequests[p].security_margin = -mfp
        self._n_env = n_e
        self._broadphase = pin.BroadPhaseManager_NaiveCollisionManager(
            self.model, self._bp_model, self._bp_data)
        self._base_ref: object = None
        self._env_version = 0  # bumped whenever the environment's placements change
        self.robot_geometry_objects = rgeom
        self._hull: tuple | None = None  # built by _hulls() on first use
        self._layout: tuple | None = None  # found by _chain_layout() on first use
        self._layout_known = False
        self._tool: tuple | None = None  # built by _tool_points() on first use
        self._base_se3 = pin.SE3.Identity()
        self._margin_managers: dict[tuple[float, bool], object] = {}  # see margin_manager
        self._hull_bp: list | None = None  # see _hull_broadphase_model
        self._sync_base()

    # ------------------------------------------------------------------------ construction
    def _build_hulls(self, rgeom: pin.GeometryModel) -> tuple:
        """(hull model, its data, its broadphase manager, env version): a copy of
        :attr:`geom_model` whose robot meshes are their convex hulls (cached per robot).
        """
        hm = self.geom_model.copy()
        hulls = robot_hulls(rgeom)
        for g, go in enumerate(list(hm.geometryObjects)[: self.robot_geometries]):
            if hulls[g] is not None:
                go.geometry = hulls[g]
        hd = pin.GeometryData(hm)
        cold_start(hd)
        for k in self.soft_finger_pairs:
            hd.collisionRequests[k].security_margin = -self.max_finger_penetration
        for req in hd.distanceRequests:
            req.enable_signed_distance = True
        mgr = pin.BroadPhaseManager_NaiveCollisionManager(self.model, hm, hd)
        return hm, hd, mgr, -1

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
        path = self.robot.spec.path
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

    def set_object_pose(self, object_pose: ArrayLike) -> None:
        """Move the grasped object to ``object_pose`` (7,) without rebuilding the checker.

        The scene must come from :meth:`Scene.with_object` / :meth:`Scene.with_object_mesh`
        (which record the object pose); :attr:`scene` is updated.

        Raises
        ------
        InputError
            When the scene has no object pose, or ``object_pose`` is not a pose.
        """
        if self._object_pose is None:
            raise InputError("set_object_pose: the scene's object has no object pose; build it "
                             "with Scene.with_object(geometry, object_pose)")
        pose = np.asarray(object_pose, dtype=float)
        if pose.shape != (7,) or not np.all(np.isfinite(pose)):
            pose = check_pose(np.asarray(object_pose).tolist(), "object_pose")  # raises
        n = float(np.linalg.norm(pose[3:]))
        if abs(n - 1.0) > 1e-3:
            check_pose(pose.tolist(), "object_pose")  # raises, naming the norm
        pose = np.concatenate([pose[:3], pose[3:] / n])
        self._sync_base()
        T_wo = pose_to_se3(pose)
        T_bw = self._base_se3.inverse()
        n_r, gos = self.robot_geometries, self.geom_model.geometryObjects
        bps = self._bp_model.geometryObjects
        for e, T_os in zip(self._object_env, self._object_local):
            T_ws = T_wo * T_os
            self._env_world[e] = T_ws
            P = T_bw * T_ws
            gos[n_r + e].placement = P
            bps[e].placement = P
            self.world_centres[n_r + e] = P.act(self._centres[n_r + e])
        self._env_version += 1
        self._object_pose = pose
        self._scene = None  # rebuilt on demand

    def set_object(self, scene: Scene) -> None:
        """Place the grasped object where ``scene`` has it, without rebuilding the checker.

        ``scene`` is the checker's scene with the object elsewhere: the same table and
        obstacles, and object shapes that differ only in their poses (as
        :meth:`Scene.with_object` gives for another object pose). The checker then answers
        exactly as ``CollisionChecker(robot, scene)`` would: the object's placements are
        computed as a fresh checker computes them, and no answer depends on earlier queries.
        (:meth:`set_object_pose` moves the object by a pose instead, equal within rounding.)

        Raises
        ------
        InputError
            When ``scene`` differs from the checker's in anything but the object's poses.
        """
        s0 = self._scene0
        if not isinstance(scene, Scene):
            raise InputError(f"scene: expected a graspplan.scene.Scene, got {type(scene).__name__}")
        if scene.table != s0.table or not (scene.obstacles is s0.obstacles
                                           or scene.obstacles == s0.obstacles):
            raise InputError("set_object: the scene's table or obstacles differ from the "
                             "checker's; build a new CollisionChecker")
        if len(scene.object) != len(s0.object) or not all(
                _same_but_pose(a, b) for a, b in zip(scene.object, s0.object)):
            raise InputError("set_object: the scene's object differs from the checker's in "
                             "more than its pose; build a new CollisionChecker")
        self._sync_base()
        T_bw = self._base_se3.inverse()
        n_r, gos = self.robot_geometries, self.geom_model.geometryObjects
        bps = self._bp_model.geometryObjects
        for e, shape in zip(self._object_env, scene.object):
            T_ws = pose_to_se3(shape.pose)  # as __init__ and _sync_base place it
            self._env_world[e] = T_ws
            P = T_bw * T_ws
            gos[n_r + e].placement = P
            bps[e].placement = gos[n_r + e].placement
            self.world_centres[n_r + e] = gos[n_r + e].placement.act(self._centres[n_r + e])
        if scene.object_pose is not None:
            T_ow = pose_to_se3(scene.object_pose).inverse()  # for a later set_object_pose
            self._object_local = [T_ow * self._env_world[e] for e in self._object_env]
        self._env_version += 1
        self._object_pose = scene.object_pose
        self._scene0 = self._scene = scene

    @property
    def scene(self) -> Scene:
        """The scene checked (its object where :meth:`set_object_pose` put it last)."""
        if self._scene is None:
            s0 = self._scene0
            # _scene is None only after set_object_pose, which needs the scene's object pose
            assert self._object_pose is not None and s0.object_pose is not None
            delta = _pose_delta(self._object_pose, s0.object_pose)
            self._scene = replace(s0, object=tuple(s.moved(delta) for s in s0.object),
                                  object_pose=self._object_pose)
        return self._scene

    @property
    def robot(self) -> Robot:
        """The robot checked; assign the same robot at another base
        (:meth:`Robot.at_base <graspplan.robot.robot.Robot.at_base>`) to move it: the scene
        stays where it is in the world.

        Raises
        ------
        InputError
            When the assigned robot is loaded from another robot file.
        """
        return self._robot

    @robot.setter
    def robot(self, robot: Robot) -> None:
        if robot.spec is not self._robot.spec:
            raise InputError(f"robot: this checker was built for {self._robot.name!r} "
                             f"({self._robot.source}); build a new one for {robot.name!r}")
        self._robot = robot

    def _sync_base(self, force: bool = False) -> None:
        """Place the environment in the base frame when ``robot.base`` was replaced."""
        base = self.robot.base
        if base is self._base_ref and not force:
            return
        T_wb = self.robot.base_se3
        T_bw = T_wb.inverse()
        gos = self.geom_model.geometryObjects
        n_r = self.robot_geometries
        for e, T_ws in enumerate(self._env_world):
            if self._env_kinds[e] == _TABLE:
                # a world-aligned box under the base, its top at z = table
                assert self._scene0.table is not None  # a table shape only with a table
                centre = np.array([T_wb.translation[0], T_wb.translation[1],
                                   self._scene0.table - _TABLE_THICKNESS / 2])
                T_ws = pin.SE3(np.eye(3), centre)
            gos[n_r + e].placement = T_bw * T_ws
            self._bp_model.geometryObjects[e].placement = gos[n_r + e].placement
            self.world_centres[n_r + e] = gos[n_r + e].placement.act(self._centres[n_r + e])
        if self._scene0.table is not None:
            n_b = T_wb.rotation.T @ np.array([0.0, 0.0, 1.0])
            self._table_plane = (n_b, T_wb.actInv(np.array([0.0, 0.0, self._scene0.table])))
        self._base_se3 = T_wb
        self._base_ref = base
        self._env_version += 1

    # ------------------------------------------------------------------------ checks
    def checked_q(self, q: ArrayLike) -> NDArray[np.float64]:
        """``q`` (nq,) as floats, checked (its shape, finite values: the error names the joint)."""
        q = np.asarray(q, dtype=float)
        if q.shape != (self.model.nq,) or not math.isfinite(q.sum()):
            self.robot.check_q(q)  # raises with the joint names / the NaN
        return q

    def is_free(self, q: ArrayLike) -> bool:
        """Whether configuration ``q`` (nq,) has no forbidden contact (the fast path).

        C++ end to end: forward kinematics, an AABB broadphase over the active pairs, coal's
        narrowphase on the overlapping ones; stops at the first contact (environment pairs
        first). (A first pass on the links' convex hulls was tried: ~10 % faster on free
        configurations, 1.5x slower on colliding ones.)
        """
        self._sync_base()
        return not pin.computeCollisions(self.model, self.data, self._broadphase,
                                         self.checked_q(q), True)

    def is_clear(self, q: ArrayLike, margin: float) -> bool:
        """Whether ``q`` (nq,) is free with ``margin`` [m] of clearance on the exact geometry:
        no active pair closer than ``margin`` (coal's security margin on the meshes as meshes,
        the finger–object pairs included); :meth:`is_free` when ``margin`` is 0.

        The same C++ path as :meth:`is_free` (the AABB broadphase honours the margin), one
        ``GeometryData`` per margin asked (a planner asks a few).
        """
        if margin <= 0.0:
            return self.is_free(q)
        self._sync_base()
        return not pin.computeCollisions(self.model, self.data, self.margin_manager(margin),
                                         self.checked_q(q), True)

    def margin_manager(self, margin: float, *, hulls: bool = False):
        """The broadphase manager of :meth:`is_clear` at ``margin`` [m] (> 0; the manager of
        :meth:`is_free` at 0), built on first use: ``pin.computeCollisions(checker.model,
        checker.data, manager, q, True)`` is True where ``q`` is not clear (the scene placed
        for the robot's base as it was at the last call of a checker method).

        With ``hulls``, the same check with every robot mesh replaced by its convex hull
        (:func:`~graspplan.robot.geometry.robot_hulls`, which contains the mesh: "clear" there
        implies clear on the meshes; "not clear" does not imply it), the environment as placed
        at this call (ask again after moving the object).
        """
        if margin <= 0.0 and not hulls:
            return self._broadphase
        key = (float(max(margin, 0.0)), hulls)
        model = self._hull_broadphase_model() if hulls else self._bp_model
        mgr = self._margin_managers.get(key)
        if mgr is None:
            gd = pin.GeometryData(model)
            cold_start(gd, distances=False)  # a manager only asks collisions
            if margin > 0.0:
                for req in gd.collisionRequests:
                    req.security_margin = float(margin)
            else:  # contact only: the fingers' allowance in the object, as is_free
                for p in self.soft_finger_pairs:
                    gd.collisionRequests[p].security_margin = -self.max_finger_penetration
            mgr = pin.BroadPhaseManager_NaiveCollisionManager(self.model, model, gd)
            self._margin_managers[key] = mgr
        return mgr

    def _hull_broadphase_model(self) -> pin.GeometryModel:
        """The broadphase's model (environment first) with the robot's meshes as their convex
        hulls, its environment placed as the broadphase's is now.
        """
        hit = self._hull_bp
        if hit is None:
            bm = self._bp_model.copy()
            gos = bm.geometryObjects
            for g, hull in enumerate(robot_hulls(self.robot_geometry_objects)):
                if hull is not None:
                    gos[self._n_env + g].geometry = hull
            hit = self._hull_bp = [bm, -1]
        if hit[1] != self._env_version:
            src, dst = self._bp_model.geometryObjects, hit[0].geometryObjects
            for e in range(self._n_env):
                dst[e].placement = src[e].placement
            hit[1] = self._env_version
        return hit[0]

    def update_placements(self, q: ArrayLike) -> None:
        """Move the robot's geometry to configuration ``q`` (nq,) (and the base in step)."""
        self._sync_base()
        pin.forwardKinematics(self.model, self.data, self.checked_q(q))
        pin.updateGeometryPlacements(self.model, self.data, self.geom_model, self.geom_data)

    def sphere_gaps(self) -> NDArray[np.float64]:
        """A lower bound of each active pair's distance (n_pairs,) [m]: the gap between
        bounding spheres, or between a sphere and the table plane (placements updated).
        """
        H = np.array([m.homogeneous for m in self.data.oMi])  # (njoints, 4, 4)
        Hg = H[self._geom_joint]  # (n_robot_geometries, 4, 4)
        C = self.world_centres
        C[: self.robot_geometries] = (np.einsum("gij,gj->gi", Hg[:, :3, :3], self._c_joint)
                                      + Hg[:, :3, 3])
        d = C[self._pi] - C[self._pj]
        gaps = np.sqrt(np.einsum("ij,ij->i", d, d)) - self._r_pair
        if self._t_idx.size:
            n_b, p_b = self._table_plane
            gaps[self._t_idx] = C[self._t_geom] @ n_b - (p_b @ n_b) - self._t_r
        return gaps

    def _first_contact(self, gaps: NDArray[np.float64], *, far: bool = False) -> int | None:
        """The first active pair in contact (placements already updated), or None: the pairs
        whose bounds overlap, in pair order (then the others when ``far``).
        """
        gm, gd = self.geom_model, self.geom_data
        near = gaps <= 0.0
        order = (*np.flatnonzero(near), *np.flatnonzero(~near)) if far else np.flatnonzero(near)
        for k in order:
            if pin.computeCollision(gm, gd, int(k)):
                return int(k)
        return None

    def pair_distance(self, k: int) -> coal.DistanceResult:
        """coal's exact (signed) distance of active pair ``k`` at the current placements."""
        return pin.computeDistance(self.geom_model, self.geom_data, k)

    def _reason(self, k: int) -> tuple[str, tuple[str, str]]:
        i, j = self.pairs[k]
        a, b = self.link_names[i], self.link_names[j]
        if k in self._strict_fingers:
            return f"{a} touches {b} (a mesh: no finger contact allowed)", (a, b)
        if self.pair_kinds[k] == _FINGER:
            # the finger's deepest point: every geometry of that finger, every object shape
            depth = max(0.0, max(-float(self.pair_distance(p).min_distance)
                                 for p in self._finger_pairs
                                 if self.link_names[self.pairs[p][0]] == a))
            return f"{a} sinks {depth * 1e3:.0f} mm into {b}", (a, b)
        return f"{a} hits {b}", (a, b)

    def _penetration(self, gaps: NDArray[np.float64]) -> float:
        depth = 0.0
        fp = self._finger_arr
        for k in fp[gaps[fp] <= 0.0].tolist():
            depth = max(depth, -float(self.pair_distance(k).min_distance))
        return depth

    def _chain_layout(self) -> tuple | None:
        """``(chain, slot)`` for :meth:`_path_gaps`: the robot's batched kinematics and, per
        robot geometry, the chain index of its parent joint (-1: fixed to the base); None when
        a geometry hangs off a joint the chain does not hold, or the two kinematics disagree
        (then each configuration's :meth:`_gaps` are used). Found on first use.
        """
        if not self._layout_known:
            self._layout_known = True
            self._layout = self._find_layout()
        return self._layout

    def _find_layout(self) -> tuple | None:
        from graspplan.robot.kinematics import chain_of

        try:
            chain = chain_of(self.robot)
        except RobotConfigError:
            return None
        pos = {int(j): s for s, j in enumerate(chain.joints)}
        if chain.nq != self.model.nq or not all(int(j) == 0 or int(j) in pos
                                                for j in self._geom_joint):
            return None
        slot = np.array([pos.get(int(j), -1) for j in self._geom_joint], dtype=int)
        qs = np.vstack([self.robot.q_home,
                        self.robot.random_configuration(np.random.default_rng(0), 3)])
        rows = self._re_idx
        for q, g in zip(qs, self._chain_gaps(chain, slot, qs, boxes=False)):
            self.update_placements(q)
            if not np.allclose(g[rows], self.sphere_gaps()[rows], rtol=0.0, atol=1e-8):
                return None  # pragma: no cover - the chain is checked against Pinocchio
        return chain, slot

    def _path_gaps(self, qs: NDArray[np.float64]) -> NDArray[np.float64] | None:
        """:meth:`_gaps` at every configuration of a path ``qs`` (n, nq) at once, shape
        (n, n_pairs), from the batched kinematics; None without them (:meth:`_chain_layout`).
        """
        lay = self._chain_layout()
        if lay is None:
            return None
        chain, slot = lay
        return self._chain_gaps(chain, slot, qs)

    def _chain_gaps(self, chain, slot: NDArray[np.int64], qs: NDArray[np.float64], *,
                    boxes: bool = True, self_pairs: bool = False) -> NDArray[np.float64]:
        """The robot–environment pairs' bounding-sphere gaps of :meth:`_gaps` at
        configurations ``qs`` (n, nq), shape (n, n_pairs), from ``chain.joint_frames``
        (``slot``: see :meth:`_chain_layout`), lowered by ``_GAP_SLACK``; with ``boxes``
        tightened by the environment bodies' boxes (:func:`_sphere_box_gaps`). The self pairs
        are bounded only with ``self_pairs`` (else ``inf``).
        """
        self._sync_base()
        n_r, n = self.robot_geometries, len(qs)
        W = chain.joint_frames(qs)  # (n_joints, n, 4, 4), base frame
        mov = slot >= 0
        Hg = W[slot[mov]]  # (m, n, 4, 4)
        rob = np.empty((n_r, n, 3))  # the robot's sphere centres, base frame
        rob[~mov] = self._c_joint[~mov][:, None, :]  # on joint 0: the base frame
        rob[mov] = (Hg[..., :3, :3] @ self._c_joint[mov][:, None, :, None])[..., 0] \
            + Hg[..., :3, 3]
        rows = self._re_idx
        d = rob[self._pi[rows]] - self.world_centres[self._pj[rows]][:, None, :]
        gaps = np.full((len(self.pairs), n), math.inf)
        gaps[rows] = np.sqrt(np.einsum("pni,pni->pn", d, d)) - self._r_pair[rows, None]
        if self_pairs and self._self_idx.size:
            sr = self._self_idx
            d = rob[self._pi[sr]] - rob[self._pj[sr]]
            gaps[sr] = np.sqrt(np.einsum("pni,pni->pn", d, d)) - self._r_pair[sr, None]
        if self._t_idx.size:
            n_b, p_b = self._table_plane
            gaps[self._t_idx] = rob[self._t_geom] @ n_b - (p_b @ n_b) - self._t_r[:, None]
        if boxes and self._b_idx.size:  # a robot sphere against a body's box: tighter
            gaps[self._b_idx] = _sphere_box_gaps(gaps[self._b_idx], rob[self._b_rob],
                                                 self.sphere_radii[self._b_rob],
                                                 *self._env_frames(), self._b_env, self._b_lo,
                                                 self._b_hi)
        return gaps.T - _GAP_SLACK

    def batched_kinematics(self) -> tuple | None:
        """``(chain, slot)``: the robot's batched kinematics
        (:class:`~graspplan.robot.kinematics.KinematicChain`) and, per robot geometry, the
        chain index of its parent joint (-1: fixed to the base); None where the chain does not
        hold every geometry (then :meth:`path_bounds` is None too).
        """
        return self._chain_layout()

    @property
    def local_sphere_centres(self) -> NDArray[np.float64]:
        """(n_robot_geometries, 3) [m]: each robot geometry's bounding-sphere centre in its
        parent joint's frame (radius :attr:`sphere_radii`).
        """
        return self._c_joint

    def path_bounds(self, qs: ArrayLike) -> NDArray[np.float64] | None:
        """Lower bounds of every active pair's signed distance (coal's, on the meshes) at each
        configuration of ``qs`` (n, nq) at once, shape (n, n_pairs) [m]: the bounding-sphere
        gaps of :meth:`sphere_gaps` from the batched kinematics, the environment pairs
        tightened by the bodies' boxes; None where the batched kinematics do not hold the
        robot.
        """
        lay = self._chain_layout()
        if lay is None:
            return None
        chain, slot = lay
        return self._chain_gaps(chain, slot, np.atleast_2d(np.asarray(qs, dtype=float)),
                                self_pairs=True)

    def _env_frames(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The environment geometries' rotations (n_env, 3, 3) and origins (n_env, 3) in the
        base frame (their placements), kept per environment version.
        """
        hit = self._env_frames_at
        if hit is None or hit[0] != self._env_version:
            gos = self.geom_model.geometryObjects
            env = range(self.robot_geometries, len(gos))
            R = np.array([gos[g].placement.rotation for g in env]).reshape(-1, 3, 3)
            t = np.array([gos[g].placement.translation for g in env]).reshape(-1, 3)
            hit = self._env_frames_at = (self._env_version, R, t)
        return hit[1], hit[2]

    def _clearance(self, gaps: NDArray[np.float64], best: float = math.inf) -> float:
        """The smallest robot–environment distance (coal, on the meshes) if below ``best``,
        else ``best`` (placements updated; ``gaps`` from :meth:`_gaps`).

        Exact, with two lower bounds pruning the mesh distances: the pairs are taken in order
        of their bounding-sphere gap until the gap reaches the best distance found, and a pair
        whose robot side is a mesh is first measured on that mesh's convex hull (which contains
        the mesh, so its distance is never larger): its mesh distance is computed only when
        the hull distance is below the best (within ``_HULL_SLACK``). ``best`` carries the
        smallest distance along a path from one configuration to the next.
        """
        env = self._env_pairs
        near = env[gaps[env] < best]
        hull = None
        for k in near[np.argsort(gaps[near], kind="stable")].tolist():
            if gaps[k] >= best:
                break
            if self.hull_bounded[k]:
                if hull is None:
                    hull = self.hull_geometry()
                    pin.updateGeometryPlacements(self.model, self.data, *hull)
                if float(pin.computeDistance(*hull, k).min_distance) - _HULL_SLACK >= best:
                    continue
            best = min(best, float(self.pair_distance(k).min_distance))
        return best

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
        self.update_placements(q)
        gaps = self.sphere_gaps()
        k = self._first_contact(gaps)  # only pairs whose bounding spheres overlap can touch
        unnamed = False
        if k is None and not self.is_free(q):  # a safety net: is_free has the last word
            self.update_placements(q)
            k = self._first_contact(gaps, far=True)
            unnamed = k is None
        pen = self._penetration(gaps) if penetration else math.nan
        clear = self._clearance(gaps) if distances else math.nan
        if unnamed:  # pragma: no cover - the broadphase and the pairs never disagree in tests
            return CollisionReport(False, "a contact no single pair reports", None, clear, pen)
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
            reasons[i] = self.check(qs[i], penetration=False).reason
        return free, reasons

    def check_path(self, qs: ArrayLike, *, distances: bool = False,
                   penetration: bool = True) -> CollisionReport:
        """The first failing configuration of a path ``qs`` (n, nq), or ok.

        When ok: with the smallest clearance (``distances=True``) and the deepest finger
        penetration along it (``penetration=False``: not computed, ``nan`` — the verdict alone
        is faster).
        """
        qs = np.atleast_2d(np.asarray(qs, dtype=float))
        idx = self.first_colliding(qs)
        if idx is not None:
            r = self.check(qs[idx], distances=distances, penetration=penetration)
            return r._replace(index=idx)
        if not (penetration or distances):
            return CollisionReport(True, None, None, math.nan, math.nan)
        clear, pen = self.path_clearance(qs, distances=distances, penetration=penetration)
        return CollisionReport(True, None, None, clear, pen)

    def first_colliding(self, qs: NDArray[np.float64]) -> int | None:
        """The index of the first configuration of ``qs`` (n, nq) that :meth:`is_free`
        rejects, or None; a valid path is validated once, not per configuration.
        """
        if qs.ndim == 2 and qs.shape[1] == self.model.nq and np.isfinite(qs).all():
            self._sync_base()
            m, d, bp = self.model, self.data, self._broadphase
            return next((i for i, q in enumerate(qs) if pin.computeCollisions(m, d, bp, q, True)),
                        None)
        return next((i for i, q in enumerate(qs) if not self.is_free(q)), None)  # raises

    def path_clearance(self, qs: ArrayLike, *, distances: bool = True,
                       penetration: bool = True) -> tuple[float, float]:
        """The smallest clearance and the deepest finger penetration along a path.

        What :meth:`check_path` reports for a free path, without its verdict: for a path
        already checked free with this checker (a selected grasp's pre-grasp, approach and
        grasp), it does not check it again.

        Parameters
        ----------
        qs : array_like of shape (n, nq)
        distances, penetration : bool
            Compute the clearance / the penetration (``nan`` in its place without).

        Returns
        -------
        clearance : float
            [m] the smallest robot–environment distance over the path (coal, on the meshes,
            as :meth:`check` with ``distances=True``); ``inf`` without such a pair.
        penetration : float
            [m] the deepest finger penetration into the object over the path (>= 0).
        """
        qs = np.atleast_2d(np.asarray(qs, dtype=float))
        clear, pen = math.inf if distances else math.nan, 0.0
        batch = self._path_gaps(qs) if len(qs) > 1 else None  # every configuration's bounds
        touch: NDArray[np.bool_] = np.ones(len(qs), bool)  # a finger may touch the object
        low = np.full(len(qs), -math.inf)  # the lowest bound of a robot–environment pair
        if batch is not None:
            fp, env = self._finger_arr, self._env_pairs
            touch = np.asarray((batch[:, fp] <= 0.0).any(axis=1) if penetration and fp.size
                               else ~touch)
            low = batch[:, env].min(axis=1) if env.size else -low
        for i, q in enumerate(qs):
            if not (touch[i] or low[i] < clear):  # nothing can change the answer here
                continue
            self.update_placements(q)
            gaps = self.sphere_gaps() if batch is None else batch[i]
            if penetration:
                pen = max(pen, self._penetration(gaps))
            if distances:  # only the pairs that may come closer than the path so far
                clear = self._clearance(gaps, clear)
        return clear, pen if penetration else math.nan

    def penetrations(self, qs: ArrayLike) -> NDArray[np.float64]:
        """The deepest finger penetration into the object at each configuration.

        :meth:`check`'s ``penetration`` without its verdict (a grasp already checked), for a
        batch: the fingers' bounds at every configuration at once, coal's depths only where a
        finger may touch the object.

        Parameters
        ----------
        qs : array_like of shape (n, nq)

        Returns
        -------
        ndarray of shape (n,)
            [m] >= 0.
        """
        qs = np.atleast_2d(np.asarray(qs, dtype=float))
        out = np.zeros(len(qs))
        fp = self._finger_arr
        if not fp.size:
            return out
        batch = self._path_gaps(qs)
        touch = np.ones(len(qs), bool) if batch is None else (batch[:, fp] <= 0.0).any(axis=1)
        for i in np.flatnonzero(touch):
            self.update_placements(qs[i])
            out[i] = self._penetration(self.sphere_gaps() if batch is None else batch[i])
        return out

    def motion_steps(self, q_a: ArrayLike, q_b: ArrayLike, *, max_step: float = 0.005,
                     max_angle: float = 0.02) -> NDArray[np.float64]:
        """Configurations along the straight joint segment ``q_a → q_b`` (both included).

        Dense enough that no joint moves more than ``max_angle`` [rad] and the grasp frame no
        more than ``max_step`` [m] between two of them.

        Returns
        -------
        ndarray of shape (k, nq), k >= 2
        """
        q_a, q_b = self.checked_q(q_a), self.checked_q(q_b)
        dq = q_b - q_a
        n = max(1, int(math.ceil(float(np.max(np.abs(dq))) / max_angle)))
        for _ in range(4):
            qs, _ = densify(np.stack([q_a, q_b]), [n])
            pts = np.array([self.robot.fk_se3(q).translation for q in qs])
            travel = float(np.max(np.linalg.norm(np.diff(pts, axis=0), axis=1)))
            if travel <= max_step:
                return qs
            n = int(math.ceil(n * travel / max_step * 1.1))
        return qs

    def check_motion(self, q_a: ArrayLike, q_b: ArrayLike, *, max_step: float = 0.005,
                     max_angle: float = 0.02, penetration: bool = True) -> CollisionReport:
        """:meth:`check_path` on the dense straight joint segment ``q_a → q_b``.

        The segment's configurations are :meth:`motion_steps`.
        """
        return self.check_path(self.motion_steps(q_a, q_b, max_step=max_step,
                                                 max_angle=max_angle), penetration=penetration)

    # ------------------------------------------------------------------------ distances
    def distances(self, q: ArrayLike, *, detection: float = 0.10,
                  include_fingers_object: bool = False) -> list[PairDistance]:
        """The active pairs closer than ``detection`` [m] at ``q`` (nq,) (coal distances).

        Pairs whose bounding spheres are farther apart than ``detection`` are skipped without
        a narrowphase; the table uses its plane. The robot's link meshes are replaced by their
        convex hulls here (GJK/EPA: ~7x faster than mesh–mesh distances; a hull distance never
        exceeds the mesh's, so a collision limit built on it is conservative: the Panda's
        collision meshes are convex and the two agree, the UR5's and xArm7's hulls come up to
        3 cm closer than their meshes). The finger–object
        pairs (which a grasp must close) are left out unless ``include_fingers_object``.

        Returns
        -------
        list of PairDistance
            World-frame witness points and normal (robot → other), sorted by distance.
        """
        self.update_placements(q)
        gos = self.geom_model.geometryObjects
        near = self.sphere_gaps() <= detection
        if not include_fingers_object:
            near &= self.pair_kinds != _FINGER
        hull_model, hull_data = self.hull_geometry()
        pin.updateGeometryPlacements(self.model, self.data, hull_model, hull_data)
        out = []
        T = self._base_se3
        for k in np.flatnonzero(near):
            i, j = self.pairs[k]
            res = pin.computeDistance(hull_model, hull_data, int(k))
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

    def hull_geometry(self) -> tuple[pin.GeometryModel, pin.GeometryData]:
        """The geometry model with the robot's meshes replaced by their convex hulls, its
        environment placements kept in step with :attr:`geom_model`.
        """
        if self._hull is None:
            self._hull = self._build_hulls(self.robot_geometry_objects)
        hm, hd, _, version = self._hull
        if version != self._env_version:
            src, dst = self.geom_model.geometryObjects, hm.geometryObjects
            for g in range(self.robot_geometries, len(src)):
                dst[g].placement = src[g].placement
            self._hull = (hm, hd, self._hull[2], self._env_version)
        return hm, hd

    # ------------------------------------------------------------------------ reference
    def _tool_points(self) -> tuple[list[str], NDArray[np.float64], NDArray[np.int64]]:
        """The geometries rigid with the grasp frame (its parent joint's): their names, their
        vertices in the grasp frame (hull points of meshes, box corners), and the geometry of
        each vertex; cached.
        """
        if self._tool is None:
            rob = self.robot
            f = rob.model.frames[rob.grasp_frame_id]
            X_gj = f.placement.inverse()  # joint frame -> grasp frame
            hulls = robot_hulls(self.robot_geometry_objects)
            names: list[str] = []
            pts: list[NDArray[np.float64]] = []
            owner: list[NDArray[np.int64]] = []
            for g, go in enumerate(self.geom_model.geometryObjects[: self.robot_geometries]):
                if go.parentJoint != f.parentJoint:
                    continue
                geo = go.geometry
                local = local_vertices(geo if isinstance(geo, coal.Box) else hulls[g])
                if local is None:
                    continue
                X = X_gj * go.placement
                pts.append(local @ X.rotation.T + X.translation)
                owner.append(np.full(len(local), len(names)))
                names.append(self.link_names[g])
            self._tool = (names, np.vstack(pts) if pts else np.zeros((0, 3)),
                          np.concatenate(owner) if owner else np.zeros(0, int))
        return self._tool

    def table_hits(self, grasp_poses: ArrayLike) -> list[str | None]:
        """Which link rigid with the grasp frame certainly hits the table at each grasp-frame
        pose (n, 7) (world frame), whatever the arm's configuration: a vertex of its geometry
        inside the table's box. None where none does (the pose may still collide).

        A cheap, exact rejection before any IK: the hand, the fingers and the last link move
        with the grasp frame, so their geometry at a pose does not depend on the arm.
        """
        poses = np.atleast_2d(np.asarray(grasp_poses, dtype=float))
        out: list[str | None] = [None] * len(poses)
        if self.scene.table is None or len(poses) == 0:
            return out
        names, pts, owner = self._tool_points()
        if len(pts) == 0:
            return out
        from graspplan.quaternion import to_matrix

        R = to_matrix(poses[:, 3:])  # (n, 3, 3)
        W = R @ pts.T + poses[:, :3, None]  # (n, 3, P) the points in the world
        base = np.asarray(self.robot.base[:2], dtype=float)
        z = W[:, 2]
        inside = ((z < self.scene.table) & (z > self.scene.table - _TABLE_THICKNESS)
                  & (np.abs(W[:, 0] - base[0]) < _TABLE_SIDE / 2)
                  & (np.abs(W[:, 1] - base[1]) < _TABLE_SIDE / 2))
        for i in np.flatnonzero(inside.any(axis=1)):
            out[i] = names[int(owner[np.argmax(inside[i])])]
        return out

    def reference_collides(self, q: ArrayLike) -> bool:
        """Pinocchio's ``computeCollisions`` on the same pairs (no broadphase).

        The reference of :meth:`is_free` (True: some pair in contact).
        """
        self._sync_base()
        return bool(pin.computeCollisions(self.model, self.data, self.geom_model,
                                          self.geom_data, self.checked_q(q), True))

    def with_fingers(self, fingers: str | float | Sequence[float]) -> CollisionChecker:
        """The same scene with the gripper at ``fingers`` (validated against the URDF's limits,
        see :func:`~graspplan.robot.geometry.finger_values`); ``self`` when it is the same.
        """
        if finger_values(self.robot, fingers) == finger_values(self.robot, self.fingers):
            return self
        return CollisionChecker(self.robot, self.scene, fingers=fingers,
                                max_finger_penetration=self.max_finger_penetration)

    def __reduce__(self):
        """Pickled as its arguments (for process pools): rebuilt on the other side."""
        return (_rebuild_checker, (self.robot, self.scene, self.fingers,
                                   self.max_finger_penetration))

    def __repr__(self) -> str:
        return (f"CollisionChecker({self.robot.name!r}, pairs={len(self.pairs)}, "
                f"table={self.scene.table}, obstacles={len(self.scene.obstacles)}, "
                f"object={len(self.scene.object)}, fingers={self.fingers!r})")


def _rebuild_checker(robot: Robot, scene: Scene, fingers, max_finger_penetration: float
                     ) -> CollisionChecker:
    return CollisionChecker(robot, scene, fingers=fingers,
                            max_finger_penetration=max_finger_penetration)
