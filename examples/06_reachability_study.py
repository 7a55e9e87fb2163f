# /// script
# dependencies = ["graspplan"]
# ///
"""An offline reachability study: where the hammer can lie on the table for the Panda to reach it.

For each placement (a grid × headings) and each grasp of the menu, the fraction of sampled
grasps whose grasp and pre-grasp poses are reachable (a girdle's free rotation resolved as the
selector does). Work goes through local processes; ``executor="ray"`` scales it out.

    python examples/06_reachability_study.py [--quick] [--robot NAME]

``--robot``: any shipped robot — ``panda`` (default), ``ur5``, ``xarm7``, ``kinova_jaco2``
(continuous joints), ``z1`` (a jaw gripper) — or a robot file.
"""

import sys

from graspplan import GraspMenu, PlacementGrid, compute_reachability


def main(quick: bool = False, robot: str = "panda") -> None:
    menu = GraspMenu.load("hammer")  # a shipped model, by name
    grid = PlacementGrid(region=(0.3, 0.7, -0.3, 0.3, 0.05),  # xmin xmax ymin ymax z [m]
                         nx=3 if quick else 6, ny=3 if quick else 6, yaws=2 if quick else 4)
    report = compute_reachability(menu, robot, placements=grid, samples=4 if quick else 16,
                                  executor="process", workers=2)
    for row in report.cluster_summary():
        print(f"{row['name']:8s} {row['type']:6s} reachable {row['mean']:.2f} of sampled grasps; "
              f"at {row['placements_any']:.0%} of placements at least one")
    print(f"menu-weighted reachable fraction, best placement: {report.overall.max():.2f}")


if __name__ == "__main__":
    args = sys.argv[1:]
    main(quick="--quick" in args,
         robot=args[args.index("--robot") + 1] if "--robot" in args[:-1] else "panda")
