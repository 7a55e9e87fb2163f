"""``graspplan verify``: do grasps hold the object in physics (MuJoCo, :mod:`graspplan.sim`)?

Two forms:

- ``graspplan verify GRASPS.csv --robot NAME --object-mesh FILE [--scale S] [--mass KG]
  [--com X Y Z] [--friction MU] [--workers N] [--executor process|ray|serial] --json``: the
  grasps of a demonstrations CSV (object frame), in input order;
- ``graspplan verify MODEL.json --robot NAME --object-pose POSE [-n K] [--table Z] …``: the
  ``K`` best grasps ``select`` returns for the object at that pose, verified there.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from graspplan.cli import (
    MAX_CANDIDATES,
    MAX_WORKERS,
    add_json_flag,
    bounded_float,
    bounded_int,
    emit,
)
from graspplan.errors import InputError

__all__ = ["register", "run", "add_physics_arguments", "physics_object", "protocol_json"]


def add_physics_arguments(p: argparse.ArgumentParser, *, mesh: bool = True) -> None:
    """``--object-mesh`` (optional), ``--scale``, ``--mass``, ``--com``, ``--friction``,
    ``--workers``, ``--executor``: the object's physics and where the trials run.
    """
    if mesh:
        p.add_argument("--object-mesh", metavar="FILE", default=None,
                       help="the object's mesh (OBJ / STL / …, object frame; decomposed into "
                            "convex parts with coacd, cached)")
    p.add_argument("--scale", type=bounded_float(0.0, 1e6, name="scale", lo_open=True),
                   default=None, metavar="S",
                   help="mesh units × S = metres (default: the model's object_mesh.scale, "
                        "else 1)")
    p.add_argument("--mass", type=bounded_float(0.0, 1e4, name="mass", lo_open=True),
                   default=None, metavar="KG",
                   help="object mass [kg] (default: the model's physical.mass, else "
                        "500 kg/m³ × the geometry's volume)")
    p.add_argument("--com", type=bounded_float(-1e3, 1e3, name="com"), nargs=3, default=None,
                   metavar=("X", "Y", "Z"),
                   help="centre of mass [m], object frame (default: the model's physical.com, "
                        "else uniform density over the geometry)")
    p.add_argument("--friction", type=bounded_float(0.0, 10.0, name="friction", lo_open=True),
                   default=None, metavar="MU",
                   help="finger–object Coulomb friction (default: the model's "
                        "physical.friction, else 0.5)")
    p.add_argument("--workers", type=bounded_int(1, MAX_WORKERS, name="workers"), default=None,
                   metavar="N", help="parallel workers (default: the CPUs available)")
    p.add_argument("--executor", choices=("process", "serial", "ray"), default="process",
                   help="where the trials run (default %(default)s; the results are the same "
                        "bytes whatever the executor and the number of workers)")


def physics_object(args, model=None):
    """The :class:`~graspplan.sim.objects.ObjectBody` of parsed ``args`` (and a model):
    ``--object-mesh``, else the model's ``object_mesh``, else its ``geometry``; the physical
    properties of the model file overridden by ``--mass`` / ``--com`` / ``--friction``.
    """
    from graspplan.model import object_mesh_path, physical_properties
    from graspplan.sim.objects import Physical, object_from_geometry, object_from_mesh

    base = Physical()
    if model is not None:
        ph = physical_properties(model)
        base = Physical(ph.get("mass"), None if ph.get("com") is None else tuple(ph["com"]),
                        ph.get("friction"),
                        None if ph.get("inertia") is None else
                        tuple(tuple(r) for r in ph["inertia"]))
    try:
        over = Physical(args.mass, None if args.com is None else tuple(args.com), args.friction)
    except InputError as e:
        raise InputError(f"--{e}") from None
    phys = base.merged(over)
    mesh = getattr(args, "object_mesh", None)
    scale = args.scale
    if mesh is None and model is not None:
        found = object_mesh_path(model)
        if found is not None:
            mesh, scale = found[0], found[1] if scale is None else scale
    if mesh is not None:
        return object_from_mesh(mesh, 1.0 if scale is None else float(scale), phys)
    if model is None:
        raise InputError("--object-mesh FILE is required: the object's shape (a model file "
                         "carries its own geometry)")
    geo = model.extra.get("geometry")
    if not geo:
        raise InputError(f"{model.source}: the model has no geometry and no object_mesh; give "
                         "--object-mesh FILE")
    return object_from_geometry(geo, phys, source=f"{model.source}: geometry")


def object_json(obj, mesh_scale: float | None = None) -> dict:
    """The object's description echoed in reports (the mesh path included)."""
    return {"source": obj.source, "mass_kg": obj.mass, "com": [float(x) for x in obj.com],
            "inertia": [[float(x) for x in r] for r in obj.inertia], "friction": obj.friction,
            "convex_parts": len(obj.parts), **({} if mesh_scale is None else
                                              {"scale": mesh_scale})}


def protocol_json(protocol) -> dict:
    """The protocol's parameters (SI units) for reports."""
    from dataclasses import asdict

    return {k: (float(v) if isinstance(v, float) else v) for k, v in asdict(protocol).items()}


def register(sub) -> None:
    """Add the ``verify`` command to the ``graspplan`` subparsers."""
    from graspplan.cli.select import add_selection_arguments

    p = sub.add_parser(
        "verify", help="do grasps hold the object in physics (MuJoCo)?",
        description="Close the robot's simulated hand on the object at each grasp (the object "
                    "floating), then lift, shake along the approach axis, swing about the "
                    "closing axis and hold: per grasp whether it holds, whether it holds "
                    "firmly, the slip, the rotation, the closed width, the contact's centre of "
                    "pressure on each pad, and where and why the object was lost. Needs "
                    "'pip install graspplan[sim]'.")
    p.add_argument("input", metavar="GRASPS.csv|MODEL.json",
                   help="object-frame grasp poses (the demonstrations CSV), or an "
                        "affordance model whose selected grasps are verified")
    p.add_argument("--robot", required=True, help="robot name (robots/NAME.toml) or .toml path")
    p.add_argument("--object", default=None, help="object name, when MODEL is a folder")
    add_selection_arguments(p)  # --object-pose, --table, --object-mesh, --seed, …
    p.add_argument("-n", "--top", type=bounded_int(1, MAX_CANDIDATES, name="top"), default=5,
                   metavar="K", help="MODEL: the K best grasps of select (default %(default)s)")
    add_physics_arguments(p, mesh=False)
    add_json_flag(p)
    p.set_defaults(func=run)


def _is_model(path: str) -> bool:
    p = Path(path)
    if p.suffix.lower() == ".csv":
        return False
    if p.suffix.lower() == ".json" or p.is_dir():
        return True
    if not p.exists():
        from graspplan.model import shipped_models

        return path in shipped_models()  # a shipped model's name (``hammer``)
    try:
        head = p.read_bytes()[:64].lstrip()
    except OSError:
        return False
    return head.startswith(b"{")


def run_trials(args, robot_name: str, obj, grasps, object_pose):
    """The trials of ``grasps`` (n, 7) object frame on the executor of ``args``."""
    from graspplan.parallel import make_executor
    from graspplan.sim.protocol import Protocol
    from graspplan.sim.verify import verify_grasps

    proto = Protocol()
    if args.executor == "serial" or len(grasps) <= 16:
        return proto, verify_grasps(robot_name, obj, grasps, object_pose, protocol=proto)
    with make_executor(args.executor, args.workers) as ex:
        return proto, verify_grasps(robot_name, obj, grasps, object_pose, protocol=proto,
                                    executor=ex)


def require_sim() -> None:
    """Refuse, with the install hint, when MuJoCo (the ``[sim]`` extra) is not installed."""
    import importlib.util

    if importlib.util.find_spec("mujoco") is None:
        raise InputError("physics verification needs MuJoCo: try 'pip install graspplan[sim]'")


def run(args) -> int:
    """Run ``graspplan verify`` on parsed arguments; returns the exit code."""
    from graspplan.robot import load_robot
    from graspplan.sim.hand import hand_model

    require_sim()
    robot = load_robot(args.robot)
    hand_model(robot)  # a robot without a gripper or a force: a clear error before any work
    robot_arg = str(robot.source)
    if _is_model(args.input):
        return _run_model(args, robot, robot_arg)
    from graspplan.learn.demos import read_demonstrations

    if args.object_pose is not None:
        from graspplan.quaternion import parse_pose

        object_pose = parse_pose(args.object_pose, what="--object-pose")
    else:
        object_pose = np.array([0.0, 0, 0, 1, 0, 0, 0])
    demos = read_demonstrations(args.input)
    obj = physics_object(args)
    proto, res = run_trials(args, robot_arg, obj, np.asarray(demos.poses), object_pose)
    grasps = [{"index": i, "pose": [float(x) for x in demos.poses[i]], **r.to_json()}
              for i, r in enumerate(res)]
    out = {"input": args.input, "robot": robot.name, "object": object_json(obj, args.scale),
           "object_pose": [float(x) for x in object_pose], "protocol": protocol_json(proto),
           "grasps": grasps, "summary": _summary(res)}
    emit(args, out, _text(robot.name, obj.source, grasps))
    return 0


def _summary(res) -> dict:
    n = len(res)
    return {"n": n, "holds": sum(r.holds for r in res), "firm": sum(r.firm for r in res)}


def _text(robot: str, source: str, grasps: list[dict]) -> str:
    held = sum(g["holds"] for g in grasps)
    firm = sum(g["firm"] for g in grasps)
    lines = [f"{robot} on {source}: {held} of {len(grasps)} grasps hold, {firm} firmly"]
    for g in grasps:
        tag = "firm " if g["firm"] else ("holds" if g["holds"] else "lost ")
        extra = (f"slip {g['slip_mm']} mm, turn {g['rotation_deg']} deg, width "
                 f"{g['closed_width_mm']} mm") if g["in_hand"] else ""
        why = f"  [{g['lost_phase']}] {g['reason']}" if g["reason"] else ""
        lines.append(f"{g.get('rank', g.get('index'))!s:>4} {tag} {extra}{why}")
    return "\n".join(lines)


def verified_candidates(args, robot, sel, candidates) -> tuple[list, list[dict]]:
    """``select --verify``: the candidates that hold in physics, firm ones first (then by
    score, as ranked), and their trials' JSON entries.
    """
    require_sim()
    from graspplan.quaternion import parse_pose
    from graspplan.sim.hand import hand_model

    hand_model(robot)
    model = sel.menu.model(sel.obj)
    obj = physics_object(args, model)
    object_pose = parse_pose(args.object_pose, what="--object-pose")
    grasps_o = np.array([c.object_frame_pose for c in candidates]).reshape(-1, 7)
    _, trials = run_trials(args, str(robot.source), obj, grasps_o, object_pose)
    kept = [(c, t) for c, t in zip(candidates, trials) if t.holds]
    kept.sort(key=lambda ct: not ct[1].firm)  # stable: the score's order within each group
    return [c for c, _ in kept], [t.to_json() for _, t in kept]


def _run_model(args, robot, robot_arg: str) -> int:
    from graspplan.cli.select import make_selection
    from graspplan.quaternion import parse_pose

    if args.base is not None:
        robot = robot.at_base(parse_pose(args.base, what="--base"))
    args.model = args.input
    sel, res = make_selection(args, robot, clearance=0)
    model = sel.menu.model(sel.obj)
    obj = physics_object(args, model)
    cands = res.candidates[:args.top]
    object_pose = parse_pose(args.object_pose, what="--object-pose")
    grasps_o = np.array([c.object_frame_pose for c in cands]).reshape(-1, 7)
    proto, trials = run_trials(args, robot_arg, obj, grasps_o, object_pose)
    grasps = [{"rank": i + 1, "cluster": c.cluster, "score": float(c.score),
               "grasp_pose": [float(x) for x in c.grasp_pose],
               "object_frame_pose": [float(x) for x in c.object_frame_pose], **t.to_json()}
              for i, (c, t) in enumerate(zip(cands, trials))]
    out = {"model": args.input, "object": sel.obj, "robot": robot.name,
           "object_pose": [float(x) for x in object_pose], "physics_object": object_json(obj),
           "protocol": protocol_json(proto), "grasps": grasps, "summary": _summary(trials),
           "unreachable": res.unreachable}
    emit(args, out, _text(robot.name, f"{sel.obj} ({obj.source})", grasps))
    return 0 if cands else 1
