# /// script
# dependencies = ["graspplan"]
# ///
"""Run a reach: ruckig jerk-limited reference to the pre-grasp and grasp, QP controller at 500 Hz.

python examples/04_reach.py
"""

import numpy as np

from graspplan import GraspMenu, GraspSelector, load_robot, reach


def main() -> None:
    panda = load_robot("panda")
    hammer = np.array([0.5, -0.1, 0.015, 1.0, 0.0, 0.0, 0.0])  # [x y z qw qx qy qz]
    best = GraspSelector(GraspMenu.load("hammer"), panda, table=0.0).select(
        hammer, clusters="handle", n_candidates=8, rng=np.random.default_rng(1)).best
    rep = reach(panda, best.grasp_pose, rate=500.0,  # [Hz]
                pregrasp_offset=0.10)  # [m] back-off along the approach axis
    print(f"converged: {rep.converged} ({rep.reason})")
    print(f"final error {rep.position_error * 1e3:.2f} mm, "
          f"{np.rad2deg(rep.orientation_error):.2f} deg; "
          f"duration {rep.duration:.2f} s, {rep.ticks} ticks")
    print(f"peak |qdot|/limit {rep.peak_velocity_ratio:.2f}, smallest joint-limit margin "
          f"{rep.min_limit_margin:.3f} rad, median tick {rep.tick_time_median_us:.0f} us")


if __name__ == "__main__":
    main()
