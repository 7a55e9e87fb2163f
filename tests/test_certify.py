"""Certified motions (graspplan.robot.certify), checked against the independent coal oracle."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from collision_oracle import Oracle, box

from graspplan.errors import InputError
from graspplan.robot import load_robot
from graspplan.robot.certify import MotionCertifier, pair_weights, polyline, sampled_curve
from graspplan.robot.collision import CollisionChecker
from graspplan.robot.planning import ClearanceValidity, plan_motion
from graspplan.scene import Scene

BOXES = [([0.12, 0.5, 0.5], [0.45, 0.0, 0.45]), ([0.5, 0.1, 0.3], [0.1, 0.45, 0.35]),
         ([0.2, 0.2, 0.2], [-0.2, -0.4, 0.5])]


def _scene():
    return Scene.from_dict({"table": 0.0, "box": [
        {"name": f"b{i}", "size": s, "pose": [*p, 1, 0, 0, 0]} for i, (s, p) in enumerate(BOXES)]})


def _oracle_hits(oracle, qs):
    obstacles = [box(s, p) for s, p in BOXES]
    return [i for i, q in enumerate(qs) if oracle.problems(q, table=0.0, obstacles=obstacles)]


def _free_pairs(robot, checker, rng, n, scale):
    out = []
    while len(out) < n:
        qa, qb = robot.random_configuration(rng, 2)
        qb = qa + scale * (qb - qa)
        if checker.is_free(qa) and checker.is_free(qb):
            out.append((qa, qb))
    return out


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_certified_segments_are_free_and_refusals_name_a_real_contact(name):
    """A certified segment has no contact at 800 dense samples by coal on the original
    meshes; a refused one is in contact where the certificate says."""
    robot = load_robot(name)
    checker = CollisionChecker(robot, _scene())
    oracle = Oracle(robot, str(robot.srdf_path))
    cert = MotionCertifier(checker)
    rng = np.random.default_rng(3)
    seen = {True: 0, False: 0}
    for qa, qb in _free_pairs(robot, checker, rng, 10, 0.5):
        c = cert.certify_path(np.stack([qa, qb]))
        seen[c.ok] += 1
        if c.ok:
            dense = qa + np.linspace(0.0, 1.0, 800)[:, None] * (qb - qa)
            assert not _oracle_hits(oracle, dense), (name, qa, qb)
        else:
            q = qa + c.at * (qb - qa)
            assert _oracle_hits(oracle, [q]) or not checker.is_free(q), c.reason
    assert seen[True] and seen[False]  # both verdicts exercised


@pytest.mark.parametrize("name", ["panda", "ur5", "kinova_jaco2"])
def test_batched_certificate_gives_the_depth_first_verdicts(name):
    """The breadth-first, batched certificate (the default) and the depth-first one accept
    the same motions and name the same first contact: multi-segment paths through the boxes
    (free and colliding), sampled trajectories, and every tightening threshold."""
    from graspplan.robot.trajectory import time_parametrize

    robot = load_robot(name)
    checker = CollisionChecker(robot, _scene())
    rng = np.random.default_rng(8)
    batched, plain = MotionCertifier(checker), MotionCertifier(checker)
    assert batched._batch is not None
    plain._batch = None  # the depth-first pass only
    seen = {True: 0, False: 0}
    pairs = _free_pairs(robot, checker, rng, 8, 0.6)
    for k, (qa, qb) in enumerate(pairs):
        mid = 0.5 * (qa + qb) + 0.2 * rng.normal(size=len(qa))
        path = np.stack([qa, np.clip(mid, robot.q_min, robot.q_max), qb])
        batched.tighten_below = (np.inf, 0.1, 0.02)[k % 3]
        a, b = batched.certify_path(path), plain.certify_path(path)
        assert (a.ok, a.reason, a.at) == (b.ok, b.reason, b.at) or (
            math.isnan(a.at) and math.isnan(b.at) and (a.ok, a.reason) == (b.ok, b.reason))
        seen[a.ok] += 1
    assert seen[True] and seen[False]
    qa, qb = pairs[0]
    traj = time_parametrize(np.stack([qa, qb]), robot.v_max, robot.a_max, robot.j_max)
    curve = sampled_curve(lambda t: traj.sample(t)[:2], 0.0, traj.duration, robot.v_max,
                          robot.a_max)
    assert batched.certify(curve).ok == plain.certify(curve).ok


def test_reach_weights_bound_every_vertex_motion():
    """No vertex of a link's geometry moves farther along a segment than the certificate's
    bound (each joint's reach times its travel), measured by FK of the vertices."""
    for name in ("panda", "ur5", "kinova_jaco2"):
        robot = load_robot(name)
        checker = CollisionChecker(robot, Scene.from_dict({"table": 0.0}))
        W = pair_weights(checker)
        gos = checker.geom_model.geometryObjects
        n_r = checker.robot_geometries
        reach = np.zeros((n_r, robot.nv))
        for k, (i, j) in enumerate(checker.pairs):
            if j >= n_r:
                reach[i] = np.maximum(reach[i], W[k])
        model, data = checker.model, checker.model.createData()
        rng = np.random.default_rng(5)
        for qa, qb in (robot.random_configuration(rng, 2) for _ in range(4)):
            ts = np.linspace(0.0, 1.0, 60)
            paths = []
            for t in ts:
                pin.forwardKinematics(model, data, qa + t * (qb - qa))
                pts = []
                for g in range(n_r):
                    go = gos[g]
                    geo = go.geometry
                    v = (np.asarray(geo.vertices(), float).reshape(-1, 3)
                         if hasattr(geo, "vertices") else np.zeros((1, 3)))
                    M = data.oMi[go.parentJoint] * go.placement
                    pts.append(v @ M.rotation.T + M.translation)
                paths.append(pts)
            for g in range(n_r):
                arc = sum(np.linalg.norm(paths[i + 1][g] - paths[i][g], axis=1)
                          for i in range(len(ts) - 1))
                bound = reach[g] @ np.abs(qb - qa)
                assert np.max(arc) <= bound + 1e-9, (name, g, np.max(arc), bound)


def test_sampled_curve_travel_bounds_the_curve():
    """The travel bound of a time-parametrised curve covers the joints' actual travel."""
    robot = load_robot("panda")
    from graspplan.robot.trajectory import time_parametrize

    rng = np.random.default_rng(2)
    path = robot.random_configuration(rng, 4)
    traj = time_parametrize(path, robot.v_max, robot.a_max, robot.j_max)
    m = sampled_curve(lambda t: traj.sample(t)[:2], 0.0, traj.duration, robot.v_max,
                      robot.a_max)
    pieces = [(0.0, m.length), (0.1, 0.3), (0.5 * m.length, m.length)]
    pieces += [tuple(sorted(rng.uniform(0.0, m.length, 2))) for _ in range(40)]
    starts = np.linspace(0.0, m.length, 80, endpoint=False)
    pieces += list(zip(starts, starts + m.length / 80))  # short pieces: mostly one way
    exact = 0
    for u0, u1 in pieces:
        ts = np.linspace(u0, u1, 2000)
        qs = np.array([traj.sample(t).q for t in ts])
        actual = np.abs(np.diff(qs, axis=0)).sum(axis=0)
        bound = m.travel(u0, u1)
        assert np.all(actual <= bound + 1e-9), (u0, u1)
        exact += int(np.sum(np.isclose(bound, np.abs(qs[-1] - qs[0]), rtol=0, atol=1e-12)))
    u0s, u1s = np.array([p[0] for p in pieces]), np.array([p[1] for p in pieces])
    assert np.array_equal(m.travel_many(u0s, u1s), np.array([m.travel(a, b) for a, b in pieces]))
    assert exact > 0.5 * 7 * 80  # the one-way rule gives the chord on most short pieces


def test_polyline_and_certifier_validate_input():
    robot = load_robot("panda")
    checker = CollisionChecker(robot)
    with pytest.raises(InputError, match="finite"):
        polyline([[0.0, math.nan]])
    with pytest.raises(InputError, match="resolution"):
        MotionCertifier(checker, resolution=0.0)
    q = robot.q_home
    assert MotionCertifier(checker).certify_path(q[None]).ok  # one configuration, free


def test_clearance_validity_ramps_down_near_the_ends_only():
    robot = load_robot("panda")
    checker = CollisionChecker(robot, _scene())
    qa = robot.q_home
    qb = qa + 0.8
    v = ClearanceValidity(checker, qa, qb, 0.01, end_radius=0.25)
    assert v.margin_at(qa) == 0.0 and v.margin_at(qb) == 0.0
    assert v.margin_at(0.5 * (qa + qb)) == pytest.approx(0.01)
    near = qa + 0.1 * (qb - qa) / np.linalg.norm(qb - qa)
    assert 0.0 <= v.margin_at(near) < 0.01


@pytest.mark.parametrize("name", ["panda", "ur5", "xarm7", "kinova_jaco2", "z1"])
def test_hull_first_validity_answers_as_the_meshes_and_by_coal(name):
    """ClearanceValidity's hull-first check gives the mesh-only check's verdict at every
    state (hulls contain the meshes: "clear" on them is clear), including states near the
    boxes and the ramp near the ends; and a state it calls valid has every active pair at
    least the margin apart by coal's exact distance on the meshes."""
    robot = load_robot(name)
    checker = CollisionChecker(robot, _scene())
    rng = np.random.default_rng(5)
    qa, qb = robot.random_configuration(rng, 2)
    fast = ClearanceValidity(checker, qa, qb, 0.01)
    meshes = ClearanceValidity(checker, qa, qb, 0.01, hulls=False)
    qs = np.vstack([robot.random_configuration(rng, 300),
                    qa + 0.05 * rng.normal(size=(20, len(qa)))])
    valid = 0
    for q in qs:
        got = fast(q)
        assert got == meshes(q)
        if got:
            valid += 1
            checker.update_placements(q)
            need = fast.margin_at(q)
            for k in range(len(checker.pairs)):
                d = float(pin.computeDistance(checker.geom_model, checker.geom_data, k)
                          .min_distance)
                assert d >= need - 1e-6 or k in checker.soft_finger_pairs, (q, k, d, need)
    assert 0 < valid < len(qs)  # both verdicts met


def test_plan_motion_is_certified_and_its_trajectory_free_by_the_oracle():
    """A planned motion around the boxes: its path's certificate is ok, and its executed
    trajectory (sampled every 2 ms) has no contact by coal on the original meshes."""
    robot = load_robot("panda")
    checker = CollisionChecker(robot, _scene())
    oracle = Oracle(robot, str(robot.srdf_path))
    rng = np.random.default_rng(11)
    solved = 0
    for qa, qb in _free_pairs(robot, checker, rng, 4, 1.0):
        mp = plan_motion(robot, checker, qa, qb, time_limit=2.0, seed=1)
        assert set(mp.times) >= {"plan", "simplify", "certify", "parametrize", "total"}
        if not mp.result.success:
            assert mp.trajectory is None and mp.result.reason
            continue
        solved += 1
        assert mp.certificate is not None and mp.certificate.ok
        ts = np.arange(0.0, mp.trajectory.duration, 0.002)
        qs = [mp.trajectory.sample(t).q for t in ts]
        assert not _oracle_hits(oracle, qs[::3] + qs[1::3] + qs[2::3])
    assert solved >= 2


def test_gripper_opening_is_validated_against_the_urdf():
    robot = load_robot("panda")
    with pytest.raises(InputError, match="outside the URDF's limits"):
        CollisionChecker(robot, fingers=[0.5, 0.5])
    c = CollisionChecker(robot, fingers=[0.02, 0.02])
    assert c.with_fingers([0.02, 0.02]) is c
    assert c.with_fingers("open").fingers == "open"


def test_fingers_on_the_command_line(capsys):
    """select and reach take --fingers; an opening outside the URDF's limits exits 2."""
    from pathlib import Path

    from graspplan.cli import main

    model = str(Path(__file__).resolve().parents[1] / "models" / "hammer.json")
    args = ["select", model, "--robot", "panda", "--object-pose",
            "0.5 0 0.02 1 0 0 0", "--table", "0", "--json"]
    assert main([*args, "--fingers", "0.5"]) == 2
    assert "outside the URDF's limits [0, 0.04]" in capsys.readouterr().err
    assert main([*args, "--fingers", "ajar"]) == 2
    assert "--fingers" in capsys.readouterr().err
    assert main([*args, "--fingers", "0.03"]) == 0
    capsys.readouterr()
    rc = main(["reach", "--robot", "panda", "--target", "0.5 0.1 0.3 0 1 0 0", "--table", "0",
               "--fingers", "0.02 0.02", "--json"])
    out = capsys.readouterr().out
    assert rc == 0
    import json

    d = json.loads(out)
    assert d["converged"] and d["collision_free"] is True and d["planned"] is False


def test_reach_reports_an_executed_collision(monkeypatch):
    """The last line of defence: with the pre-check disabled (as if a planner had returned a
    colliding path), the motion runs into the block, and the report says so — collision_free
    false, the contact in the reason — while the oracle confirms the contact."""
    import importlib

    R = importlib.import_module("graspplan.robot.reach")  # (the package exports the function)
    robot = load_robot("panda")
    target = np.array([0.45, 0.25, 0.35, 0.0, 1.0, 0.0, 0.0])
    scene = Scene.from_dict({"table": 0.0, "box": [
        {"name": "block", "size": [0.12, 0.12, 0.5], "pose": [0.5, 0.05, 0.25, 1, 0, 0, 0]}]})
    checker = CollisionChecker(robot, scene)
    monkeypatch.setattr(R, "_check_plan",
                        lambda robot, checker, plan, *a: (plan, None, None))
    rep = R.reach(robot, target, checker=checker, collision_limit=False,
                  rng=np.random.default_rng(0), record_every=1)
    oracle = Oracle(robot, str(robot.srdf_path))
    hits = [q for q in rep.qs
            if oracle.problems(q, table=0.0, obstacles=[box([0.12, 0.12, 0.5],
                                                             [0.5, 0.05, 0.25])])]
    assert hits, "test setup: the unchecked motion should run through the block"
    assert rep.collision_free is False
    assert "the executed motion is not collision-free" in rep.reason and "block" in rep.reason


def test_certificates_catch_a_pin_between_coarse_checks():
    """A 2 mm pin beside the Panda's hand as it sweeps about the base: checks 0.02 rad apart
    step over it (the coarse verdict is "free"), checks 0.2 mrad apart find it, and so do both
    certificates (2 mm of link-point motion)."""
    robot = load_robot("panda")
    qa = robot.q_home.copy()
    qb = qa.copy()
    qb[0] += 0.6
    pin_ = {"name": "pin", "radius": 0.002, "pose": [0.3055, 0.1013, 0.4813, 1, 0, 0, 0]}
    checker = CollisionChecker(robot, Scene.from_dict({"sphere": [pin_]}))
    coarse = qa + np.linspace(0.0, 1.0, 31)[:, None] * (qb - qa)  # 0.02 rad apart
    fine = qa + np.linspace(0.0, 1.0, 3001)[:, None] * (qb - qa)
    assert checker.check_path(coarse, penetration=False).ok  # the coarse check misses it
    assert not checker.check_path(fine, penetration=False).ok  # (it is there)
    cert = MotionCertifier(checker)
    dense = cert.certify_dense(np.stack([qa, qb]))
    assert not dense.ok and "pin" in dense.reason
    ca = cert.certify_path(np.stack([qa, qb]))
    assert not ca.ok and "pin" in ca.reason


def test_plan_path_step_is_validated():
    from graspplan.robot.planning import plan_path

    robot = load_robot("panda")
    q = robot.q_home
    with pytest.raises(InputError, match="step"):
        plan_path(robot, q, q, lambda x: True, step=0.0)
    r = plan_path(robot, q, q + 0.1, lambda x: True, step=None)
    assert r.success and r.straight


def test_blended_corners_are_refused_once_the_budget_is_spent():
    """The corners' certificate runs within plan_motion's budget: past the deadline a blended
    trajectory is not taken as certified (plan_motion then stops at the waypoints), while a
    rest-to-rest one has no corner to certify; before it, the same corners are certified."""
    import time

    from graspplan.robot.certify import certifier_of
    from graspplan.robot.planning import _corners_certified
    from graspplan.robot.trajectory import is_straight, time_parametrize

    robot = load_robot("panda")
    checker = CollisionChecker(robot, Scene.from_dict({"table": 0.0}))
    q0 = np.array(robot.q_home, dtype=float)
    path = np.stack([q0, q0 + [0.3, 0.2, 0, -0.2, 0, 0.2, 0],
                     q0 + [0.6, 0.2, 0.1, -0.3, 0, 0.3, 0]])
    v, a, j = 0.8 * robot.v_max, 0.8 * robot.a_max, 0.8 * robot.j_max
    blended = time_parametrize(path, v, a, j, blend=0.9)
    stopped = time_parametrize(path, v, a, j, blend=0.0)
    assert not all(is_straight(s) for s in blended.segments)
    assert all(is_straight(s) for s in stopped.segments)
    cert = certifier_of(checker)
    past = time.perf_counter() - 1.0
    assert _corners_certified(cert, blended, v, a)  # free space, no deadline: certified
    assert not _corners_certified(cert, blended, v, a, deadline=past)
    assert _corners_certified(cert, stopped, v, a, deadline=past)


def test_a_motion_certifies_only_its_pieces():
    """Motion.pieces: the certificate covers the parts named and nothing else (both passes):
    a path whose middle edge goes through a box is certified on its outer edges alone, and
    refused, naming the box, once the middle edge is among the pieces."""
    robot = load_robot("panda")
    checker = CollisionChecker(robot, _scene())
    rng = np.random.default_rng(4)
    batched, plain = MotionCertifier(checker), MotionCertifier(checker)
    plain._batch = None
    for qa, qb in _free_pairs(robot, checker, rng, 40, 0.6):
        whole = polyline(np.stack([qa, qb]))
        if batched.certify(whole).ok:
            continue
        # qa -> qb hits something: make it the middle edge of a 3-edge path
        path = np.stack([qa - 1e-3, qa, qb, qb + 1e-3])
        m = polyline(path)
        outer = m._replace(pieces=((0.0, 1.0), (2.0, 3.0)))
        every = m._replace(pieces=((0.0, 1.0), (1.0, 2.0), (2.0, 3.0)))
        for cert in (batched, plain):
            assert cert.certify(outer).ok
            r = cert.certify(every)
            assert not r.ok and 1.0 <= r.at <= 2.0 and "hits" in r.reason
        return
    pytest.fail("no colliding segment drawn")  # pragma: no cover
