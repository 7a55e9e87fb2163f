"""``graspplan fk / ik / reach``: the robot commands.

Poses are ``"x y z qw qx qy qz"`` (metres, **wxyz** unit quaternion), configurations
``"q1 … qn"`` (rad or m); spaces or commas separate the numbers. Exit codes: 0 success, 1 the
IK found no solution / the reach did not converge (the report says why), 2 bad input.
"""

from __future__ import annotations

import argparse
import math
from typing import Any, NamedTuple

import numpy as np

from graspplan.cli import (
    MAX_CANDIDATES,
    MAX_RATE,
    add_json_flag,
    bounded_float,
    bounded_int,
    emit,
    seed_int,
)
from graspplan.cli.select import (
    add_fingers_argument,
    add_pregrasp_argument,
    add_scene_arguments,
    fingers_from_args,
    scene_from_args,
)
from graspplan.engine import check_pose, check_pregrasp_offset
from graspplan.errors import InputError

__all__ = ["register", "parse_q", "add_target_arguments", "target_from_args", "ReachTarget"]


def parse_q(text: str, robot, *, what: str = "--q", within_limits: bool = False) -> np.ndarray:
    """Parse ``"q1 … qn"`` for ``robot``: exactly ``nq`` finite numbers.

    Raises
    ------
    InputError
        Naming the robot's joints when the count is wrong, or the joint out of its limits.
    """
    parts = text.replace(",", " ").split()
    try:
        vals = np.array([float(p) for p in parts])
    except ValueError as e:
        raise InputError(f"{what}: not a number in {text!r}: {e}") from None
    return robot.check_q(vals, what=what, within_limits=within_limits)


def _load(args: argparse.Namespace):
    """The robot of ``--robot``, standing at ``--base`` when the command has one."""
    from graspplan.robot import load_robot

    robot = load_robot(args.robot)
    if getattr(args, "base", None) is not None:
        robot = robot.at_base(check_pose(args.base, what="--base"))
    return robot


def _fmt(v, digits: int = 6) -> str:
    return " ".join(f"{x:.{digits}g}" for x in v)


# ------------------------------------------------------------------------------------ fk
def _cmd_fk(args: argparse.Namespace) -> int:
    robot = _load(args)
    q = parse_q(args.q, robot)
    pose = robot.fk(q)
    inside = bool(np.all((q >= robot.q_min) & (q <= robot.q_max)))
    obj = {"robot": robot.name, "frame": "grasp", "quaternion_order": "wxyz",
           "pose": [float(x) for x in pose], "q": [float(x) for x in q],
           "within_limits": inside}
    text = f"{robot.name} grasp frame (x y z qw qx qy qz): {_fmt(pose)}"
    if not inside:
        text += "\n(note: q is outside the joint limits)"
    emit(args, obj, text)
    return 0


# ------------------------------------------------------------------------------------ ik
def _cmd_ik(args: argparse.Namespace) -> int:
    from graspplan.robot.ik import solve_ik

    robot = _load(args)
    target = check_pose(args.target, what="--target")
    q0 = None if args.q0 is None else parse_q(args.q0, robot, what="--q0", within_limits=True)
    if not (args.time_budget > 0):
        raise InputError(f"--time-budget must be positive, got {args.time_budget}")
    res = solve_ik(robot, target, q0=q0, rng=np.random.default_rng(args.seed),
                   time_budget=args.time_budget)
    obj = {"robot": robot.name, "target": [float(x) for x in target], **res.to_dict()}
    lines = [
        f"{robot.name} IK: {'success' if res.success else 'FAILED'}"
        + ("" if res.success else f" ({res.reason})"),
        f"  q: {_fmt(res.q)}",
        f"  position error {res.position_error * 1e3:.3f} mm, "
        f"orientation error {math.degrees(res.orientation_error):.3f} deg",
        f"  {res.iterations} iterations, {res.restarts} restarts, {res.time * 1e3:.2f} ms",
    ]
    emit(args, obj, "\n".join(lines))
    return 0 if res.success else 1


# ------------------------------------------------------------------------------------ reach
def add_target_arguments(p: argparse.ArgumentParser) -> None:
    """The ways ``reach`` can be given its target (more sources plug in here)."""
    g = p.add_argument_group("target", "either --target, or --model with --object-pose (the "
                                       "best reachable grasp of the model is selected)")
    g.add_argument("--target", metavar="POSE",
                   help='grasp-frame target "x y z qw qx qy qz" in the world (m, wxyz)')
    g.add_argument("--model", metavar="MODEL.json",
                   help="affordance model: select its best reachable grasp and reach it")
    g.add_argument("--object-pose", metavar="POSE",
                   help='with --model: the object frame in the world "x y z qw qx qy qz"')
    g.add_argument("--cluster", action="append", default=None, metavar="NAME",
                   help="with --model: a cluster to consider (repeatable; default: all)")
    g.add_argument("--base", metavar="POSE", default=None,
                   help="robot base in the world (default: the origin)")
    g.add_argument("--candidates", type=bounded_int(1, MAX_CANDIDATES, name="candidates"),
                   default=32, metavar="N",
                   help=f"with --model: grasp poses sampled, 1 … {MAX_CANDIDATES} (default 32)")
    g.add_argument("--object-mesh", metavar="FILE", default=None,
                   help="with --model: OBJ / STL mesh of the object for the collision checks")
    add_scene_arguments(g)
    add_fingers_argument(g)


class ReachTarget(NamedTuple):
    """Where ``reach`` goes: a pose, or a selected grasp with the selection that vetted it."""

    pose: np.ndarray
    """Shape (7,): the grasp-frame target in the world ``[x y z qw qx qy qz]``."""
    source: dict
    """JSON-safe: where the target came from (``"target"`` or ``"model"`` and its selection)."""
    candidate: Any = None
    """The selected :class:`~graspplan.selector.Candidate` (``--model``), else None."""
    selector: Any = None
    """The :class:`~graspplan.selector.GraspSelector` that selected it, else None."""
    choice: Any = None
    """The :class:`~graspplan.engine.GraspChoice` it is the best of (``--model``), else None."""


def target_from_args(args: argparse.Namespace, robot) -> ReachTarget:
    """The reach's target: ``--target``, or the best feasible grasp of ``--model`` (for
    ``robot`` where it stands: ``--base`` is applied when it is loaded).

    Raises
    ------
    InputError
        When no target source is given.
    """
    has_model = getattr(args, "model", None) is not None
    if getattr(args, "target", None) is not None:
        if has_model:
            raise InputError("give either --target or --model, not both")
        return ReachTarget(check_pose(args.target, what="--target"), {"source": "target"})
    if has_model:
        return _target_from_model(args, robot)
    raise InputError('reach needs a target: --target "x y z qw qx qy qz", or --model MODEL.json '
                     '--object-pose "x y z qw qx qy qz"')


def _target_from_model(args: argparse.Namespace, robot) -> ReachTarget:
    """Select the best feasible grasp of ``--model`` for the object at ``--object-pose``."""
    from graspplan.cli.select import choose_from_args

    choice = choose_from_args(args, robot, clearance=1)
    best = choice.require_best(name=args.model, at=args.object_pose)
    return ReachTarget(np.asarray(best.grasp_pose), choice.source(best), best, choice.selector,
                       choice)


def _cmd_reach(args: argparse.Namespace) -> int:
    from graspplan import engine
    from graspplan.robot.collision import CollisionChecker

    robot = _load(args)
    q0 = None if args.q0 is None else parse_q(args.q0, robot, what="--q0", within_limits=True)
    if not (math.isfinite(args.rate) and args.rate > 0):
        raise InputError(f"--rate must be a positive number of Hz, got {args.rate}")
    offset = check_pregrasp_offset(args.pregrasp_offset, what="--pregrasp-offset")
    goal = target_from_args(args, robot)
    planner = None if args.planner.lower() == "none" else args.planner
    common = {"q0": q0, "rate": args.rate, "seed": args.seed, "planner": planner,
              "planning_time": args.planning_time}
    if goal.choice is not None:  # drive to exactly the selected, collision-checked grasp
        result = engine.reach_grasp(goal.choice, goal.candidate, **common)
    else:
        scene = scene_from_args(args)
        checker = CollisionChecker(robot, scene, fingers=fingers_from_args(args, robot))
        result = engine.reach_target(robot, goal.pose, checker=checker, pregrasp_offset=offset,
                                     **common)
    rep, source = result.report, result.source
    obj = result.to_dict(include_trajectory=args.trajectory)
    lines = [
        f"{robot.name} reach: {'converged' if rep.converged else 'NOT converged'}"
        + ("" if rep.converged else f" ({rep.reason})"),
    ]
    if source["source"] == "model":
        c = source["selected"]
        turn = c["girdle_angle_deg"]
        lines.append(f"  grasp: {source['object']} '{c['cluster']}' (best of "
                     f"{source['candidates']} feasible, score {c['score']:+.3f}"
                     + ("" if turn is None else f", turned {turn:.0f} deg about its free axis")
                     + ")")
    if rep.planned:
        lines.append(f"  planned around the scene with {rep.planner} in "
                     f"{rep.planning_time * 1e3:.0f} ms (path {rep.path_length:.2f} rad)")
    if math.isfinite(rep.min_clearance):
        lines.append(f"  smallest clearance along the motion {rep.min_clearance * 1e3:.1f} mm")
    lines += [
        f"  final error {rep.position_error * 1e3:.3f} mm, "
        f"{math.degrees(rep.orientation_error):.3f} deg",
        f"  duration {rep.duration:.3f} s (reference {rep.trajectory_duration:.3f} s, "
        f"{rep.approach}), {rep.ticks} ticks at {rep.rate:g} Hz",
        f"  peak |qdot|/limit {rep.peak_velocity_ratio:.3f}, "
        f"smallest joint-limit margin {rep.min_limit_margin:.4f}",
        f"  controller tick: median {rep.tick_time_median_us:.1f} us, "
        f"p99 {rep.tick_time_p99_us:.1f} us",
        f"  q_final: {_fmt(rep.q_final)}",
    ]
    emit(args, obj, "\n".join(lines))
    return 0 if rep.converged else 1


# ------------------------------------------------------------------------------------ register
def register(subparsers) -> None:
    """Add ``fk``, ``ik`` and ``reach`` to the ``graspplan`` command line."""
    # no robot import here: building the parser must stay cheap for every command
    robot_help = "robot name (a robots/NAME.toml; an unknown name lists them) or a .toml path"

    p = subparsers.add_parser("fk", help="grasp-frame pose of a configuration",
                              description="Forward kinematics of the grasp frame.")
    p.add_argument("--robot", required=True, help=robot_help)
    p.add_argument("--q", required=True, metavar="Q", help='"q1 ... qn" [rad or m]')
    add_json_flag(p)
    p.set_defaults(func=_cmd_fk)

    p = subparsers.add_parser("ik", help="a configuration that reaches a grasp-frame pose",
                              description="Inverse kinematics (1 mm / 1 deg, joint limits).")
    p.add_argument("--robot", required=True, help=robot_help)
    p.add_argument("--target", required=True, metavar="POSE",
                   help='"x y z qw qx qy qz" (m, wxyz quaternion)')
    p.add_argument("--q0", metavar="Q", help="first seed (default: the home configuration)")
    p.add_argument("--seed", type=seed_int, default=0,
                   help="seed of the random restarts, 0 … 2**63-1 (default 0)")
    p.add_argument("--time-budget", type=bounded_float(0, 60, lo_open=True, name="time-budget"),
                   default=0.05, metavar="S",
                   help="seconds for all restarts, at most 60 (default 0.05)")
    add_json_flag(p)
    p.set_defaults(func=_cmd_ik)

    p = subparsers.add_parser("reach", help="simulate reaching a grasp pose",
                              description="Simulated kinematic reach: Ruckig reference to the "
                              "pre-grasp and grasp poses, tracked by the QP controller.")
    p.add_argument("--robot", required=True, help=robot_help)
    add_target_arguments(p)
    p.add_argument("--q0", metavar="Q", help="start configuration (default: home)")
    p.add_argument("--rate", type=bounded_float(1, MAX_RATE, name="rate"), default=500.0,
                   metavar="HZ", help=f"control rate [Hz], 1 … {MAX_RATE:g} (default 500)")
    add_pregrasp_argument(p)
    p.add_argument("--seed", type=seed_int, default=0,
                   help="seed of the IK restarts and the planner, 0 … 2**63-1 (default 0)")
    p.add_argument("--planner", default="RRTConnect", metavar="NAME",
                   help="OMPL planner used when the straight move to the pre-grasp collides "
                        "(RRTConnect, RRT, BKPIECE1, LBKPIECE1, KPIECE1, PRM, PRMstar, RRTstar, "
                        "InformedRRTstar, BITstar, AORRTC; 'none': refuse instead; default "
                        "%(default)s)")
    p.add_argument("--planning-time", type=bounded_float(1e-3, 60.0, name="planning-time"),
                   default=1.0, metavar="S",
                   help="the planner's time limit [s], 0.001 … 60 (default %(default)s)")
    p.add_argument("--trajectory", action="store_true",
                   help="include the joint trajectory (ts, qs) in the JSON output")
    add_json_flag(p)
    p.set_defaults(func=_cmd_reach)
