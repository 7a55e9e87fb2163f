"""Time to the best of 32 candidates for one girdle cluster on the Panda (median of runs).

The model is a hammer-like menu (a handle girdle about the object's x axis); the object lies on
a table in front of the Panda at several placements and yaws. Each query samples 32 handle
grasps, sweeps each about the free axis (16 angles, warm-started IK of pre-grasp and grasp),
refines the best angle and ranks the reachable candidates.

Run: ``.venv/bin/python benchmarks/selector.py`` (not ``select.py``: a script of that name
would shadow the standard library's ``select`` module for everything it imports).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from graspplan.learn import from_mixture

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--queries", type=int, default=12)
    ap.add_argument("--model", default=None, help="model file (default: the hammer-like test "
                                                  "menu); its first girdle cluster is used")
    args = ap.parse_args()

    from graspplan import quaternion as Q
    from graspplan.menu import GraspMenu
    from graspplan.robot import load_robot
    from graspplan.selector import GraspSelector

    if args.model:
        menu = GraspMenu.load(args.model)
    else:
        from conftest import hammer_like_mixture

        menu = GraspMenu(from_mixture(hammer_like_mixture(), object="hammer",
                                                      names=["handle", "head-a", "head-b"]))
    girdle = [r["name"] for r in menu.clusters() if r["type"] == "girdle"][0]
    robot = load_robot("panda")
    sel = GraspSelector(menu, robot)
    rng = np.random.default_rng(0)
    times, found, reach = [], 0, []
    for i in range(args.queries):
        x, y = rng.uniform(0.35, 0.65), rng.uniform(-0.3, 0.3)
        yaw = rng.uniform(-np.pi, np.pi)
        pose = np.concatenate([[x, y, 0.05], Q.from_axis_angle([0, 0, 1.0], yaw)])
        t = time.perf_counter()
        res = sel.select(pose, clusters=girdle, n_candidates=32, rng=np.random.default_rng(i))
        times.append(time.perf_counter() - t)
        found += res.best is not None
        reach.append(res.reachable[girdle])
    print(f"GraspSelector.select, Panda, girdle cluster {girdle!r}, 32 candidates, "
          f"{args.queries} placements on a table (x 0.35-0.65 m, y +-0.3 m, any yaw)")
    print(f"  time to the ranked result: median {statistics.median(times) * 1e3:.0f} ms, "
          f"min {min(times) * 1e3:.0f} ms, max {max(times) * 1e3:.0f} ms")
    print(f"  queries with a reachable grasp: {found}/{args.queries}; reachable candidates "
          f"per query: median {statistics.median(reach):.0f} of 32")


if __name__ == "__main__":
    main()
