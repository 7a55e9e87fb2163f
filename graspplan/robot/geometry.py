"""The collision geometry of a robot and a scene: the one place it is built (Pinocchio + coal).

Everything that checks, measures or certifies contacts (:mod:`graspplan.robot.collision`'s
checker, :mod:`graspplan.robot.distances`' fast distances for the controller and the planner,
:mod:`graspplan.robot.certify`'s path certificates) takes its geometry from here:

- :func:`robot_collision_model`: the URDF's collision geometry (the **original** meshes and
  primitives: the truth of every "collision-free"), reduced with the robot's locked joints and
  the gripper at a given opening (:func:`finger_values`, validated against the URDF's limits);
- :func:`robot_hulls` / :func:`convex_hull`: the conservative stand-ins of the meshes, their
  **true** convex hulls (qhull on the mesh's vertices). A hull contains its mesh, so a distance
  measured on it is never larger than the mesh's: a lower bound. (coal's
  ``buildConvexRepresentation`` is *not* a hull of a non-convex mesh: it keeps the mesh's own
  triangles as the faces of a polytope and over-reports distances, by up to 0.43 m on the
  UR5's upper arm.)
- :func:`shape_geometry`: the coal shape of a scene entry;
- :func:`self_pair_exclusions`: which self pairs are never checked: the SRDF's disabled pairs
  and the **adjacent** links (joined by a joint of the URDF, directly or through links without
  collision geometry), as MoveIt does.
"""

from __future__ import annotations

import math
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from graspplan.errors import InputError, RobotConfigError, SceneError
from graspplan.robot.description import angle_model
from graspplan.robot.robot import Robot
from graspplan.scene import Shape

__all__ = [
    "read_disabled_pairs",
    "adjacent_links",
    "self_pair_exclusions",
    "finger_values",
    "finger_limits",
    "robot_collision_model",
    "robot_hulls",
    "convex_meshes",
    "convex_hull",
    "hull_of_points",
    "box_corners",
    "local_vertices",
    "shape_geometry",
    "cold_start",
]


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


_SRDF_CACHE: dict[tuple[str, float], frozenset] = {}


def disabled_pairs(srdf: Path) -> set[frozenset[str]]:
    """The SRDF's disabled collision pairs (link-name pairs), cached per file and mtime."""
    key = (str(srdf), Path(srdf).stat().st_mtime)
    if key not in _SRDF_CACHE:
        _SRDF_CACHE[key] = frozenset(read_disabled_pairs(srdf))
    return set(_SRDF_CACHE[key])


_ROBOT_CACHE: dict[tuple, tuple[pin.Model, pin.GeometryModel]] = {}


def finger_values(robot: Robot, fingers: str | float | Sequence[float]) -> tuple[float, ...]:
    """The gripper joint values for ``fingers``.

    ``fingers`` is "open", "closed", a fraction (0 open … 1 closed) or the values themselves.
    """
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
    try:
        vals = tuple(float(v) for v in fingers)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        raise InputError(f"fingers: expected 'open', 'closed', a fraction or "
                         f"{len(g.joints)} joint values, got {fingers!r}") from None
    if len(vals) != len(g.joints):
        raise InputError(f"fingers: {len(g.joints)} values ({', '.join(g.joints)}), "
                         f"got {len(vals)}")
    lo, hi = finger_limits(robot)
    for name, v, a, b in zip(g.joints, vals, lo, hi):
        if not (math.isfinite(v) and a - 1e-9 <= v <= b + 1e-9):
            raise InputError(f"fingers: {name} = {v:g} is outside the URDF's limits "
                             f"[{a:g}, {b:g}]")
    return vals


def finger_limits(robot: Robot) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The URDF's position limits of the gripper joints (``[gripper] joints``): (lower, upper)."""
    g = robot.gripper
    if g is None or not g.joints:
        return (), ()
    full = robot.spec.full_model
    lo, hi = [], []
    for name in g.joints:
        jm = full.joints[full.getJointId(name)]
        lo.append(float(full.lowerPositionLimit[jm.idx_q]))
        hi.append(float(full.upperPositionLimit[jm.idx_q]))
    return tuple(lo), tuple(hi)


def robot_collision_model(robot: Robot, fingers: str | float | Sequence[float] = "open"
                          ) -> tuple[pin.Model, pin.GeometryModel]:
    """The reduced kinematic model and its collision geometry.

    Cached per robot file and finger configuration; do not modify the returned objects.
    The URDF's collision geometry reduced with the robot's locked joints, the gripper joints
    (``[gripper] joints``) locked at ``fingers``; the model speaks one angle per joint
    (:func:`graspplan.robot.description.angle_model`), as :attr:`Robot.model`.
    """
    built = robot.spec
    vals = finger_values(robot, fingers)
    key = (str(built.path), str(built.urdf), built.locked_ids,
           tuple(np.asarray(built.q_full_ref).tolist()), vals)
    hit = _ROBOT_CACHE.get(key)
    if hit is not None:
        return hit
    try:
        full, geom = pin.buildModelsFromUrdf(str(built.urdf), package_dirs=robot.package_dirs,
                                             geometry_types=pin.GeometryType.COLLISION)
    except (RuntimeError, ValueError, OSError) as e:  # a mesh gone since the robot loaded
        raise RobotConfigError(f"{built.urdf}: cannot read its collision geometry: {e}") \
            from None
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
    model = angle_model(model)  # one angle per continuous joint, as the robot's model
    names = [model.names[i] for i in range(1, model.njoints)]
    if names != robot.joint_names:  # pragma: no cover - same reduction as Robot
        raise RobotConfigError(f"{built.path}: collision model joints {names} differ from "
                               f"the robot's {robot.joint_names}")
    _ROBOT_CACHE[key] = (model, geom)
    return model, geom


def hull_of_points(points: ArrayLike) -> coal.ConvexBase:
    """The convex hull (qhull) of ``points`` (k, 3), k >= 4 not all in a plane."""
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    return coal.Convex.convexHull(list(pts), False, None)


def convex_hull(geo) -> coal.ConvexBase:
    """The true convex hull of a coal mesh's vertices (:func:`hull_of_points`), in the mesh's
    frame.

    A conservative stand-in: it contains the mesh, so every distance to it is <= the mesh's.
    """
    return hull_of_points(np.asarray(geo.vertices(), dtype=float))


_HULL_CACHE: dict[int, tuple[pin.GeometryModel, list]] = {}


def robot_hulls(rgeom: pin.GeometryModel) -> list:
    """The convex hull (:func:`convex_hull`) of each robot mesh of ``rgeom``, None for a
    primitive (cached per cached robot geometry model).
    """
    hit = _HULL_CACHE.get(id(rgeom))
    if hit is not None and hit[0] is rgeom:
        return hit[1]
    hulls = [convex_hull(go.geometry) if isinstance(go.geometry, coal.BVHModelBase) else None
             for go in rgeom.geometryObjects]
    _HULL_CACHE[id(rgeom)] = (rgeom, hulls)
    return hulls


_CONVEX_CACHE: dict[int, tuple[pin.GeometryModel, list]] = {}


def convex_meshes(rgeom: pin.GeometryModel) -> list[bool]:
    """Per robot geometry of ``rgeom``: whether its hull's distances are its own (a convex
    mesh, or a primitive).

    Judged by the distances to both from 192 points outside the hull agreeing within 10 µm (a
    mesh is a surface: a point inside it is not inside the mesh). Used only to skip exact
    distances that cannot be tighter than the hull's: a wrong "convex" costs a certificate's
    speed, never its safety. Cached.
    """
    hit = _CONVEX_CACHE.get(id(rgeom))
    if hit is not None and hit[0] is rgeom:
        return hit[1]
    hulls = robot_hulls(rgeom)
    rng = np.random.default_rng(0)
    dirs = rng.normal(size=(64, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    ball = coal.Sphere(1e-3)
    req = coal.DistanceRequest()
    out = []
    for go, hull in zip(rgeom.geometryObjects, hulls):
        if hull is None:
            out.append(True)
            continue
        geo = go.geometry
        geo.computeLocalAABB()
        centre, radius = np.asarray(geo.aabb_center, dtype=float), float(geo.aabb_radius)
        same = True
        I = coal.Transform3s()
        for u in dirs:
            for f in (0.3, 0.7, 1.2):  # inside the box and around it
                T = coal.Transform3s()
                T.setTranslation(centre + f * radius * u)
                r1, r2 = coal.DistanceResult(), coal.DistanceResult()
                coal.distance(geo, I, ball, T, req, r1)
                coal.distance(hull, I, ball, T, req, r2)
                if r2.min_distance > 0 and abs(r1.min_distance - r2.min_distance) > 1e-5:
                    same = False
                    break
            if not same:
                break
        out.append(same)
    _CONVEX_CACHE[id(rgeom)] = (rgeom, out)
    return out


def box_corners(lo: ArrayLike, hi: ArrayLike) -> NDArray[np.float64]:
    """The 8 corners (8, 3) of the axis-aligned box ``lo`` .. ``hi`` (3,) each."""
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    pick = np.array([[sx, sy, sz] for sx in (0, 1) for sy in (0, 1) for sz in (0, 1)])
    return np.where(pick == 1, hi, lo)


def local_vertices(geo) -> NDArray[np.float64] | None:
    """The vertices (k, 3), in its own frame, of a box (its corners) or of a convex polytope
    without a swept-sphere radius (its points); None for other geometries.
    """
    if isinstance(geo, coal.Box):
        h = np.asarray(geo.halfSide, dtype=float)
        return box_corners(-h, h)
    if isinstance(geo, coal.ConvexBase) and geo.getSweptSphereRadius() == 0:
        return np.asarray(geo.points(), dtype=float).reshape(-1, 3)
    return None


def shape_geometry(shape: Shape) -> coal.CollisionGeometry:
    """The coal geometry of a scene shape (centred at the shape's pose, axis along local z)."""
    if shape.kind == "box":
        assert shape.size is not None  # Shape validates its fields per kind
        return coal.Box(*map(float, shape.size))
    if shape.kind == "sphere":
        assert shape.radius is not None
        return coal.Sphere(float(shape.radius))
    if shape.kind in ("cylinder", "capsule"):
        assert shape.radius is not None and shape.length is not None
        kind = coal.Cylinder if shape.kind == "cylinder" else coal.Capsule
        return kind(float(shape.radius), float(shape.length))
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


def cold_start(gd: pin.GeometryData, *, distances: bool = True) -> None:
    """Start every GJK of ``gd`` from coal's default guess (its distance queries' too unless
    not ``distances``: a collision-only data, ~0.35 ms less).

    Pinocchio's ``GeometryData`` warm-starts each pair's GJK from the pair's previous query,
    so an answer depends (in its last digits, up to GJK's tolerance) on what was asked before.
    Without it an answer is a function of the placements alone, and a checker re-used across
    requests answers exactly as a fresh one (measured: a selection is no slower).
    """
    with warnings.catch_warnings():  # coal 3 deprecates the flag that Pinocchio sets
        warnings.simplefilter("ignore", DeprecationWarning)
        for reqs in ((gd.collisionRequests, gd.distanceRequests) if distances
                     else (gd.collisionRequests,)):
            for req in reqs:
                if getattr(req, "enable_cached_gjk_guess", False):
                    req.enable_cached_gjk_guess = False


# --------------------------------------------------------------------------------------------
# Self pairs never checked
# --------------------------------------------------------------------------------------------
_ADJ_CACHE: dict[tuple[str, float], frozenset] = {}


def adjacent_links(robot: Robot) -> frozenset[frozenset[str]]:
    """The pairs of adjacent links, as MoveIt counts them: links with collision geometry joined
    by a joint of the URDF (fixed ones included), directly or through links without collision
    geometry. Cached per URDF file.
    """
    path = Path(robot.urdf_path)
    key = (str(path), path.stat().st_mtime)
    hit = _ADJ_CACHE.get(key)
    if hit is not None:
        return hit
    try:
        full, geom = pin.buildModelsFromUrdf(str(path), package_dirs=robot.package_dirs,
                                             geometry_types=pin.GeometryType.COLLISION)
    except (RuntimeError, ValueError, OSError) as e:
        raise RobotConfigError(f"{path}: cannot read its collision geometry: {e}") from None
    with_geom = {full.frames[go.parentFrame].name for go in geom.geometryObjects}
    frames = full.frames

    def parent_body(fid: int) -> int | None:
        """The body frame of the parent link (through the joint frame in between)."""
        f = frames[fid].parentFrame
        while True:
            if frames[f].type == pin.FrameType.BODY:
                return f
            if f == 0 or frames[f].parentFrame == f:
                return None
            f = frames[f].parentFrame

    pairs = set()
    for fid, fr in enumerate(frames):
        if fr.type != pin.FrameType.BODY or fr.name not in with_geom:
            continue
        p = parent_body(fid)
        while p is not None and frames[p].name not in with_geom:
            p = parent_body(p)
        if p is not None:
            pairs.add(frozenset((fr.name, frames[p].name)))
    _ADJ_CACHE[key] = out = frozenset(pairs)
    return out


def self_pair_exclusions(robot: Robot) -> set[frozenset[str]]:
    """The self pairs (link names) never checked: the SRDF's disabled pairs (when the robot
    file names one) and the adjacent links (:func:`adjacent_links`).
    """
    pairs = set(adjacent_links(robot))
    if robot.srdf_path is not None:
        pairs |= disabled_pairs(robot.srdf_path)
    return pairs
