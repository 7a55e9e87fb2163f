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
from graspplan.robot.ik import solve_ik
from graspplan.robot.model import ROBOTS_DIR, load_robot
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
             for (i, j), k in zip(checker._pairs, kinds) if k == 0}
    srdf = {frozenset((e.get("link1"), e.get("link2"))) for e in ET.parse(
        robot.urdf_path.parents[1] / "srdf" / "panda.srdf").getroot().iter("disable_collisions")}
    assert names and not names & srdf
    assert frozenset(("panda_link2", "panda_link6")) in names
    assert frozenset(("panda_link1", "panda_link2")) not in names


# --------------------------------------------------------------------------------------------
# Grasps on a table (Panda, configurations from solve_ik)
# --------------------------------------------------------------------------------------------
def _ik(robot, z, y=0.0):
    res = solve_ik(robot, [0.5, y, z, *DOWN], rng=np.random.default_rng(0))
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
    rep = CollisionChecker(robot, scene).check(q)
    assert rep.ok == ok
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
    robot.base = [0.0, 0.5, 0.0, 1, 0, 0, 0]  # the hand moves under the post
    rep = checker.check(q)
    base = _pose_matrix(robot.base)
    shapes = [("post", coal.Box(*post.size), _pose_matrix(post.pose))]
    hits = ref.contacts(q, table=0.0, shapes=shapes, base=base)
    assert hits and rep.pair in hits and rep.reason.endswith("hits post")
    robot.base = [0.0, 0.0, -0.3, 1, 0, 0, 0]  # sunk into the table
    rep = checker.check(q)
    hits = ref.contacts(q, table=0.0, base=_pose_matrix(robot.base))
    assert not rep.ok and rep.pair in hits and rep.pair[1] == "table"
    robot.base = [0.0, 0.0, 0.0, 0.7071068, 0, 0, 0.7071068]  # turned 90 degrees: free again
    assert checker.is_free(q) and checker.check(q).ok
    robot.base = IDENTITY
    assert checker.is_free(q)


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
    for p in self_pairs:
        assert np.linalg.norm(p.point_other - p.point_robot) == pytest.approx(p.distance,
                                                                             abs=1e-6)
    # the detection distance filters
    near = checker.distances(q, detection=0.05)
    assert all(p.distance <= 0.05 for p in near) and len(near) <= len(out)


def test_bad_configurations_and_arguments():
    robot = load_robot("panda")
    checker = CollisionChecker(robot, Scene())
    with pytest.raises(ValueError, match="7 joints"):
        checker.is_free([0.0, 0.0])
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
