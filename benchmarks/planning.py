"""Planning around obstacles: OMPL RRTConnect + simplification vs plain RRTConnect, same run.

100 seeded problems on the Panda (default): ``--table`` of them a hammer placed at random on a
table (the goal is the pre-grasp 10 cm above its handle, hand pointing down) with a block put
in the straight joint path (a pillar under the point where the hand crosses it); the others a
shelf in front of the robot, the goal inside its middle compartment. Every problem is
checked: start and goal free, the straight joint segment colliding (the scene's
``CollisionChecker.check_motion``).

The validity checker of the first two settings asks ``--margin`` (1 cm) of clearance on the
convex hulls (:meth:`~graspplan.robot.limits.ConvexPairDistances.is_clear` over the scene's
``CollisionChecker``), so that the controller's collision limit has room; the third is ours
with the scene's contact-only ``CollisionChecker.is_free`` (faster, but its paths graze the
obstacles). Per planner setting: success within ``--time-limit`` (1 s), planning time median
and p95, path length over the straight path's, and — on the executed, time-parametrised trajectory
(:func:`~graspplan.robot.trajectory.time_parametrize`, chained Ruckig at the robot's limits,
checked against the scene) sampled at 500 Hz — collisions (``is_free`` at every tick) and the
minimum clearance (convex-hull distances every tick: a lower bound of the mesh clearance).

Then the time parametrisation: chained Ruckig (ours) against TOPP-RA (``toppra``, velocity and
acceleration limits along a cubic spline through the same waypoints) on the first
``--topp`` solved paths: compute time, duration, the largest sampled |v|/v_max, |a|/a_max and
|jerk|/j_max (finite differences at 500 Hz), and collisions of the TOPP-RA trajectory.

Run: ``.venv/bin/python benchmarks/planning.py [--problems 100] [--table 60]``
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
import pinocchio as pin

from graspplan.robot import load_robot, se3_to_pose
from graspplan.robot.collision import CollisionChecker
from graspplan.robot.ik import solve_ik
from graspplan.robot.limits import ConvexPairDistances
from graspplan.robot.planning import plan_path
from graspplan.robot.trajectory import time_parametrize
from graspplan.scene import Scene

DT = 0.002
FINE = 0.0002  # [s] the finer sampling of the jerk comparison (5 kHz)


def _down(yaw: float) -> np.ndarray:
    """A grasp frame pointing down (+z towards the table), rotated by ``yaw`` about world z."""
    return pin.rpy.rpyToMatrix(0.0, 0.0, yaw) @ np.diag([1.0, -1.0, -1.0])


def _ik(robot, R, p, rng):
    res = solve_ik(robot, se3_to_pose(pin.SE3(R, np.asarray(p))), q0=robot.q_home, rng=rng,
                   max_restarts=50, time_budget=1.0)
    return res.q if res.success else None


def _clear(robot, scene, qs, margin):
    """Every configuration of ``qs`` at least ``margin`` [m] from everything (convex hulls)."""
    fast = ConvexPairDistances(CollisionChecker(robot, scene))
    return all(fast.is_clear(q, margin) for q in qs)


def table_problem(robot, rng, margin):
    """(scene, q_goal, label) or None: a hammer on the table and a block in the way."""
    x, y, yaw = rng.uniform(0.4, 0.65), rng.uniform(-0.4, 0.4), rng.uniform(-np.pi, np.pi)
    hammer = {"name": "hammer", "size": [0.25, 0.03, 0.03],
              "pose": [x, y, 0.015, np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]}
    q_goal = _ik(robot, _down(yaw + np.pi / 2), [x, y, 0.03 + 0.10], rng)
    if q_goal is None:
        return None
    for f in (0.5, 0.4, 0.6, 0.3, 0.7):
        p = robot.fk_se3(robot.q_home + f * (q_goal - robot.q_home)).translation
        h = p[2] + 0.05
        block = {"name": "block", "size": [0.08, 0.08, h], "pose": [p[0], p[1], h / 2, 1, 0, 0, 0]}
        scene = Scene.from_dict({"table": 0.0, "box": [hammer, block]})
        checker = CollisionChecker(robot, scene)
        if (_clear(robot, scene, (robot.q_home, q_goal), margin)
                and not checker.check_motion(robot.q_home, q_goal).ok):
            return scene, q_goal, "table"
    return None


def shelf_problem(robot, rng, margin):
    """(scene, q_goal, label) or None: the goal inside a shelf's middle compartment."""
    cx, w = 0.75, 0.3  # shelf centre x, half width
    boards = [
        {"name": "shelf-bottom", "size": [0.3, 2 * w, 0.02], "pose": [cx, 0, 0.25, 1, 0, 0, 0]},
        {"name": "shelf-middle", "size": [0.3, 2 * w, 0.02], "pose": [cx, 0, 0.55, 1, 0, 0, 0]},
        {"name": "shelf-top", "size": [0.3, 2 * w, 0.02], "pose": [cx, 0, 0.85, 1, 0, 0, 0]},
        {"name": "shelf-left", "size": [0.3, 0.02, 0.85], "pose": [cx, w, 0.425, 1, 0, 0, 0]},
        {"name": "shelf-right", "size": [0.3, 0.02, 0.85], "pose": [cx, -w, 0.425, 1, 0, 0, 0]},
        {"name": "shelf-back", "size": [0.02, 2 * w, 0.85],
         "pose": [cx + 0.15, 0, 0.425, 1, 0, 0, 0]},
    ]
    scene = Scene.from_dict({"table": 0.0, "box": boards})
    checker = CollisionChecker(robot, scene)
    # hand pointing +x into the compartment (grasp z = world x), fingers closing along y
    R = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
    p = [rng.uniform(0.62, 0.70), rng.uniform(-0.15, 0.15), rng.uniform(0.36, 0.44)]
    R = pin.rpy.rpyToMatrix(0.0, 0.0, rng.uniform(-0.3, 0.3)) @ R
    q_goal = _ik(robot, R, p, rng)
    if q_goal is None or not _clear(robot, scene, (robot.q_home, q_goal), margin):
        return None
    if checker.check_motion(robot.q_home, q_goal).ok:
        return None
    return scene, q_goal, "shelf"


def make_problems(robot, n, n_table, seed, margin=0.01):
    """``n`` problems (scene, q_goal, label).

    Start and goal ``margin`` [m] clear of everything, the straight segment between them colliding.
    """
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        pb = (table_problem if len(out) < n_table else shelf_problem)(robot, rng, margin)
        if pb is not None:
            out.append(pb)
    return out


def execute(robot, checker, fast, traj):
    """(collision ticks, min convex-hull clearance [m]) along ``traj`` at 500 Hz."""
    ts = np.arange(0.0, traj.duration + DT / 2, DT)
    hits, clearance = 0, np.inf
    for t in ts:
        q = traj.sample(t).q
        if not checker.is_free(q):
            hits += 1
        pairs = fast.distances(q, detection=0.05)
        if pairs:
            clearance = min(clearance, min(p.distance for p in pairs))
    return hits, clearance


def summary(name, rows, limit):
    ok = [r for r in rows if r["success"] and r["time"] <= limit]
    t = np.array([r["time"] for r in rows]) * 1e3
    ratio = np.array([r["length"] / r["straight"] for r in ok])
    hits = sum(r["hits"] > 0 for r in ok)
    clr = min(r["clearance"] for r in ok) if ok else float("nan")
    print(f"{name:<30} solved {len(ok):3d}/{len(rows)} within {limit:g} s   planning median "
          f"{np.median(t):7.1f} ms  p95 {np.percentile(t, 95):7.1f} ms   length / straight "
          f"median {np.median(ratio):5.2f}  p95 {np.percentile(ratio, 95):5.2f}   executed "
          f"collisions {hits}   min clearance {clr * 1e3:5.1f} mm")
    return np.median(t)


def compare_topp(robot, cases):
    try:
        import toppra as ta
        import toppra.algorithm as algo
        import toppra.constraint as constraint
    except ImportError:
        print("toppra not installed (pip install toppra): TOPP-RA comparison skipped")
        return
    ta.setup_logging("WARNING")
    v, a, j = np.asarray(robot.v_max), np.asarray(robot.a_max), np.asarray(robot.j_max)
    rows = {"chained ruckig (ours)": [], "TOPP-RA (spline)": []}
    for _, is_valid, path in cases:
        t0 = time.perf_counter()
        tr = time_parametrize(path, v, a, j, is_valid=is_valid, q_min=robot.q_min,
                              q_max=robot.q_max)
        t_ours = time.perf_counter() - t0
        ts = np.arange(0.0, tr.duration + DT / 2, DT)
        q = tr.sample_many(ts)[0]
        q_fine = tr.sample_many(np.arange(0.0, tr.duration, FINE))[0]
        rows["chained ruckig (ours)"].append((t_ours, tr.duration, q, q_fine))
        t0 = time.perf_counter()
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
        spline = ta.SplineInterpolator(s / s[-1], path)
        inst = algo.TOPPRA([constraint.JointVelocityConstraint(np.stack([-v, v], axis=1)),
                            constraint.JointAccelerationConstraint(np.stack([-a, a], axis=1))],
                           spline, parametrizer="ParametrizeConstAccel")
        jt = inst.compute_trajectory()
        t_topp = time.perf_counter() - t0
        ts = np.arange(0.0, jt.duration + DT / 2, DT)
        q_fine = jt(np.arange(0.0, jt.duration, FINE))
        rows["TOPP-RA (spline)"].append((t_topp, jt.duration, jt(ts), q_fine))
    for name, rs in rows.items():
        comp = np.array([r[0] for r in rs]) * 1e3
        dur = np.array([r[1] for r in rs])
        worst = np.zeros(4)
        coll = 0
        for (_, _, q, q_fine), (checker, _, _) in zip(rs, cases):
            vel = np.diff(q, axis=0) / DT
            acc = np.diff(vel, axis=0) / DT
            jerk = np.diff(acc, axis=0) / DT
            jf = np.diff(q_fine, n=3, axis=0) / FINE**3
            worst = np.maximum(worst, [np.max(np.abs(vel) / v), np.max(np.abs(acc) / a),
                                       np.max(np.abs(jerk) / j), np.max(np.abs(jf) / j)])
            coll += any(not checker.is_free(x) for x in q)
        print(f"{name:<24} compute median {np.median(comp):6.2f} ms   duration median "
              f"{np.median(dur):5.2f} s   max |v|/v_max {worst[0]:5.2f}  |a|/a_max "
              f"{worst[1]:5.2f}  |jerk|/j_max {worst[2]:6.2f} (at {1 / FINE:g} Hz "
              f"{worst[3]:6.2f})   trajectories colliding {coll}/{len(rs)}")
    d_ours = np.median([r[1] for r in rows["chained ruckig (ours)"]])
    d_topp = np.median([r[1] for r in rows["TOPP-RA (spline)"]])
    print(f"duration ratio ours / TOPP-RA (medians): {d_ours / d_topp:.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problems", type=int, default=100)
    ap.add_argument("--table", type=int, default=60, help="table problems (the rest: shelf)")
    ap.add_argument("--time-limit", type=float, default=1.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--topp", type=int, default=30, help="paths for the TOPP-RA comparison")
    ap.add_argument("--margin", type=float, default=0.01,
                    help="[m] clearance the planner's validity check asks (convex hulls)")
    args = ap.parse_args()
    robot = load_robot("panda")
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs "
          "(wall-clock timings; a busy machine inflates every column)")
    t0 = time.perf_counter()
    problems = make_problems(robot, args.problems, min(args.table, args.problems), args.seed,
                             args.margin)
    print(f"{len(problems)} problems ({sum(p[2] == 'table' for p in problems)} table + block, "
          f"{sum(p[2] == 'shelf' for p in problems)} shelf) built in "
          f"{time.perf_counter() - t0:.1f} s; start and goal {args.margin * 1e3:g} mm clear, "
          "every straight segment colliding")
    # name: (simplify, clearance margin of the validity check)
    settings = {"RRTConnect + simplify (ours)": (True, args.margin),
                "RRTConnect, no simplification": (False, args.margin),
                "ours, contact-only check": (True, 0.0)}
    rows = {k: [] for k in settings}
    topp_cases = []
    for i, (scene, q_goal, _) in enumerate(problems):
        checker = CollisionChecker(robot, scene)
        fast = ConvexPairDistances(checker)
        straight = float(np.linalg.norm(q_goal - robot.q_home))

        def clear(q, fast=fast):
            return fast.is_clear(q, args.margin)
        for name, (simplify, margin) in settings.items():
            is_valid = clear if margin > 0 else checker.is_free
            res = plan_path(robot, robot.q_home, q_goal, is_valid, simplify=simplify,
                            time_limit=args.time_limit, seed=i + 1)
            row = {"success": res.success, "time": res.planning_time, "straight": straight,
                   "length": res.length, "hits": 0, "clearance": np.inf}
            if res.success:
                tr = time_parametrize(res.path, robot.v_max, robot.a_max, robot.j_max,
                                      is_valid=is_valid, q_min=robot.q_min, q_max=robot.q_max)
                row["hits"], row["clearance"] = execute(robot, checker, fast, tr)
                if margin > 0 and simplify and len(topp_cases) < args.topp:
                    topp_cases.append((checker, is_valid, res.path))
            rows[name].append(row)
    print("\nplanning (same problems, same seeds; executed = the time-parametrised trajectory "
          "at 500 Hz)")
    med = {name: summary(name, r, args.time_limit) for name, r in rows.items()}
    a, b, c = med.values()
    print(f"planning time ratio ours / plain (medians): {a / b:.2f}; contact-only / ours "
          f"{c / a:.2f}  "
          "(targets: >= 98 % solved within 1 s, median <= 100 ms, 0 executed collisions)")
    print(f"\ntime parametrisation on {len(topp_cases)} of our paths (the robot's full limits)")
    compare_topp(robot, topp_cases)


if __name__ == "__main__":
    main()
