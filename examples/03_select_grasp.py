# /// script
# dependencies = ["graspplan"]
# ///
"""Select a reachable grasp for the Panda: the handle's free rotation resolved by reachability.

python examples/03_select_grasp.py
"""

import numpy as np

from graspplan import GraspMenu, GraspSelector, load_robot
from graspplan import quaternion as Q


def main() -> None:
    menu = GraspMenu.load("hammer")  # a shipped model, by name
    panda = load_robot("panda")  # base at the world origin
    selector = GraspSelector(menu, panda, table=0.0)  # the table top is at z = 0 [m]
    for yaw_deg in (0, 60, 120):  # the hammer lying on the table, turned about the vertical
        turn = Q.from_axis_angle([0, 0, 1], np.deg2rad(yaw_deg))
        hammer = np.concatenate([[0.45, 0.1, 0.015], turn])  # [x y z qw qx qy qz]
        res = selector.select(hammer, clusters="handle", n_candidates=16,
                              rng=np.random.default_rng(0))
        best = res.best
        print(f"yaw {yaw_deg:3d} deg: {len(res.candidates)}/16 reachable; best score "
              f"{best.score:+.2f}, turned {np.rad2deg(best.girdle_angle):.0f} deg about the "
              f"handle, q_goal {best.q_goal.round(2)}")


if __name__ == "__main__":
    main()
