"""Planning in clutter: ``plan_motion`` (ours) vs plain OMPL RRTConnect over the exact checker.

Five seeded scene families (``benchmarks/_clutter_scenes.py``: ``shelf`` with 2-4 tiers,
``cage``, ``box`` (an open bin), ``table`` (a pick among 5-10 primitives), ``under`` (a pick from
under a raised table top)), ``--problems`` (100) problems per family and robot (the Panda and the
UR5 by default). A problem is a scene, a start (the home configuration when it is free, else a
random configuration at least 2 cm from everything) and a goal from graspplan's IK
(``solve_ik``) of a grasp pose inside the clutter; only goals that the benchmark's own check
finds collision-free, and whose straight joint segment from the start collides (a planning
problem), are kept; the rejected candidates are counted (IK failures, colliding IK solutions,
free straight segments). Problems are generated once per (robot, family, seed) and cached in
``benchmarks/results/clutter_problems_<robot>_<family>_<seed>.npz`` (written atomically), so
reruns are comparable.

The truth (``benchmarks/_clutter_check.py``, never ``graspplan.robot.collision`` /
``graspplan.robot.limits``): coal on the URDF's original collision meshes (Pinocchio's
``GeometryType.COLLISION`` models), the SRDF's disabled pairs and adjacent links left out, the
scene as coal primitives. Every returned path is verified densely: no link point moves more
than 1 mm between two checks (the bound ``sum_j |dq_j| r_j`` with ``r_j`` the reach of joint
``j``), except over stretches proven free by a security-margin test; for ours, the returned
path and the time-parametrised trajectory (``trajectory.sample`` every 1 ms, the polyline
through the samples checked the same way). A path touching anywhere (distance <= 0) is
colliding.

- **ours**: ``graspplan.robot.planning.plan_motion(robot, CollisionChecker(robot, scene), q_start,
  q_goal, time_limit=..., seed=...)``, the whole call timed;
- **peer**: plain OMPL RRTConnect (``ompl`` 2.x) with the exact check as its state validity
  checker, 0.02 rad motion resolution, the same time limit for solve + OMPL's own simplifier
  (``PathSimplifier.simplify`` in what is left of it), the whole call timed.

Printed per robot and family, side by side: solved within the limit (count, %), median and p95
planning time of the solved problems, colliding paths, the ratio of medians (ours / peer), and
the targets (>= 99 % solved within 1 s, median <= 20 ms, 0 colliding paths): MET / MISSED.

Run: ``.venv/bin/python benchmarks/clutter.py [--robots panda ur5] [--families shelf cage ...]
[--problems 100] [--seed 0] [--time-limit 1.0] [--json OUT]``; ``--indices 0 7`` replays single
problems of each family, ``--from-json OUT`` reprints the tables of a saved run.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
import zlib
from pathlib import Path

import numpy as np
import pinocchio as pin

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _clutter_check import RobotTruth, Truth  # noqa: E402
from _clutter_scenes import FAMILIES, GENERATORS  # noqa: E402

from graspplan.robot import load_robot, se3_to_pose  # noqa: E402
from graspplan.robot.collision import CollisionChecker  # noqa: E402
from graspplan.robot.ik import solve_ik  # noqa: E402
from graspplan.robot.planning import plan_motion  # noqa: E402
from graspplan.scene import Scene  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
#: bump when the generator changes: old caches are then ignored
GENERATOR_VERSION = 2
TRAJ_DT = 1e-3  # [s] the trajectory's sampling for the dense check
RESOLUTION = 0.02  # [rad] the peer's motion-check resolution
TARGET_SOLVED, TARGET_MEDIAN = 0.99, 0.020


# ---------------------------------------------------------------------------------- problems
def _start(robot, truth: Truth, rng, tries: int = 400):
    """Home when it is free (half the time), else a random configuration 2 cm clear of
    everything (the truth's 2 cm security-margin test) with the grasp frame above 10 cm.
    """
    if rng.random() < 0.5 and not truth.touches(robot.q_home):
        return np.array(robot.q_home), "home"
    margin = list(truth.margin_data)[1]
    for _ in range(tries):
        q = robot.random_configuration(rng)
        if robot.fk_se3(q).translation[2] < 0.10:
            continue
        if not pin.computeCollisions(truth.rt.full, truth.data, truth.geom, margin,
                                     truth._full(q), True):
            return q, "random"
    if not truth.touches(robot.q_home):
        return np.array(robot.q_home), "home"
    return None, None


def generate(robot, rt: RobotTruth, family: str, n: int, seed: int, log=print):
    """``n`` problems of ``family`` and the candidate statistics (see the module docstring)."""
    rng = np.random.default_rng([seed, FAMILIES.index(family), zlib.crc32(robot.name.encode())])
    gen = GENERATORS[family]
    docs, starts, goals, grasps, kinds = [], [], [], [], []
    stats = {"scenes": 0, "no_start": 0, "candidates": 0, "ik_failed": 0, "colliding": 0,
             "straight_free": 0}
    t0 = time.perf_counter()
    while len(goals) < n:
        doc, draw = gen(rng)
        stats["scenes"] += 1
        truth = Truth(rt, doc)
        q0, kind = _start(robot, truth, rng)
        if q0 is None:
            stats["no_start"] += 1
            continue
        for _ in range(4):  # grasp poses tried in this scene
            M = draw(rng)
            stats["candidates"] += 1
            pose = se3_to_pose(pin.SE3(M[:3, :3], M[:3, 3]))
            ik = solve_ik(robot, pose, q0=robot.q_home, rng=rng, max_restarts=15,
                          time_budget=5.0)
            if not ik.success:
                stats["ik_failed"] += 1
                continue
            q = np.asarray(ik.q, float)
            if truth.touches(q):
                stats["colliding"] += 1
                continue
            if truth.first_hit(np.stack([q0, q])) is None:  # no planning needed: too easy
                stats["straight_free"] += 1
                continue
            docs.append(json.dumps(doc))
            starts.append(q0)
            goals.append(q)
            grasps.append(M)
            kinds.append(kind)
            break
    stats["seconds"] = time.perf_counter() - t0
    log(f"  {robot.name} {family}: {n} problems from {stats['candidates']} grasp candidates "
        f"in {stats['scenes']} scenes ({stats['ik_failed']} IK failures, {stats['colliding']} "
        f"colliding IK solutions, {stats['straight_free']} with a free straight segment rejected; "
        f"{stats['no_start']} scenes without a free start) in "
        f"{stats['seconds']:.0f} s")
    return {"doc": np.array(docs), "q_start": np.array(starts), "q_goal": np.array(goals),
            "grasp": np.array(grasps), "start_kind": np.array(kinds),
            "stats": np.array(json.dumps(stats))}


def problems(robot, rt, family, n, seed, log=print):
    """The cached problems (the first ``n``) or freshly generated ones (then cached)."""
    path = RESULTS / f"clutter_problems_{robot.name}_{family}_{seed}.npz"
    if path.exists():
        with np.load(path, allow_pickle=False) as z:
            if int(z["version"]) == GENERATOR_VERSION and len(z["q_goal"]) >= n:
                out = {k: z[k] for k in z.files}
                st = json.loads(str(out["stats"]))
                log(f"  {robot.name} {family}: {len(out['q_goal'])} cached problems "
                    f"({path.name}; {st['ik_failed']} IK failures, {st['colliding']} colliding "
                    f"IK solutions rejected of {st['candidates']} candidates)")
                return {k: (v[:n] if v.ndim and k != "stats" else v) for k, v in out.items()}
    out = generate(robot, rt, family, n, seed, log)
    out["version"] = np.array(GENERATOR_VERSION)
    RESULTS.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=RESULTS, suffix=".npz")
    os.close(fd)
    np.savez_compressed(tmp, **out)
    os.chmod(tmp, 0o644)
    os.replace(tmp, path)
    return out


# ----------------------------------------------------------------------------------- planners
def plan_ours(robot, scene, q0, q1, time_limit, seed):
    checker = CollisionChecker(robot, scene)
    t0 = time.perf_counter()
    mp = plan_motion(robot, checker, q0, q1, time_limit=time_limit, seed=seed)
    wall = time.perf_counter() - t0
    res = mp.result
    rec = {"success": bool(res.success), "time": wall, "reason": str(res.reason),
           "straight": bool(getattr(res, "straight", False)),
           "margin": float(getattr(mp, "margin", math.nan))}
    rec.update(_extras(mp, ("result", "trajectory", "margin")))
    rec.update(_extras(res, ("success", "path", "reason", "planner", "planning_time", "length",
                             "straight", "raw_length")))
    path = np.asarray(res.path, float) if res.success else None
    traj = mp.trajectory if res.success else None
    return rec, path, traj


def _extras(obj, known) -> dict:
    """Fields of a result beyond ``known`` (a newer graspplan's per-part timings, ...)."""
    names = getattr(obj, "_fields", None)
    if names is None and hasattr(obj, "__dataclass_fields__"):
        names = list(obj.__dataclass_fields__)
    out = {}
    for k in names or ():
        if k in known:
            continue
        v = getattr(obj, k, None)
        if isinstance(v, (bool, int, float, str)):
            out[f"x.{k}"] = v
        elif isinstance(v, dict):
            for kk, vv in v.items():
                if isinstance(vv, (bool, int, float, str)):
                    out[f"x.{k}.{kk}"] = vv
        elif hasattr(v, "_fields") or hasattr(v, "__dataclass_fields__"):
            for kk, vv in _extras(v, ()).items():
                out[f"x.{k}.{kk[2:]}"] = vv
    return out


def plan_peer(robot, truth: Truth, q0, q1, time_limit, seed):
    """Plain OMPL RRTConnect over the exact check, its own simplifier in the time left."""
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    t0 = time.perf_counter()
    n = robot.nq
    ou.setLogLevel(ou.LogLevel.LOG_NONE)
    ou.RNG.setSeed(max(1, int(seed)))
    space = ob.RealVectorStateSpace(n)
    bounds = ob.RealVectorBounds(n)
    for i in range(n):
        bounds.setLow(i, float(robot.q_min[i]))
        bounds.setHigh(i, float(robot.q_max[i]))
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)
    buf = np.empty(n)

    def valid(state) -> bool:
        for i in range(n):
            buf[i] = state[i]
        return truth.free(buf)

    ss.setStateValidityChecker(valid)
    si = ss.getSpaceInformation()
    si.setStateValidityCheckingResolution(RESOLUTION / space.getMaximumExtent())
    ss.setPlanner(og.RRTConnect(si))
    start, goal = space.allocState(), space.allocState()
    for i in range(n):
        start[i], goal[i] = float(q0[i]), float(q1[i])
    ss.setStartAndGoalStates(start, goal)
    ss.solve(float(time_limit))
    ok = bool(ss.haveExactSolutionPath())
    path = None
    if ok:
        sol = ss.getSolutionPath()
        left = time_limit - (time.perf_counter() - t0)
        if left > 0:
            og.PathSimplifier(si).simplify(sol, float(left), False)
        path = np.array([[sol.getState(j)[i] for i in range(n)]
                         for j in range(sol.getStateCount())])
    wall = time.perf_counter() - t0
    return {"success": ok, "time": wall, "reason": "planned" if ok else "no path"}, path


# ------------------------------------------------------------------------------ verification
def verify(truth: Truth, path, traj) -> dict:
    """The benchmark's own dense check of a returned path (and trajectory)."""
    t0 = time.perf_counter()
    out = {"colliding": False}
    checks0 = truth.checks
    hit = truth.first_hit(path)
    if hit is not None:
        out.update(colliding=True, where="path", segment=hit.segment, s=round(hit.s, 4),
                   contacts=hit.pairs, q=hit.q.tolist())
    if traj is not None:
        ts = np.arange(0.0, float(traj.duration) + TRAJ_DT, TRAJ_DT)
        ts[-1] = min(ts[-1], float(traj.duration))
        qs = np.array([traj.sample(float(t)).q for t in ts])
        th = truth.first_hit(qs)
        if th is not None and not out["colliding"]:
            out.update(colliding=True, where="trajectory", t=round(float(ts[th.segment]), 4),
                       contacts=th.pairs, q=th.q.tolist())
        elif th is not None:
            out["where"] = "path+trajectory"
        out["duration"] = float(traj.duration)
    out["verify_checks"] = truth.checks - checks0
    out["verify_s"] = time.perf_counter() - t0
    return out


# ------------------------------------------------------------------------------------ report
def _stats(rows, limit):
    solved = [r for r in rows if r["success"] and r["time"] <= limit]
    t = np.array([r["time"] for r in solved])
    coll = sum(bool(r.get("colliding")) for r in rows if r["success"])
    return {"n": len(rows), "solved": len(solved),
            "median": float(np.median(t)) if len(t) else math.nan,
            "p95": float(np.percentile(t, 95)) if len(t) else math.nan,
            "colliding": coll, "returned": sum(r["success"] for r in rows)}


def _ms(x):
    return "     -" if not math.isfinite(x) else (f"{x * 1e3:6.1f}" if x < 10 else f"{x:5.1f}s")


def report_problems(gen_stats, records):
    """Per robot and family: the grasp candidates tried and rejected, the starts, and how many
    problems ours solved with the straight segment (no planning needed).
    """
    print("\nproblems: grasp candidates tried / rejected (IK failed, IK solution colliding by "
          "the benchmark's check, straight start-goal segment free: no planning needed) for the "
          "problems kept; starts at home / random; straight = ours returned the straight "
          "segment")
    for key, st in gen_stats.items():
        rb, fam = key.split("/")
        rows = [r for r in records if r["robot"] == rb and r["family"] == fam]
        ours = [r for r in rows if r["planner"] == "ours"]
        home = sum(r["start"] == "home" for r in ours) or sum(r["start"] == "home" for r in rows)
        n = len({r["index"] for r in rows})
        straight = sum(bool(r.get("straight")) for r in ours)
        print(f"  {rb:<6} {fam:<6} {n:4d} problems ({st['scenes']} scenes): "
              f"{st['candidates']:5d} candidates, "
              f"{st['ik_failed'] + st['colliding'] + st['straight_free']:5d} rejected "
              f"({st['ik_failed']} IK failed, {st['colliding']} colliding, "
              f"{st['straight_free']} straight free); starts "
              f"{home} home / {n - home} random; straight {straight}")


def report(records, robots, families, limit):
    print(f"\nsolved = success within {limit:g} s wall time (the whole call); times of the "
          "solved problems [ms]; colliding = returned paths the benchmark's dense coal check "
          "finds touching (ours: path or its trajectory)")
    hdr = (f"{'robot':<6} {'family':<6} | {'ours solved':>12} {'med':>6} {'p95':>6} {'coll':>4} | "
           f"{'RRTConnect solved':>17} {'med':>6} {'p95':>6} {'coll':>4} | {'ratio':>6} | targets")
    summary = {}
    for rb in robots:
        print("\n" + hdr)
        print("-" * len(hdr))
        for fam in families:
            rows = [r for r in records if r["robot"] == rb and r["family"] == fam]
            if not rows:
                continue
            o = _stats([r for r in rows if r["planner"] == "ours"], limit)
            p = _stats([r for r in rows if r["planner"] == "peer"], limit)
            ratio = o["median"] / p["median"] if p["median"] > 0 else math.nan
            ok_solved = o["solved"] >= TARGET_SOLVED * o["n"]
            ok_med = o["median"] <= TARGET_MEDIAN
            ok_coll = o["colliding"] == 0
            met = ok_solved and ok_med and ok_coll
            why = [w for w, good in (("solved", ok_solved), ("median", ok_med),
                                     ("colliding", ok_coll)) if not good]
            summary[f"{rb}/{fam}"] = {"ours": o, "peer": p, "ratio": ratio, "met": met}
            print(f"{rb:<6} {fam:<6} | {o['solved']:4d}/{o['n']:<3d}"
                  f"{100 * o['solved'] / max(1, o['n']):4.0f}% {_ms(o['median'])} {_ms(o['p95'])} "
                  f"{o['colliding']:4d} | "
                  f"{p['solved']:9d}/{p['n']:<3d}{100 * p['solved'] / max(1, p['n']):4.0f}% "
                  f"{_ms(p['median'])} {_ms(p['p95'])} {p['colliding']:4d} | {ratio:6.2f} | "
                  + ("MET" if met else "MISSED (" + ", ".join(why) + ")"))
        o_all = _stats([r for r in records if r["robot"] == rb and r["planner"] == "ours"], limit)
        p_all = _stats([r for r in records if r["robot"] == rb and r["planner"] == "peer"], limit)
        print(f"{rb:<6} {'all':<6} | {o_all['solved']:4d}/{o_all['n']:<3d}"
              f"{100 * o_all['solved'] / max(1, o_all['n']):4.0f}% {_ms(o_all['median'])} "
              f"{_ms(o_all['p95'])} {o_all['colliding']:4d} | {p_all['solved']:9d}/"
              f"{p_all['n']:<3d}{100 * p_all['solved'] / max(1, p_all['n']):4.0f}% "
              f"{_ms(p_all['median'])} {_ms(p_all['p95'])} {p_all['colliding']:4d} | "
              f"{o_all['median'] / p_all['median'] if p_all['median'] > 0 else math.nan:6.2f} |")
    print(f"\ntargets per family (ours): >= {TARGET_SOLVED:.0%} solved within {limit:g} s, "
          f"median <= {TARGET_MEDIAN * 1e3:g} ms, 0 colliding paths")
    met = sum(s["met"] for s in summary.values())
    print(f"{met} of {len(summary)} robot/family cells MET")
    _details(records, limit)
    return summary


def _details(records, limit):
    """Failures and colliding paths, with examples (for the planner's authors)."""
    ours = [r for r in records if r["planner"] == "ours"]
    slow = [r for r in ours if r["success"] and r["time"] > limit]
    fails = [r for r in ours if not r["success"]]
    coll = [r for r in records if r["success"] and r.get("colliding")]
    print(f"\nours: {len(fails)} failures, {len(slow)} solved after the {limit:g} s limit, "
          f"{sum(r['planner'] == 'ours' for r in coll)} colliding; peer: "
          f"{sum(r['planner'] == 'peer' for r in coll)} colliding")
    reasons: dict = {}
    for r in fails:
        key = r["reason"].split(" (")[0]
        reasons[key] = reasons.get(key, 0) + 1
    for k, v in sorted(reasons.items(), key=lambda kv: -kv[1]):
        print(f"  {v:4d} x {k}")
    for r in fails[:8]:
        print(f"  failed: {r['robot']} {r['family']} #{r['index']} ({r['time'] * 1e3:.0f} ms): "
              f"{r['reason']}")
    for r in slow[:5]:
        print(f"  slow: {r['robot']} {r['family']} #{r['index']} {r['time'] * 1e3:.0f} ms")
    for planner in ("ours", "peer"):
        rows = [r for r in coll if r["planner"] == planner]
        if not rows:
            continue
        pairs: dict = {}
        for r in rows:
            for c in r.get("contacts", []):
                link, obst = c.split(" - ", 1)
                key = (r["robot"], link, obst.rstrip("0123456789+-").rstrip("-"))
                pairs[key] = pairs.get(key, 0) + 1
        where: dict = {}
        for r in rows:
            where[r.get("where", "?")] = where.get(r.get("where", "?"), 0) + 1
        print(f"  {planner} colliding paths by where the first contact is: "
              + ", ".join(f"{k} {v}" for k, v in sorted(where.items())) + "; by pair: "
              + ", ".join(f"{rb} {a} - {b} x{v}" for (rb, a, b), v in
                          sorted(pairs.items(), key=lambda kv: -kv[1])[:12]))
        shown: dict = {}
        for r in rows:
            key = (r["robot"], r["family"])
            shown[key] = shown.get(key, 0) + 1
            if shown[key] > 3:
                continue
            w = r.get("where", "?")
            at = (f"segment {r.get('segment')} s={r.get('s')}" if w.startswith("path")
                  else f"t={r.get('t')} s")
            print(f"    {planner} {r['robot']} {r['family']} #{r['index']} ({r['reason']}): first "
                  f"contact on the {w} at {at}: {', '.join(r.get('contacts', []))}")
    extras = sorted({k for r in ours for k in r if k.startswith("x.")})
    for k in extras:
        v = [r[k] for r in ours if isinstance(r.get(k), (int, float))
             and not isinstance(r.get(k), bool)]
        if v:
            print(f"  ours {k[2:]}: median {np.median(v):.4g}, p95 {np.percentile(v, 95):.4g}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", nargs="+", default=["panda", "ur5"])
    ap.add_argument("--families", nargs="+", default=list(FAMILIES), choices=FAMILIES)
    ap.add_argument("--problems", type=int, default=100, help="problems per family and robot")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--time-limit", type=float, default=1.0)
    ap.add_argument("--planners", nargs="+", default=["ours", "peer"], choices=["ours", "peer"])
    ap.add_argument("--indices", nargs="+", type=int, metavar="I",
                    help="run only these problem indices of each family (to reproduce one)")
    ap.add_argument("--json", metavar="OUT", help="write the per-problem records here")
    ap.add_argument("--from-json", metavar="IN",
                    help="print the tables of a saved --json run (no planning)")
    args = ap.parse_args()
    if args.from_json:
        saved = json.loads(Path(args.from_json).read_text())
        a = saved["args"]
        report_problems(saved["generation"], saved["records"])
        report(saved["records"], a["robots"], a["families"], a["time_limit"])
        return
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs "
          "(wall-clock timings; a busy machine inflates every column)")
    t_all = time.perf_counter()
    records = []
    gen_stats = {}
    for rb in args.robots:
        robot = load_robot(rb)
        rt = RobotTruth(robot)
        print(f"{rb}: truth of {rt.n_robot} collision geometries, {len(rt.self_pairs)} self pairs;"
              f" joint reach r_j [m] {np.round(rt.reach, 3).tolist()}")
        for fam in args.families:
            pb = problems(robot, rt, fam, args.problems, args.seed)
            gen_stats[f"{rb}/{fam}"] = json.loads(str(pb["stats"]))
            t_fam = time.perf_counter()
            for i in args.indices if args.indices else range(len(pb["q_goal"])):
                doc = json.loads(str(pb["doc"][i]))
                truth = Truth(rt, doc)
                scene = Scene.from_dict(doc, source=f"{fam}#{i}")
                q0, q1 = pb["q_start"][i], pb["q_goal"][i]
                base = {"robot": rb, "family": fam, "index": i,
                        "start": str(pb["start_kind"][i])}
                if "ours" in args.planners:
                    rec, path, traj = plan_ours(robot, scene, q0, q1, args.time_limit, i + 1)
                    if rec["success"]:
                        rec.update(verify(truth, path, traj))
                    records.append({**base, "planner": "ours", **rec})
                if "peer" in args.planners:
                    rec, path = plan_peer(robot, truth, q0, q1, args.time_limit, i + 1)
                    if rec["success"]:
                        rec.update(verify(truth, path, None))
                    records.append({**base, "planner": "peer", **rec})
            print(f"  {rb} {fam}: planned and verified in {time.perf_counter() - t_fam:.0f} s")
    report_problems(gen_stats, records)
    summary = report(records, args.robots, args.families, args.time_limit)
    print(f"\nwhole run {time.perf_counter() - t_all:.0f} s")
    if args.json:
        Path(args.json).write_text(json.dumps({"args": vars(args), "generation": gen_stats,
                                               "summary": summary, "records": records},
                                              indent=1, default=float))


if __name__ == "__main__":
    main()
