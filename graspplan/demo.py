"""The main job end to end: a hammer on a table, the Panda grasps its handle.

``run_demo()`` loads ``models/hammer.json`` (learned from the synthetic teacher); the Panda
stands on a table (its base on the table top, z = 0) with the hammer lying on the table in front
of it and a block beside the hammer. It selects the best feasible ``handle`` grasp (reachable and
collision-free: the girdle's free rotation resolved by reachability and the scene's collision
checks), checks the motion to it against the scene — the straight joint-space move hits the
block, so OMPL plans around it — and executes exactly that grasp's configurations with ruckig and
the QP controller (its collision limit on; gripper open on the approach, closed at the grasp).
It builds the meshcat scene: robot, table, block, hammer, every cluster, the candidates, the
target and the grasp-frame path, the reach animated.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from graspplan import quaternion as quat
from graspplan._io import atomic_write_text

__all__ = ["DemoResult", "run_demo", "default_model_path", "demo_scene", "HAMMER_POSE",
           "TABLE_HEIGHT", "BLOCK"]

#: [m] the table top: the Panda's base plane (the robot stands on the table).
TABLE_HEIGHT = 0.0
#: A block standing on the table beside the hammer, in the way of the straight joint-space
#: move from home to the pre-grasp: the reach plans around it (OMPL) and keeps its clearance.
BLOCK = {"name": "block", "size": [0.05, 0.12, 0.35], "pose": [0.40, 0.15, 0.175, 1, 0, 0, 0]}
#: The hammer on the table in front of the Panda (the handle's radius lifts the object frame
#: 1.5 cm above the table top), turned 30° about the vertical.
HAMMER_POSE = np.concatenate([[0.45, 0.05, 0.015], quat.from_axis_angle([0, 0, 1.0],
                                                                        np.deg2rad(30))])
_CLOSE_TIME = 0.6  # [s] closing the gripper at the grasp
_RATE = 500.0  # [Hz] the reach's control rate


def default_model_path() -> Path:
    """``models/hammer.json`` of this checkout, or the copy a wheel installs."""
    from graspplan.resources import data_dir

    return data_dir("models") / "hammer.json"


def demo_scene():
    """The demo's :class:`~graspplan.scene.Scene`: the table and the block."""
    from graspplan.scene import Scene

    return Scene.from_dict({"table": TABLE_HEIGHT, "box": [BLOCK]}, source="the demo scene")


@dataclass
class DemoResult:
    """What the demo did."""

    report: dict  #: JSON-safe summary
    html: str | None  #: the static page (None when not built)
    scene: Any  #: None, or the live :class:`~graspplan.viz.meshcat.Scene` (if kept open)


def run_demo(*, model_path=None, robot_name: str = "panda", object_pose=None,
             cluster: str = "handle", candidates: int = 16, seed: int = 0,
             keep_scene: bool = False, build_scene: bool = True, scene=None) -> DemoResult:
    """Select, plan, execute and show one grasp (see the module docstring).

    ``scene`` (a :class:`~graspplan.scene.Scene`) replaces the demo's table and block.
    """
    from graspplan import engine
    from graspplan.menu import GraspMenu
    from graspplan.robot import load_robot

    t0 = time.perf_counter()
    model_path = Path(model_path) if model_path else default_model_path()
    menu = GraspMenu.load(model_path)
    model = menu.model()
    robot = load_robot(robot_name)
    obj_pose = HAMMER_POSE if object_pose is None else np.asarray(object_pose, float)
    sel = engine.make_selector(menu, robot, scene=demo_scene() if scene is None else scene)
    choice = engine.select_grasps(sel, obj_pose, model=str(model_path), clusters=cluster,
                                  n_candidates=candidates, seed=seed, clearance=_VERIFIED)
    res = choice.selection
    report = {"model": str(model_path), "object": model.object, "robot": robot.name,
              "object_pose": [float(x) for x in obj_pose], "cluster": cluster,
              "table": sel.scene.table, "candidates": len(res.candidates),
              "sampled": sum(res.sampled.values()), "select_s": round(res.elapsed, 3)}
    best = res.best
    if best is None:
        report.update(converged=False, reason=res.unreachable.get(cluster, "nothing feasible"))
        return DemoResult(report, None, None)
    trials = _verify(robot, model, res.candidates[:_VERIFIED], obj_pose)
    if trials:  # with MuJoCo: the best-ranked grasp that holds firmly (else that holds)
        order = sorted(range(len(trials)), key=lambda i: (not trials[i]["firm"],
                                                          not trials[i]["holds"], i))
        best = res.candidates[order[0]]
        report["verified"] = {**trials[order[0]], "rank": order[0] + 1}
    else:
        report["verified"] = None
    rep = engine.reach_grasp(choice, best, rate=_RATE, seed=seed, record_every=10).report
    report.update(
        clearance_mm=None if best.clearance is None else float(best.clearance * 1e3),
        penetration_mm=float(best.penetration * 1e3), collision_free=rep.collision_free,
        obstacles=[o.name for o in sel.scene.obstacles], planner=rep.planner,
        planning_time_s=float(rep.planning_time),
        min_clearance_mm=float(rep.min_clearance * 1e3),
        q_goal=[float(x) for x in best.q_goal],
        score=float(best.score), score_parts={k: float(v) for k, v in best.score_parts.items()},
        girdle_angle_deg=None if best.girdle_angle is None else float(np.rad2deg(
            best.girdle_angle)),
        grasp_pose=[float(x) for x in best.grasp_pose], converged=bool(rep.converged),
        reason=rep.reason, position_error_mm=float(rep.position_error * 1e3),
        orientation_error_deg=float(np.rad2deg(rep.orientation_error)),
        duration_s=float(rep.duration), ticks=int(rep.ticks),
        tick_median_us=float(rep.tick_time_median_us),
        peak_velocity_ratio=float(rep.peak_velocity_ratio),
        min_limit_margin=float(rep.min_limit_margin))
    html = scene = None
    if build_scene:
        scene = _build_scene(robot, model, obj_pose, res, rep, sel.scene)
        html = scene.static_html()
        if not keep_scene:
            scene.close()
            scene = None
    report["elapsed_s"] = round(time.perf_counter() - t0, 3)
    return DemoResult(report, html, scene)


#: The demo's best-ranked grasps verified in physics (with MuJoCo), the first that holds
#: firmly executed.
_VERIFIED = 5


def _verify(robot, model, cands, obj_pose) -> list[dict] | None:
    """The candidates verified in physics (:mod:`graspplan.sim`), in their order; None
    without MuJoCo.
    """
    import importlib.util

    if importlib.util.find_spec("mujoco") is None or not model.extra.get("geometry"):
        return None
    from graspplan.model import physical_properties
    from graspplan.sim import Physical, object_from_geometry
    from graspplan.sim.verify import verify_grasps

    ph = physical_properties(model)
    obj = object_from_geometry(model.extra["geometry"],
                               Physical(ph.get("mass"), None if ph.get("com") is None
                                        else tuple(ph["com"]), ph.get("friction")))
    grasps = np.array([c.object_frame_pose for c in cands]).reshape(-1, 7)
    return [r.to_json() for r in verify_grasps(str(robot.source), obj, grasps, obj_pose)]


def _build_scene(robot, model, obj_pose, res, rep, env):
    from graspplan.viz.meshcat import Scene

    scene = Scene()
    try:
        scene.add_robot(robot)
        scene.add_environment(env, table_center=(0.25, 0.0), table_size=(1.3, 1.3))
        scene.add_object(model.extra.get("geometry", []), obj_pose)
        colors = scene.add_clusters(model, obj_pose)
        cands = res.candidates[:12]
        scene.add_grasps(np.array([c.grasp_pose for c in cands]),
                         [colors[c.cluster] for c in cands], size=0.7)
        scene.add_grasps(res.best.grasp_pose[None], ["#e00000"], path="target", size=1.3)
        path = np.array([robot.fk(q)[:3] for q in rep.qs])
        scene.add_path(path)
        t_end = float(rep.ts[-1])
        ts = np.append(rep.ts, t_end + _CLOSE_TIME)
        qs = np.vstack([rep.qs, rep.qs[-1]])
        scene.animate_robot(ts, qs, lambda t: min(max(t - t_end, 0.0) / _CLOSE_TIME, 1.0))
        # the pose shown when the animation is not playing (after it ends): the grasp, closed
        scene.show_robot(rep.q_final, fingers="closed")
        scene.vis["/Cameras/default"].set_transform(
            quat.pose_to_matrix([0.35, 0.0, 0.15, 1, 0, 0, 0]))
        scene.vis["/Cameras/default/rotated/<object>"].set_property("position", [0.75, 0.55, 0.85])
    except BaseException:
        scene.close()
        raise
    return scene


def write_html(path, html: str) -> Path:
    """Write the static page atomically."""
    return atomic_write_text(path, html)
