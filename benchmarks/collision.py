"""Collision checks: graspplan's ``CollisionChecker.is_free`` vs Pinocchio's ``computeCollisions``.

The scene: the Panda (fingers open), a table top at z = 0 and the hammer lying on it at
``0.45 0.05 0.015 0.9659 0 0 0.2588`` (its primitives from ``models/hammer.json``). Seeded random
configurations inside the joint limits are split into free and colliding ones by the reference.

* graspplan: :meth:`graspplan.robot.collision.CollisionChecker.is_free` — forward kinematics,
  geometry placements, an AABB broadphase over the active pairs and coal's narrowphase on the
  overlapping ones, stopping at the first contact (C++ end to end, one Python call).
* Pinocchio: ``pin.computeCollisions(model, data, geom_model, geom_data, q,
  stop_at_first_collision=True)`` on the same ``GeometryModel`` (the same pairs, the same
  security margins), every pair through coal's narrowphase.

Both run on the same configurations, taking turns block by block (so they see the same load);
the figures are medians over the blocks of µs per configuration. Also printed: ``check`` (the
verdict with its reason), ``check(distances=True)`` and ``distances(q, detection=0.10)``.

Run: ``.venv/bin/python benchmarks/collision.py [--configurations 2000] [--repeats 15]``
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

from graspplan.robot import load_robot
from graspplan.robot.collision import CollisionChecker
from graspplan.scene import Scene

HAMMER_POSE = [0.45, 0.05, 0.015, 0.9659, 0.0, 0.0, 0.2588]
REPO = Path(__file__).resolve().parents[1]


def _per_config(fn, qs) -> float:
    """µs per configuration of ``fn`` over ``qs``."""
    t = time.perf_counter()
    for q in qs:
        fn(q)
    return (time.perf_counter() - t) / len(qs) * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--configurations", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    robot = load_robot("panda")
    geometry = json.loads((REPO / "models" / "hammer.json").read_text())["geometry"]
    scene = Scene(table=0.0).with_object(geometry, HAMMER_POSE)
    checker = CollisionChecker(robot, scene)
    model, data = checker.model, checker.model.createData()
    gm, gd = checker.geom_model, pin.GeometryData(checker.geom_model)
    for k in checker.soft_finger_pairs:  # the same finger allowance as the checker's
        gd.collisionRequests[k].security_margin = -checker.max_finger_penetration

    def pinocchio(q):
        return pin.computeCollisions(model, data, gm, gd, q, True)

    qs = robot.random_configuration(np.random.default_rng(args.seed), args.configurations)
    colliding = np.array([pinocchio(q) for q in qs])
    ours = np.array([not checker.is_free(q) for q in qs])
    assert np.array_equal(colliding, ours), "is_free disagrees with pin.computeCollisions"
    groups = {"free": qs[~colliding], "colliding": qs[colliding]}

    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    print(f"Panda + table + hammer on the table: {len(gm.collisionPairs)} active pairs "
          f"({int(np.sum(checker.pair_kinds == 0))} self, {int(np.sum(checker.pair_kinds == 1))} "
          f"table, {int(np.sum(checker.pair_kinds >= 3))} object); {len(qs)} configurations, "
          f"{len(groups['free'])} free, {len(groups['colliding'])} colliding "
          f"(both checkers agree on every one)")
    print(f"{'configurations':<12} {'is_free [µs]':>13} {'pin.computeCollisions [µs]':>27} "
          f"{'ratio pin / ours':>17}")
    for name, group in groups.items():
        t_ours, t_pin = [], []
        for _ in range(args.repeats):
            t_ours.append(_per_config(checker.is_free, group))
            t_pin.append(_per_config(pinocchio, group))
        mo, mp = float(np.median(t_ours)), float(np.median(t_pin))
        print(f"{name:<12} {mo:13.1f} {mp:27.1f} {mp / mo:16.1f}x")
    col = groups["colliding"][:300]
    sub = qs[:300]
    t_reason = np.median([_per_config(lambda q: checker.check(q, penetration=False), col)
                          for _ in range(3)])
    t_check = np.median([_per_config(checker.check, sub) for _ in range(3)])
    t_dist = np.median([_per_config(lambda q: checker.check(q, distances=True), sub)
                        for _ in range(3)])
    t_near = np.median([_per_config(checker.distances, sub) for _ in range(3)])
    print(f"check(penetration=False) on colliding configurations (verdict + reason): "
          f"{t_reason:.1f} µs;  check() (+ finger penetration): {t_check:.1f} µs;  "
          f"check(distances=True) (+ clearance): {t_dist:.1f} µs;  "
          f"distances(detection=0.10): {t_near:.1f} µs per configuration")


if __name__ == "__main__":
    main()
