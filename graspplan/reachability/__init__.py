"""Offline reachability checks: where an object can be placed so that its grasps are reachable.

For each object **placement** (a grid over a table region × K yaws about the world vertical) and
each cluster of the object's grasp menu, the fraction of S sampled grasps that the robot can
reach, with the selector's criterion (:mod:`graspplan.selector`), the one approach rule of
:func:`~graspplan.robot.ik.solve_approach_batch`: the **pre-grasp** pose (backed off
``pregrasp_offset`` along the grasp frame's −z) and the **grasp** pose both have an IK solution
inside the joint limits, the grasp IK seeded from the pre-grasp solution and no joint more than
``max_joint_step`` away from it; with a scene, the straight approach's waypoints are solved as
:func:`~graspplan.robot.ik.solve_approach_path` does (each seeded between the two ends'
solutions) and every configuration must be collision-free. (Without a scene the waypoints are
not solved: the selector, which always has a scene, solves them too.) The seeds differ (warm
starts along a row, below), the rule does not. A sample of a **girdle** cluster is reachable when
some angle of a ``sweep``-angle turn about the cluster's free axis (object frame, through the
grasp point) is; a Watson sample is checked as sampled. One such check is a **query**.

Determinism
-----------
Samples are seeded **per placement**: placement ``p`` (index ``(yaw * ny + iy) * nx + ix``)
draws its S grasps of every cluster, in menu order, from
``default_rng(SeedSequence(seed, spawn_key=(p,)))``. The work unit is :data:`ROWS_PER_UNIT`
**rows** of placements (one yaw, one y, every x; solved in one batch): the IK warm-starts each
placement from the previous one along its row, and every search is bounded by iteration and
restart counts (never by wall-clock time), so the results depend only on the problem — not on
the executor (serial, processes, Ray) nor on the number of workers.

The fast path (``method="fast"``, the default)
---------------------------------------------
1. A vectorised, conservative workspace prefilter over every sample × angle × placement of the
   unit at once: the origin of the grasp frame's parent joint is fixed by the target pose, and
   it is never farther from the shoulder circle than the sum of the link offsets in between
   (triangle inequality), for the grasp and the pre-grasp pose. Nothing reachable is removed.
2. The IK core of :mod:`graspplan.robot.ik` (:func:`~graspplan.robot.ik.ik_step`, the step
   of :func:`~graspplan.robot.ik.solve_ik` and every other IK) over all of a row's candidates
   at once, as lanes on the
   batched chain of :mod:`graspplan.robot.kinematics` (one forward-kinematics / Jacobian
   evaluation per iteration for the whole batch, exactly Pinocchio's kinematics).
3. Warm starts: a query first tries the girdle angle that worked for the same sample index at
   the previous placement of the row, seeded from that pre-grasp solution; otherwise the angle
   whose pose is nearest one of a fixed library of configurations, seeded from it. Restarts use
   the home configuration (the selector's first seed), then the next nearest library
   configurations (instead of uniform random ones). A query stops at
   its first reachable angle; the remaining angles of the unresolved queries are then tried all
   at once.

Collisions
----------
With a ``scene`` (a :class:`graspplan.scene.Scene`: obstacles, a table) or a ``table`` height, a
query is reachable only when one of its candidates is also collision-free: the object is in the
scene at each placement (the model file's ``geometry``), the approach is solved at waypoints
every <= 5 mm of hand travel (:func:`~graspplan.robot.ik.approach_waypoints`: 19 for 0.10 m),
each seeded between the pre-grasp and grasp solutions, on their IK branch, and
:meth:`~graspplan.robot.collision.CollisionChecker.is_free` must hold at the grasp, the
pre-grasp and every waypoint (checked as soon as each is solved). A contact ends the candidate
(no further seeds); the query's other candidates (girdle angles) are still tried.

``method="plain"`` runs the slow reference instead (:func:`plain_check`: the pre-grasp by
``solve_ik`` with random restarts, then the same approach rule, every angle of the sweep in
turn).

Layout: :mod:`~graspplan.reachability.grid` (placements), :mod:`~graspplan.reachability.report`
(the report), ``_solver`` (the work units); the heatmaps are drawn by
:mod:`graspplan.viz.plots`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from concurrent.futures import Executor, as_completed
from pathlib import Path

import numpy as np

from graspplan.errors import InputError
from graspplan.menu import GraspMenu
from graspplan.model import AffordanceModel
from graspplan.reachability._solver import ReachabilityTask, plain_check, run_rows
from graspplan.reachability.grid import (
    DEFAULT_GRID,
    DEFAULT_REGION,
    DEFAULT_YAWS,
    PlacementGrid,
)
from graspplan.reachability.report import ReachabilityReport
from graspplan.robot.ik import PREGRASP_OFFSET, approach_waypoints
from graspplan.robot.robot import Robot, load_robot
from graspplan.scene import Scene

__all__ = [
    "MAX_REACHABILITY_CHECKS",
    "check_reachability_size",
    "DEFAULT_REGION",
    "DEFAULT_GRID",
    "DEFAULT_YAWS",
    "DEFAULT_SAMPLES",
    "METHODS",
    "PlacementGrid",
    "ReachabilityReport",
    "compute_reachability",
    "plain_check",
    "plot_heatmaps",
    "heatmap_paths",
    "write_heatmaps",
]

#: Sampled grasps per cluster and placement.
DEFAULT_SAMPLES = 16
#: ``method`` values of :func:`compute_reachability`.
METHODS = ("fast", "plain")
#: Rows of placements per work unit (solved in one batch; fixed, so that the results do not
#: depend on the executor or the number of workers).
ROWS_PER_UNIT = 8


def _robot_path(robot: Robot | str) -> tuple[Robot, str]:
    r = robot if isinstance(robot, Robot) else load_robot(robot)
    return r, str(r.source)


#: The most grasp checks (clusters × placements × yaws × samples) one study may ask for: its
#: table of answers is one byte each (100 MB here), and at ~1 ms a check it runs ~1 CPU-day.
MAX_REACHABILITY_CHECKS = 10**8


def check_reachability_size(clusters: int, placements: int, samples: int) -> int:
    """The number of grasp checks of a study, refused above :data:`MAX_REACHABILITY_CHECKS`.

    Checked before anything is allocated (the counts are bounded one by one too, but their
    product is what the table of answers takes).

    Raises
    ------
    InputError
        Naming the product and the options that lower it.
    """
    n = int(clusters) * int(placements) * int(samples)
    if n > MAX_REACHABILITY_CHECKS:
        raise InputError(f"{clusters} clusters × {placements} placements × {samples} samples = "
                         f"{n:.3g} grasp checks; at most {MAX_REACHABILITY_CHECKS:.3g}: lower "
                         "--grid, --yaws or --samples (or pick --object with fewer clusters)")
    return n


def compute_reachability(
    menu,
    robot: Robot | str,
    *,
    obj: str | None = None,
    placements: PlacementGrid | None = None,
    samples: int = DEFAULT_SAMPLES,
    seed: int = 0,
    executor: str | Executor = "process",
    workers: int | None = None,
    method: str = "fast",
    pregrasp_offset: float = PREGRASP_OFFSET,
    sweep: int = 16,
    attempts: int = 6,
    plain_restarts: int = 6,
    plain_stream: int = 1,
    progress: Callable[[int, int], None] | None = None,
    scene=None,
    table: float | None = None,
) -> ReachabilityReport:
    """Reachable fraction of every cluster's sampled grasps at every placement.

    Parameters
    ----------
    menu : GraspMenu, AffordanceModel or path of a model file
    robot : Robot or str
        A robot (its :attr:`~graspplan.robot.Robot.base` applies) or a name / ``.toml`` path.
    obj : str, optional
        The object, when the menu holds several.
    placements : PlacementGrid, optional
        Defaults to ``PlacementGrid()`` (an 8 × 8 grid over x 0.2–0.8 m, y −0.5–0.5 m,
        z 0.05 m, 4 yaws).
    samples : int
        Sampled grasps per cluster and placement.
    seed : int
        Root of the per-placement seeds (module docstring).
    executor : {"process", "serial", "ray"} or concurrent.futures.Executor
        Where the rows go (:func:`graspplan.parallel.make_executor`), or an executor to use as
        is (it is not shut down).
    workers : int, optional
        Workers of a new executor (default: the CPUs available).
    method : {"fast", "plain"}
    pregrasp_offset : float
        [m] pre-grasp back-off along the approach axis.
    sweep : int
        Girdle angles per sample (over the full turn).
    attempts : int
        Fast path: seeds per candidate (the warm seed, then library configurations).
    plain_restarts : int
        Plain path: random IK restarts per pre-grasp pose (the selector's default 6).
    plain_stream : int
        Plain path: the restarts of placement ``p`` come from
        ``SeedSequence(seed, spawn_key=(p, plain_stream))`` (another stream, same samples).
    progress : callable, optional
        Called as ``progress(done_rows, total_rows)`` as rows complete.
    scene : graspplan.scene.Scene, optional
        Obstacles (and a table) in the world. With a scene or a ``table``, a query is
        reachable only when a candidate is also collision-free
        (:class:`~graspplan.robot.collision.CollisionChecker`) at its pre-grasp and grasp
        configurations and at approach waypoints solved every <= 5 mm of hand travel
        (:func:`~graspplan.robot.ik.approach_waypoints`); the object is in the scene at each
        placement (the model file's ``geometry``, when it has one).
    table : float, optional
        [m] table-top height (overrides the scene's ``table``).

    Returns
    -------
    ReachabilityReport
    """
    from graspplan.parallel import EXECUTORS, make_executor

    t0 = time.perf_counter()
    if isinstance(menu, AffordanceModel):
        menu = GraspMenu(menu)
    elif not isinstance(menu, GraspMenu):
        menu = GraspMenu.load(menu)
    placements = PlacementGrid() if placements is None else placements
    if int(samples) != samples or samples < 1:
        raise InputError(f"samples must be an integer >= 1, got {samples!r}")
    if method not in METHODS:
        raise InputError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
    if not (math.isfinite(pregrasp_offset) and pregrasp_offset >= 0):
        raise InputError(f"pregrasp_offset must be >= 0 m, got {pregrasp_offset}")
    if int(sweep) != sweep or sweep < 1:
        raise InputError(f"sweep must be an integer >= 1, got {sweep!r}")
    if int(attempts) != attempts or attempts < 1:
        raise InputError(f"attempts must be an integer >= 1, got {attempts!r}")
    if isinstance(executor, str) and executor not in EXECUTORS:
        raise InputError(f"unknown executor {executor!r}; choose one of {', '.join(EXECUTORS)}")
    if scene is not None and not isinstance(scene, Scene):
        raise InputError(f"scene: expected a graspplan.scene.Scene, got {type(scene).__name__}")
    if table is not None and not math.isfinite(float(table)):
        raise InputError(f"table: must be a finite height [m], got {table!r}")
    collide = scene is not None or table is not None
    if collide:
        scene = (scene or Scene()) if table is None else (scene or Scene()).with_table(
            float(table))
    robot, path = _robot_path(robot)
    name = menu.model(obj).object
    geometry = menu.model(name).extra.get("geometry") if collide else None
    mix = menu.mixture(name)
    names = tuple(menu.cluster_names(name))
    check_reachability_size(len(names), placements.n_placements, int(samples))
    specs = menu.cluster_specs(name)
    task = ReachabilityTask(
                 robot_path=path, base=tuple(float(v) for v in robot.base), mixture=mix,
                 clusters=tuple(range(len(names))),
                 free_axes=tuple(c.free_axis for c in specs), placements=placements,
                 samples=int(samples), seed=int(seed), method=method,
                 pregrasp_offset=float(pregrasp_offset), sweep=int(sweep),
                 checker_opts=(("attempts", int(attempts)),), plain_restarts=int(plain_restarts),
                 plain_stream=int(plain_stream), scene=scene,
                 object_geometry=tuple(geometry) if geometry else None,
                 waypoints=approach_waypoints(pregrasp_offset) if collide else 0)
    rows = [(k, iy) for k in range(placements.yaws) for iy in range(placements.ny)]
    reach = np.zeros((len(names), placements.yaws, placements.ny, placements.nx, samples), bool)
    stats: dict[str, int] = {}

    units = [tuple(rows[i:i + ROWS_PER_UNIT]) for i in range(0, len(rows), ROWS_PER_UNIT)]

    def run(ex):
        futs = [ex.submit(run_rows, task, unit) for unit in units]
        done = 0
        for f in as_completed(futs):
            res, st = f.result()
            for k, iy, r in res:
                reach[:, k, iy] = r
            for key, v in st.items():
                stats[key] = stats.get(key, 0) + v
            done += len(res)
            if progress is not None:
                progress(done, len(rows))

    if isinstance(executor, Executor):
        kinds = {"ProcessPoolExecutor": "process", "SerialExecutor": "serial",
                 "_RayExecutor": "ray"}
        kind = kinds.get(type(executor).__name__, type(executor).__name__)
        n_workers = int(getattr(executor, "_max_workers", 0) or workers or 0)
        if kind == "serial":
            n_workers = 1
        run(executor)
    else:
        kind = executor
        from graspplan.parallel import default_workers

        n_workers = 1 if executor == "serial" else (workers or default_workers())
        with make_executor(executor, workers) as ex:
            run(ex)
    w = np.array([c.weight for c in specs], float)
    return ReachabilityReport(
        object=name, robot=robot.name, base=np.array(robot.base), clusters=names,
        cluster_types=tuple(c.type for c in specs), weights=w / w.sum(),
        placements=placements, samples=int(samples), reachable=reach, seed=int(seed),
        method=method, pregrasp_offset=float(pregrasp_offset), sweep=int(sweep),
        elapsed=time.perf_counter() - t0, executor=kind, workers=n_workers, stats=stats,
        scene=None if scene is None else scene.to_dict(), object_in_scene=bool(geometry),
        approach_waypoints=task.waypoints)


# ============================================================================================
# Heatmaps (drawn by graspplan.viz.plots)
# ============================================================================================
def heatmap_paths(report: ReachabilityReport, path: str | Path) -> dict[str, Path]:
    """The PNG of each cluster (and ``overall``) for a ``--plot`` path ``DIR/STEM.png``.

    See :func:`graspplan.viz.plots.reachability_heatmap_paths`.
    """
    from graspplan.viz.plots import reachability_heatmap_paths

    return reachability_heatmap_paths(report, path)


def plot_heatmaps(report: ReachabilityReport) -> dict[str, bytes]:
    """PNG heatmaps of the reachable fraction, ``{cluster or "overall": PNG bytes}``.

    See :func:`graspplan.viz.plots.plot_reachability_heatmaps`.
    """
    from graspplan.viz.plots import plot_reachability_heatmaps

    return plot_reachability_heatmaps(report)


def write_heatmaps(report: ReachabilityReport, path: str | Path) -> dict[str, Path]:
    """Render every heatmap, then write each atomically next to ``path``.

    See :func:`graspplan.viz.plots.write_reachability_heatmaps`.
    """
    from graspplan.viz.plots import write_reachability_heatmaps

    return write_reachability_heatmaps(report, path)
