"""Controller tick time and convergence: graspplan's QP controller vs pink (daqp, osqp).

On the Panda and the Kinova Jaco2 (joints 1, 4, 6 continuous: no position limit, only their
velocity limit). The same seeded reachable targets (FK of random configurations inside the
limits) are regulated from the home configuration at ``--rate`` Hz by

* graspplan's :class:`~graspplan.robot.controller.QPController` (one persistent OSQP problem),
* pink 4.x ``solve_ik`` with a ``FrameTask`` + ``PostureTask`` (default configuration and
  velocity limits), solver ``daqp``, and the same with solver ``osqp`` (rebuilt every call),

with equivalent weights (pink's costs are the square roots of our weights), the same damping and
a dead-beat feedback (pink's ``gain=1`` is our ``gain = 1/dt``). A step is timed from the
configuration to the commanded velocity: FK + Jacobian + QP build/update + solve (for pink,
``Configuration`` update + ``solve_ik``). Steps to converge count ticks to 1 mm / 1°.

Then the tick with the collision limit active: a table, an object (a hammer-sized box) and a
block beside the hand; a straight Cartesian reference (Ruckig) drawn from the home pose through
the block, tracked at ``--rate`` Hz by

* graspplan's controller with :class:`~graspplan.robot.limits.CollisionAvoidanceLimit` (the
  velocity damper on the 8 nearest pairs within 10 cm, from
  :class:`~graspplan.robot.limits.ConvexPairDistances` over the scene's ``CollisionChecker``),
* pink + daqp with ``pink.barriers.SelfCollisionBarrier`` (8 pairs, ``d_min`` the same) on a
  ``pink.Configuration`` holding the same geometry model (the same convex hulls — one per
  link — and pairs, robot–environment and self), so both see the same bodies.

The tick is timed from the configuration to the command: for ours FK + Jacobians + distances +
limit rows + QP update + solve; for pink ``Configuration.update`` (FK, collisions and distances
of every pair) + ``solve_ik``. Clearance: the smallest hull distance over the run.

The collision-limit comparison runs on the Panda.

Run: ``.venv/bin/python benchmarks/controller.py [--targets 30] [--max-steps 3000]
[--robots panda kinova_jaco2]``

``--plain-only`` measures only graspplan's plain tick (frame + posture task, configuration and
velocity limits; no pink), robustly on a shared machine: the configurations of one regulation
run per target are recorded, then the same ticks are replayed ``--repeats`` times and each
replay is timed with the **process** time (``time.process_time``: CPU time of this process,
not wall time) over all its ticks; the median over replays of the mean tick is printed, with the
wall-clock median of ``ControlStep.tick_time`` beside it.
"""

from __future__ import annotations

import argparse
import os
import time
import warnings

import numpy as np
import pinocchio as pin

from graspplan.robot import load_robot
from graspplan.robot.collision import CollisionChecker
from graspplan.robot.controller import ControllerSettings, QPController
from graspplan.robot.limits import (
    CollisionAvoidanceLimit,
    ConfigurationLimit,
    ConvexPairDistances,
    VelocityLimit,
)
from graspplan.robot.trajectory import plan_segment
from graspplan.scene import Scene

POS_TOL = 1e-3  # [m]
ROT_TOL = np.deg2rad(1.0)  # [rad]


def run_ours(ctl, robot, T, dt, max_steps):
    """Regulate to ``T`` from home; returns (step times [s], steps to converge or None)."""
    ctl.reset()
    q = robot.q_home.copy()
    times = []
    for i in range(max_steps):
        st = ctl.step(q, T)
        if st.position_error <= POS_TOL and st.orientation_error <= ROT_TOL:
            return times, i
        times.append(st.tick_time)
        q = np.minimum(np.maximum(q + st.qdot * dt, robot.q_min), robot.q_max)
    return times, None


def run_pink(robot, T, dt, max_steps, settings, solver):
    """The same regulation with pink; returns (step times [s], steps or None)."""
    import pink
    from pink.tasks import FrameTask, PostureTask

    s = settings
    data = robot.model.createData()
    conf = pink.Configuration(robot.model, data, robot.q_home.copy())
    frame = FrameTask(robot.GRASP_FRAME, position_cost=np.sqrt(s.position_weight),
                      orientation_cost=np.sqrt(s.orientation_weight), gain=1.0)
    posture = PostureTask(cost=np.sqrt(s.posture_weight), gain=s.posture_gain * dt)
    posture.set_target(robot.q_home.copy())
    frame.set_target(T)
    times = []
    for i in range(max_steps):
        M = conf.get_transform_frame_to_world(robot.GRASP_FRAME)
        dp = np.linalg.norm(M.translation - T.translation)
        dr = np.linalg.norm(pin.log3(M.rotation.T @ T.rotation))
        if dp <= POS_TOL and dr <= ROT_TOL:
            return times, i
        t0 = time.perf_counter()
        v = pink.solve_ik(conf, [frame, posture], dt, solver=solver, damping=s.damping,
                          safety_break=False)
        q = conf.q + v * dt
        # OSQP's loose default tolerances can step a hair outside a limit: clip like ours
        q = np.minimum(np.maximum(q, robot.q_min), robot.q_max)
        conf.update(q)  # FK + Jacobians for the next step
        times.append(time.perf_counter() - t0)
    return times, None


def summary(name, times, steps):
    ok = [s for s in steps if s is not None]
    med = float(np.median(times)) * 1e6
    print(f"{name:<22} median step {med:8.1f} us   p99 {np.percentile(times, 99) * 1e6:8.1f} us"
          f"   converged {len(ok)}/{len(steps)}   median steps {np.median(ok) if ok else 'n/a'}")
    return med


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--targets", type=int, default=30)
    ap.add_argument("--max-steps", type=int, default=1500)
    ap.add_argument("--rate", type=float, default=500.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--skip-pink-osqp", action="store_true", help="it takes ~1.7 ms a step")
    ap.add_argument("--collision-runs", type=int, default=5,
                    help="runs of the collision-limit comparison (0: skip it)")
    ap.add_argument("--robots", nargs="+", default=["panda", "kinova_jaco2"])
    ap.add_argument("--plain-only", action="store_true",
                    help="only our plain tick, replayed and timed with the process time")
    ap.add_argument("--repeats", type=int, default=15, help="replays of --plain-only")
    args = ap.parse_args()
    warnings.filterwarnings("ignore", module="qpsolvers")
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs "
          "(wall-clock timings; a busy machine inflates every column)")
    if args.plain_only:
        for name in args.robots:
            plain_tick(load_robot(name), args)
        return
    for name in args.robots:
        run_robot(load_robot(name), args)
        print()


def run_robot(robot, args) -> None:
    """The regulation comparison on one robot (and the collision one on the Panda)."""
    dt = 1.0 / args.rate
    # --max-steps is the Panda's; a slower arm (the Jaco2: 0.63-0.84 rad/s) gets more ticks in
    # proportion to its median velocity limit, so that both may travel as far
    panda_v = float(np.median(load_robot("panda").v_max))
    max_steps = int(round(args.max_steps * max(1.0, panda_v / float(np.median(robot.v_max)))))
    rng = np.random.default_rng(args.seed)
    targets = [robot.fk_se3(q) for q in robot.random_configuration(rng, args.targets)]
    settings = ControllerSettings(gain=1.0 / dt)
    print(f"{robot.name}, {args.targets} seeded targets from home, {args.rate:g} Hz, "
          f"at most {max_steps} ticks, "
          f"dead-beat gain, converged = {POS_TOL * 1e3:g} mm / {np.rad2deg(ROT_TOL):g} deg; "
          "the solvers run one after the other on each target (same load)")
    ctl = QPController(robot, dt, settings=settings)
    runs = {"graspplan (OSQP)": ([], []), "pink + daqp": ([], [])}
    if not args.skip_pink_osqp:
        runs["pink + osqp"] = ([], [])
    for T in targets:
        for name, (times, steps) in runs.items():
            if name.startswith("graspplan"):
                t, n = run_ours(ctl, robot, T, dt, max_steps)
            else:
                t, n = run_pink(robot, T, dt, max_steps, settings, name.split()[-1])
            times.extend(t)
            steps.append(n)
    med = {name: summary(name, np.array(t), s) for name, (t, s) in runs.items()}
    ours = med["graspplan (OSQP)"]
    print(f"ratio ours / pink+daqp: {ours / med['pink + daqp']:.3f}  (target <= 0.25)")
    if "pink + osqp" in med:
        print(f"ratio ours / pink+osqp: {ours / med['pink + osqp']:.4f}")
    s_ours, s_daqp = runs["graspplan (OSQP)"][1], runs["pink + daqp"][1]
    both = [(a, b) for a, b in zip(s_ours, s_daqp) if a is not None and b is not None]
    if both:
        fewer = sum(a <= b for a, b in both)
        print(f"steps to converge, ours <= pink+daqp on {fewer}/{len(both)} targets both "
              f"converged on; converged ours {sum(x is not None for x in s_ours)}, "
              f"pink+daqp {sum(x is not None for x in s_daqp)}")
    if args.collision_runs > 0 and robot.name == "panda":
        collision_benchmark(robot, dt, args.collision_runs)

def plain_tick(robot, args) -> None:
    """Our plain tick only: record the ticks of one run per target, replay them, process time."""
    dt = 1.0 / args.rate
    rng = np.random.default_rng(args.seed)
    targets = [robot.fk_se3(q) for q in robot.random_configuration(rng, args.targets)]
    ctl = QPController(robot, dt, settings=ControllerSettings(gain=1.0 / dt))
    ticks = []  # (q, T) of every tick of every run
    for T in targets:
        ctl.reset()
        q = robot.q_home.copy()
        for _ in range(args.max_steps):
            st = ctl.step(q, T)
            ticks.append((q, T))
            if st.position_error <= POS_TOL and st.orientation_error <= ROT_TOL:
                break
            q = np.minimum(np.maximum(q + st.qdot * dt, robot.q_min), robot.q_max)
    means, walls = [], []
    for _ in range(args.repeats):
        ctl.reset()
        step = ctl.step
        t0 = time.process_time()
        for q, T in ticks:
            walls.append(step(q, T).tick_time)
        means.append((time.process_time() - t0) / len(ticks))
    print(f"{robot.name:<14} plain tick, {len(ticks)} ticks x {args.repeats} replays: "
          f"process time median {np.median(means) * 1e6:6.1f} us "
          f"(replays {min(means) * 1e6:.1f}-{max(means) * 1e6:.1f} us); "
          f"wall-clock tick_time median {np.median(walls) * 1e6:6.1f} us")


D_MIN = 0.012  # [m]
N_PAIRS = 8


def collision_scene(robot, dy):
    """A table, a hammer-sized object and a block ``dy`` beside the hand at home (world y)."""
    p = robot.fk_se3(robot.q_home).translation
    return Scene.from_dict({"table": 0.0, "box": [
        {"name": "block", "size": [0.2, 0.04, 0.2], "pose": [p[0] + 0.04, p[1] + dy, p[2] - 0.06,
                                                            1, 0, 0, 0]},
        {"name": "hammer", "size": [0.25, 0.03, 0.03], "pose": [p[0], p[1] - 0.1, 0.015,
                                                              1, 0, 0, 0]},
    ]})


def run_collision_ours(robot, fast, seg, dt, settings, extra):
    lim = CollisionAvoidanceLimit(robot, fast, d_min=D_MIN, max_pairs=N_PAIRS)
    ctl = QPController(robot, dt, settings=settings, limits=(
        ConfigurationLimit(robot.q_min, robot.q_max), VelocityLimit(robot.v_max), lim))
    q = robot.q_home.copy()
    times, clearance, unsolved = [], np.inf, 0
    for k in range(int((seg.duration + extra) / dt)):
        ref = seg.sample(k * dt)
        st = ctl.step(q, ref.pose, ref.twist)
        times.append(st.tick_time)
        unsolved += not st.solved
        clearance = min(clearance, st.min_distance)
        q = np.minimum(np.maximum(q + st.qdot * dt, robot.q_min), robot.q_max)
    return times, clearance, unsolved


def run_collision_pink(robot, fast, seg, dt, settings, extra):
    import pink
    from pink.barriers import SelfCollisionBarrier
    from pink.tasks import FrameTask, PostureTask

    s = settings
    gm = fast.geom_model
    gd = pin.GeometryData(gm)
    conf = pink.Configuration(robot.model, robot.model.createData(), robot.q_home.copy(),
                              collision_model=gm, collision_data=gd)
    frame = FrameTask(robot.GRASP_FRAME, position_cost=np.sqrt(s.position_weight),
                      orientation_cost=np.sqrt(s.orientation_weight), gain=s.gain * dt)
    posture = PostureTask(cost=np.sqrt(s.posture_weight), gain=s.posture_gain * dt)
    posture.set_target(robot.q_home.copy())
    barrier = SelfCollisionBarrier(n_collision_pairs=N_PAIRS, d_min=D_MIN)
    times, clearance = [], np.inf
    for k in range(int((seg.duration + extra) / dt)):
        frame.set_target(seg.sample(k * dt).pose)
        t0 = time.perf_counter()
        v = pink.solve_ik(conf, [frame, posture], dt, solver="daqp", damping=s.damping,
                          barriers=[barrier], safety_break=False)
        q = np.minimum(np.maximum(conf.q + v * dt, robot.q_min), robot.q_max)
        conf.update(q)
        times.append(time.perf_counter() - t0)
        pairs = fast.distances(q, detection=0.05)
        if pairs:
            clearance = min(clearance, min(p.distance for p in pairs))
    return times, clearance


def collision_benchmark(robot, dt, runs):
    print(f"\nwith the collision limit: table + object + a block, a straight reference through "
          f"the block, {runs} runs at {1 / dt:g} Hz, d_min {D_MIN * 1e3:g} mm, {N_PAIRS} pairs")
    settings = ControllerSettings()
    ours, theirs, c_ours, c_pink, unsolved = [], [], np.inf, np.inf, 0
    per_run = []  # (ours, pink) median tick of each run: the spread shows the machine's noise
    for i in range(runs):
        dy = 0.15 + 0.02 * i
        checker = CollisionChecker(robot, collision_scene(robot, dy))
        fast = ConvexPairDistances(checker)
        A = robot.fk_se3(robot.q_home)
        B = pin.SE3(A.rotation, A.translation + np.array([0.0, dy + 0.25, 0.0]))
        seg = plan_segment(A, B, robot.cartesian_limits)
        t, c, u = run_collision_ours(robot, fast, seg, dt, settings, 0.5)
        ours += t
        med_ours = float(np.median(t))
        c_ours, unsolved = min(c_ours, c), unsolved + u
        try:
            t, c = run_collision_pink(robot, fast, seg, dt, settings, 0.5)
        except Exception as e:  # pragma: no cover - a peer's failure is reported, not fatal
            print(f"pink + daqp + SelfCollisionBarrier failed: {e!r}")
            return
        theirs += t
        c_pink = min(c_pink, c)
        per_run.append((med_ours, float(np.median(t))))
    m_ours, m_pink = np.median(ours) * 1e6, np.median(theirs) * 1e6
    print(f"{'graspplan + collision limit':<34} median tick {m_ours:7.1f} us   p99 "
          f"{np.percentile(ours, 99) * 1e6:7.1f} us   min clearance {c_ours * 1e3:5.1f} mm   "
          f"ticks not solved {unsolved}/{len(ours)}")
    print(f"{'pink + daqp + SelfCollisionBarrier':<34} median tick {m_pink:7.1f} us   p99 "
          f"{np.percentile(theirs, 99) * 1e6:7.1f} us   min clearance {c_pink * 1e3:5.1f} mm")
    print("median tick of each run, ours / pink [us]: "
          + ", ".join(f"{a * 1e6:.0f} / {b * 1e6:.0f}" for a, b in per_run))
    print(f"ratio ours / pink (median tick): {m_ours / m_pink:.3f}  (target: ours <= 100 us)")


if __name__ == "__main__":
    main()
