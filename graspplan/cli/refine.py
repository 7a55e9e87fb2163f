"""``graspplan refine MODEL --robot NAME -o OUT.json``: learn from the robot's own trials.

Every cluster is tried at ``--placements`` random table placements (the grasps ``select``
would return there, a random choice of them verified in physics); the model is written again
with an ``experience`` section (docs/model-format.md, :mod:`graspplan.sim.trials`), which
``select`` then uses to rank by the probability of a firm hold times the density's quantile in
its cluster (:mod:`graspplan.sim.ranking`), skipping the clusters a parallel jaw cannot execute
(no trial got past the start, or wider than the stroke with clearance). The default of 96
trials a cluster gives the success model's two factors (the contact inside the pads, and the
hold given it: 7 or 9 weights and 6 or 8, :mod:`graspplan.sim.success`) about a dozen outcomes
per weight; with 48 the physics benchmark's firm share after refine was 2–3 points lower on
both of its seeds (measured with the single-factor model of the previous version).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from graspplan.cli import add_json_flag, bounded_int, check_output_path, emit, seed_int

__all__ = ["register", "run"]


def register(sub) -> None:
    """Add the ``refine`` command to the ``graspplan`` subparsers."""
    from graspplan.cli.verify import add_physics_arguments

    p = sub.add_parser(
        "refine", help="learn from the robot's own simulated trials (an experience section)",
        description="Try every cluster of the model at random table placements (the grasps "
                    "select returns there, verified in physics), and write the model again "
                    "with an experience section: per cluster the trials, hold and firm rates "
                    "with 95 %% intervals, the reasons counted, and a success model over the "
                    "cluster's own coordinates. Needs 'pip install graspplan[sim]'.")
    p.add_argument("model", help="affordance-model JSON file (or a shipped model's name)")
    p.add_argument("--robot", required=True, help="robot name (robots/NAME.toml) or .toml path")
    p.add_argument("--trials", type=bounded_int(1, 100_000, name="trials"), default=96,
                   metavar="N", help="trials per cluster (default %(default)s)")
    p.add_argument("--placements", type=bounded_int(1, 10_000, name="placements"), default=6,
                   metavar="K", help="table placements (default %(default)s)")
    p.add_argument("--table", type=float, default=0.0, metavar="Z",
                   help="table height [m] (default %(default)s)")
    p.add_argument("--seed", type=seed_int, default=0, help="random seed (default %(default)s)")
    p.add_argument("-o", "--output", required=True, metavar="OUT.json",
                   help="the refined model file")
    add_physics_arguments(p)
    add_json_flag(p)
    p.set_defaults(func=run)


def run(args) -> int:
    """Run ``graspplan refine`` on parsed arguments; returns the exit code."""
    from graspplan.cli.verify import physics_object, require_sim
    from graspplan.errors import InputError
    from graspplan.menu import GraspMenu
    from graspplan.model import load_model, resolve_model_path
    from graspplan.parallel import make_executor
    from graspplan.robot import load_robot
    from graspplan.scene import Scene
    from graspplan.selector import GraspSelector
    from graspplan.sim.hand import hand_model
    from graspplan.sim.trials import experience, run_cluster_trials, table_placements

    require_sim()
    if not math.isfinite(args.table):
        raise InputError(f"--table must be a finite height [m], got {args.table}")
    out_path = check_output_path(args.output, what="-o/--output")
    model = load_model(resolve_model_path(args.model))
    robot = load_robot(args.robot)
    hand = hand_model(robot)
    obj = physics_object(args, model)
    rng = np.random.default_rng(args.seed)
    placements = table_placements(obj, rng, args.placements, args.table)
    per = max(1, math.ceil(args.trials / args.placements))
    menu = GraspMenu([model])
    sel = GraspSelector(menu, robot, scene=Scene().with_table(float(args.table)))
    with make_executor(args.executor, args.workers) as ex:
        trials, rejected = run_cluster_trials(sel, obj, str(robot.source), model.names,
                                              placements, per, rng, executor=ex)
    exp = experience(model, trials, rejected, robot=robot.name, hand_width=hand.open_width,
                     friction=obj.friction, seed=args.seed, com=obj.com, rng=rng, menu=menu,
                     pad_half=hand.jaws[0].pad_half)
    exp["placements"] = int(args.placements)
    exp["table"] = float(args.table)
    refined = replace(model, extra={**model.extra, "experience": exp})
    refined.save(out_path)
    rows = []
    for name, e in exp["clusters"].items():
        tag = "" if e["executable"] else f"  (skipped: {e['reason']})"
        rows.append(f"  {name:12s} {e['trials']:4d} trials  hold {e['hold_rate']:.2f}  firm "
                    f"{e['firm_rate']:.2f} [{e['firm_ci'][0]:.2f}, {e['firm_ci'][1]:.2f}]{tag}")
    text = (f"{model.object} on {robot.name}: {len(trials)} trials at {args.placements} "
            f"placements → {out_path}\n" + "\n".join(rows))
    emit(args, {"model": str(args.model), "output": str(out_path), "robot": robot.name,
                "trials": len(trials), "experience": exp}, text)
    return 0
