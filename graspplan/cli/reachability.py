"""``graspplan reachability MODEL.json --robot NAME``: where the object can go on the table.

For every placement of a grid over a table region × K yaws and every cluster of the model, the
fraction of S sampled grasps whose grasp and pre-grasp poses the robot reaches
(:mod:`graspplan.reachability`). Prints a per-cluster table and the overall map, writes a JSON
report (``-o``) and, only when asked (``--plot MAP.png``), a heatmap PNG per cluster plus an
overall one. Exit codes: 0 done, 2 bad input (nothing written).
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

from graspplan.cli import MAX_PREGRASP_OFFSET, add_json_flag, emit
from graspplan.errors import InputError

__all__ = ["register", "parse_region", "parse_count"]

def parse_region(text: str, *, what: str = "--region"
                 ) -> tuple[float, float, float, float, float]:
    """``"xmin xmax ymin ymax z"`` [m] (spaces or commas) → 5 floats, validated."""
    parts = text.replace(",", " ").split()
    if len(parts) != 5:
        raise InputError(f"{what}: expected 5 numbers 'xmin xmax ymin ymax z' (metres), "
                         f"got {len(parts)}: {text!r}")
    try:
        x0, x1, y0, y1, z = (float(p) for p in parts)
    except ValueError as e:
        raise InputError(f"{what}: not a number in {text!r}: {e}") from None
    vals = (x0, x1, y0, y1, z)
    if not all(math.isfinite(v) for v in vals):
        raise InputError(f"{what}: NaN or inf in {text!r}")
    return vals


def parse_count(text, *, what: str, lo: int = 1, hi: int = 100_000) -> int:
    """An integer in ``[lo, hi]`` from the command line, or an :class:`InputError` naming it."""
    try:
        v = int(str(text).strip())
    except ValueError:
        raise InputError(f"{what}: expected an integer, got {text!r}") from None
    if not lo <= v <= hi:
        raise InputError(f"{what}: must be between {lo} and {hi}, got {v}")
    return v


#: The defaults of :mod:`graspplan.reachability`, restated so that building the parser does not
#: import the study (and Pinocchio); tests/test_hardening.py checks that they agree.
DEFAULT_REGION = (0.2, 0.8, -0.5, 0.5, 0.05)
DEFAULT_GRID = (8, 8)
DEFAULT_YAWS = 4
DEFAULT_SAMPLES = 16
from graspplan.engine import PREGRASP_OFFSET  # noqa: E402  [m] the one default


def register(sub) -> None:
    """Add the ``reachability`` command to the ``graspplan`` subparsers."""
    from graspplan.parallel import EXECUTORS

    region = " ".join(f"{v:g}" for v in DEFAULT_REGION)
    p = sub.add_parser(
        "reachability", help="reachable fraction of each grasp over object placements",
        description="For each object placement (a grid over a table region x K yaws about the "
                    "vertical) and each cluster of the model, the fraction of S sampled grasps "
                    "(a girdle's free angle resolved as the selector does) whose pre-grasp and "
                    "grasp poses the robot reaches inside its joint limits. Prints the tables, "
                    "writes a JSON report (-o) and, with --plot, heatmaps.")
    p.add_argument("model", help="affordance-model JSON file")
    p.add_argument("--robot", required=True,
                   help="robot name (robots/NAME.toml) or .toml path (required)")
    p.add_argument("--object", default=None,
                   help="object name, when MODEL holds several (default: its only object)")
    p.add_argument("--base", metavar="POSE", default=None,
                   help='robot base in the world "x y z qw qx qy qz" (default: the origin)')
    p.add_argument("--region", metavar="REGION", default=region,
                   help=f'table region "xmin xmax ymin ymax z" [m] in the world; z is the '
                        f'height of the object frame (default "{region}" m)')
    p.add_argument("--grid", nargs=2, metavar=("NX", "NY"),
                   default=[str(v) for v in DEFAULT_GRID],
                   help=f"grid points along x and y (default {DEFAULT_GRID[0]} "
                        f"{DEFAULT_GRID[1]})")
    p.add_argument("--yaws", default=str(DEFAULT_YAWS), metavar="K",
                   help="object headings evenly spaced over a full turn about the world "
                        "vertical (default %(default)s)")
    p.add_argument("--samples", default=str(DEFAULT_SAMPLES), metavar="S",
                   help="sampled grasps per cluster and placement (default %(default)s)")
    p.add_argument("--seed", default="0",
                   help="random seed of the per-placement samples (default %(default)s)")
    p.add_argument("--pregrasp-offset", type=float, default=PREGRASP_OFFSET, metavar="M",
                   help="pre-grasp back-off along the approach axis [m] "
                        f"(default {PREGRASP_OFFSET:g} m)")
    p.add_argument("--workers", default=None, metavar="N",
                   help="parallel workers (default: the CPUs available to this process)")
    p.add_argument("--executor", choices=[e for e in EXECUTORS], default="process",
                   help="where the rows run: process (default: local processes), serial, or "
                        "ray (RAY_ADDRESS, else a local Ray)")
    p.add_argument("--table", type=float, default=None, metavar="Z",
                   help="table-top height [m] in the world: grasps are then collision-checked "
                        "(overrides the scene's table; default: no table)")
    p.add_argument("--scene", default=None, metavar="FILE.toml",
                   help="scene TOML (table, obstacles; see docs/scene-format.md): grasps are "
                        "then collision-checked, the object at each placement "
                        "(default: no scene, IK only)")
    p.add_argument("--method", choices=["fast", "plain"], default="fast",
                   help="fast batched IK check (default) or the plain selector-style IK")
    p.add_argument("-o", "--output", default=None, metavar="REPORT.json",
                   help="write the JSON report here (default: not written)")
    p.add_argument("--plot", default=None, metavar="MAP.png",
                   help="write heatmaps MAP-CLUSTER.png and MAP-overall.png (default: none)")
    p.add_argument("--no-plot", action="store_true",
                   help="write no heatmaps (the default; accepted so that older scripts run)")
    add_json_flag(p)
    p.set_defaults(func=run)


def _check_folder(path: str, what: str) -> Path:
    """:func:`graspplan.cli.check_output_path`, the message naming the argument."""
    from graspplan.cli import check_output_path

    try:
        return check_output_path(path)
    except InputError as e:
        raise InputError(f"{what}: {e}") from None


class _Progress:
    """A one-line progress display on a terminal (stderr)."""

    def __init__(self, total_queries: int):
        self.t0 = time.perf_counter()
        self.total = total_queries

    def __call__(self, done: int, total: int) -> None:
        dt = time.perf_counter() - self.t0
        q = self.total * done / total
        rate = q / dt if dt > 0 else 0.0
        eta = (total - done) * dt / done if done else 0.0
        sys.stderr.write(f"\r  reachability: {done}/{total} rows, {q:.0f} queries, "
                         f"{rate:.0f}/s, {dt:.1f} s (eta {eta:.0f} s)   ")
        if done == total:
            sys.stderr.write("\n")
        sys.stderr.flush()


def _collision_line(report) -> str:
    if report.scene is None:
        return "reachable = IK solutions inside the joint limits (no scene: no collision checks)"
    sc = report.scene
    parts = [f"table at z {sc['table']:g} m" if sc.get("table") is not None else "no table",
             f"{len(sc.get('obstacles', []))} obstacles",
             "the object at each placement" if report.object_in_scene
             else "no object geometry in the model"]
    return (f"reachable = IK solutions that are collision-free ({', '.join(parts)}; pre-grasp, "
            f"grasp and {report.approach_waypoints} approach waypoints checked)")


def _table(report) -> str:
    g = report.placements
    lines = [
        f"{report.object} on {report.robot}: {g.n_placements} placements "
        f"({g.nx} x {g.ny} grid over x {g.region[0]:.2f}..{g.region[1]:.2f} m, "
        f"y {g.region[2]:.2f}..{g.region[3]:.2f} m, z {g.region[4]:.3g} m; {g.yaws} yaws) "
        f"x {len(report.clusters)} clusters x {report.samples} grasps = {report.n_queries} "
        f"queries in {report.elapsed:.1f} s ({report.n_queries / max(report.elapsed, 1e-9):.0f}"
        f"/s, {report.workers} {report.executor} worker{'s' if report.workers != 1 else ''})",
        _collision_line(report),
        "",
        f"{'cluster':12s} {'type':7s} {'weight':>6s} {'reachable':>9s} {'placements: any':>16s} "
        f"{'all':>5s}",
    ]
    for r in report.cluster_summary():
        lines.append(f"{r['name']:12s} {r['type']:7s} {r['weight']:6.3f} {r['mean']:9.2f} "
                     f"{r['placements_any']:16.2f} {r['placements_all']:5.2f}")
    ov = report.overall
    lines.append(f"{'overall':12s} {'(menu weights)':14s} {ov.mean():9.2f} "
                 f"{(ov > 0).mean():16.2f} {(ov >= 1).mean():5.2f}")
    lines += ["", f"overall reachable fraction, mean over {g.yaws} yaw{'s' if g.yaws > 1 else ''}"
              f" (rows y [m], columns x [m]):",
              "  y \\ x " + " ".join(f"{x:5.2f}" for x in g.xs)]
    m = ov.mean(axis=0)
    for iy in range(g.ny - 1, -1, -1):
        lines.append(f"  {g.ys[iy]:5.2f} " + " ".join(f"{v:5.2f}" for v in m[iy]))
    return "\n".join(lines)


def run(args) -> int:
    from graspplan._io import atomic_write_files
    from graspplan.menu import GraspMenu
    from graspplan.quaternion import parse_pose
    from graspplan.reachability import (
        PlacementGrid,
        check_reachability_size,
        compute_reachability,
        heatmap_paths,
        plot_heatmaps,
    )
    from graspplan.robot import load_robot

    # ---- validate everything before any work, so bad input writes nothing
    region = parse_region(args.region)
    nx = parse_count(args.grid[0], what="--grid NX", hi=1000)
    ny = parse_count(args.grid[1], what="--grid NY", hi=1000)
    yaws = parse_count(args.yaws, what="--yaws", hi=360)
    samples = parse_count(args.samples, what="--samples", hi=10_000)
    seed = parse_count(args.seed, what="--seed", lo=0, hi=2**63 - 1)
    workers = None if args.workers is None else parse_count(args.workers, what="--workers",
                                                            hi=4096)
    if not (math.isfinite(args.pregrasp_offset)
            and 0 <= args.pregrasp_offset <= MAX_PREGRASP_OFFSET):
        raise InputError(f"--pregrasp-offset must be in [0, {MAX_PREGRASP_OFFSET:g}] m, got "
                         f"{args.pregrasp_offset}")
    try:
        grid = PlacementGrid(region=region, nx=nx, ny=ny, yaws=yaws)
    except InputError as e:
        raise InputError(f"--region / --grid: {e}") from None
    out = _check_folder(args.output, "-o/--output") if args.output else None
    if args.plot is not None and args.no_plot:
        raise InputError(f"--plot {args.plot} and --no-plot contradict each other: pass one")
    plot = None if args.plot is None else _check_folder(args.plot, "--plot")
    if plot is not None and plot.suffix.lower() not in ("", ".png"):
        raise InputError(f"--plot: expected a .png file name, got {args.plot!r}")
    if plot is not None:
        try:
            import matplotlib  # noqa: F401
        except ImportError:
            raise InputError("--plot needs matplotlib: try 'pip install graspplan[plot]' "
                             "(or leave out --plot)") from None
    if args.table is not None and not math.isfinite(args.table):
        raise InputError(f"--table: must be a finite height [m], got {args.table}")
    scene = None
    if args.scene is not None:
        from graspplan.scene import Scene

        scene = Scene.load(args.scene)
    menu = GraspMenu.load(args.model)
    name = menu.model(args.object).object
    try:  # before the robot is loaded and anything allocated
        check_reachability_size(len(menu.cluster_names(name)), grid.n_placements, samples)
    except InputError as e:
        raise InputError(f"--grid {nx} {ny} --yaws {yaws} --samples {samples}: {e}") from None
    robot = load_robot(args.robot)
    if args.base is not None:
        robot = robot.at_base(parse_pose(args.base, what="--base"))

    progress = None
    if not args.json and sys.stderr.isatty():
        progress = _Progress(grid.n_placements * samples * len(menu.cluster_names(name)))
    report = compute_reachability(
        menu, robot, obj=name, placements=grid, samples=samples, seed=seed,
        executor=args.executor, workers=workers, method=args.method,
        pregrasp_offset=args.pregrasp_offset, progress=progress, scene=scene, table=args.table)

    # ---- render everything, then write each file atomically
    obj = {"model": args.model, **report.to_dict()}
    files: dict[str, bytes | str] = {}  # path -> PNG bytes or JSON text
    if plot is not None:
        paths = heatmap_paths(report, plot)
        pngs = plot_heatmaps(report)
        files.update({str(paths[k]): v for k, v in pngs.items()})
    import json

    heatmaps = list(files)
    if out is not None:
        obj["report"] = str(out)
        report_obj = {k: v for k, v in obj.items() if k != "report"}
        files = {str(out): json.dumps(report_obj, indent=1, allow_nan=False) + "\n", **files}
    atomic_write_files(files)  # all or none
    obj["heatmaps"] = heatmaps
    text = _table(report)
    if out is not None:
        text += f"\nreport: {out}"
    if files:
        text += "\nheatmaps: " + ", ".join(files)
    emit(args, obj, text)
    return 0
