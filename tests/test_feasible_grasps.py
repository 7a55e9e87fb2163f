"""Feasible grasps: what the selector returns and what reach executes is collision-free.

Every check of a configuration here goes through ``tests/collision_oracle.py`` (coal directly on
the URDF's collision geometry), never through ``graspplan.robot.collision``.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from collision_oracle import Oracle, box, object_shapes

from graspplan import quaternion as Q
from graspplan.cli import main
from graspplan.errors import InputError
from graspplan.menu import GraspMenu
from graspplan.model import load_model
from graspplan.robot import load_robot
from graspplan.robot.description import ROBOTS_DIR, example_robot_data_dir
from graspplan.robot.reach import reach
from graspplan.scene import Scene, Shape
from graspplan.selector import GraspSelector

MODELS = ROBOTS_DIR.parent / "models"
PANDA_SRDF = str(example_robot_data_dir() / "example-robot-data" / "robots" / "panda_description"
                 / "srdf" / "panda.srdf")
#: The issue's placement: the hammer lying on the table (handle radius 1.5 cm), yaw 30°.
HAMMER_POSE = [0.45, 0.05, 0.015, 0.9659, 0.0, 0.0, 0.2588]


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


@pytest.fixture(scope="module")
def oracle(panda):
    return Oracle(panda, PANDA_SRDF)


def resting_pose(geometry, x, y, yaw_deg, table=0.0):
    """The object pose that puts the lowest point of its (yawed) geometry on the table."""
    q = Q.from_axis_angle([0, 0, 1.0], math.radians(yaw_deg))
    low = np.inf
    for g in geometry:
        R = Q.to_matrix(np.asarray(g["pose"][3:], float))
        c = np.asarray(g["pose"][:3], float)
        if g["shape"] == "box":
            half = 0.5 * np.abs(R) @ np.asarray(g["size"], float)
        elif g["shape"] == "sphere":
            half = np.full(3, g["radius"])
        else:  # cylinder along its local z
            ax = R[:, 2]
            half = np.abs(ax) * g["length"] / 2 + g["radius"] * np.sqrt(np.maximum(1 - ax**2, 0))
        low = min(low, (c - half)[2])
    return np.concatenate([[x, y, table - low + 1e-3], q])


def _problems(oracle, q, table, geometry, obj_pose):
    return oracle.problems(q, table=table, objects=object_shapes(geometry, obj_pose))


@pytest.mark.parametrize("name", ["cylinder", "hammer", "heat_gun", "spray_bottle"])
def test_every_selected_candidate_is_collision_free(name, panda, oracle, capsys):
    model = load_model(MODELS / f"{name}.json")
    geometry = model.extra["geometry"]
    n_found = 0
    for x, y, yaw in [(0.45, 0.05, 30.0), (0.55, -0.2, -60.0), (0.35, 0.25, 120.0)]:
        pose = resting_pose(geometry, x, y, yaw)
        rc = main(["select", str(MODELS / f"{name}.json"), "--robot", "panda", "--object-pose",
                   " ".join(f"{v:.6f}" for v in pose), "--table", "0", "--candidates", "12",
                   "-n", "12", "--json"])
        out = json.loads(capsys.readouterr().out)
        assert rc in (0, 1)
        for c in out["candidates"]:
            for key in ("q_goal", "q_pregrasp"):
                assert _problems(oracle, np.array(c[key]), 0.0, geometry, pose) == [], (pose, c)
            assert c["penetration"] <= 1e-3 and c["clearance"] is not None
        n_found += len(out["candidates"])
    assert n_found > 0, f"no feasible {name} grasp at any placement"


def test_the_issue_placement_gives_collision_free_handle_grasps(panda, oracle, capsys):
    rc = main(["select", str(MODELS / "hammer.json"), "--robot", "panda", "--object-pose",
               " ".join(map(str, HAMMER_POSE)), "--table", "0", "--json", "-n", "32"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0 and out["candidates"]
    assert "handle" in {c["cluster"] for c in out["candidates"]}
    geometry = load_model(MODELS / "hammer.json").extra["geometry"]
    pose = np.concatenate([HAMMER_POSE[:3], Q.normalize(HAMMER_POSE[3:])])
    for c in out["candidates"]:
        assert _problems(oracle, np.array(c["q_goal"]), 0.0, geometry, pose) == []
        assert c["clearance"] >= 0.0 and 0.0 <= c["penetration"] <= 1e-3


def test_approach_configurations_are_checked_and_on_the_line(panda, oracle):
    menu = GraspMenu.load(MODELS / "hammer.json")
    sel = GraspSelector(menu, panda, table=0.0)
    res = sel.select(HAMMER_POSE, clusters="handle", n_candidates=8,
                     rng=np.random.default_rng(0), clearance=0)
    assert res.candidates
    geometry = menu.model().extra["geometry"]
    for c in res.candidates[:3]:
        assert len(c.q_approach) >= 19  # 10 cm at <= 5 mm
        qs = np.vstack([c.q_pregrasp, c.q_approach, c.q_goal])
        pts = np.array([panda.fk(q)[:3] for q in qs])
        assert np.max(np.linalg.norm(np.diff(pts, axis=0), axis=1)) <= 5e-3 + 1e-3
        # on the straight line from the pre-grasp to the grasp point
        a, b = c.pregrasp_pose[:3], c.grasp_pose[:3]
        u = (b - a) / np.linalg.norm(b - a)
        off = (pts - a) - np.outer((pts - a) @ u, u)
        assert np.max(np.linalg.norm(off, axis=1)) < 1.5e-3
        for q in c.q_approach:
            assert _problems(oracle, q, 0.0, geometry, np.asarray(HAMMER_POSE)) == []


def test_reach_executes_the_selected_configurations_without_collision(panda, oracle):
    menu = GraspMenu.load(MODELS / "hammer.json")
    sel = GraspSelector(menu, panda, table=0.0)
    res = sel.select(HAMMER_POSE, clusters="handle", n_candidates=8,
                     rng=np.random.default_rng(1), clearance=0)
    checker = sel.checker_at(HAMMER_POSE)
    for best in res.candidates:  # the best one whose straight move from home is clear
        rep = reach(panda, candidate=best, checker=checker, record_every=5)
        if rep.collision_free:
            break
        assert rep.ticks == 0 and "collides" in rep.reason
    assert rep.converged and rep.collision_free and rep.given_configurations
    # the robot went to the vetted branch, not another IK solution
    assert np.max(np.abs(rep.q_final - best.q_goal)) < 0.05
    geometry = menu.model().extra["geometry"]
    for q in rep.qs:
        assert _problems(oracle, q, 0.0, geometry, np.asarray(HAMMER_POSE)) == []


def _blocked(panda, oracle, best):
    """A 10 cm block where joint 7 passes half-way along the straight move from home to the
    pre-grasp; start and goal stay clear of it and the straight move hits it (oracle)."""
    import pinocchio as pin

    m = panda.model
    d = m.createData()
    pin.forwardKinematics(m, d, 0.5 * (panda.q_home + best.q_pregrasp))
    p = d.oMi[7].translation.copy()
    block = box([0.1, 0.1, 0.1], p)
    for q in (panda.q_home, best.q_pregrasp, best.q_goal):
        assert oracle.problems(q, obstacles=[block]) == []
    straight = [panda.q_home + t * (best.q_pregrasp - panda.q_home)
                for t in np.linspace(0, 1, 101)]
    assert any(oracle.problems(q, obstacles=[block]) for q in straight)
    scene = Scene.from_dict({"table": 0.0, "box": [{"name": "block", "size": [0.1, 0.1, 0.1],
                                                    "pose": [*p, 1, 0, 0, 0]}]})
    return scene, block


@pytest.fixture(scope="module")
def handle_grasp(panda):
    menu = GraspMenu.load(MODELS / "hammer.json")
    sel = GraspSelector(menu, panda, table=0.0)
    return menu, sel.select(HAMMER_POSE, clusters="handle", n_candidates=8,
                            rng=np.random.default_rng(1), clearance=0).best


def test_reach_refuses_a_blocked_move_without_a_planner(panda, oracle, handle_grasp):
    menu, best = handle_grasp
    scene, _ = _blocked(panda, oracle, best)
    checker = GraspSelector(menu, panda, scene=scene).checker_at(HAMMER_POSE)
    rep = reach(panda, candidate=best, checker=checker, planner=None)
    assert not rep.converged and rep.collision_free is False
    assert "collides" in rep.reason and "block" in rep.reason and "planning is off" in rep.reason
    assert rep.ticks == 0 and np.allclose(rep.q_final, panda.q_home)


def test_reach_plans_around_a_blocked_move(panda, oracle, handle_grasp):
    menu, best = handle_grasp
    scene, block = _blocked(panda, oracle, best)
    checker = GraspSelector(menu, panda, scene=scene).checker_at(HAMMER_POSE)
    rep = reach(panda, candidate=best, checker=checker, record_every=2,
                rng=np.random.default_rng(0))
    assert rep.converged and rep.collision_free, rep.reason
    assert rep.planner == "RRTConnect" and 0 < rep.planning_time < 1.0
    assert rep.path_length > np.linalg.norm(best.q_pregrasp - panda.q_home) - 1e-9
    assert rep.min_clearance > 0
    geometry = menu.model().extra["geometry"]
    objects = object_shapes(geometry, np.asarray(HAMMER_POSE))
    for q in rep.qs:  # every executed configuration, at 250 Hz: nothing touched
        assert oracle.problems(q, table=0.0, objects=objects, obstacles=[block]) == []
    # the same reach with a bad planner name or time is refused up front
    with pytest.raises(InputError, match="RRTConnect"):
        reach(panda, candidate=best, checker=checker, planner="RRTfast")
    with pytest.raises(InputError, match="planning_time"):
        reach(panda, candidate=best, checker=checker, planning_time=0.0)


def test_a_selector_at_another_base_selects_relative_to_it(panda):
    robot = load_robot("panda")
    menu = GraspMenu.load(MODELS / "hammer.json")
    sel = GraspSelector(menu, robot, table=0.0)
    a = sel.select(HAMMER_POSE, n_candidates=6, rng=np.random.default_rng(2), clearance=0)
    there = sel.at_base([0.1, -0.05, 0.0, 1, 0, 0, 0])
    robot = there.robot
    moved = np.array(HAMMER_POSE) + [0.1, -0.05, 0, 0, 0, 0, 0]
    b = there.select(moved, n_candidates=6, rng=np.random.default_rng(2), clearance=0)
    np.testing.assert_array_equal(sel.robot.base, [0, 0, 0, 1, 0, 0, 0])  # sel did not move
    assert len(a.candidates) == len(b.candidates) > 0
    for ca, cb in zip(a.candidates, b.candidates):
        np.testing.assert_allclose(cb.grasp_pose[:3], ca.grasp_pose[:3] + [0.1, -0.05, 0],
                                   atol=1e-9)
        np.testing.assert_allclose(robot.fk(cb.q_goal)[:3], cb.grasp_pose[:3], atol=1e-3)
    assert not hasattr(sel, "_object_pose")


def test_score_parts_have_their_documented_meaning(panda):
    menu = GraspMenu.load(MODELS / "hammer.json")
    res = GraspSelector(menu, panda, table=0.0).select(
        HAMMER_POSE, n_candidates=10, rng=np.random.default_rng(3), clearance=0)
    assert res.candidates
    span = panda.q_max - panda.q_min
    for c in res.candidates:
        p = c.score_parts
        q = np.asarray(c.q_goal)
        margin = 2 * min(np.min((q - panda.q_min) / span), np.min((panda.q_max - q) / span))
        assert p["limit_margin"] == pytest.approx(margin) and 0 <= margin <= 1
        assert p["distance"] == pytest.approx(
            -np.linalg.norm(q - panda.q_home) / (np.pi * np.sqrt(7)))
        assert -1 <= p["distance"] <= 0
        assert 0 < p["density"] <= 1 and p["manipulability"] >= 0
        J = panda.jacobian(q)
        assert p["manipulability"] > 0 and np.sqrt(np.linalg.det(J @ J.T)) > 0
        assert c.score == pytest.approx(p["limit_margin"] + p["manipulability"]
                                        + 0.5 * p["distance"] + 0.5 * p["density"])


def test_demo_grasp_is_collision_free(panda, oracle):
    from graspplan.demo import HAMMER_POSE as DEMO_POSE
    from graspplan.demo import TABLE_HEIGHT, run_demo

    res = run_demo(build_scene=False)
    rep = res.report
    assert rep["converged"] and rep["collision_free"]
    geometry = load_model(MODELS / "hammer.json").extra["geometry"]
    assert _problems(oracle, np.array(rep["q_goal"]), TABLE_HEIGHT, geometry, DEMO_POSE) == []
    assert rep["clearance_mm"] is not None and rep["penetration_mm"] <= 1.0


def test_table_hits_are_real_table_contacts(panda, oracle):
    """A pose the checker rejects by its hand alone is, at any IK solution, a table contact."""
    from graspplan.robot.collision import CollisionChecker
    from graspplan.robot.ik import solve_ik_batch

    rng = np.random.default_rng(11)
    n = 200
    pos = np.column_stack([rng.uniform(0.3, 0.6, n), rng.uniform(-0.3, 0.3, n),
                           rng.uniform(0.0, 0.08, n)])
    poses = np.hstack([pos, Q.random_uniform(rng, n)])
    hits = CollisionChecker(panda, Scene(table=0.0)).table_hits(poses)
    assert 20 < sum(h is not None for h in hits) < n  # both kinds are sampled
    sol = solve_ik_batch(panda, poses)
    checked = 0
    for i in np.flatnonzero(sol.success):
        found = oracle.problems(sol.q[i], table=0.0)
        if hits[i] is not None:
            assert any(p.startswith(hits[i]) and p.endswith("hits table") for p in found), \
                (hits[i], found)
            checked += 1
    assert checked >= 5


def test_demo_takes_a_scene(tmp_path, capsys):
    scene = tmp_path / "s.toml"
    scene.write_text("table = 0.0\n")  # the table alone: no block to plan around
    rc = main(["demo", "--no-serve", "--html", str(tmp_path / "d.html"), "--scene", str(scene),
               "--json"])
    rep = json.loads(capsys.readouterr().out)
    assert rc == 0 and rep["converged"] and rep["obstacles"] == [] and rep["planner"] is None
    scene.write_text("table = 'high'\n")
    assert main(["demo", "--no-serve", "--html", str(tmp_path / "d.html"), "--scene",
                 str(scene)]) == 2
    assert "table" in capsys.readouterr().err


# ------------------------------------------------------------------ clearance, cached checkers
def _without_times(sel) -> dict:
    d = sel.to_dict()
    del d["elapsed_s"], d["timing_s"]
    return d


@pytest.mark.parametrize("name", ["panda", "ur5", "xarm7"])
def test_candidate_clearance_is_the_oracles_smallest_mesh_distance(name):
    """Each reported clearance is the smallest distance (coal on the URDF's meshes, checked
    here by the oracle) over the candidate's grasp, pre-grasp and approach configurations."""
    robot = load_robot(name)
    oracle = Oracle(robot, str(robot.srdf_path))
    menu = GraspMenu.load(MODELS / "hammer.json")
    geometry = menu.model().extra["geometry"]
    res = GraspSelector(menu, robot, table=0.0).select(
        HAMMER_POSE, n_candidates=16, rng=np.random.default_rng(0), clearance=4)
    assert res.candidates
    pose = np.concatenate([HAMMER_POSE[:3], Q.normalize(HAMMER_POSE[3:])])
    for c in res.candidates[:4]:
        qs = np.vstack([c.q_goal, c.q_pregrasp, c.q_approach])
        ref = min(oracle.clearance(q, table=0.0, objects=object_shapes(geometry, pose))
                  for q in qs)
        assert c.clearance == pytest.approx(ref, abs=1e-9), c
    assert all(c.clearance is None for c in res.candidates[4:])


@pytest.mark.parametrize("name", ["ur5", "xarm7"])
def test_clearance_is_the_meshes_where_their_hulls_are_closer(name):
    """The links' convex hulls only prune: where a hull comes closer than its mesh, the
    clearance is still the mesh's (the UR5's and xArm7's meshes are not convex)."""
    from graspplan.robot.collision import CollisionChecker

    robot = load_robot(name)
    oracle = Oracle(robot, str(robot.srdf_path))
    rng = np.random.default_rng(5)
    hull_closer = 0
    for _ in range(6):
        c = rng.uniform([0.2, -0.4, 0.1], [0.6, 0.4, 0.6])
        block = Shape("box", [*c, 1, 0, 0, 0], "block", size=[0.08, 0.08, 0.08])
        checker = CollisionChecker(robot, Scene(table=0.0, obstacles=(block,)))
        qs = [q for q in robot.random_configuration(rng, 60) if checker.is_free(q)]
        for i in range(0, len(qs) - 2, 3):
            path = np.array(qs[i:i + 3])
            got = checker.check_path(path, distances=True, penetration=False).clearance
            ref = min(oracle.clearance(q, table=0.0, obstacles=[box([0.08] * 3, c)])
                      for q in path)
            assert got == pytest.approx(ref, abs=1e-9)
            hull = min(p.distance for q in path for p in checker.distances(q, detection=2.0)
                       if p.other in ("table", "block"))
            hull_closer += hull < got - 1e-3
    assert hull_closer >= 1  # the case the test is about did occur


def test_a_selector_answers_every_call_as_a_fresh_selector():
    """The selector keeps its collision checker between calls (re-posed, not rebuilt): each
    answer is the one a brand-new selector gives, as the object and the base move."""
    menu = GraspMenu.load(MODELS / "hammer.json")
    block = Shape("box", [0.5, -0.25, 0.05, 1, 0, 0, 0], "block", size=[0.1, 0.1, 0.1])
    scene = Scene(table=0.0, obstacles=(block,))
    robot, ref_robot = load_robot("panda"), load_robot("panda")
    home = GraspSelector(menu, robot, scene=scene)
    moved = home.at_base([0.1, -0.05, 0.0, 1, 0, 0, 0])
    calls = [(HAMMER_POSE, None), ([0.5, 0.1, 0.015, 1, 0, 0, 0], None),
             ([0.55, 0.05, 0.015, 0.9659, 0, 0, 0.2588], [0.1, -0.05, 0.0, 1, 0, 0, 0]),
             (HAMMER_POSE, None), ([0.5, 0.1, 0.015, 1, 0, 0, 0], [0.1, -0.05, 0.0, 1, 0, 0, 0])]
    seen: dict = {}
    for i, (pose, base) in enumerate(calls):
        sel = home if base is None else moved
        ref = ref_robot if base is None else ref_robot.at_base(base)
        got = sel.select(pose, n_candidates=8, rng=np.random.default_rng(i), clearance=3)
        want = GraspSelector(menu, ref, scene=scene).select(
            pose, n_candidates=8, rng=np.random.default_rng(i), clearance=3)
        assert _without_times(got) == _without_times(want), i
        seen.setdefault(id(sel), set()).add(id(sel._checker(pose)))
    assert [len(s) for s in seen.values()] == [1, 1]  # one checker per selector, re-used
    sel = home
    assert sum(len(sel.select(p, n_candidates=8, rng=np.random.default_rng(0)).candidates)
               for p, _ in calls) > 0


def test_threads_sharing_a_selector_get_the_answers_of_one_thread():
    """Each thread has its own collision checker: concurrent calls do not mix their scenes."""
    import threading

    menu = GraspMenu.load(MODELS / "hammer.json")
    sel = GraspSelector(menu, load_robot("panda"), table=0.0)
    poses = [np.array(HAMMER_POSE) + [dx, dy, 0, 0, 0, 0, 0]
             for dx, dy in [(0, 0), (0.1, -0.1), (-0.05, 0.15), (0.08, 0.2)]]
    want = [_without_times(sel.select(p, n_candidates=6, rng=np.random.default_rng(k),
                                      clearance=2)) for k, p in enumerate(poses)]
    got: dict = {}
    checkers: dict = {}
    start = threading.Barrier(len(poses))

    def one(k):
        start.wait()
        got[k] = [_without_times(sel.select(poses[k], n_candidates=6,
                                            rng=np.random.default_rng(k), clearance=2))
                  for _ in range(3)]
        checkers[k] = id(sel._checker(poses[k]))

    threads = [threading.Thread(target=one, args=(k,)) for k in range(len(poses))]
    for t in threads:
        t.start()
    for t in threads:
        t.join(300)
    assert len(set(checkers.values())) == len(poses)  # one checker per thread
    for k in range(len(poses)):
        assert got[k] == [want[k]] * 3, k
