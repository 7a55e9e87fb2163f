"""The robot's hand for physics verification, read from its URDF and its robot file.

:func:`hand_model` reads the URDF's collision geometry through Pinocchio (as
:func:`graspplan.robot.collision.robot_collision_model` does, without its reduction) and keeps
the geometry of the *hand*: the tool frame's link, the ``[gripper] finger_links`` and their
parent links, and the links holding ``[gripper] finger_geometries``. Every part is expressed in
the grasp frame with the fingers **open** (docs/model-format.md: origin between the fingers,
+z approach, +y closing, finger 1 → finger 2).

The hand is split into a *palm* (everything that does not move) and two *jaws*; jaw 0 sits on
the −y side and closes towards +y, jaw 1 on the +y side closes towards −y. How a robot's jaws
move:

- **finger joints in the URDF** (``[gripper] joints``): each joint moves the geometry it
  carries, from ``open`` to ``closed``, along (prismatic) or about (revolute) its URDF axis. The
  Panda: two prismatic fingers. The Z1: one revolute jaw (``gripperMover``) that closes onto a
  fixed jaw, which is part of the stator's mesh; the stator is then a *fixed* jaw (it does not
  move, but its pad counts).
- **no finger joint** (the UR5's two boxes on ``tool0``, the Jaco2 whose URDF fixes its
  fingers open): the finger geometry is split by side (the sign of its centre's y) and each
  side becomes a jaw that slides along the grasp y axis towards the other, at most until the two
  inner faces meet at the grasp point. A parallel jaw is the one gripper that closes these
  shapes along the closing direction the robot file's grasp frame declares; the alternative
  (fingers that cannot move) can hold nothing, and the Jaco2's real finger curl is not in its
  URDF. The stroke is the gap between the open fingers (UR5: 50 mm).

Each jaw presses with the robot file's ``[gripper] force`` [N]; a revolute jaw's torque limit
is that force times its lever (the distance from the hinge axis to the grasp point).

A jaw's **pad** is the face of its geometry nearest the closing plane ``y = 0``: the vertices
within :data:`PAD_DEPTH` of the innermost one, among those no more than :data:`PAD_REACH` behind
the grasp point; its rectangle in the grasp frame's x and z is where a contact's centre of
pressure is measured (:mod:`graspplan.sim.protocol`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from graspplan.errors import RobotConfigError
from graspplan.robot.description import resolve_frame
from graspplan.robot.robot import Robot, load_robot, pose_to_se3

__all__ = ["Part", "Jaw", "HandModel", "hand_model", "PAD_DEPTH", "PAD_REACH"]

#: [m] vertices within this distance (along y) of a jaw's innermost vertex form its pad.
PAD_DEPTH = 1.5e-3
#: [m] pad vertices lie at most this far behind the grasp point (grasp z >= −PAD_REACH).
PAD_REACH = 0.04
#: [m] a curling finger's pad is its inner face when it holds an object twice this wide.
CURL_PAD_HALF_WIDTH = 0.015


@dataclass(frozen=True)
class Part:
    """One convex collision shape of the hand, in the grasp frame with the fingers open.

    ``kind`` is ``box`` (``size``: half sizes (3,)), ``sphere`` (radius (1,)), ``cylinder`` /
    ``capsule`` (radius, half length (2,)) or ``mesh`` (``vertices`` (k, 3): the part is their
    convex hull). ``pose`` is (7,) ``[x y z qw qx qy qz]``; mesh vertices are already in the
    grasp frame (pose identity).
    """

    name: str
    kind: str
    size: NDArray[np.float64]
    pose: NDArray[np.float64]
    vertices: NDArray[np.float64] | None = None

    def points(self) -> NDArray[np.float64]:
        """Points of the part in the grasp frame (k, 3): a box's corners, a mesh's vertices,
        the end caps' extreme points of a round shape (enough for its bounding box).
        """
        if self.vertices is not None:
            return self.vertices
        from graspplan.quaternion import to_matrix

        R = to_matrix(self.pose[3:])
        if self.kind == "box":
            h = self.size
            loc = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h
        else:
            r = self.size[0]
            hl = self.size[1] + (r if self.kind == "capsule" else 0.0) if self.size.size > 1 else r
            loc = np.array([[sx * r, sy * r, sz * hl] for sx in (-1, 1) for sy in (-1, 1)
                            for sz in (-1, 1)])
        return loc @ R.T + self.pose[:3]


@dataclass(frozen=True)
class Jaw:
    """A jaw of the hand.

    ``motion`` is ``slide`` (along ``axis``), ``hinge`` (about ``axis`` through ``anchor``) or
    ``fixed``; ``axis`` (3,) is the closing direction in the grasp frame (a positive joint value
    closes), ``travel`` the joint range from open (0) to closed [m or rad], ``force`` [N] the
    closing force (a hinge's torque limit is ``force * lever`` [N m]). ``pad_centre`` (3,) and
    ``pad_half`` (2,) (grasp x and z) are the pad rectangle at the open pose.
    """

    name: str
    parts: tuple[Part, ...]
    motion: str
    axis: NDArray[np.float64]
    anchor: NDArray[np.float64]
    travel: float
    lever: float
    pad_centre: NDArray[np.float64]
    pad_half: NDArray[np.float64]


@dataclass(frozen=True)
class HandModel:
    """A robot's hand: palm parts, two jaws (0 at −y, 1 at +y), the finger force [N], and the
    open width [m] between the two pads along y.
    """

    robot: str
    palm: tuple[Part, ...]
    jaws: tuple[Jaw, Jaw]
    force: float
    open_width: float


def _body_ancestor(model, fid: int) -> int:
    """The nearest BODY frame at or above frame ``fid``."""
    import pinocchio as pin

    while model.frames[fid].type != pin.FrameType.BODY and fid > 0:
        fid = model.frames[fid].parentFrame
    return fid


def _part(go, T_go, *, decompose: bool) -> list[Part]:
    """The :class:`Part` list of one Pinocchio geometry object placed at ``T_go`` (grasp ←
    geometry, ``pin.SE3``).
    """
    import coal

    from graspplan.quaternion import from_matrix

    geo = go.geometry
    pose = np.concatenate([T_go.translation, from_matrix(T_go.rotation)])
    if isinstance(geo, coal.Box):
        return [Part(go.name, "box", np.asarray(geo.halfSide, float), pose)]
    if isinstance(geo, coal.Sphere):
        return [Part(go.name, "sphere", np.array([geo.radius]), pose)]
    if isinstance(geo, (coal.Cylinder, coal.Capsule)):
        kind = "cylinder" if isinstance(geo, coal.Cylinder) else "capsule"
        return [Part(go.name, kind, np.array([geo.radius, geo.halfLength]), pose)]
    if isinstance(geo, coal.BVHModelBase):
        from graspplan.sim.mesh import bvh_arrays, convex_parts

        v, t = bvh_arrays(geo, go.meshPath or go.name)
        pieces = convex_parts(v, t, quality="hand") if decompose else [_hull_points(v)]
        R, p = T_go.rotation, T_go.translation
        return [Part(f"{go.name}:{i}", "mesh", np.zeros(3), np.array([0, 0, 0, 1.0, 0, 0, 0]),
                     pc @ R.T + p) for i, pc in enumerate(pieces)]
    raise RobotConfigError(f"geometry {go.name}: {type(geo).__name__} is not supported in "
                           "physics verification (box, sphere, cylinder, capsule, mesh)")


def _rotation(axis: NDArray, angle: float) -> NDArray[np.float64]:
    """The rotation matrix (3, 3) of ``angle`` [rad] about the unit ``axis`` (3,)."""
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)


def _moved(p: Part, R: NDArray, anchor: NDArray) -> Part:
    """Part ``p`` as a mesh of its points rotated by ``R`` (3, 3) about ``anchor`` (3,)."""
    return Part(p.name, "mesh", np.zeros(3), np.array([0, 0, 0, 1.0, 0, 0, 0]),
                (p.points() - anchor) @ R.T + anchor)


def _hull_points(v: NDArray) -> NDArray[np.float64]:
    from scipy.spatial import ConvexHull

    return np.asarray(v[ConvexHull(v).vertices], dtype=float)


def _pad(parts: tuple[Part, ...], side: float) -> tuple[NDArray, NDArray]:
    """The pad rectangle of a jaw on ``side`` (−1: at −y, +1: at +y): centre (3,), half sizes
    in grasp x and z (2,).
    """
    pts = np.vstack([p.points() for p in parts])
    near = pts[(pts[:, 2] >= -PAD_REACH) & (pts[:, 1] * side > -1e-3)]
    if near.size == 0:
        near = pts
    inner = np.min(near[:, 1] * side)
    face = near[near[:, 1] * side <= inner + PAD_DEPTH]
    lo, hi = face[:, [0, 2]].min(axis=0), face[:, [0, 2]].max(axis=0)
    c = (lo + hi) / 2
    return np.array([c[0], inner * side, c[1]]), (hi - lo) / 2


def _joint_motion(full, data, q_open, q_step, jid: int, T_gw) -> tuple[str, NDArray, NDArray]:
    """The closing motion of joint ``jid``: ("slide" | "hinge", axis (3,), anchor (3,)) in the
    grasp frame, from the joint placement at ``q_open`` and ``q_step`` (a small step closed).
    """
    import pinocchio as pin

    pin.forwardKinematics(full, data, q_open)
    M0 = T_gw * data.oMi[jid]
    pin.forwardKinematics(full, data, q_step)
    M1 = T_gw * data.oMi[jid]
    d = M1.translation - M0.translation
    w = pin.log3(M1.rotation @ M0.rotation.T)
    if np.linalg.norm(w) > 1e-9:
        return "hinge", w / np.linalg.norm(w), np.array(M0.translation)
    return "slide", d / np.linalg.norm(d), np.array(M0.translation)


def hand_model(robot: Robot | str) -> HandModel:
    """The hand of ``robot`` (a :class:`~graspplan.robot.robot.Robot` or a robot name / file),
    cached per robot file.

    Raises
    ------
    RobotConfigError
        When the robot file has no ``[gripper]`` with finger links or geometries, no
        ``[gripper] force``, or a gripper whose fingers are not on both sides of the grasp
        frame.
    """
    r = robot if isinstance(robot, Robot) else load_robot(robot)
    return _hand_model(str(r.source), r.source.stat().st_mtime)


@lru_cache(maxsize=16)
def _hand_model(path: str, mtime: float) -> HandModel:
    import pinocchio as pin

    r = load_robot(path)
    g = r.gripper
    if g is None or not (g.finger_links or g.finger_geometries):
        raise RobotConfigError(f"{path}: physics verification needs a [gripper] with "
                               "finger_links or finger_geometries (the hand's fingers)")
    if g.force is None:
        raise RobotConfigError(f"{path}: physics verification needs [gripper] force (the "
                               "force of each finger [N])")
    full, geom = pin.buildModelsFromUrdf(str(r.urdf_path), package_dirs=r.package_dirs,
                                         geometry_types=pin.GeometryType.COLLISION)
    data = full.createData()
    q = np.array(r.spec.q_full_ref, dtype=float)
    jids = []
    for jname, v in zip(g.joints, g.open):
        jid = full.getJointId(jname)
        q[full.joints[jid].idx_q] = v
        jids.append(jid)
    pin.forwardKinematics(full, data, q)
    pin.updateFramePlacements(full, data)
    gd = pin.GeometryData(geom)
    pin.updateGeometryPlacements(full, data, geom, gd)
    tool = resolve_frame(full, r.tool_frame)
    T_gw = (data.oMf[tool] * pose_to_se3(r.tool_to_grasp)).inverse()

    names = {f.name: i for i, f in enumerate(full.frames) if f.type == pin.FrameType.BODY}
    for n in g.finger_links:
        if n not in names:
            raise RobotConfigError(f"{path}: gripper.finger_links: {n!r} is not a link")
    finger_links = set(g.finger_links)
    hand_links = {full.frames[_body_ancestor(full, tool)].name} | finger_links
    for n in g.finger_links:
        parent = _body_ancestor(full, full.frames[names[n]].parentFrame)
        while full.frames[parent].name in finger_links and parent > 0:
            parent = _body_ancestor(full, full.frames[parent].parentFrame)
        hand_links.add(full.frames[parent].name)
    by_name = {go.name: go for go in geom.geometryObjects}
    for n in g.finger_geometries:
        if n not in by_name:
            raise RobotConfigError(f"{path}: gripper.finger_geometries: {n!r} is not a "
                                   "collision geometry")
        hand_links.add(full.frames[_body_ancestor(full, by_name[n].parentFrame)].name)

    palm: list[Part] = []
    moving: dict[int, list[Part]] = {j: [] for j in jids}
    fingers_fixed: list[Part] = []
    part_link: dict[str, str] = {}
    for i, go in enumerate(geom.geometryObjects):
        link = full.frames[_body_ancestor(full, go.parentFrame)].name
        if link not in hand_links:
            continue
        is_finger = link in finger_links or go.name in g.finger_geometries
        parts = _part(go, T_gw * gd.oMg[i], decompose=is_finger)
        if go.parentJoint in moving:
            moving[go.parentJoint].extend(parts)
        elif is_finger:
            fingers_fixed.extend(parts)
            part_link.update({p.name: link for p in parts})
        else:
            palm.extend(parts)

    force = float(g.force)
    jaws: list[tuple[float, Jaw]] = []
    if jids:
        for jid, v_open, v_closed in zip(jids, g.open, g.closed):
            parts_j = tuple(moving[jid])
            if not parts_j:
                raise RobotConfigError(f"{path}: gripper joint {full.names[jid]!r} moves no "
                                       "collision geometry")
            q1 = q.copy()
            step = 1e-4 * np.sign(v_closed - v_open)
            q1[full.joints[jid].idx_q] += step
            motion, axis, anchor = _joint_motion(full, data, q, q1, jid, T_gw)
            side = -float(np.sign(np.vstack([p.points() for p in parts_j])[:, 1].mean()))
            travel = abs(v_closed - v_open)
            if motion == "hinge":  # the pad of the closed jaw, carried back to the open pose
                Rc = _rotation(axis, travel)
                closed = tuple(_moved(p, Rc, anchor) for p in parts_j)
                centre, half = _pad(closed, -side)
                centre = Rc.T @ (centre - anchor) + anchor
            else:
                centre, half = _pad(parts_j, -side)
            lever = float(np.linalg.norm(np.cross(axis, -anchor))) if motion == "hinge" else 1.0
            jaws.append((-side, Jaw(full.names[jid], parts_j, motion, axis, anchor,
                                    travel, lever, centre, half)))
        if len(jaws) == 1:  # one moving jaw: the fixed finger geometry is the other jaw
            if not fingers_fixed:
                raise RobotConfigError(f"{path}: one finger joint, and no fixed finger "
                                       "geometry for it to close against")
            side = -jaws[0][0]
            centre, half = _pad(tuple(fingers_fixed), side)
            jaws.append((side, Jaw("fixed", tuple(fingers_fixed), "fixed", np.zeros(3),
                                   np.zeros(3), 0.0, 1.0, centre, half)))
        else:
            palm.extend(fingers_fixed)
    else:  # no finger joint: a parallel jaw of the finger geometry, split by side
        for side in (-1.0, 1.0):
            parts_s = tuple(p for p in fingers_fixed if np.sign(p.points()[:, 1].mean()) == side)
            if not parts_s:
                raise RobotConfigError(f"{path}: no finger geometry on the "
                                       f"{'−' if side < 0 else '+'}y side of the grasp frame")
            links = {part_link[p.name] for p in parts_s}
            roots = [n for n in g.finger_links if n in links and full.frames[_body_ancestor(
                full, full.frames[names[n]].parentFrame)].name not in finger_links]
            name = f"jaw{'+' if side > 0 else '-'}y"
            if len(roots) == 1:  # a finger fixed open in the URDF: it turns about its base
                M = T_gw * data.oMf[names[roots[0]]]
                jaws.append((side, _curling_jaw(roots[0], parts_s, side, np.array(M.translation),
                                                np.array(M.rotation[:, 2]))))
                continue
            centre, half = _pad(parts_s, side)
            jaws.append((side, Jaw(name, parts_s, "slide", np.array([0.0, -side, 0.0]),
                                   np.zeros(3), abs(float(centre[1])), 1.0, centre, half)))
    jaws.sort(key=lambda sj: sj[0])
    if [s for s, _ in jaws] != [-1.0, 1.0]:
        raise RobotConfigError(f"{path}: the fingers must sit on both sides of the grasp "
                               "frame's y = 0 plane")
    j0, j1 = jaws[0][1], jaws[1][1]
    if j0.motion == "hinge":
        j0 = _with_lever(j0)
    if j1.motion == "hinge":
        j1 = _with_lever(j1)
    width = float(j1.pad_centre[1] - j0.pad_centre[1])
    return HandModel(r.name, tuple(palm), (j0, j1), force, width)


def _curling_jaw(name: str, parts: tuple[Part, ...], side: float, anchor: NDArray,
                 axis: NDArray) -> Jaw:
    """A finger the URDF fixes open (the Jaco2's) as a hinge about its base link's z axis
    (the URDF's axis of that fixed joint) through its origin, turning towards y = 0; it may
    turn until a point of it reaches the closing plane (at most 90°). Its pad is its inner face
    at the angle where it holds a 30 mm object (:data:`CURL_PAD_HALF_WIDTH`).
    """
    pts = np.vstack([p.points() for p in parts])
    if np.mean(np.abs(((pts - anchor) @ _rotation(axis, 0.05).T + anchor)[:, 1])) > \
            np.mean(np.abs(pts[:, 1])):
        axis = -axis
    travel, mid = np.pi / 2, None
    for a in np.radians(np.arange(0.5, 90.5, 0.5)):
        y = ((pts - anchor) @ _rotation(axis, a).T + anchor)[:, 1]
        if mid is None and np.any(y * side <= CURL_PAD_HALF_WIDTH):
            mid = float(a)
        if np.any(y * side <= 0):
            travel = float(a)
            break
    # the pad: the inner face where the finger holds a 30 mm object (its innermost point
    # 15 mm from the closing plane), carried back to the open pose
    Rc = _rotation(axis, travel if mid is None else mid)
    closed = tuple(_moved(p, Rc, anchor) for p in parts)
    centre, half = _pad(closed, side)
    centre = Rc.T @ (centre - anchor) + anchor
    return Jaw(name, parts, "hinge", axis, anchor, travel, 1.0, centre, half)


def _with_lever(j: Jaw) -> Jaw:
    """A hinge jaw's lever [m]: the distance from its axis to the grasp point."""
    d = -j.anchor
    lever = float(np.linalg.norm(d - (d @ j.axis) * j.axis))
    return Jaw(j.name, j.parts, j.motion, j.axis, j.anchor, j.travel, max(lever, 1e-3),
               j.pad_centre, j.pad_half)
