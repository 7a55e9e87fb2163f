"""Time to the best of 32 collision-checked candidates for the hammer's handle (a girdle).

The shipped hammer model (``models/hammer.json``) lies on a table (top at z = 0, the Panda's
base plane) at several placements and yaws in front of the Panda. Each query samples 32 handle
grasps, turns each about the girdle's free axis (16 angles), solves pre-grasp, approach and
grasp IK for all of them, and keeps each sample's best-scoring collision-free angle (the scene:
self-collisions, the table, the hammer itself); then ranks them. The target (issue 10) is a
median of at most 50 ms. The time is split between IK and collision checks, and the scene's
check is timed per configuration beside Pinocchio's ``computeCollisions`` on the same pairs.

Run: ``.venv/bin/python benchmarks/selector.py`` (not ``select.py``: a script of that name
would shadow the standard library's ``select`` module for everything it imports).
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np


def _median_us(fn, qs, repeat: int = 3) -> float:
    """The median over ``repeat`` passes of the mean time of ``fn(q)`` over ``qs`` [µs]."""
    runs = []
    for _ in range(repeat):
        t = time.perf_counter()
        for q in qs:
            fn(q)
        runs.append((time.perf_counter() - t) / len(qs) * 1e6)
    return statistics.median(runs)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--queries", type=int, default=12)
    args = ap.parse_args()

    import pinocchio as pin

    from graspplan import quaternion as Q
    from graspplan.demo import default_model_path
    from graspplan.menu import GraspMenu
    from graspplan.robot import load_robot
    from graspplan.selector import GraspSelector

    menu = GraspMenu.load(default_model_path())
    robot = load_robot("panda")
    sel = GraspSelector(menu, robot, table=0.0)
    rng = np.random.default_rng(0)
    poses = []
    for _ in range(args.queries):
        x, y = rng.uniform(0.35, 0.6), rng.uniform(-0.3, 0.3)
        yaw = rng.uniform(-np.pi, np.pi)
        poses.append(np.concatenate([[x, y, 0.015], Q.from_axis_angle([0, 0, 1.0], yaw)]))
    sel.select(poses[0], clusters="handle", n_candidates=32, rng=np.random.default_rng(99),
               clearance=0)  # warm-up: the collision model is built and cached
    times, ik, col, found, feasible = [], [], [], 0, []
    checked = []
    for i, pose in enumerate(poses):
        t = time.perf_counter()
        res = sel.select(pose, clusters="handle", n_candidates=32,
                         rng=np.random.default_rng(i), clearance=0)
        times.append(time.perf_counter() - t)
        ik.append(res.timing["ik"])
        col.append(res.timing["collision"])
        found += res.best is not None
        feasible.append(res.reachable["handle"])
        for c in res.candidates[:4]:
            checked.append(np.vstack([c.q_goal, c.q_pregrasp, c.q_approach]))
    print(f"GraspSelector.select, Panda, hammer 'handle' (girdle), 32 candidates x 16 angles, "
          f"{args.queries} placements lying on a table (x 0.35-0.6 m, y +-0.3 m, any yaw), "
          f"collisions checked")
    med = statistics.median(times)
    print(f"  time to the ranked result: median {med * 1e3:.1f} ms (target <= 50 ms), "
          f"min {min(times) * 1e3:.1f} ms, max {max(times) * 1e3:.1f} ms")
    print(f"  split (medians): IK {statistics.median(ik) * 1e3:.1f} ms, collision checks "
          f"{statistics.median(col) * 1e3:.1f} ms, the rest "
          f"{(med - statistics.median(ik) - statistics.median(col)) * 1e3:.1f} ms")
    print(f"  placements with a feasible grasp: {found}/{args.queries}; feasible candidates per "
          f"placement: median {statistics.median(feasible):.0f} of 32")

    # the scene's check per configuration, beside Pinocchio's computeCollisions (same pairs)
    checker = sel.checker_at(poses[0])
    qs_free = np.vstack(checked)
    qs_rand = robot.random_configuration(np.random.default_rng(5), 300)
    gm = checker.geom_model
    gd = pin.GeometryData(gm)
    model, data = checker.model, checker.model.createData()

    def pin_check(q):
        pin.computeCollisions(model, data, gm, gd, q, True)

    for label, qs in (("collision-free grasp configurations", qs_free),
                      ("random configurations", qs_rand)):
        ours = _median_us(checker.is_free, qs)
        ref = _median_us(pin_check, qs)
        print(f"  scene check on {len(qs)} {label}: {ours:.1f} us per configuration; "
              f"pinocchio.computeCollisions (stop at first, {len(gm.collisionPairs)} pairs) "
              f"{ref:.1f} us; ratio {ours / ref:.2f}")


if __name__ == "__main__":
    main()
