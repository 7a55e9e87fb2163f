# /// script
# dependencies = ["graspplan"]
# ///
"""An offline reachability study: where the hammer can lie on the table for the Panda to reach it.

For each placement (a grid × headings) and each grasp of the menu, the fraction of sampled
grasps whose grasp and pre-grasp poses are reachable (a girdle's free rotation resolved as the
selector does). Work goes through local processes; ``executor="ray"`` scales it out.

    python examples/06_reachability_study.py [--quick]
"""

import sys

from graspplan import GraspMenu, PlacementGrid, compute_reachability


def main(quick: bool = False) -> None:
    menu = GraspMenu.load("hammer")  # a shipped model, by name
    grid = PlacementGrid(region=(0.3, 0.7, -0.3, 0.3, 0.05),  # xmin xmax ymin ymax z [m]
                         nx=3 if quick else 6, ny=3 if quick else 6, yaws=2 if quick else 4)
    report = compute_reachability(menu, "panda", placements=grid, samples=4 if quick else 16,
                                  executor="process", workers=2)
    for row in report.cluster_summary():
        print(f"{row['name']:8s} {row['type']:6s} reachable {row['mean']:.2f} of sampled grasps; "
              f"at {row['placements_any']:.0%} of placements at least one")
    print(f"menu-weighted reachable fraction, best placement: {report.overall.max():.2f}")


if __name__ == "__main__":
    main(quick="--quick" in sys.argv)
