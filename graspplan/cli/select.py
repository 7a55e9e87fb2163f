"""``graspplan select MODEL.json --robot NAME --object-pose POSE``: ranked reachable grasps."""

from __future__ import annotations

import math

from graspplan.cli import (
    MAX_CANDIDATES,
    add_json_flag,
    bounded_int,
    emit,
    seed_int,
)
from graspplan.engine import PREGRASP_OFFSET, check_pose
from graspplan.errors import InputError


def add_selection_arguments(p) -> None:
    """Arguments shared by ``select`` and ``reach --model``."""
    p.add_argument("--object-pose", metavar="POSE",
                   help='object frame in the world "x y z qw qx qy qz" (m, wxyz)')
    p.add_argument("--base", metavar="POSE", default=None,
                   help="robot base in the world (default: the origin)")
    p.add_argument("--cluster", action="append", default=None, metavar="NAME",
                   help="a cluster to consider (repeatable; default: all, by weight)")
    p.add_argument("--candidates", type=bounded_int(1, MAX_CANDIDATES, name="candidates"),
                   default=32, metavar="N",
                   help=f"grasp poses sampled, 1 … {MAX_CANDIDATES} (default %(default)s)")
    add_pregrasp_argument(p)
    add_scene_arguments(p)
    add_fingers_argument(p)
    p.add_argument("--object-mesh", metavar="FILE", default=None,
                   help="OBJ / STL mesh of the object (object frame) for the collision checks "
                        "(default: the model file's geometry)")
    p.add_argument("--seed", type=seed_int, default=0,
                   help="random seed, 0 … 2**63-1 (default %(default)s)")


def add_pregrasp_argument(p) -> None:
    """``--pregrasp-offset`` (``select``, ``reach``): :data:`graspplan.engine.PREGRASP_OFFSET`."""
    p.add_argument("--pregrasp-offset", type=float, default=PREGRASP_OFFSET, metavar="M",
                   help="pre-grasp back-off along the approach axis (default "
                        f"{PREGRASP_OFFSET:.2f} m)")


def add_fingers_argument(p) -> None:
    """``--fingers``: the gripper opening of the collision checks (``select``, ``reach``)."""
    p.add_argument("--fingers", default=None, metavar="OPENING",
                   help="the gripper opening of the collision checks: open, closed, or the "
                        "gripper joints' values (m or rad, one value for all, or one each), "
                        "within the URDF's limits (default: the robot file's open)")


def add_scene_arguments(p) -> None:
    """``--table``, ``--scene`` (and the deprecated ``--floor``): the collision scene."""
    p.add_argument("--table", type=float, default=None, metavar="Z",
                   help="a table top at height Z [m] under the whole workspace (overrides the "
                        "scene file's table; default: no table)")
    p.add_argument("--scene", metavar="FILE.toml", default=None,
                   help="obstacles (and a table) from a scene TOML file (docs/scene-format.md)")
    p.add_argument("--floor", type=float, default=None, metavar="Z",
                   help="deprecated alias of --table")


def fingers_from_args(args, robot):
    """The gripper opening of ``--fingers``: ``"open"`` (the default), ``"closed"`` or the
    gripper joints' values, validated against the URDF's limits.
    """
    from graspplan.robot.geometry import finger_values

    text = getattr(args, "fingers", None)
    if text is None:
        return "open"
    text = str(text).strip()
    if text in ("open", "closed"):
        return text
    try:
        vals = [float(x) for x in text.replace(",", " ").split()]
    except ValueError:
        raise InputError(f"--fingers: expected open, closed or numbers, got {text!r}") from None
    joints = robot.gripper.joints if robot.gripper is not None else ()
    if not joints:
        raise InputError(f"--fingers: {robot.name} has no gripper joints to open or close")
    if len(vals) == 1:
        vals = vals * len(joints)
    try:
        finger_values(robot, vals)
    except InputError as e:
        raise InputError(f"--{e}") from None
    return tuple(vals)


def scene_from_args(args):
    """The :class:`~graspplan.scene.Scene` of ``--scene`` / ``--table`` / ``--floor``."""
    import warnings

    from graspplan.scene import Scene

    table = getattr(args, "table", None)
    floor = getattr(args, "floor", None)
    if floor is not None:
        warnings.warn("--floor is deprecated: use --table", DeprecationWarning, stacklevel=2)
        if table is not None and table != floor:
            raise InputError(f"--floor {floor} and --table {table} disagree; give --table only")
        table = floor
    if table is not None and not math.isfinite(table):
        raise InputError(f"--table must be a finite height [m], got {table}")
    path = getattr(args, "scene", None)
    scene = Scene() if path is None else Scene.load(path)
    return scene if table is None else scene.with_table(float(table))


def register(sub) -> None:
    """Add the ``select`` command to the ``graspplan`` subparsers."""
    p = sub.add_parser(
        "select", help="ranked reachable grasps of an object for a robot",
        description="Sample grasps from the model's clusters for the object's pose, resolve a "
                    "girdle's free rotation by reachability, and rank the reachable candidates "
                    "(IK of the grasp and of its pre-grasp approach).")
    p.add_argument("model", help="affordance-model JSON file (or a folder of them with --object)")
    p.add_argument("--robot", required=True, help="robot name (robots/NAME.toml) or .toml path")
    p.add_argument("--object", default=None, help="object name, when MODEL is a folder")
    add_selection_arguments(p)
    p.add_argument("-n", "--top", type=bounded_int(1, MAX_CANDIDATES, name="top"), default=5,
                   metavar="K",
                   help="candidates to print (default %(default)s)")
    p.add_argument("--verify", action="store_true",
                   help="verify the candidates in physics (graspplan verify; needs "
                        "graspplan[sim]): keep only grasps that hold, firm ones first")
    from graspplan.cli.verify import add_physics_arguments

    add_physics_arguments(p, mesh=False)
    add_json_flag(p)
    p.set_defaults(func=run)


def make_selection(args, robot, *, clearance: int | None = None):
    """Run the selector for parsed ``args`` on ``robot``; returns (selector, selection).

    The robot's base is already set. Shared by ``select``, ``reach --model`` and ``verify``
    (:func:`choose_from_args` with the result's parts); ``clearance``: how many of the best
    candidates get their clearance computed (all by default).
    """
    choice = choose_from_args(args, robot, clearance=clearance)
    return choice.selector, choice.selection


def choose_from_args(args, robot, *, clearance: int | None = None, menu=None):
    """The :class:`~graspplan.engine.GraspChoice` of parsed ``args`` on ``robot`` (its base set):
    :func:`graspplan.engine.select_grasps` with the selector of ``--object-pose``,
    ``--pregrasp-offset``, the scene, ``--object-mesh`` and ``--fingers``; ``menu`` is the
    model's menu when the caller has already loaded it.
    """
    from graspplan import engine
    from graspplan.menu import GraspMenu

    if args.object_pose is None:
        raise InputError('--object-pose "x y z qw qx qy qz" is required')
    obj_pose = check_pose(args.object_pose, what="--object-pose")
    if args.candidates < 1:
        raise InputError(f"--candidates must be >= 1, got {args.candidates}")
    engine.check_pregrasp_offset(args.pregrasp_offset, what="--pregrasp-offset")
    scene = scene_from_args(args)
    menu = GraspMenu.load(args.model) if menu is None else menu
    sel = engine.make_selector(menu, robot, obj=getattr(args, "object", None), scene=scene,
                               object_mesh=getattr(args, "object_mesh", None),
                               pregrasp_offset=args.pregrasp_offset,
                               what="--pregrasp-offset", fingers=fingers_from_args(args, robot))
    return engine.select_grasps(sel, obj_pose, model=args.model, clusters=args.cluster,
                                n_candidates=args.candidates, seed=args.seed,
                                clearance=clearance)


def _fmt(v, d=3):
    return " ".join(f"{x:.{d}f}" for x in v)


def run(args) -> int:
    """Run ``graspplan select`` on parsed arguments; returns the exit code."""
    from graspplan.robot import load_robot

    if args.top < 1:
        raise InputError(f"-n/--top must be >= 1, got {args.top}")
    robot = load_robot(args.robot)
    if args.base is not None:
        robot = robot.at_base(check_pose(args.base, what="--base"))
    from graspplan import engine
    from graspplan.menu import GraspMenu

    menu = GraspMenu.load(args.model)
    obj_name = getattr(args, "object", None)
    exp = engine.model_experience(menu, obj_name, robot.name)
    skipped: dict = {}
    if exp is not None and args.cluster is None:  # skip what no trial could execute
        args.cluster, skipped = engine.experienced_clusters(exp, menu.cluster_names(obj_name))
    if args.cluster == []:
        obj = {"model": args.model, "object": menu.model(obj_name).object, "robot": robot.name,
               "candidates": [], "skipped": skipped}
        lines = [f"{obj['object']} for {robot.name}: no cluster the robot can execute "
                 "(refine's experience; --cluster NAME asks for one anyway)"]
        lines += [f"  {name}: {why}" for name, why in skipped.items()]
        emit(args, obj, "\n".join(lines))
        return 1
    choice = choose_from_args(args, robot, clearance=args.top, menu=menu)
    sel, res = choice.selector, choice.selection
    ranking = None if exp is None else engine.rank_by_experience(choice, exp)
    physics = None
    if args.verify:
        from graspplan.cli.verify import verified_candidates

        kept, physics = verified_candidates(args, robot, sel, res.candidates)
        if ranking is not None:
            by_id = {id(c): r for c, r in zip(res.candidates, ranking)}
            ranking = [by_id[id(c)] for c in kept]
        res.candidates = kept
    obj = choice.to_dict(top=args.top)
    if ranking is not None:
        for c, rk in zip(obj["candidates"], ranking):
            c["experience"] = rk
    if physics is not None:
        for c, ph in zip(obj["candidates"], physics):
            c["physics"] = ph
    lines = [f"{sel.obj} for {robot.name}: {len(res.candidates)} feasible (reachable and "
             f"collision-free) of {sum(res.sampled.values())} sampled grasps in "
             f"{res.elapsed:.2f} s"]
    for i, c in enumerate(res.candidates[:args.top]):
        ang = "" if c.girdle_angle is None else f", turn {math.degrees(c.girdle_angle):.0f} deg"
        parts = ", ".join(f"{k} {v:+.2f}" for k, v in c.score_parts.items())
        lines.append(f"{i + 1:2d}. {c.cluster:10s} score {c.score:+.3f} ({parts}{ang})")
        lines.append(f"    grasp  {_fmt(c.grasp_pose)}")
        lines.append(f"    q_goal {_fmt(c.q_goal)}")
        clear = "n/a" if c.clearance is None else f"{c.clearance * 1e3:.1f} mm"
        lines.append(f"    clearance {clear}, finger penetration {c.penetration * 1e3:.2f} mm")
        if ranking is not None:
            rk = ranking[i]
            lines.append(f"    experience: p(firm) {rk['p_firm']:.2f} × density quantile "
                         f"{rk['density_quantile']:.2f}")
        if physics is not None:
            ph = physics[i]
            lines.append(f"    physics: holds{' firmly' if ph['firm'] else ''} (slip "
                         f"{ph['slip_mm']} mm, turn {ph['rotation_deg']} deg)")
    for name, why in res.unreachable.items():
        lines.append(f"  {name}: {why}")
    if skipped:
        obj["skipped"] = skipped
        lines += [f"  {name}: skipped ({why})" for name, why in skipped.items()]
    emit(args, obj, "\n".join(lines))
    return 0 if res.candidates else 1
