"""``graspplan view MODEL.json``: a model (and its demonstrations) in meshcat."""

from __future__ import annotations

from graspplan.cli import add_json_flag, check_output_path, emit
from graspplan.cli.select import add_scene_arguments, scene_from_args
from graspplan.errors import InputError


def register(sub) -> None:
    """Add the ``view`` command to the ``graspplan`` subparsers."""
    p = sub.add_parser("view", help="show a model (and demonstrations) in the browser",
                       description="The object's geometry, each cluster's 1-sigma ellipsoid and "
                                   "orientation marker, optionally the demonstrations as grasp "
                                   "markers and a robot; served on 127.0.0.1 and/or written as a "
                                   "static page.")
    p.add_argument("model", help="affordance-model JSON file")
    p.add_argument("--robot", default=None, help="also show this robot (robots/NAME.toml)")
    p.add_argument("--object-pose", default="0.5 0 0.015 1 0 0 0", metavar="POSE",
                   help='object pose in the world (default "%(default)s")')
    p.add_argument("--demos", default=None, metavar="CSV", help="demonstrations to show")
    p.add_argument("--max-demos", type=int, default=300, metavar="N",
                   help="at most this many demonstrations (default %(default)s)")
    add_scene_arguments(p)
    p.add_argument("--html", default=None, metavar="OUT", help="write a static page")
    p.add_argument("--no-serve", action="store_true", help="do not serve the live viewer")
    p.add_argument("--verify", action="store_true",
                   help="with --robot: the best grasp select returns, verified in physics and "
                        "animated (close, lift, shake, swing, hold; needs graspplan[sim])")
    add_json_flag(p)
    p.set_defaults(func=run)


def _animate_verified(scene, menu, model, robot, env, obj_pose) -> dict:
    """``view --verify``: select's best grasp, its physics trial recorded and animated."""
    import numpy as np

    from graspplan.cli.verify import require_sim
    from graspplan.selector import GraspSelector
    from graspplan.sim import Physical, build_world, hand_model, object_from_geometry, run_trial
    from graspplan.sim.protocol import Protocol

    if robot is None:
        raise InputError("--verify needs --robot NAME (whose hand is simulated)")
    require_sim()
    if not model.extra.get("geometry"):
        raise InputError(f"{model.source}: --verify needs the model's geometry")
    from graspplan.model import physical_properties

    ph = physical_properties(model)
    obj = object_from_geometry(model.extra["geometry"], Physical(
        ph.get("mass"), None if ph.get("com") is None else tuple(ph["com"]), ph.get("friction")))
    res = GraspSelector(menu, robot, scene=env).select(
        obj_pose, n_candidates=16, rng=np.random.default_rng(0), clearance=0)
    if res.best is None:
        raise InputError("--verify: select finds no feasible grasp at --object-pose")
    hand = hand_model(robot)
    w = build_world(hand, obj)
    frames: list = []
    r = run_trial(w, res.best.grasp_pose, obj_pose, Protocol(), record=frames, record_every=15)
    scene.animate_trial(hand, obj, frames)
    return {"cluster": res.best.cluster, "grasp_pose": [float(x) for x in res.best.grasp_pose],
            **r.to_json()}


def run(args) -> int:
    """Run ``graspplan view`` on parsed arguments; returns the exit code."""
    from graspplan._io import atomic_write_text
    from graspplan.learn.demos import read_demonstrations
    from graspplan.menu import GraspMenu, poses_to_world
    from graspplan.quaternion import parse_pose
    from graspplan.viz.meshcat import Scene

    menu = GraspMenu.load(args.model)
    model = menu.model()
    obj_pose = parse_pose(args.object_pose, what="--object-pose")
    if args.html is None and args.no_serve:
        raise InputError("nothing to do: --no-serve without --html")
    if args.html is not None:
        check_output_path(args.html, what="--html")
    robot = None
    if args.robot:
        from graspplan.robot import load_robot

        robot = load_robot(args.robot)
    demos = read_demonstrations(args.demos) if args.demos else None
    env = scene_from_args(args)
    scene = Scene()
    try:
        scene.add_environment(env)
        if robot is not None:
            scene.add_robot(robot)
        scene.add_object(model.extra.get("geometry", []), obj_pose)
        colors = scene.add_clusters(model, obj_pose)
        n_demos = 0
        if demos is not None:
            X = demos.poses[:: max(1, len(demos) // max(args.max_demos, 1))][:args.max_demos]
            cl = menu.classify(X)
            col = [colors.get(lab, "#444444") for lab in cl.labels]
            scene.add_grasps(poses_to_world(X, obj_pose), col, path="demos", size=0.4)
            n_demos = len(X)
        verified = None
        if args.verify:
            verified = _animate_verified(scene, menu, model, robot, env, obj_pose)
        out = {"model": args.model, "object": model.object, "clusters": len(model.clusters),
               "demonstrations": n_demos, "colors": colors, "scene": env.to_dict()}
        if verified is not None:
            out["verified"] = verified
        if args.html:
            atomic_write_text(args.html, scene.static_html())
            out["html"] = args.html
        if not args.no_serve:
            out["url"] = scene.url
        lines = [f"{model.object}: {len(model.clusters)} clusters"
                 + (f", {n_demos} demonstrations" if n_demos else "")]
        if verified is not None:
            lines.append(f"verified ({verified['cluster']}): " + (
                "holds firmly" if verified["firm"] else "holds, not firmly" if verified["holds"]
                else f"does not hold ({verified['lost_phase']}: {verified['reason']})")
                + (f", slip {verified['slip_mm']} mm" if verified["in_hand"] else ""))
        if args.html:
            lines.append(f"wrote {args.html}")
        if not args.no_serve:
            lines.append(f"live viewer: {scene.url}  (Ctrl-C to stop)")
        emit(args, out, "\n".join(lines))
        if not args.no_serve:
            scene.serve_until_interrupted()
    finally:
        scene.close()
    return 0
