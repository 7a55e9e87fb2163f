"""graspplan.robot.collision, checked independently: coal called directly on the URDF's collision
geometry (built here from the URDF, the robot TOML and the SRDF, not through the module)."""

from __future__ import annotations

import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
import pytest

from graspplan.robot.collision import CollisionChecker
from graspplan.robot.description import ROBOTS_DIR
from graspplan.robot.ik import solve_ik
from graspplan.robot.robot import load_robot
from graspplan.scene import Scene, Shape
from graspplan.tools import disabled_pairs as dp

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

IDENTITY = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
DOWN = [0.0, 0.0, 1.0, 0.0]  # grasp +z along world -z (from above), closing along world y


# --------------------------------------------------------------------------------------------
# The independent reference: coal on the full URDF model (fingers set from the robot TOML)
# --------------------------------------------------------------------------------------------
class CoalReference:
    """Coal directly on the URDF's collision geometry of the full (unreduced) model."""

    def __init__(self, name: str, fingers: str = "open"):
        robot = load_robot(name)
        cfg = tomllib.loads((ROBOTS_DIR / f"{name}.toml").read_text())
        self.full, self.geom = pin.buildModelsFromUrdf(
            str(robot.urdf_path), package_dirs=robot.package_dirs,
            geometry_types=pin.GeometryType.COLLISION)
        self.data = self.full.createData()
        self.gdata = pin.GeometryData(self.geom)
        self.q0 = pin.neutral(self.full)
        for j, v in cfg.get("locked_joints", {}).items():
            self.q0[self.full.joints[self.full.getJointId(j)].idx_q] = v
        grip = cfg.get("gripper", {})
        for j, v in zip(grip.get("joints", []), grip.get(fingers, [])):
            self.q0[self.full.joints[self.full.getJointId(j)].idx_q] = v
        self.idx = [self.full.joints[self.full.getJointId(n)].idx_q for n in robot.joint_names]
        srdf = Path(cfg["srdf"])
        srdf = ROBOTS_DIR / srdf if (ROBOTS_DIR / srdf).is_file() else \
            robot.urdf_path.parents[2] / srdf
        self.disabled = {frozenset((e.get("link1"), e.get("link2")))
                         for e in ET.parse(srdf).getroot().iter("disable_collisions")}
        self.links = [self.full.frames[g.parentFrame].name for g in self.geom.geometryObjects]

    def transforms(self, q, base=None):
        base = np.eye(4) if base is None else base
        qf = self.q0.copy()
        qf[self.idx] = q
        pin.forwardKinematics(self.full, self.data, qf)
        pin.updateGeometryPlacements(self.full, self.data, self.geom, self.gdata)
        out = []
        for m in self.gdata.oMg:
            T = base @ m.homogeneous
            out.append(coal.Transform3s(T[:3, :3].copy(), T[:3, 3].copy()))
        return out

    def frame(self, q, name):
        qf = self.q0.copy()
        qf[self.idx] = q
        pin.framesForwardKinematics(self.full, self.data, qf)
        return self.data.oMf[self.full.getFrameId(name)].homogeneous.copy()

    def contacts(self, q, *, table=None, shapes=(), base=None, ignore=None):
        """The contacts at q: {(link, link)} self pairs, {(link, "table")}, {(link, name)}.

        Self pairs in ``ignore`` (default: the SRDF's disabled pairs) are not tested."""
        ignore = self.disabled if ignore is None else ignore
        tfs = self.transforms(q, base)
        gos = self.geom.geometryObjects
        hits = set()
        req = coal.CollisionRequest()
        for i in range(len(gos)):
            for j in range(i + 1, len(gos)):
                la, lb = self.links[i], self.links[j]
                if la == lb or frozenset((la, lb)) in ignore \
                        or gos[i].parentJoint == gos[j].parentJoint:
                    continue
                if coal.collide(gos[i].geometry, tfs[i], gos[j].geometry, tfs[j], req,
                                coal.CollisionResult()):
                    hits.add((la, lb))
        if table is not None:  # a half-space here (the module uses a box)
            hs = coal.Halfspace(np.array([0.0, 0.0, 1.0]), float(table))
            for i in range(len(gos)):
                if gos[i].parentJoint != 0 and coal.collide(
                        gos[i].geometry, tfs[i], hs, coal.Transform3s(), req,
                        coal.CollisionResult()):
                    hits.add((self.links[i], "table"))
        for name, geometry, T in shapes:
            tf = coal.Transform3s(T[:3, :3].copy(), T[:3, 3].copy())
            for i in range(len(gos)):
                if coal.collide(gos[i].geometry, tfs[i], geometry, tf, req,
                                coal.CollisionResult()):
                    hits.add((self.links[i], name))
        return hits


def _pose_matrix(pose):
    T = np.eye(4)
    p = np.asarray(pose, float)
    T[:3, :3] = pin.Quaternion(p[3], p[4], p[5], p[6]).normalized().matrix()
    T[:3, 3] = p[:3]
    return T


@pytest.fixture(scope="module")
def references():
    return {n: CoalReference(n) for n in ("panda", "ur5", "xarm7")}


# --------------------------------------------------------------------------------------------
# coal's conventions, as the module relies on them
# --------------------------------------------------------------------------------------------
def test_coal_signed_distance_and_negative_security_margin():
    a, b = coal.Box(0.1, 0.1, 0.1), coal.Box(0.1, 0.1, 0.1)
    ta = coal.Transform3s()
    for gap in (0.001, -0.0005, -0.002):
        tb = coal.Transform3s(np.eye(3), np.array([0.0, 0.0, 0.1 + gap]))
        res = coal.DistanceResult()
        coal.distance(a, ta, b, tb, coal.DistanceRequest(), res)
        assert res.min_distance == pytest.approx(gap, abs=1e-7)  # negative: penetration depth
        np.testing.assert_allclose(res.normal, [0, 0, 1], atol=1e-6)  # from a towards b
        req = coal.CollisionRequest()
        req.security_margin = -0.001  # contact only when overlapping by more than 1 mm
        assert bool(coal.collide(a, ta, b, tb, req, coal.CollisionResult())) == (gap < -0.001)


# --------------------------------------------------------------------------------------------
# Known configurations per robot (verified here with coal directly)
# --------------------------------------------------------------------------------------------
KNOWN = {
    "panda": {"free": [-2.4, -0.93, 1.75, -1.32, -2.35, 1.62, -0.12],
              "table": [1.38, 1.61, -1.25, -1.12, 1.14, 1.09, -2.89],
              "self": [1.19, -0.53, -1.77, -3.06, -1.38, 3.49, -2.61]},
    "ur5": {"free": [-0.13, -2.14, 1.47, -2.43, -0.68, 0.11],
            "table": [-0.44, 0.55, 1.49, 2.87, -1.36, 0.93],
            "self": [-2.6, -1.65, 1.89, 0.52, -2.55, -0.42]},
    "xarm7": {"free": [-5.21, -1.08, 3.79, 2.21, -5.1, 0.4, -0.26],
              "table": [1.34, 1.97, 3.61, 3.06, -5.6, 0.09, -5.22],
              "self": [-3.4, -1.28, 6.2, -0.15, 2.4, 2.56, -3.38]},
}


@pytest.mark.parametrize("name", sorted(KNOWN))
@pytest.mark.parametrize("kind", ["free", "table", "self"])
def test_known_configurations(references, name, kind):
    ref = references[name]
    q = np.array(KNOWN[name][kind])
    hits = ref.contacts(q, table=0.0)
    if kind == "free":
        assert hits == set()
    elif kind == "table":
        assert hits and all(b == "table" for _, b in hits)
    else:
        assert hits and all(b != "table" for _, b in hits)
    checker = CollisionChecker(load_robot(name), Scene(table=0.0))
    rep = checker.check(q)
    assert rep.ok == (kind == "free") == checker.is_free(q)
    if kind != "free":
        # the UR5's fingers are named by their geometry (tool0_0, tool0_1), on link tool0
        geoms = {g.name: link for g, link in zip(ref.geom.geometryObjects, ref.links)}
        pair = tuple(geoms.get(n, n) for n in rep.pair)
        assert pair in hits or pair[::-1] in hits, (rep, hits)
        assert rep.reason == f"{rep.pair[0]} hits {rep.pair[1]}"


@pytest.mark.parametrize("name", ["panda", "ur5", "xarm7"])
def test_random_configurations_agree_with_coal_and_pinocchio(references, name):
    """is_free (broadphase) == coal directly == pin.computeCollisions, on the same question."""
    robot = load_robot(name)
    checker = CollisionChecker(robot, Scene(table=0.0))
    ref = references[name]
    qs = robot.random_configuration(np.random.default_rng(7), 120)
    n_free = 0
    for q in qs:
        expected = not ref.contacts(q, table=0.0)
        assert checker.is_free(q) == expected
        assert (not checker.reference_collides(q)) == expected
        n_free += expected
    assert 10 < n_free < 115  # both outcomes were exercised


def test_the_srdf_pairs_are_honoured():
    robot = load_robot("panda")
    checker = CollisionChecker(robot, Scene())
    kinds = checker.pair_kinds
    names = {frozenset((checker.link_names[i], checker.link_names[j]))
             for (i, j), k in zip(checker.pairs, kinds) if k == 0}
    srdf = {frozenset((e.get("link1"), e.get("link2"))) for e in ET.parse(
        robot.urdf_path.parents[1] / "srdf" / "panda.srdf").getroot().iter("disable_collisions")}
    assert names and not names & srdf
    assert frozenset(("panda_link2", "panda_link6")) in names
    assert frozenset(("panda_link1", "panda_link2")) not in names


# --------------------------------------------------------------------------------------------
# Grasps on a table (Panda, configurations from solve_ik)
# --------------------------------------------------------------------------------------------
def _ik(robot, z, y=0.0):
    res = solve_ik(robot, [0.5, y, z, *DOWN], rng=np.random.default_rng(0), time_budget=5.0)
    assert res.success
    return res.q


@pytest.fixture(scope="module")
def grasps():
    """Hand-made top-down grasps of boxes standing on a table at z = 0."""
    robot = load_robot("panda")
    narrow = [{"shape": "box", "size": [0.05, 0.05, 0.10]}]  # fits the 80 mm opening
    wide = [{"shape": "box", "size": [0.05, 0.09, 0.10]}]  # 5 mm too wide on each side
    on_table = [0.5, 0.0, 0.05, 1, 0, 0, 0]
    return {
        "clean": (Scene(table=0.0).with_object(narrow, on_table), _ik(robot, 0.08)),
        "through the table": (Scene(table=0.0).with_object(narrow, on_table), _ik(robot, 0.004)),
        "finger in the object": (Scene(table=0.0).with_object(wide, on_table), _ik(robot, 0.08)),
    }


def _object_shapes(scene):
    out = []
    for s in scene.object:
        assert s.kind == "box"
        out.append(("the object", coal.Box(*s.size), _pose_matrix(s.pose)))
    return out


def test_grasps_on_a_table_are_classified_with_reasons(grasps, references):
    robot = load_robot("panda")
    ref = references["panda"]
    verdicts = {}
    for name, (scene, q) in grasps.items():
        rep = CollisionChecker(robot, scene).check(q, distances=True)
        verdicts[name] = rep
    clean = verdicts["clean"]
    assert clean.ok and clean.reason is None
    assert 0 < clean.clearance < 0.1 and clean.penetration == 0.0
    table = verdicts["through the table"]
    assert not table.ok and table.reason in ("panda_leftfinger hits table",
                                             "panda_rightfinger hits table")
    assert table.clearance < 0
    finger = verdicts["finger in the object"]
    assert not finger.ok
    assert finger.reason in ("panda_leftfinger sinks 5 mm into the object",
                             "panda_rightfinger sinks 5 mm into the object"), finger.reason
    assert finger.penetration == pytest.approx(0.005, abs=0.0015)

    # independently: the table grasp touches the table; the finger grasp overlaps the object
    scene, q = grasps["through the table"]
    assert any(b == "table" for _, b in ref.contacts(q, table=0.0))
    scene, q = grasps["finger in the object"]
    hits = ref.contacts(q, table=0.0, shapes=_object_shapes(scene))
    assert hits == {("panda_leftfinger", "the object"), ("panda_rightfinger", "the object")}
    scene, q = grasps["clean"]
    assert ref.contacts(q, table=0.0, shapes=_object_shapes(scene)) == set()


def test_only_the_fingers_may_touch_the_object(grasps):
    robot = load_robot("panda")
    _, q = grasps["clean"]
    # a tall box: the fingers straddle it, the palm lands on its top
    tall = Scene(table=0.0).with_object([{"shape": "box", "size": [0.05, 0.05, 0.30]}],
                                        [0.5, 0.0, 0.15, 1, 0, 0, 0])
    rep = CollisionChecker(robot, tall).check(_ik(robot, 0.2))
    assert rep.reason == "panda_hand hits the object"
    # the same shape as an obstacle: the fingers may not touch it either
    shelf = Scene(table=0.0).with_obstacles(
        [Shape("box", [0.5, 0.0, 0.10, 1, 0, 0, 0], "shelf", size=np.array([0.3, 0.3, 0.01]))])
    rep = CollisionChecker(robot, shelf).check(q)
    assert not rep.ok and rep.reason.endswith(" hits shelf")


def _pad_and_box(ref, q, depth):
    """An object box against the inner face of panda_leftfinger's tip pad, overlapping it by
    ``depth`` [m] (placement computed from the URDF here)."""
    k = [g.name for g in ref.geom.geometryObjects].index("panda_leftfinger_3")
    tf = ref.transforms(q)[k]
    R, c = np.asarray(tf.getRotation()), np.asarray(tf.getTranslation())
    half = np.asarray(ref.geom.geometryObjects[k].geometry.halfSide)
    tcp = ref.frame(q, "panda_hand_tcp")[:3, 3]
    u = R[:, 1] * np.sign(R[:, 1] @ (tcp - c))  # towards the other finger
    h = 0.004
    centre = c + u * (half[1] + h - depth)
    quat = pin.Quaternion(R)
    pose = [*centre, quat.w, quat.x, quat.y, quat.z]
    return [{"shape": "box", "size": [0.008, 2 * h, 0.008], "pose": IDENTITY}], pose


@pytest.mark.parametrize("depth, ok", [(0.0005, True), (0.002, False)])
def test_finger_penetration_threshold(references, depth, ok):
    robot = load_robot("panda")
    ref = references["panda"]
    q = robot.q_home
    geometry, pose = _pad_and_box(ref, q, depth)
    scene = Scene().with_object(geometry, pose)
    checker = CollisionChecker(robot, scene)
    rep = checker.check(q)
    assert rep.ok == ok == checker.is_free(q) == (not checker.reference_collides(q))
    assert rep.penetration == pytest.approx(depth, abs=2e-5)
    if not ok:
        assert rep.reason == "panda_leftfinger sinks 2 mm into the object"
        assert rep.pair == ("panda_leftfinger", "the object")
    # a stricter allowance rejects the 0.5 mm too; the same box as an obstacle is a contact
    assert not CollisionChecker(robot, scene, max_finger_penetration=1e-4).is_free(q)
    as_obstacle = Scene().with_obstacles(scene.object)
    assert CollisionChecker(robot, as_obstacle).check(q).reason == "panda_leftfinger hits object[0]"


def test_closed_fingers_are_checked_closed():
    robot = load_robot("panda")
    q = robot.q_home
    tcp = robot.fk(q)
    box = Scene().with_object([{"shape": "box", "size": [0.01, 0.03, 0.01]}], tcp)
    assert CollisionChecker(robot, box, fingers="open").is_free(q)
    rep = CollisionChecker(robot, box, fingers="closed").check(q)
    assert not rep.ok and "sinks" in rep.reason and rep.penetration > 0.005


# --------------------------------------------------------------------------------------------
# Base pose, paths, motions, distances
# --------------------------------------------------------------------------------------------
def test_base_pose_changes_are_honoured(references):
    robot = load_robot("panda")
    ref = references["panda"]
    post = Shape("box", [0.31, 0.5, 0.62, 1, 0, 0, 0], "post", size=np.array([0.06, 0.06, 0.06]))
    checker = CollisionChecker(robot, Scene(table=0.0).with_obstacles([post]))
    q = robot.q_home
    assert checker.is_free(q)
    checker.robot = robot = robot.at_base([0.0, 0.5, 0.0, 1, 0, 0, 0])  # under the post
    rep = checker.check(q)
    base = _pose_matrix(robot.base)
    shapes = [("post", coal.Box(*post.size), _pose_matrix(post.pose))]
    hits = ref.contacts(q, table=0.0, shapes=shapes, base=base)
    assert hits and rep.pair in hits and rep.reason.endswith("hits post")
    checker.robot = robot = robot.at_base([0.0, 0.0, -0.3, 1, 0, 0, 0])  # sunk into the table
    rep = checker.check(q)
    hits = ref.contacts(q, table=0.0, base=_pose_matrix(robot.base))
    assert not rep.ok and rep.pair in hits and rep.pair[1] == "table"
    checker.robot = robot.at_base([0.0, 0.0, 0.0, 0.7071068, 0, 0, 0.7071068])  # turned 90°
    assert checker.is_free(q) and checker.check(q).ok
    checker.robot = robot.at_base(IDENTITY)
    assert checker.is_free(q)
    with pytest.raises(ValueError, match="build a new one for 'ur5'"):
        checker.robot = load_robot("ur5")


def test_check_path_and_check_motion():
    robot = load_robot("panda")
    tcp = robot.fk(robot.q_home)
    ball = Shape("sphere", [*tcp[:3], 1, 0, 0, 0], "ball", radius=0.05)
    checker = CollisionChecker(robot, Scene(table=0.0).with_obstacles([ball]))
    q_a, q_b = robot.q_home.copy(), robot.q_home.copy()
    q_a[0], q_b[0] = -0.8, 0.8
    assert checker.is_free(q_a) and checker.is_free(q_b)
    qs = checker.motion_steps(q_a, q_b)
    np.testing.assert_allclose(qs[0], q_a)
    np.testing.assert_allclose(qs[-1], q_b)
    assert np.max(np.abs(np.diff(qs, axis=0))) <= 0.02 + 1e-12
    travel = np.linalg.norm(np.diff([robot.fk(q)[:3] for q in qs], axis=0), axis=1)
    assert travel.max() <= 0.005 + 1e-9
    rep = checker.check_motion(q_a, q_b)
    assert not rep.ok and rep.reason.endswith("hits ball")
    assert 0 < rep.index < len(qs) - 1
    assert not checker.is_free(qs[rep.index]) and checker.is_free(qs[rep.index - 1])
    path = checker.check_path(np.array([q_a, q_b]), distances=True)
    assert path.ok and path.index is None and 0 < path.clearance < 0.5
    free, reasons = checker.check_many(qs[[0, rep.index, -1]])
    assert free.tolist() == [True, False, True]
    assert reasons[0] is None and reasons[1] == rep.reason


def test_distances_match_coal_and_name_joints(references):
    robot = load_robot("panda")
    ref = references["panda"]
    checker = CollisionChecker(robot, Scene(table=0.0))
    q = np.array(KNOWN["panda"]["free"])
    out = checker.distances(q, detection=0.5)
    assert out == sorted(out, key=lambda p: p.distance)
    table = [p for p in out if p.other == "table"]
    assert table
    tfs = ref.transforms(q)
    for p in table:
        # independently: the lowest vertex of the link's mesh above the table top
        ks = [k for k, n in enumerate(ref.links) if n == p.robot_link]
        zmin = min(float(np.min(np.asarray(ref.geom.geometryObjects[k].geometry.vertices())
                                @ np.asarray(tfs[k].getRotation())[2]
                                + np.asarray(tfs[k].getTranslation())[2]))
                   for k in ks if hasattr(ref.geom.geometryObjects[k].geometry, "vertices"))
        assert p.distance == pytest.approx(zmin, abs=1e-6)
        assert p.point_robot[2] - p.point_other[2] == pytest.approx(p.distance, abs=1e-6)
        np.testing.assert_allclose(p.normal, [0, 0, -1], atol=1e-6)  # robot → table
        assert p.joint_other == 0
        if p.robot_link.startswith("panda_link"):  # panda_linkN moves with panda_jointN
            assert robot.model.names[p.joint_robot] == p.robot_link.replace("link", "joint")
    self_pairs = [p for p in out if p.other.startswith("panda_")]
    assert self_pairs
    gos = ref.geom.geometryObjects
    for p in self_pairs:
        assert np.linalg.norm(p.point_other - p.point_robot) == pytest.approx(p.distance,
                                                                             abs=1e-6)
        # independently: coal's distance between the two links' meshes (convex for the Panda)
        best = np.inf
        for a in [k for k, n in enumerate(ref.links) if n == p.robot_link]:
            for b in [k for k, n in enumerate(ref.links) if n == p.other]:
                res = coal.DistanceResult()
                coal.distance(gos[a].geometry, tfs[a], gos[b].geometry, tfs[b],
                              coal.DistanceRequest(), res)
                best = min(best, res.min_distance)
        # one entry per geometry pair: the closest of the link pair's entries is coal's best
        closest = min(e.distance for e in self_pairs
                      if (e.robot_link, e.other) == (p.robot_link, p.other))
        assert closest == pytest.approx(best, abs=1e-4)
    # the detection distance filters
    near = checker.distances(q, detection=0.05)
    assert all(p.distance <= 0.05 for p in near) and len(near) <= len(out)


def test_bad_configurations_and_arguments():
    robot = load_robot("panda")
    checker = CollisionChecker(robot, Scene())
    with pytest.raises(ValueError, match="7 joints"):
        checker.is_free([0.0, 0.0])
    q_nan = robot.q_home.copy()
    q_nan[3] = np.nan
    for method in (checker.is_free, checker.check, checker.distances):
        with pytest.raises(ValueError, match="NaN or inf"):  # never "free"
            method(q_nan)
    with pytest.raises(ValueError, match="fingers"):
        CollisionChecker(robot, Scene(), fingers="half")
    with pytest.raises(ValueError, match="max_finger_penetration"):
        CollisionChecker(robot, Scene(), max_finger_penetration=-1)


def test_ur5_fingers_are_named_by_geometry():
    robot = load_robot("ur5")
    checker = CollisionChecker(robot, Scene())
    names = set(checker.link_names[: checker.robot_geometries])
    assert {"tool0_0", "tool0_1", "tool0", "wrist_3_link"} <= names
    fingers = [checker.link_names[i] for i in np.flatnonzero(checker._is_finger)]
    assert sorted(fingers) == ["tool0_0", "tool0_1"]


# --------------------------------------------------------------------------------------------
# The xArm7's disabled pairs
# --------------------------------------------------------------------------------------------
def _urdf_adjacent(urdf: Path) -> set[frozenset[str]]:
    root = ET.parse(urdf).getroot()
    with_geom = {link.get("name") for link in root.findall("link")
                 if link.find("collision") is not None}
    parent = {j.find("child").get("link"): j.find("parent").get("link")
              for j in root.findall("joint")}
    pairs = set()
    for link in with_geom:
        p = parent.get(link)
        while p is not None and p not in with_geom:
            p = parent.get(p)
        if p is not None:
            pairs.add(frozenset((link, p)))
    return pairs


def test_the_shipped_xarm7_srdf_is_what_the_tool_computes(references):
    robot = load_robot("xarm7")
    shipped_text = (ROBOTS_DIR / "xarm7.srdf").read_text()
    disabled = dp.compute_disabled_pairs(robot)  # 10 000 samples, seed 0 (about a second)
    assert dp.srdf_text(robot, disabled, samples=dp.DEFAULT_SAMPLES,
                        seed=dp.DEFAULT_SEED) == shipped_text
    shipped = {frozenset((e.get("link1"), e.get("link2"))): e.get("reason")
               for e in ET.fromstring(shipped_text).iter("disable_collisions")}
    assert shipped and set(shipped.values()) <= {"Adjacent", "Never", "Always"}

    # independently, over the first 300 of the tool's samples, with coal directly
    ref = references["xarm7"]
    adjacent = _urdf_adjacent(robot.urdf_path)
    links = sorted(set(ref.links))
    qs = np.random.default_rng(0).uniform(robot.q_min, robot.q_max, size=(300, robot.nq))
    np.testing.assert_array_equal(qs, dp.sample_configurations(robot, 10_000, 0)[:300])
    seen = {}
    for q in qs:
        hits = {frozenset(p) for p in ref.contacts(q, ignore=adjacent)}
        for i, a in enumerate(links):
            for b in links[i + 1:]:
                seen.setdefault(frozenset((a, b)), []).append(frozenset((a, b)) in hits)
    for pair, why in shipped.items():
        if why == "Adjacent":
            assert pair in adjacent
        elif why == "Never":
            assert not any(seen[pair]), pair
        else:
            assert all(seen[pair]), pair
    for pair, hits in seen.items():
        if pair not in adjacent and any(hits) and not all(hits):
            assert pair not in shipped, f"{sorted(pair)} collides sometimes but is disabled"
    assert adjacent <= set(shipped)
    assert any(any(h) for p, h in seen.items() if p not in shipped)  # some pairs are checked


def test_set_object_pose_moves_the_object_like_a_fresh_checker(grasps):
    robot = load_robot("panda")
    scene, q = grasps["finger in the object"]
    geometry = [{"shape": "box", "size": [0.05, 0.09, 0.10]}]
    far = Scene(table=0.0).with_object(geometry, [-0.5, 0.3, 0.05, 1, 0, 0, 0])
    checker = CollisionChecker(robot, far)
    assert checker.check(q).ok
    checker.distances(q)  # builds the hull model at the old pose
    checker.set_object_pose([0.5, 0.0, 0.05, 1, 0, 0, 0])
    fresh = CollisionChecker(robot, scene)
    assert checker.check(q, distances=True) == fresh.check(q, distances=True)
    assert "sinks 5 mm into the object" in checker.check(q).reason
    for a, b in zip(checker.scene.object, scene.object):
        np.testing.assert_allclose(a.pose, b.pose, atol=1e-12)
    near = checker.distances(q, detection=0.05, include_fingers_object=True)
    assert [(p.robot_link, p.other) for p in near] == [
        (p.robot_link, p.other) for p in fresh.distances(q, detection=0.05,
                                                         include_fingers_object=True)]
    assert any(p.other == "the object" and p.distance < 0 for p in near)
    qs = robot.random_configuration(np.random.default_rng(3), 50)
    assert checker.check_many(qs)[1] == fresh.check_many(qs)[1]
    moved = robot.at_base([0.05, -0.02, 0.0, 0.9998477, 0, 0, 0.0174524])  # the base moves
    checker.robot = fresh.robot = moved
    assert checker.check_many(qs)[1] == fresh.check_many(qs)[1]
    assert checker.check(q, distances=True) == fresh.check(q, distances=True)
    checker.robot = robot
    with pytest.raises(ValueError, match="object_pose: the quaternion"):
        checker.set_object_pose([0.5, 0.0, 0.05, 2, 0, 0, 0])
    with pytest.raises(ValueError, match="object_pose: must be 7 finite numbers"):
        checker.set_object_pose([0.5, 0.0, 0.05])
    with pytest.raises(ValueError, match="no object pose"):
        CollisionChecker(robot, Scene(object=scene.object)).set_object_pose(IDENTITY)


def _hammer_scene(table=0.0, obstacles=()):
    from graspplan.model import load_model

    geometry = load_model(ROBOTS_DIR.parent / "models" / "hammer.json").extra["geometry"]
    return geometry, Scene(table=table, obstacles=tuple(obstacles))


def test_set_object_answers_exactly_as_a_fresh_checker():
    robot = load_robot("panda")
    block = Shape("box", [0.45, -0.25, 0.05, 1, 0, 0, 0], "block", size=[0.1, 0.1, 0.1])
    geometry, env = _hammer_scene(obstacles=[block])
    poses = [[0.45, 0.05, 0.015, 0.9659, 0, 0, 0.2588], [0.5, -0.1, 0.015, 1, 0, 0, 0],
             [0.4, 0.2, 0.015, 0.7071068, 0, 0, 0.7071068]]
    bases = [IDENTITY, IDENTITY, [0.05, -0.02, 0.0, 0.9998477, 0, 0, 0.0174524]]
    qs = np.vstack([robot.q_home, robot.random_configuration(np.random.default_rng(4), 40)])
    checker = CollisionChecker(robot, env.with_object(geometry, poses[0]))
    home = robot
    try:
        for pose, base in zip(poses[1:] + poses[:1], bases[1:] + bases[:1]):
            checker.robot = robot = home.at_base(base)
            checker.set_object(env.with_object(geometry, pose))
            fresh = CollisionChecker(robot, env.with_object(geometry, pose))
            assert checker.scene == fresh.scene
            for q in qs[:12]:  # the same reports, bit for bit (clearance and depth included)
                assert checker.check(q, distances=True) == fresh.check(q, distances=True)
            assert checker.check_many(qs)[1] == fresh.check_many(qs)[1]
            assert checker.check_path(qs[:6], distances=True) == fresh.check_path(
                qs[:6], distances=True)
            assert [(p.robot_link, p.other, p.distance) for p in checker.distances(qs[3])] == [
                (p.robot_link, p.other, p.distance) for p in fresh.distances(qs[3])]
            # and moving it by pose from there agrees with a fresh checker within rounding
            checker.set_object_pose(poses[0])
            again = CollisionChecker(robot, env.with_object(geometry, poses[0]))
            for q in qs[:5]:
                a, b = checker.check(q, distances=True), again.check(q, distances=True)
                assert a.ok == b.ok and a.reason == b.reason
                assert a.clearance == pytest.approx(b.clearance, abs=1e-9)
    finally:
        checker.robot = home


def test_set_object_refuses_a_scene_that_differs_in_more_than_the_object_pose():
    robot = load_robot("panda")
    geometry, env = _hammer_scene()
    pose = [0.45, 0.05, 0.015, 1, 0, 0, 0]
    checker = CollisionChecker(robot, env.with_object(geometry, pose))
    block = Shape("box", [0.4, -0.3, 0.05, 1, 0, 0, 0], "block", size=[0.1, 0.1, 0.1])
    bigger = [{**g, "radius": g["radius"] * 2} if "radius" in g else g for g in geometry]
    for other in (env.with_table(0.01).with_object(geometry, pose),
                  env.with_obstacles([block]).with_object(geometry, pose),
                  env.with_object(bigger, pose), env.with_object(geometry[:1], pose)):
        with pytest.raises(ValueError, match="set_object: the scene"):
            checker.set_object(other)
    with pytest.raises(ValueError, match="expected a graspplan.scene.Scene"):
        checker.set_object("scene.toml")


def test_an_answer_does_not_depend_on_the_queries_before_it():
    robot = load_robot("panda")
    geometry, env = _hammer_scene()
    checker = CollisionChecker(robot, env.with_object(geometry, [0.45, 0.05, 0.015, 1, 0, 0, 0]))
    qs = robot.random_configuration(np.random.default_rng(8), 30)
    first = [checker.check(q, distances=True) for q in qs[:5]]
    for q in qs[5:]:  # other queries in between (GJK would warm-start from them)
        checker.check(q, distances=True)
        checker.distances(q)
    assert [checker.check(q, distances=True) for q in qs[:5]] == first


@pytest.mark.parametrize("name", ["panda", "ur5", "xarm7", "kinova_jaco2"])
def test_path_clearance_is_the_smallest_clearance_of_its_configurations(name):
    """The path's pruning (bounds carried from one configuration to the next, the batched
    kinematics' bounds) leaves exactly each configuration's own clearance, minimised."""
    robot = load_robot(name)
    block = Shape("box", [0.4, 0.1, 0.3, 1, 0, 0, 0], "block", size=[0.08, 0.08, 0.08])
    geometry, env = _hammer_scene(obstacles=[block])
    checker = CollisionChecker(robot, env.with_object(geometry, [0.45, -0.2, 0.015, 1, 0, 0, 0]))
    rng = np.random.default_rng(2)
    free = [q for q in robot.random_configuration(rng, 120) if checker.is_free(q)]
    assert len(free) >= 12
    for k in range(0, 12, 4):
        path = np.array(free[k:k + 4])
        rep = checker.check_path(path, distances=True)
        each = [checker.check(q, distances=True) for q in path]
        assert rep.ok and rep.clearance == min(r.clearance for r in each)
        assert rep.penetration == max(r.penetration for r in each)
        assert checker.path_clearance(path) == (rep.clearance, rep.penetration)
    # without the batched kinematics (a robot they cannot describe): each configuration's bounds
    checker._layout, checker._layout_known = None, True
    path = np.array(free[:4])
    assert checker._path_gaps(path) is None
    assert checker.path_clearance(path) == (
        min(checker.check(q, distances=True).clearance for q in path),
        max(checker.check(q).penetration for q in path))


def test_path_clearance_follows_fingers_sinking_into_the_object():
    """Down onto a box 1 cm wider than the open fingers: the penetration grows along the
    path, and the path's figures are its configurations' (the bounds skip none that count)."""
    robot = load_robot("panda")
    wide = [{"shape": "box", "size": [0.05, 0.10, 0.10]}]
    scene = Scene(table=0.0).with_object(wide, [0.5, 0.0, 0.05, 1, 0, 0, 0])
    checker = CollisionChecker(robot, scene)
    path = np.array([_ik(robot, z) for z in (0.2, 0.15, 0.12, 0.10, 0.09, 0.08)])
    each = [checker.check(q, distances=True) for q in path]
    clear, pen = checker.path_clearance(path)
    assert pen == max(r.penetration for r in each) > 0.004  # ~5 mm at the bottom
    assert clear == min(r.clearance for r in each)
    assert each[0].penetration == 0.0 and not each[-1].ok
    assert checker.penetrations(path).tolist() == [r.penetration for r in each]
    assert checker.penetrations(path[-1]).tolist() == [each[-1].penetration]


def _coal_shape(s: Shape):
    """The shape as coal geometry, built here from its fields (cylinder / capsule along z)."""
    if s.kind == "box":
        return coal.Box(*s.size)
    if s.kind == "sphere":
        return coal.Sphere(s.radius)
    if s.kind == "cylinder":
        return coal.Cylinder(s.radius, s.length)
    if s.kind == "capsule":
        return coal.Capsule(s.radius, s.length)
    return coal.MeshLoader().load(str(s.file), np.full(3, s.scale))


def test_every_obstacle_kind_agrees_with_coal(references, tmp_path):
    """The example shelf scene plus a mesh, around the Panda: is_free == coal directly."""
    corners = [(x, y, z) for z in (0, 1) for y in (0, 1) for x in (0, 1)]  # a unit cube
    faces = [(1, 2, 4), (1, 4, 3), (5, 8, 6), (5, 7, 8), (1, 6, 2), (1, 5, 6),
             (3, 4, 8), (3, 8, 7), (1, 3, 7), (1, 7, 5), (2, 6, 8), (2, 8, 4)]
    (tmp_path / "cube.obj").write_text("".join(f"v {x} {y} {z}\n" for x, y, z in corners)
                                       + "".join(f"f {a} {b} {c}\n" for a, b, c in faces))
    shelf = Scene.load(Path(__file__).resolve().parents[1] / "examples" / "scenes" / "shelf.toml")
    cube = Scene.from_dict({"mesh": [{"file": "cube.obj", "scale": 0.2, "name": "crate",
                                      "pose": [0.2, 0.3, 0.3, 0.9238795, 0.3826834, 0, 0]}]},
                           base_dir=tmp_path)
    scene = shelf.with_obstacles(cube.obstacles)
    assert {s.kind for s in scene.obstacles} == {"box", "cylinder", "sphere", "capsule", "mesh"}
    robot = load_robot("panda")
    checker = CollisionChecker(robot, scene)
    ref = references["panda"]
    shapes = [(s.name, _coal_shape(s), _pose_matrix(s.pose)) for s in scene.obstacles]
    qs = robot.random_configuration(np.random.default_rng(11), 150)
    seen = set()
    for q in qs:
        hits = ref.contacts(q, table=scene.table, shapes=shapes)
        rep = checker.check(q)
        assert rep.ok == (not hits) == checker.is_free(q)
        if hits:
            assert rep.pair in hits
            seen |= {b for _, b in hits}
    # every kind was hit at least once: box, cylinder, sphere, capsule, mesh, table
    assert {"shelf", "lamp-post", "lamp", "cable", "crate", "table"} <= seen, seen


def test_a_support_may_touch_the_links_fixed_to_the_base():
    robot = load_robot("panda").at_base([0.0, 0.0, 0.3, 1, 0, 0, 0])  # on a 0.3 m pedestal
    doc = {"table": 0.0, "box": [{"name": "pedestal", "size": [0.3, 0.3, 0.3],
                                  "pose": [0.0, 0.0, 0.15, 1, 0, 0, 0], "support": True}]}
    q = robot.q_home
    assert CollisionChecker(robot, Scene.from_dict(doc)).check(q).ok
    doc["box"][0]["support"] = False
    rep = CollisionChecker(robot, Scene.from_dict(doc)).check(q)
    assert rep.reason == "panda_link0 hits pedestal"
    # a support still stops the moving links
    q_down = np.array(KNOWN["panda"]["table"])
    doc["box"][0].update(support=True, size=[2.0, 2.0, 0.3])
    rep = CollisionChecker(robot, Scene.from_dict(doc)).check(q_down)
    assert not rep.ok and rep.pair[1] == "pedestal"


def test_a_checker_pickles_for_process_pools(grasps):
    import pickle

    robot = load_robot("panda").at_base([0.0, 0.0, 0.0, 1, 0, 0, 0])
    scene, q = grasps["finger in the object"]
    checker = CollisionChecker(robot, scene, max_finger_penetration=2e-3)
    clone = pickle.loads(pickle.dumps(checker))
    assert clone.max_finger_penetration == 2e-3 and clone.scene == checker.scene
    assert clone.check(q) == checker.check(q) and not clone.is_free(q)


def test_penetration_can_be_skipped(grasps):
    robot = load_robot("panda")
    scene, q = grasps["finger in the object"]
    checker = CollisionChecker(robot, scene)
    fast = checker.check(q, penetration=False)
    full = checker.check(q)
    assert fast.reason == full.reason and np.isnan(fast.penetration) and full.penetration > 0
    clean_scene, q_clean = grasps["clean"]
    ok = CollisionChecker(robot, clean_scene).check_path([q_clean, q_clean], penetration=False)
    assert ok.ok and np.isnan(ok.penetration) and np.isnan(ok.clearance)
    assert checker.check_path([robot.q_home, q], penetration=False).index == 1


def test_the_tool_reproduces_moveits_panda_srdf():
    """MoveIt Setup Assistant's SRDF of the Panda: the same pairs for the same reasons, but for
    its 'Default' pairs (in contact at its default state, fingers nearly closed: a rule the tool
    does not use; with the fingers open the two fingers are 'Never' in contact)."""
    robot = load_robot("panda")
    moveit = {frozenset((e.get("link1"), e.get("link2"))): e.get("reason")
              for e in ET.parse(robot.srdf_path).getroot().iter("disable_collisions")}
    ours = dp.compute_disabled_pairs(robot)
    assert set(ours) <= set(moveit)
    for pair, why in moveit.items():
        if why != "Default":
            assert ours[pair] == why, (sorted(pair), why, ours.get(pair))
    fingers = frozenset(("panda_leftfinger", "panda_rightfinger"))
    assert moveit[fingers] == "Default" and ours[fingers] == "Never"


def test_the_tool_command_line(tmp_path, capsys):
    out = tmp_path / "x.srdf"
    assert dp.main(["xarm7", "--samples", "50", "-o", str(out)]) == 0
    pairs = {frozenset((e.get("link1"), e.get("link2")))
             for e in ET.parse(out).getroot().iter("disable_collisions")}
    assert set(dp.compute_disabled_pairs(load_robot("xarm7"), samples=50)) == pairs
    assert dp.main(["no-such-robot"]) == 2
    assert "unknown robot 'no-such-robot'" in capsys.readouterr().err


def test_the_hammer_handle_from_above_across_not_along(references):
    """The handle's cylinder runs along the object's x axis (local z of its primitive, as the
    viewer draws it): fingers closing across it straddle it, fingers closing along it sink in."""
    import json

    from graspplan import quaternion as quat

    repo = Path(__file__).resolve().parents[1]
    geometry = json.loads((repo / "models" / "hammer.json").read_text())["geometry"]
    T_wo = np.array([0.45, 0.05, 0.015, 0.9659, 0, 0, 0.2588])
    T_wo[3:] /= np.linalg.norm(T_wo[3:])
    scene = Scene(table=0.0).with_object(geometry, T_wo)
    robot = load_robot("panda")
    checker = CollisionChecker(robot, scene)
    axis = quat.to_matrix(T_wo[3:])[:, 0]
    centre = quat.compose_poses(T_wo, np.array([-0.0175, 0, 0, 1, 0, 0, 0]))[:3]
    z = np.array([0.0, 0.0, -1.0])
    shapes = [("the object", coal.Cylinder(s.radius, s.length) if s.kind == "cylinder"
               else coal.Box(*s.size), _pose_matrix(s.pose)) for s in scene.object]
    for closing, ok in ((np.cross([0.0, 0.0, 1.0], axis), True), (axis, False)):
        y = closing / np.linalg.norm(closing)
        R = np.column_stack([np.cross(y, z), y, z])
        target = np.r_[centre[:2], 0.02, quat.from_matrix(R)]
        res = solve_ik(robot, target, rng=np.random.default_rng(0), time_budget=5.0)
        assert res.success
        rep = checker.check(res.q)
        assert rep.ok == ok, rep
        hits = references["panda"].contacts(res.q, table=0.0, shapes=shapes)
        assert (not hits) == ok  # coal directly: the fingers overlap the handle, or nothing
        if not ok:
            assert rep.reason.startswith(("panda_leftfinger sinks", "panda_rightfinger sinks"))
            assert rep.penetration > 0.005
            assert {b for _, b in hits} == {"the object"}


def test_a_mesh_object_may_not_touch_the_fingers(references, tmp_path):
    """coal has no negative security margin for meshes: a finger touching a mesh object is a
    contact, however shallow; 2 mm away is free."""
    robot = load_robot("panda")
    corners = [(x, y, z) for z in (-.5, .5) for y in (-.5, .5) for x in (-.5, .5)]
    faces = [(1, 2, 4), (1, 4, 3), (5, 8, 6), (5, 7, 8), (1, 6, 2), (1, 5, 6),
             (3, 4, 8), (3, 8, 7), (1, 3, 7), (1, 7, 5), (2, 6, 8), (2, 8, 4)]
    (tmp_path / "c.obj").write_text("".join(f"v {x} {y} {z}\n" for x, y, z in corners)
                                    + "".join(f"f {a} {b} {c}\n" for a, b, c in faces))
    q = robot.q_home
    for depth, ok in ((0.0005, False), (-0.002, True)):
        _, pose = _pad_and_box(references["panda"], q, depth)  # an 8 mm cube there
        scene = Scene().with_object_mesh(tmp_path / "c.obj", pose, scale=0.008)
        checker = CollisionChecker(robot, scene)
        rep = checker.check(q)
        assert rep.ok == ok == checker.is_free(q) == (not checker.reference_collides(q))
        if not ok:
            assert rep.reason == ("panda_leftfinger touches the object "
                                  "(a mesh: no finger contact allowed)")


def _robot_variant(tmp_path, **edits) -> Path:
    """A copy of robots/panda.toml with some lines replaced (key -> new line)."""
    lines = (ROBOTS_DIR / "panda.toml").read_text().splitlines()
    out = []
    for line in lines:
        key = line.split("=")[0].strip()
        out.append(edits.get(key, line))
    p = tmp_path / "variant.toml"
    p.write_text("\n".join(out) + "\n")
    return p


def test_bad_srdf_and_finger_entries_are_named(tmp_path):
    from graspplan.errors import RobotConfigError

    with pytest.raises(RobotConfigError, match="srdf 'nope.srdf' not found"):
        load_robot(_robot_variant(tmp_path, srdf='srdf = "nope.srdf"'))
    (tmp_path / "bad.srdf").write_text(
        '<robot name="panda"><disable_collisions link1="panda_link1" link2="panda_lnk2"/>'
        "</robot>")
    robot = load_robot(_robot_variant(tmp_path, srdf='srdf = "bad.srdf"'))
    assert robot.srdf_path == tmp_path / "bad.srdf"  # beside the robot file
    with pytest.raises(RobotConfigError, match="names link 'panda_lnk2'"):
        CollisionChecker(robot, Scene())
    robot = load_robot(_robot_variant(tmp_path, finger_links='finger_links = ["panda_thumb"]'))
    with pytest.raises(RobotConfigError, match="finger_links: 'panda_thumb' is not a link"):
        CollisionChecker(robot, Scene())
