"""IK success rate and solve time: graspplan vs TRAC-IK (pytracik) vs pink (daqp), on the Panda
and the Kinova Jaco2 (joints 1, 4, 6 continuous).

Targets are the grasp-frame poses of seeded random configurations inside the joint limits
(1000 by default), so every one is reachable. Each solver starts from the home configuration
and gets the same 5 ms per target; a solution counts when its grasp frame is within 1 mm / 1°
(checked with Pinocchio), inside the joint limits, and returned within the budget (+5 %
slack for the call). The solvers take turns on each target, so they see the same load.

* graspplan: :func:`graspplan.robot.ik.solve_ik` (damped least squares + random restarts).
* TRAC-IK: pytracik on the same URDF, chain root link → tool frame (``panda_link0`` →
  ``panda_hand_tcp``, the Panda's grasp frame; ``base`` → ``j2s6s200_end_effector`` on the
  Jaco2, the target moved by the robot file's ``tool_to_grasp``), ``Speed`` mode, timeout 5 ms.
  It reads example-robot-data's Panda limits as zero, so they are set from the robot file; a
  continuous joint is left unbounded (±FLT_MAX, as TRAC-IK reads the Jaco2's itself).
* pink: ``solve_ik`` with one ``FrameTask`` and the configuration limit, solver daqp, iterated
  from home as an IK loop (``dt = 1``: one step is a Gauss–Newton step) until 1 mm / 1° or 5 ms.

The IK core itself, side by side with an earlier run: process time (not wall clock, so
that other processes on the machine count less) of ``solve_ik`` per target without a time
budget (the restarts end the search, so the work is the same on every run) and of
``solve_ik_batch`` per target, each the median of ``--repeat`` runs. ``--save FILE`` writes
these medians (JSON); ``--baseline FILE`` prints them next to a saved run with the ratio
(now / before). ``--core-only`` skips the peer comparison.

Run: ``.venv/bin/python benchmarks/ik.py [--targets 1000] [--budget 0.005]
[--robots panda kinova_jaco2] [--repeat 5] [--save F] [--baseline F] [--core-only]``
"""

from __future__ import annotations

import argparse
import json
import os
import time
import warnings

import numpy as np
import pinocchio as pin

from graspplan.robot import load_robot
from graspplan.robot.ik import solve_ik, solve_ik_batch

POS_TOL = 1e-3  # [m]
ROT_TOL = np.deg2rad(1.0)  # [rad]


def _ok(robot, q, T) -> bool:
    if q is None or not np.all(np.isfinite(q)):
        return False
    if np.any(q < robot.q_min - 1e-9) or np.any(q > robot.q_max + 1e-9):
        return False
    M = robot.fk_se3(q)
    dp = np.linalg.norm(M.translation - T.translation)
    dr = np.linalg.norm(pin.log3(M.rotation.T @ T.rotation))
    return dp <= POS_TOL and dr <= ROT_TOL


def make_ours(robot, budget, seed):
    rng = np.random.default_rng(seed)

    def solve(T, pose):
        res = solve_ik(robot, pose, rng=rng, time_budget=budget)
        return res.q if res.success else None

    return solve


def make_tracik(robot, budget):
    import pytracik

    root = next(f.name for f in robot.model.frames if f.type == pin.FrameType.BODY)
    solver = pytracik.TRAC_IK(root, robot.tool_frame, robot.urdf_path.read_text(), budget, 1e-5,
                              pytracik.SolveType.Speed)
    # the robot file's limits (example-robot-data's Panda ones are read as zero); a continuous
    # joint unbounded, as TRAC-IK reads one itself (±FLT_MAX)
    big = float(np.finfo(np.float32).max)
    pytracik.set_joint_limits(solver, list(np.where(robot.continuous, -big, robot.q_min)),
                              list(np.where(robot.continuous, big, robot.q_max)))
    # TRAC-IK solves for the tool frame: T_tool = T_grasp · tool_to_grasp⁻¹
    g_inv = pin.XYZQUATToSE3(np.concatenate([robot.tool_to_grasp[:3],
                                             robot.tool_to_grasp[[4, 5, 6, 3]]])).inverse()
    seed = np.array(robot.q_home)

    def solve(T, pose):
        M = T * g_inv
        x, y, z = M.translation
        qx, qy, qz, qw = pin.Quaternion(M.rotation).coeffs()
        r = pytracik.ik(solver, seed, x, y, z, qx, qy, qz, qw)
        return np.asarray(r[1:]) if r[0] >= 0 else None

    return solve


def make_pink(robot, budget):
    import pink
    from pink.limits import ConfigurationLimit
    from pink.tasks import FrameTask

    limits = [ConfigurationLimit(robot.model)]

    def solve(T, pose):
        t0 = time.perf_counter()
        conf = pink.Configuration(robot.model, robot.model.createData(), np.array(robot.q_home))
        task = FrameTask(robot.GRASP_FRAME, position_cost=1.0, orientation_cost=1.0,
                         lm_damping=1e-3)
        task.set_target(T)
        while time.perf_counter() - t0 < budget:
            M = conf.get_transform_frame_to_world(robot.GRASP_FRAME)
            if (np.linalg.norm(M.translation - T.translation) <= POS_TOL
                    and np.linalg.norm(pin.log3(M.rotation.T @ T.rotation)) <= ROT_TOL):
                return conf.q
            try:
                v = pink.solve_ik(conf, [task], 1.0, solver="daqp", limits=limits,
                                  safety_break=False)
            except Exception:  # pink.exceptions.NoSolutionFound
                return None
            conf.integrate_inplace(v, 1.0)
        return None

    return solve


def summary(name, times, ok):
    succ = float(np.mean(ok))
    med = float(np.median(times)) * 1e3
    med_ok = float(np.median(times[ok])) * 1e3 if ok.any() else float("nan")
    print(f"{name:<18} success {succ * 100:6.2f} %   median {med:7.3f} ms   "
          f"median of successes {med_ok:7.3f} ms   p99 {np.percentile(times, 99) * 1e3:7.3f} ms")
    return succ, med


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--targets", type=int, default=1000)
    ap.add_argument("--budget", type=float, default=0.005, help="seconds per target")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--skip-pink", action="store_true")
    ap.add_argument("--robots", nargs="+", default=["panda", "kinova_jaco2"])
    ap.add_argument("--repeat", type=int, default=5, help="runs of the core timing")
    ap.add_argument("--save", help="write the core timing medians to this JSON file")
    ap.add_argument("--baseline", help="a --save file to print the core timing against")
    ap.add_argument("--core-only", action="store_true", help="skip the peer comparison")
    args = ap.parse_args()
    warnings.filterwarnings("ignore", module="qpsolvers")
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs "
          "(wall-clock timings; a busy machine inflates every column)")
    before = {}
    if args.baseline:
        with open(args.baseline) as f:
            before = json.load(f)
    core = {}
    for name in args.robots:
        robot = load_robot(name)
        if not args.core_only:
            run_robot(robot, args)
        core[name] = core_timing(robot, args)
        print_side_by_side(name, core[name], before.get(name))
        print()
    if args.save:
        with open(args.save, "w") as f:
            json.dump(core, f, indent=1)


def core_timing(robot, args) -> dict:
    """Process-time medians [us per target] of the scalar and batched IK on fixed work."""
    rng = np.random.default_rng(args.seed)
    poses = np.array([robot.fk(q) for q in robot.random_configuration(rng, args.targets)])
    solve_ik_batch(robot, poses[:10])  # build the chain and the seed library once
    scalar, batch = [], []
    for _ in range(args.repeat):
        per = []
        for i, pose in enumerate(poses):
            t0 = time.process_time()
            solve_ik(robot, pose, rng=np.random.default_rng(i), time_budget=1e9,
                     max_restarts=20)
            per.append(time.process_time() - t0)
        scalar.append(float(np.median(per)) * 1e6)
        t0 = time.process_time()
        solve_ik_batch(robot, poses)
        batch.append((time.process_time() - t0) / len(poses) * 1e6)
    return {"solve_ik_us": float(np.median(scalar)), "solve_ik_batch_us": float(np.median(batch)),
            "runs": args.repeat, "targets": len(poses)}


def print_side_by_side(name, now: dict, before: dict | None) -> None:
    """One line per timing: now, and next to it the baseline's and the ratio."""
    for key, label in (("solve_ik_us", "solve_ik (median per target)"),
                       ("solve_ik_batch_us", "solve_ik_batch (per target)")):
        line = f"core, process time, {name}: {label:29s} now {now[key]:8.1f} us"
        if before:
            line += (f"   before {before[key]:8.1f} us   ratio now/before "
                     f"{now[key] / before[key]:.2f}")
        print(line + f"  (median of {now['runs']} runs)")


def run_robot(robot, args) -> None:
    """The comparison on one robot."""
    rng = np.random.default_rng(args.seed)
    targets = []
    for q in robot.random_configuration(rng, args.targets):
        T = robot.fk_se3(q)
        targets.append((T, robot.fk(q)))
    print(f"{robot.name}, {args.targets} seeded reachable targets, "
          f"{args.budget * 1e3:g} ms per target, success = {POS_TOL * 1e3:g} mm / "
          f"{np.rad2deg(ROT_TOL):g} deg inside the limits")
    solvers = {"graspplan": make_ours(robot, args.budget, args.seed + 1),
               "TRAC-IK (pytracik)": make_tracik(robot, args.budget)}
    if not args.skip_pink:
        solvers["pink + daqp (loop)"] = make_pink(robot, args.budget)
    results = {name: ([], []) for name in solvers}
    for T, pose in targets:  # the solvers take turns on each target: the same machine load
        for name, solve in solvers.items():
            t0 = time.perf_counter()
            q = solve(T, pose)
            dt = time.perf_counter() - t0
            results[name][0].append(dt)
            results[name][1].append(_ok(robot, q, T) and dt <= args.budget * 1.05)
    stats = {name: summary(name, np.array(t), np.array(ok)) for name, (t, ok) in
             results.items()}
    ours, trac = stats["graspplan"], stats["TRAC-IK (pytracik)"]
    line = (f"median time ratio ours / TRAC-IK: {ours[1] / trac[1]:.2f};  "
            f"success ours {ours[0] * 100:.2f} % (target >= 99.5 %)")
    if not args.skip_pink:
        line += f";  median ratio ours / pink: {ours[1] / stats['pink + daqp (loop)'][1]:.2f}"
    print(line)

    # the batched core on the same targets (home, then the seed library; no wall clock)
    poses = np.array([pose for _, pose in targets])
    solve_ik_batch(robot, poses[:10])  # build the chain and the seed library once
    t0 = time.perf_counter()
    res = solve_ik_batch(robot, poses)
    tb = time.perf_counter() - t0
    ok_b = np.array([_ok(robot, q, T) for q, (T, _) in zip(res.q, targets)]) & res.success
    print(f"solve_ik_batch     success {ok_b.mean() * 100:6.2f} %   "
          f"{tb / len(poses) * 1e6:7.1f} us per target ({len(poses)} at once; scalar mean "
          f"{np.mean(results['graspplan'][0]) * 1e6:.1f} us, ratio "
          f"{tb / len(poses) / np.mean(results['graspplan'][0]):.2f})")

    # an unreachable target (2 m away): how long until each solver gives up (the budget)
    far = pin.SE3(np.eye(3), np.array([2.0, 0.0, 0.5]))
    far_pose = np.array([2.0, 0.0, 0.5, 1.0, 0.0, 0.0, 0.0])
    fails = {name: [] for name in ("graspplan", "TRAC-IK (pytracik)")}
    for _ in range(20):
        for name in fails:
            t0 = time.perf_counter()
            q = solvers[name](far, far_pose)
            fails[name].append(time.perf_counter() - t0)
            assert q is None or not _ok(robot, q, far)
    a, b = (np.array(fails[k]) * 1e3 for k in fails)
    print(f"unreachable target, {args.budget * 1e3:g} ms budget: graspplan gives up after median "
          f"{np.median(a):.2f} ms (max {a.max():.2f}), TRAC-IK {np.median(b):.2f} ms "
          f"(max {b.max():.2f}); ratio {np.median(a) / np.median(b):.2f}")

if __name__ == "__main__":
    main()
