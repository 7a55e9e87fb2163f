"""Collision safety on every shipped arm (issue 19), checked independently of the code under test.

The truth is coal on the URDF's **original** collision geometry (meshes as meshes), built by
``tests/collision_oracle.py`` straight from the URDF (never through ``graspplan.robot.collision``,
``graspplan.robot.limits`` or the scene's geometry):

1. every fast distance (``ConvexPairDistances``, ``CollisionChecker.distances``) is a lower bound
   of the exact link distance, and no pair closer than the detection distance is missing;
2. no trajectory ``reach`` executes around an obstacle across its way collides, and no report
   says ``collision_free`` next to a negative clearance (the API and the command line);
3. a robot file without an ``srdf`` still reaches a target;
4. the gripper opening is validated against the URDF's finger limits.
"""

from __future__ import annotations

import json
import subprocess
import sys
import warnings
from pathlib import Path

import coal
import numpy as np
import pytest

from graspplan import quaternion as Q
from graspplan.errors import InputError
from graspplan.robot import load_robot
from graspplan.robot.collision import CollisionChecker
from graspplan.robot.reach import reach
from graspplan.scene import Scene, Shape

try:  # the issue splits the distance engine out of limits.py; limits keeps the name
    from graspplan.robot.limits import ConvexPairDistances
except ImportError:  # pragma: no cover - after the split, if limits no longer re-exports it
    from graspplan.robot.distances import ConvexPairDistances  # type: ignore[no-redef]
from collision_oracle import LinkOracle

ROBOTS = ["panda", "ur5", "xarm7", "kinova_jaco2", "z1"]

#: [m] how much a fast distance may exceed the exact one (GJK's tolerance)
TOL = 1e-6
#: [m] the detection distance of the distance queries
DETECTION = 0.3


_ORACLES: dict[str, tuple] = {}


def _robot_and_oracle(name: str):
    """The robot and its oracle (SRDF pairs, adjacent and welded links left out), cached."""
    if name not in _ORACLES:
        robot = load_robot(name)
        _ORACLES[name] = (robot, LinkOracle(robot, robot.srdf_path))
    return _ORACLES[name]


def _coal_box(shape: Shape):
    """The coal box and its world transform of a scene box (built here, not by graspplan)."""
    T = coal.Transform3s(Q.to_matrix(np.asarray(shape.pose[3:], float)),
                         np.asarray(shape.pose[:3], float))
    return coal.Box(*map(float, shape.size)), T


def _names(p) -> tuple[str, str]:
    """The two body names of a ``PairDistance`` (robot link first)."""
    return str(p[4]), str(p[5])


# --------------------------------------------------------------------------------------------
# 1. Fast distances are lower bounds of the exact mesh distance
# --------------------------------------------------------------------------------------------
def _random_unit_quat(rng) -> np.ndarray:
    u = rng.normal(size=4)
    return u / np.linalg.norm(u)


def _box_near(orc: LinkOracle, link: str, rng, tag: str, tries: int = 20) -> Shape | None:
    """A random box (2–20 cm sides, random orientation) whose exact distance to ``link``'s
    geometry is 0–5 cm and which touches no link (exact distances), at the oracle's last
    placements; None when none was found.
    """
    geoms = [i for i, ln in enumerate(orc.link_of) if ln == link]
    gos = orc.geom.geometryObjects
    for _ in range(tries):
        g = int(rng.choice(geoms))
        geo = gos[g].geometry
        geo.computeLocalAABB()
        M = orc.gdata.oMg[g]
        size = rng.uniform(0.02, 0.20, 3)
        quat = _random_unit_quat(rng)
        box = coal.Box(*size)
        R = Q.to_matrix(quat)
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        pos = M.act(np.asarray(geo.aabb_center, float)) + u * (geo.aabb_radius + size.max())
        want = rng.uniform(0.0, 0.05)
        for _ in range(8):  # slide the box along the witness direction to the wanted gap
            res = coal.DistanceResult()
            d = coal.distance(geo, orc.transform(g), box, coal.Transform3s(R, pos),
                              coal.DistanceRequest(), res)
            n = np.asarray(res.getNearestPoint2(), float) - np.asarray(res.getNearestPoint1(),
                                                                        float)
            if d <= 0 or np.linalg.norm(n) < 1e-9:
                break
            pos = pos - n / np.linalg.norm(n) * (d - want)
        shape = Shape("box", [*pos, *quat], tag, size=size)
        cb, T = _coal_box(shape)
        d_link = orc.link_distance(link, cb, T)
        if not 1e-4 < d_link <= 0.05:
            continue
        if min(orc.link_distance(ln, cb, T) for ln in orc.links) <= 1e-4:
            continue  # touches another link
        return shape
    return None


def _free_configuration(robot, free: CollisionChecker, orc: LinkOracle, rng) -> np.ndarray:
    for _ in range(500):
        q = robot.random_configuration(rng)
        if free.is_free(q) and not orc.contacts(q):
            return q
    raise AssertionError(f"{robot.name}: no free random configuration in 500 draws")


def _lower_bound_violations(robot, orc, q, boxes, reports, what):
    """The (link, other, fast, exact) of every reported pair whose smallest fast distance
    exceeds the exact one by more than TOL, and every robot–box pair closer than the
    detection distance (exactly) that is not reported.
    """
    box_names = {s.name for s in boxes}
    coal_boxes = {s.name: _coal_box(s) for s in boxes}
    fast: dict[tuple[str, str], float] = {}
    for p in reports:
        key = _names(p)
        fast[key] = min(fast.get(key, np.inf), float(p[0]))
    orc.placements(q)
    bad, over = [], []
    for (link, other), d in fast.items():
        if other in box_names:
            exact = orc.link_distance(link, *coal_boxes[other])
        elif other in orc.links:
            exact = orc.link_link_distance(link, other)
        else:
            continue  # the table / the object: not in this scene
        over.append((d - exact, link, other, d, exact))
        if d > exact + TOL:
            bad.append((d - exact,
                        f"{robot.name} {what}: {link} – {other}: fast {d * 1e3:+.2f} mm > "
                        f"exact {exact * 1e3:+.2f} mm (over by {(d - exact) * 1e3:.2f} mm) "
                        f"at q = {np.round(q, 4).tolist()}"))
    for link in orc.links:
        for name, (cb, T) in coal_boxes.items():
            exact = orc.link_distance(link, cb, T)
            if exact < DETECTION - TOL and (link, name) not in fast:
                bad.append((np.inf, f"{robot.name} {what}: {link} – {name} missing from the "
                                    f"report (exact {exact * 1e3:+.2f} mm < detection "
                                    f"{DETECTION * 1e3:g} mm)"))
    return bad, over


@pytest.mark.slow
@pytest.mark.parametrize("name", ROBOTS)
def test_fast_distances_are_lower_bounds_of_the_mesh_distance(name):
    """Random free configurations, random boxes 0–5 cm from random links: every distance of
    ``ConvexPairDistances`` and of ``CollisionChecker.distances`` is <= coal's exact distance on
    the original meshes (+1e-6), and every pair exactly closer than the detection is reported.
    """
    robot, orc = _robot_and_oracle(name)
    rng = np.random.default_rng(1900 + ROBOTS.index(name))
    free = CollisionChecker(robot)
    problems: list[tuple[float, str]] = []
    worst: dict[tuple[str, str], tuple[float, str]] = {}
    n_pairs = 0
    for k in range(15):
        q = _free_configuration(robot, free, orc, rng)
        orc.placements(q)
        links = rng.permutation(orc.links)[:4]
        boxes = []
        for b, link in enumerate(links):
            orc.placements(q)
            s = _box_near(orc, str(link), rng, f"box{b}")
            if s is not None:
                boxes.append(s)
        assert boxes, f"{name}: no box placed near the links at configuration {k}"
        checker = CollisionChecker(robot, Scene().with_obstacles(boxes))
        fast = ConvexPairDistances(checker)
        for what, reports in (
            ("ConvexPairDistances", fast.distances(q, detection=DETECTION)),
            ("CollisionChecker.distances", checker.distances(q, detection=DETECTION)),
        ):
            bad, over = _lower_bound_violations(robot, orc, q, boxes, reports, what)
            problems += bad
            n_pairs += len(over)
            for o in over:
                key = (what, o[1])
                if o[0] > worst.get(key, (-np.inf, ""))[0]:
                    worst[key] = (o[0], f"{o[1]} – {o[2]}: fast {o[3] * 1e3:+.2f} mm, exact "
                                        f"{o[4] * 1e3:+.2f} mm")
    assert n_pairs > 0, f"{name}: no pair was reported at all"
    summary = "\n".join(f"  worst {what} {link}: over by {v * 1e3:+.2f} mm ({txt})"
                        for (what, link), (v, txt) in sorted(worst.items()) if v > TOL)
    # the over-reports first (largest first), then the missing pairs
    shown = sorted(problems, key=lambda x: -x[0] if np.isfinite(x[0]) else 1.0)[:10]
    assert not problems, (f"{name}: {len(problems)} fast distances above the exact mesh "
                          f"distance or missing:\n" + "\n".join(t for _, t in shown)
                          + f"\nper link:\n{summary}")


# --------------------------------------------------------------------------------------------
# 2. No executed trajectory collides
# --------------------------------------------------------------------------------------------
#: Per robot: (seed, target grasp pose [x y z qw qx qy qz], box centre, box size), found by a
#: seeded search (a target the IK reaches in front of the home configuration; a box at the
#: forearm / elbow of the straight joint path home -> IK solution, clear of the start and of
#: the end of the path by >= 3 cm, checked with the oracle). The test re-checks that the
#: straight path hits the box.
SCENARIOS = {
    "panda": ("panda", 2, [0.0126, 0.3815, 0.4682, 0.0, 0.7911, 0.6117, 0.0],
              [0.1864, 0.1921, 0.7285], [0.0879, 0.0567, 0.1068]),
    "ur5": ("ur5", 19, [0.7348, -0.264, 0.4051, 0.0, -1.0, 0.0, 0.0],
            [0.5587, -0.022, 0.5605], [0.0805, 0.0642, 0.1111]),
    "ur5-b": ("ur5", 24, [0.7321, -0.2063, 0.1534, 0.0, -1.0, 0.0, 0.0],
              [0.5324, 0.0065, 0.4347], [0.0523, 0.0531, 0.0525]),
    "xarm7": ("xarm7", 1, [0.0856, -0.4497, 0.3145, 0.0, -0.7962, 0.605, 0.0],
              [0.2105, -0.1829, 0.5378], [0.0546, 0.1175, 0.0952]),
    "kinova_jaco2": ("kinova_jaco2", 15, [0.0174, 0.1847, 0.3195, 0.2484, 0.6579, 0.5271, -0.4772],
                     [0.2341, 0.1395, 0.5444], [0.0566, 0.0678, 0.1071]),
    "z1": ("z1", 3, [0.3692, 0.2186, 0.2473, 0.5, -0.5, 0.5, -0.5],
           [0.2255, 0.0941, 0.3904], [0.0776, 0.0836, 0.0602]),
}


def _scenario(key):
    """(robot name, seed, target pose (7,), the box Shape) of a scenario."""
    name, seed, target, centre, size = SCENARIOS[key]
    target = np.array(target, float)
    target[3:] /= np.linalg.norm(target[3:])
    box = Shape("box", [*centre, 1, 0, 0, 0], "block", size=np.array(size, float))
    return name, seed, target, box


def _straight_path_hits(robot, orc, target, seed, box) -> list[str]:
    """What the oracle finds on the straight joint path from home to the IK solution."""
    from graspplan.robot.ik import solve_ik

    ik = solve_ik(robot, target, q0=robot.q_home, rng=np.random.default_rng(seed),
                  time_budget=2.0, max_restarts=200)
    assert ik.success, f"{robot.name}: test setup: the target {target.tolist()} has no IK"
    home = robot.q_home
    hits = []
    for s in np.linspace(0.0, 1.0, 41):
        hits += orc.contacts(home + s * (ik.q - home), obstacles=[_coal_box(box)])
    return hits


def _trajectory_contacts(robot, orc, qs, box, table=0.0) -> tuple[list[str], float]:
    """The oracle's contacts along ``qs`` (one line per colliding configuration) and the
    smallest link–box mesh distance [m] met at them (negative: depth).
    """
    cb = _coal_box(box)
    bad, deepest = [], np.inf
    for k, q in enumerate(np.asarray(qs, float)):
        found = orc.contacts(q, table=table, obstacles=[cb])
        if found:
            orc.placements(q)
            d = min(orc.link_distance(ln, *cb) for ln in orc.links)
            deepest = min(deepest, d)
            bad.append(f"frame {k}: {', '.join(found)} (link–box {d * 1e3:+.1f} mm)")
    return bad, deepest


def _assert_report_consistent(name, d: dict) -> None:
    """No report says collision-free next to a negative clearance; a refusal says why."""
    cf, clr = d.get("collision_free"), d.get("min_clearance")
    if cf is True and clr is not None:
        assert clr >= 0.0, (f"{name}: the report says collision_free: true with min_clearance "
                            f"{clr * 1e3:+.1f} mm")
    if d.get("converged"):
        assert cf is True, f"{name}: converged but collision_free is {cf!r}"
    if cf is False:
        assert d.get("reason"), f"{name}: refused without a reason"


@pytest.mark.slow
@pytest.mark.parametrize("key", list(SCENARIOS))
def test_no_executed_trajectory_collides(key):
    """``reach`` with a table and a box across the straight joint path: every recorded
    configuration is free by coal on the original meshes (SRDF pairs and adjacent links left
    out); a report that says collision-free agrees with the oracle, a refusal says why.
    """
    name, seed, target, box = _scenario(key)
    robot, orc = _robot_and_oracle(name)
    scene = Scene(table=0.0).with_obstacles([box])
    assert not orc.contacts(robot.q_home, table=0.0, obstacles=[_coal_box(box)]), \
        f"{name}: test setup: the home configuration touches the scene"
    assert _straight_path_hits(robot, orc, target, seed, box), \
        f"{name}: test setup: the straight joint path does not cross the box"
    checker = CollisionChecker(robot, scene)
    rep = reach(robot, target, checker=checker, rng=np.random.default_rng(seed),
                record_every=1)
    bad, deepest = _trajectory_contacts(robot, orc, rep.qs, box)
    assert not bad, (f"{name}: {len(bad)} of {len(rep.qs)} executed configurations collide "
                     f"(deepest link–box {deepest * 1e3:+.1f} mm; report: converged "
                     f"{rep.converged}, collision_free {rep.collision_free}, min_clearance "
                     f"{rep.min_clearance * 1e3:+.1f} mm, planner {rep.planner}):\n  "
                     + "\n  ".join(bad[:5]))
    _assert_report_consistent(name, rep.to_dict())


@pytest.mark.slow
def test_cli_reach_ur5_with_a_box_across_the_way(tmp_path):
    """The issue's reproduction: ``graspplan reach --robot ur5 --scene S.toml --trajectory
    --json`` never says ``collision_free: true`` next to a negative ``min_clearance``, and
    the trajectory it prints is free by the oracle.
    """
    name, seed, target, box = _scenario("ur5-b")
    robot, orc = _robot_and_oracle(name)
    scene = tmp_path / "S.toml"
    scene.write_text("table = 0.0\n\n[[box]]\nname = \"block\"\n"
                     f"size = {[float(x) for x in box.size]}\n"
                     f"pose = {[float(x) for x in box.pose]}\n")
    cmd = [sys.executable, "-m", "graspplan", "reach", "--robot", "ur5",
           "--target", " ".join(f"{x:.6g}" for x in target), "--scene", str(scene),
           "--seed", str(seed), "--trajectory", "--json"]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert out.returncode in (0, 1), f"exit {out.returncode}: {out.stderr[-2000:]}"
    d = json.loads(out.stdout)
    qs = np.array(d["qs"], float)
    bad, deepest = _trajectory_contacts(robot, orc, qs, box)
    assert not bad, (f"ur5 CLI: {len(bad)} of {len(qs)} printed configurations collide "
                     f"(deepest link–box {deepest * 1e3:+.1f} mm; JSON: converged "
                     f"{d['converged']}, collision_free {d['collision_free']}, min_clearance "
                     f"{d['min_clearance']}):\n  " + "\n  ".join(bad[:5]))
    _assert_report_consistent("ur5 CLI", d)


# --------------------------------------------------------------------------------------------
# 3. A robot file without an srdf moves
# --------------------------------------------------------------------------------------------
def _without_srdf(name: str, folder: Path) -> Path:
    """A copy of a shipped robot file without its ``srdf`` key (its ``urdf`` absolute)."""
    src = load_robot(name)
    lines = []
    for line in Path(src.source).read_text().splitlines():
        key = line.split("=", 1)[0].strip()
        if key == "srdf":
            continue
        if key == "urdf":
            line = f"urdf = {json.dumps(str(src.urdf_path))}"
        lines.append(line)
    path = folder / f"{name}_without_srdf.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_robot_file_without_srdf_reaches_a_target(name, tmp_path):
    """Without an ``srdf`` the adjacent links are still left out, so the robot reaches a
    target over a table; and ``load_robot`` warns naming ``python -m
    graspplan.tools.disabled_pairs``, or computed the disabled pairs itself.
    """
    path = _without_srdf(name, tmp_path)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        robot = load_robot(path)
        checker = CollisionChecker(robot, Scene(table=0.0))
    target = robot.fk(robot.q_home)
    target[:3] += [0.10, 0.05, -0.10]
    rep = reach(robot, target, checker=checker, rng=np.random.default_rng(0))
    assert rep.converged, f"{name} without an srdf: {rep.reason}"
    assert rep.planner is None or np.isfinite(rep.path_length), \
        f"{name}: a planner is named ({rep.planner}) without a path: {rep.path_length}"
    warned = any("graspplan.tools.disabled_pairs" in str(w.message) for w in caught)
    computed = robot.srdf_path is not None or len(checker.disabled_pairs) > 0
    assert warned or computed, (
        f"{name} without an srdf: load_robot neither warned naming 'python -m "
        f"graspplan.tools.disabled_pairs' nor computed the disabled pairs (warnings: "
        f"{[str(w.message) for w in caught]})")


# --------------------------------------------------------------------------------------------
# 4. The gripper opening is validated against the URDF's limits
# --------------------------------------------------------------------------------------------
def test_finger_values_outside_the_urdf_limits_are_refused():
    """The Panda's fingers move in [0, 0.04] m: 0.5 m is refused with the limits named."""
    robot = load_robot("panda")
    with pytest.raises(InputError, match=r"0\.04") as err:
        CollisionChecker(robot, fingers=[0.5, 0.5])
    assert "limit" in str(err.value).lower(), str(err.value)
    CollisionChecker(robot, fingers=[0.02, 0.02])  # inside the limits: accepted
