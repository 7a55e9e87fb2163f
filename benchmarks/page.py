"""The static page's size and the time to draw the robot: light meshes against whole ones.

For each arm, a meshcat scene with only the robot (``Scene.add_robot``), its page written by
``Scene.static_html``: the page's bytes, and the median wall-clock time of drawing the robot and
writing the page (``--repeat`` runs; the first run of the light meshes reads and decimates each
mesh file, later runs reuse them), with the whole meshes (Pinocchio's own MeshcatVisualizer,
``full_meshes=True``) and the light ones (:mod:`graspplan.viz.meshes`) side by side.

Run: ``.venv/bin/python benchmarks/page.py [--robots panda ur5] [--repeat 3]``.
"""

from __future__ import annotations

import argparse
import statistics
import time


def measure(robot_name: str, full: bool, repeat: int) -> tuple[int, float, float]:
    """(page bytes, first run [s], median of the runs [s])."""
    from graspplan.robot import load_robot
    from graspplan.viz.meshcat import Scene
    from graspplan.viz.meshes import light_visual_mesh

    light_visual_mesh.cache_clear()
    robot = load_robot(robot_name)
    times, size = [], 0
    for _ in range(repeat):
        with Scene() as scene:
            t0 = time.perf_counter()
            scene.add_robot(robot, full_meshes=full)
            size = len(scene.static_html().encode())
            times.append(time.perf_counter() - t0)
    return size, times[0], statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", nargs="+", default=["panda", "ur5", "xarm7", "z1",
                                                     "kinova_jaco2"])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    print(f"{'robot':14s} {'whole MB':>9s} {'light MB':>9s} {'ratio':>6s}   "
          f"{'whole s (median)':>16s} {'light s first/median':>21s}")
    for name in args.robots:
        fs, _, ft = measure(name, True, args.repeat)
        ls, l0, lt = measure(name, False, args.repeat)
        print(f"{name:14s} {fs / 1e6:9.2f} {ls / 1e6:9.2f} {fs / ls:5.1f}x   {ft:16.2f} "
              f"{l0:10.2f} / {lt:8.2f}")


if __name__ == "__main__":
    main()
