# /// script
# dependencies = ["graspplan"]
# ///
"""Query a grasp menu: list its grasps, sample and score poses, classify an observed hand.

    python examples/02_query_menu.py [MODEL]

MODEL is a model file, or a shipped model's name (default: hammer).
"""

import sys

import numpy as np

from graspplan import GraspMenu


def main(path: str = "hammer") -> None:
    menu = GraspMenu.load(path)
    for row in menu.clusters():
        free = row["free_axis"]
        axis = "" if free is None else f", turns freely about {np.round(free, 2)}"
        print(f"{row['name']:8s} {row['type']:6s} weight {row['weight']:.2f}{axis}")
    rng = np.random.default_rng(0)
    poses, names = menu.sample(5, rng)  # object-frame [x y z qw qx qy qz]
    print("log-density of 5 sampled grasps:", menu.log_density(poses).round(1))
    # another agent's hand pose, observed in the object frame: which grasp is it making?
    observed = np.vstack([poses[0], [0.0, 0.4, 0.0, 1.0, 0.0, 0.0, 0.0]])  # 2nd: 40 cm away
    cl = menu.classify(observed)
    for lab, p, lp in zip(cl.labels, cl.posterior, cl.log_density):
        if lab == "none":  # outside every cluster: no posterior to speak of
            print(f"  classified as 'none': outside every grasp (log-density {lp:.0f})")
        else:
            print(f"  classified as {lab!r} (posterior {np.round(p, 3)} over {cl.names})")


if __name__ == "__main__":
    main(*sys.argv[1:2])
