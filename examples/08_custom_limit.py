# /// script
# dependencies = ["graspplan"]
# ///
"""A limit of your own in the QP controller: a joint speed cap, honoured at every tick.

A limit subclasses ``graspplan.robot.limits.Limit`` (the protocol of mink's and pink's limits):
``compute_qp_inequalities`` gives its rows ``G q̇ ≤ h``, and the controller hands it the block of
its one OSQP problem to write into. A cap on joint speeds is a box on ``q̇``, so it writes its
bounds into the box (``write_qp_bounds``: intersect, in place); the controller projects every
command onto that box, so the cap holds exactly, at every tick. (A limit with general rows sets
``dim`` instead; the default ``write_qp_rows`` writes the rows of ``compute_qp_inequalities``.)

The cap goes into a reach next to the default limits (``reach(..., limits=...)``), and into a
bare controller (``QPController(robot, dt, tasks, limits)``).

python examples/08_custom_limit.py
"""

import numpy as np

from graspplan import load_robot
from graspplan.robot.controller import QPController, default_tasks
from graspplan.robot.limits import Constraint, Limit, default_limits
from graspplan.robot.reach import reach


class JointSpeedCap(Limit):
    """``|q̇_j| ≤ cap_j`` [rad/s] on every joint (``cap`` of shape (nv,); ``inf``: no cap)."""

    def __init__(self, cap):
        self.cap = np.asarray(cap, dtype=float)
        self._neg = -self.cap

    def compute_qp_inequalities(self, model, data, q, dt, qd_prev=None):
        """``Constraint(G = [I; −I] (2nv, nv), h = [cap; cap] (2nv,))``."""
        n = len(self.cap)
        return Constraint(np.vstack([np.eye(n), -np.eye(n)]), np.concatenate([self.cap] * 2))

    def write_qp_bounds(self, q, dt, qd_prev, lo, hi):
        """Intersect ``−cap ≤ q̇ ≤ cap`` into the controller's box ``lo``, ``hi`` (nv,)."""
        np.maximum(lo, self._neg, out=lo)
        np.minimum(hi, self.cap, out=hi)


def main() -> None:
    panda = load_robot("panda")
    rate = 500.0  # [Hz]
    cap = np.full(panda.nv, np.inf)
    cap[[0, 3]] = 0.4  # [rad/s] the shoulder pan and the elbow, ~1/5 of their limits
    limits = default_limits(panda) + (JointSpeedCap(cap),)

    q_goal = panda.clip(panda.q_home + np.array([0.8, 0.3, 0.0, -0.6, 0.0, 0.5, 0.0]))
    target = panda.fk(q_goal)  # [x y z qw qx qy qz]
    free = reach(panda, target, rate=rate, record_every=1)
    capped = reach(panda, target, rate=rate, record_every=1, limits=limits)
    for name, rep in (("default limits", free), ("with the cap", capped)):
        speed = np.abs(np.diff(rep.qs, axis=0)).max(axis=0) * rate  # [rad/s] every tick
        print(f"{name:>15}: converged {rep.converged} in {rep.duration:.2f} s; peak speed of "
              f"joints 1 and 4 {speed[0]:.3f}, {speed[3]:.3f} rad/s")
    speed = np.abs(np.diff(capped.qs, axis=0)) * rate
    print(f"cap held at every tick: {bool(np.all(speed <= cap + 1e-9))}")

    # the same limit in a bare controller: its tasks and limits
    dt = 1.0 / rate
    ctl = QPController(panda, dt, default_tasks(panda), limits)
    q, T = panda.q_home.copy(), panda.fk_se3(q_goal)
    worst = 0.0
    for _ in range(500):
        st = ctl.step(q, T)
        worst = max(worst, float(np.max(np.abs(st.qdot[[0, 3]]))))
        q = q + st.qdot * dt
    print(f"bare controller, 500 ticks: fastest capped joint {worst:.3f} rad/s (cap 0.4)")


if __name__ == "__main__":
    main()
