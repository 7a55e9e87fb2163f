"""Grasp-reachability queries per second (1 vs 2 workers) and fast-path vs plain-IK success.

A *query* is one sampled grasp at one object placement checked for reachability (pre-grasp and
grasp IK inside the joint limits, a girdle's free angle resolved over a 16-angle sweep). The
object is the shipped hammer (``models/hammer.json``) on a table in front of the Panda: the
default ``graspplan reachability`` problem, an 8 × 8 grid over x 0.2–0.8 m, y −0.5–0.5 m
× 4 yaws × 3 clusters × 16 grasps = 12288 queries.

1. Throughput of the fast path through the process executor with 1 and 2 workers: each run
   on a started, warmed-up pool (start-up is printed separately), median of ``--repeat`` runs.
2. Success on the same queries (a sub-problem, ``--compare-samples`` grasps per placement):
   the fast path vs the plain selector-style check (``solve_ik`` with 6 random restarts per
   pre-grasp pose, every angle of the sweep in turn), and the plain check against itself with
   another random-restart stream — how much of any difference is the plain check's own luck.

3. The fast path side by side with an earlier run: process time (not wall clock, so that
   other processes on the machine count less) of the serial executor on a sub-grid
   (``--core-rows`` rows of 8 placements × 3 clusters × 16 grasps), IK only and with the table,
   median of ``--repeat`` runs. ``--save FILE`` writes these medians (JSON); ``--baseline FILE``
   prints them next to a saved run with the ratio (now / before). ``--core-only`` runs only
   this part.

Run: ``.venv/bin/python benchmarks/reachability.py`` (about a minute on 2 free cores).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _menu():
    """The shipped hammer model (the checkout's ``models/``, else the installed copy)."""
    from graspplan.menu import GraspMenu

    path = ROOT / "models" / "hammer.json"
    if not path.is_file():
        import graspplan

        path = Path(graspplan.__file__).resolve().parent / "data" / "models" / "hammer.json"
    return GraspMenu.load(path), "models/hammer.json"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3, help="timed runs per worker count")
    ap.add_argument("--samples", type=int, default=16)
    ap.add_argument("--compare-samples", type=int, default=4)
    ap.add_argument("--skip-compare", action="store_true")
    ap.add_argument("--core-rows", type=int, default=4, help="rows of the process-time part")
    ap.add_argument("--save", help="write the process-time medians to this JSON file")
    ap.add_argument("--baseline", help="a --save file to print the process times against")
    ap.add_argument("--core-only", action="store_true", help="only the process-time part")
    args = ap.parse_args()
    if args.core_only:
        core_timing(args)
        return

    from graspplan.parallel import make_executor
    from graspplan.reachability import PlacementGrid, compute_reachability
    from graspplan.robot import load_robot

    menu, what = _menu()
    robot = load_robot("panda")
    grid = PlacementGrid()
    n_q = grid.n_placements * len(menu.cluster_names()) * args.samples
    print(f"graspplan reachability benchmark: {what} on the Panda, {grid.nx} x {grid.ny} grid x "
          f"{grid.yaws} yaws x {len(menu.cluster_names())} clusters x {args.samples} grasps = "
          f"{n_q} queries per run")

    # ---------------------------------------------------------------- 1. throughput
    def throughput(label, placements, **kw):
        rates, ref = {}, None
        for workers in (1, 2):
            t = time.perf_counter()
            with make_executor("process", workers) as ex:
                # start every worker and build its robot / IK tables (not part of the rate)
                compute_reachability(menu, robot, placements=PlacementGrid(
                    region=(0.4, 0.6, -0.1, 0.1, placements.region[4]), nx=2, ny=2 * workers,
                    yaws=1), samples=2, executor=ex, **kw)
                startup = time.perf_counter() - t
                times = []
                for _ in range(args.repeat):
                    r = compute_reachability(menu, robot, placements=placements,
                                             samples=args.samples, executor=ex, **kw)
                    times.append(r.elapsed)
                    if ref is None:
                        ref = r
                    assert np.array_equal(r.reachable, ref.reachable), "results depend on workers"
            med = statistics.median(times)
            rates[workers] = n_q / med
            print(f"  {label}, {workers} process worker{'s' if workers > 1 else ' '}: "
                  f"median {med:.2f} s -> {rates[workers]:6.0f} queries/s "
                  f"(runs {', '.join(f'{x:.2f}' for x in times)} s; pool start-up "
                  f"{startup:.1f} s)")
        print(f"  2 vs 1 workers: x{rates[2] / rates[1]:.2f}; results identical: yes "
              f"(target >= 1000 queries/s on 2 workers)")
        st = ref.stats
        print(f"  per run: {st['prefiltered']} of {st['candidates']} candidate poses removed by "
              f"the workspace prefilter, {st['ik_attempts']} IK attempts, {st['ik_iterations']} "
              f"batched IK iterations ({st['ik_iterations'] / n_q:.1f} per query)")
        if "collision_checks" in st:
            print(f"  collisions: {st['collision_checks']} configurations checked, "
                  f"{st['collision_rejected']} rejected; {st['ik_iterations_approach']} IK "
                  f"iterations on the approach waypoints")
        for row in ref.cluster_summary():
            print(f"    {row['name']:10s} {row['type']:7s} reachable {row['mean']:.3f}")
        return ref

    print("IK only (no scene):")
    throughput("fast path", grid)
    on_table = PlacementGrid(region=(*grid.region[:4], 0.015), nx=grid.nx, ny=grid.ny,
                             yaws=grid.yaws)
    print("with collisions: the hammer lying on a table (object frame at z 0.015 m, table top "
          "at 0), the object in the scene, pre-grasp + grasp + 19 approach waypoints checked:")
    throughput("fast path + collisions", on_table, table=0.0)
    from graspplan.robot.collision import CollisionChecker
    from graspplan.scene import Scene

    chk = CollisionChecker(robot, Scene(table=0.0).with_object(
        menu.model().extra.get("geometry"), [0.5, 0.0, 0.015, 1, 0, 0, 0]))
    qs = robot.random_configuration(np.random.default_rng(0), 2000)
    t = time.perf_counter()
    for q in qs:
        chk.is_free(q)
    print(f"  CollisionChecker.is_free: {(time.perf_counter() - t) / len(qs) * 1e6:.1f} us per "
          "configuration (random configurations)")

    core_timing(args)
    if args.skip_compare:
        return
    # ---------------------------------------------------------------- 2. success, same queries
    S = args.compare_samples
    sub = PlacementGrid(nx=grid.nx, ny=4, yaws=2)
    nq = sub.n_placements * len(menu.cluster_names()) * S
    print(f"\nsuccess on the same {nq} queries ({sub.nx} x {sub.ny} grid x {sub.yaws} yaws x "
          f"{S} grasps per cluster, seed 0):")
    fast = compute_reachability(menu, robot, placements=sub, samples=S, executor="process",
                                workers=2)
    plain = compute_reachability(menu, robot, placements=sub, samples=S, executor="process",
                                 workers=2, method="plain")
    plain2 = compute_reachability(menu, robot, placements=sub, samples=S, executor="process",
                                  workers=2, method="plain", plain_stream=2)
    F, P, P2 = fast.reachable, plain.reachable, plain2.reachable
    print(f"  fast path          : {F.mean():.4f} reachable ({nq / fast.elapsed:6.0f} queries/s "
          f"incl. pool start-up)")
    print(f"  plain IK check     : {P.mean():.4f} reachable ({nq / plain.elapsed:6.0f} queries/s "
          f"on 2 workers)")
    print(f"  plain, other stream: {P2.mean():.4f} reachable")
    print(f"  found by plain, not by fast: {int((P & ~F).sum())}; by fast, not by plain: "
          f"{int((F & ~P).sum())}")
    print(f"  plain vs plain (other restart stream): {int((P & ~P2).sum())} / "
          f"{int((P2 & ~P).sum())} queries differ each way")
    print(f"  found by either plain run, not by fast: {int(((P | P2) & ~F).sum())}")
    for c, name in enumerate(fast.clusters):
        print(f"    {name:10s} fast {F[c].mean():.3f}  plain {P[c].mean():.3f}  "
              f"plain(2) {P2[c].mean():.3f}")


def core_timing(args) -> None:
    """Process time of the fast path (serial executor), IK only and with the table, side by
    side with ``--baseline``; ``--save`` writes it.
    """
    from graspplan.reachability import PlacementGrid, compute_reachability
    from graspplan.robot import load_robot

    menu, _ = _menu()
    robot = load_robot("panda")
    grid = PlacementGrid(nx=8, ny=args.core_rows, yaws=1)
    n_q = grid.n_placements * len(menu.cluster_names()) * args.samples
    before = {}
    if args.baseline:
        with open(args.baseline) as f:
            before = json.load(f)
    now = {}
    print(f"\nfast path, serial, process time ({n_q} queries a run, median of {args.repeat}):")
    for key, kw in (("ik_only", {}), ("with_table", {"table": 0.0})):
        placements = grid if not kw else PlacementGrid(
            region=(*grid.region[:4], 0.015), nx=grid.nx, ny=grid.ny, yaws=grid.yaws)
        compute_reachability(menu, robot, placements=PlacementGrid(nx=2, ny=1, yaws=1),
                             samples=2, executor="serial", **kw)  # tables built once
        times, rate = [], None
        for _ in range(args.repeat):
            t0 = time.process_time()
            r = compute_reachability(menu, robot, placements=placements, samples=args.samples,
                                     executor="serial", **kw)
            times.append(time.process_time() - t0)
            rate = float(r.reachable.mean())
        now[key] = {"seconds": statistics.median(times), "reachable": rate,
                    "ik_iterations": int(r.stats["ik_iterations"])}
        line = (f"  {key:10s} now {now[key]['seconds']:6.2f} s ({n_q / now[key]['seconds']:5.0f} "
                f"queries/s, reachable {rate:.4f}, {now[key]['ik_iterations']} IK iterations)")
        b = before.get(key)
        if b:
            line += (f"   before {b['seconds']:6.2f} s (reachable {b['reachable']:.4f}, "
                     f"{b['ik_iterations']} IK iterations)   ratio now/before "
                     f"{now[key]['seconds'] / b['seconds']:.2f}")
        print(line)
    if args.save:
        with open(args.save, "w") as f:
            json.dump(now, f, indent=1)


if __name__ == "__main__":
    main()
