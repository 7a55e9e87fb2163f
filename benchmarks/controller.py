"""Controller tick time and convergence: graspplan's QP controller vs pink (daqp, osqp).

The same seeded reachable Panda targets (FK of random configurations inside the limits) are
regulated from the home configuration at ``--rate`` Hz by

* graspplan's :class:`~graspplan.robot.controller.QPController` (one persistent OSQP problem),
* pink 4.x ``solve_ik`` with a ``FrameTask`` + ``PostureTask`` (default configuration and
  velocity limits), solver ``daqp``, and the same with solver ``osqp`` (rebuilt every call),

with equivalent weights (pink's costs are the square roots of our weights), the same damping and
a dead-beat feedback (pink's ``gain=1`` is our ``gain = 1/dt``). A step is timed from the
configuration to the commanded velocity: FK + Jacobian + QP build/update + solve (for pink,
``Configuration`` update + ``solve_ik``). Steps to converge count ticks to 1 mm / 1°.

Run: ``.venv/bin/python benchmarks/controller.py [--targets 30] [--max-steps 3000]``
"""

from __future__ import annotations

import argparse
import os
import time
import warnings

import numpy as np
import pinocchio as pin

from graspplan.robot import load_robot
from graspplan.robot.controller import ControllerSettings, QPController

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
    args = ap.parse_args()
    warnings.filterwarnings("ignore", module="qpsolvers")
    robot = load_robot("panda")
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs "
          "(wall-clock timings; a busy machine inflates every column)")
    dt = 1.0 / args.rate
    rng = np.random.default_rng(args.seed)
    targets = [robot.fk_se3(q) for q in robot.random_configuration(rng, args.targets)]
    settings = ControllerSettings(gain=1.0 / dt)
    print(f"Panda, {args.targets} seeded targets from home, {args.rate:g} Hz, "
          f"dead-beat gain, converged = {POS_TOL * 1e3:g} mm / {np.rad2deg(ROT_TOL):g} deg; "
          "the solvers run one after the other on each target (same load)")
    ctl = QPController(robot, dt, settings)
    runs = {"graspplan (OSQP)": ([], []), "pink + daqp": ([], [])}
    if not args.skip_pink_osqp:
        runs["pink + osqp"] = ([], [])
    for T in targets:
        for name, (times, steps) in runs.items():
            if name.startswith("graspplan"):
                t, n = run_ours(ctl, robot, T, dt, args.max_steps)
            else:
                t, n = run_pink(robot, T, dt, args.max_steps, settings, name.split()[-1])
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

if __name__ == "__main__":
    main()
