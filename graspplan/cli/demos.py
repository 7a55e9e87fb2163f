"""``graspplan demos simulate | convert | import-acronym``: make demonstration files.

- ``simulate OBJECT [--raw] -o FILE``: the synthetic teacher (a raw world stream with
  ``--raw``, else object-frame demonstrations, dwell-filtered, subsampled and split).
- ``convert RAW.csv -o DEMOS.csv``: a raw world stream → object-frame demonstrations.
- ``import-acronym FILE.h5 [--successful-only] -o DEMOS.csv``: ACRONYM grasps.
"""

from __future__ import annotations

import math

import numpy as np

from graspplan.cli import (
    add_json_flag,
    bounded_float,
    bounded_int,
    check_output_path,
    emit,
    seed_int,
)
from graspplan.errors import InputError
from graspplan.learn.demos import SEED_SPLIT, write_demonstrations

#: ``demos simulate`` bounds: an hour of exploration at up to 240 Hz (under a million frames).
MAX_DURATION = 3600.0
MIN_RATE, MAX_RATE = 1.0, 240.0
#: ``--samples`` at most a million rows.
MAX_SAMPLES = 1_000_000


def min_duration(obj) -> float:
    """The shortest ``--duration`` [s] the teacher can fill for ``obj``.

    Its schedule visits each grasp up to ``obj.visits[1]`` times with transitions of up to 1.4 s
    between visits; a trial shorter than those transitions plus one second per visit leaves no
    time to dwell.
    """
    n = len(obj.grasps) * obj.visits[1]
    return 1.4 * (n - 1) + 1.0 * n


def _add_conversion_args(p) -> None:
    p.add_argument("--samples", type=bounded_int(6, MAX_SAMPLES, name="samples"),
                   default=sum(SEED_SPLIT), metavar="N",
                   help=f"frames kept, at random, 6 … {MAX_SAMPLES} (default %(default)s, "
                        "split 1000/250/250)")
    p.add_argument("--all", action="store_true", help="keep every (dwell) frame")
    p.add_argument("--max-speed", type=float, default=None, metavar="V",
                   help="dwell filter: drop frames where the grasp point moves faster than V "
                        "m/s relative to the object (default 0.08)")
    p.add_argument("--no-dwell-filter", action="store_true",
                   help="keep transition frames (the seed's conversion)")


def _conversion_kwargs(args) -> dict:
    from graspplan.learn.streams import DEFAULT_MAX_SPEED

    if args.samples < 6:
        raise InputError(f"--samples must be >= 6 (three non-empty splits), got {args.samples}")
    if args.no_dwell_filter and args.max_speed is not None:
        raise InputError("--max-speed and --no-dwell-filter exclude each other")
    ms = None if args.no_dwell_filter else (
        DEFAULT_MAX_SPEED if args.max_speed is None else args.max_speed)
    if ms is not None and not ms > 0:
        raise InputError(f"--max-speed must be > 0 m/s, got {ms}")
    return {"n_samples": None if args.all else args.samples, "max_speed": ms}


def register(sub) -> None:
    """Add the ``demos`` commands to the ``graspplan`` subparsers."""
    p = sub.add_parser("demos", help="make demonstration files (teacher, streams, ACRONYM)",
                       description="Simulate the synthetic teacher, convert raw world streams "
                                   "to object-frame demonstrations, or import ACRONYM grasps.")
    s = p.add_subparsers(dest="demos_command", metavar="SUBCOMMAND")
    s.required = True

    from graspplan.synthetic import OBJECTS

    q = s.add_parser("simulate", help="the synthetic teacher exploring an object",
                     description="A ~5-minute haptic exploration at 15 Hz (seed §3.1). Writes "
                                 "the raw world stream with --raw, else object-frame "
                                 "demonstrations (the same as simulate --raw | convert).")
    q.add_argument("object", help=f"one of: {', '.join(OBJECTS)}")
    q.add_argument("-o", "--output", required=True, help="CSV file to write")
    q.add_argument("--raw", action="store_true",
                   help="write the raw stream (t, wrist and object sensor world poses, label)")
    q.add_argument("--seed", type=seed_int, default=0,
                   help="random seed, 0 … 2**63-1 (default %(default)s)")
    q.add_argument("--duration", type=bounded_float(0, MAX_DURATION, lo_open=True,
                                                    name="duration"),
                   default=300.0, metavar="S",
                   help=f"trial length [s], at most {MAX_DURATION:g} and long enough for the "
                        f"object's visits and transitions (about 30 s for the hammer; default "
                        f"%(default)s)")
    q.add_argument("--rate", type=bounded_float(MIN_RATE, MAX_RATE, name="rate"), default=15.0,
                   metavar="HZ",
                   help=f"tracker rate [Hz], {MIN_RATE:g} … {MAX_RATE:g} (default %(default)s)")
    _add_conversion_args(q)
    add_json_flag(q)
    q.set_defaults(func=run_simulate)

    c = s.add_parser("convert", help="raw world stream → object-frame demonstrations",
                     description="T_og = T_wo⁻¹ T_ws T_sg for every frame, then the dwell "
                                 "filter, random subsampling and the 1000/250/250 split.")
    c.add_argument("raw", help="raw stream CSV (t, wrist_*, object_* [, label])")
    c.add_argument("-o", "--output", required=True, help="demonstrations CSV to write")
    c.add_argument("--wrist-to-grasp", default=None, metavar='"x y z qw qx qy qz"',
                   help="wrist sensor → grasp frame transform (default: the teacher's glove)")
    c.add_argument("--seed", type=seed_int, default=0,
                   help="seeds subsampling and split, 0 … 2**63-1 (default %(default)s)")
    _add_conversion_args(c)
    add_json_flag(c)
    c.set_defaults(func=run_convert)

    a = s.add_parser("import-acronym", help="ACRONYM grasps (HDF5) → demonstrations",
                     description="Object ← gripper transforms of an ACRONYM file to grasp poses "
                                 "in graspplan's grasp frame (0.1034 m along the approach, "
                                 "closing along +y). Label: success / failure.")
    a.add_argument("h5", help="ACRONYM .h5 file")
    a.add_argument("-o", "--output", required=True, help="demonstrations CSV to write")
    a.add_argument("--successful-only", action="store_true",
                   help="keep only grasps that held the object in simulation")
    add_json_flag(a)
    a.set_defaults(func=run_import_acronym)


def _summary(args, out, poses, split, label, extra):
    lab = {}
    if label is not None:
        names, counts = np.unique(np.asarray(label, dtype=str), return_counts=True)
        lab = {str(n) if n else "(transition)": int(c) for n, c in zip(names, counts)}
    obj = {"output": str(out), "rows": len(poses), "labels": lab, **extra}
    if split is not None:
        obj["split"] = {s: int(np.sum(split == s)) for s in ("train", "val1", "val2")}
    return obj


def run_simulate(args) -> int:
    """Run ``graspplan demos simulate``; returns the exit code."""
    from graspplan.learn.streams import (
        convert_stream,
        format_raw_stream,
        parse_raw_stream,
        write_raw_stream,
    )
    from graspplan.synthetic import get_object, simulate_stream

    out = check_output_path(args.output, what="-o/--output")
    obj = get_object(args.object)
    if not (math.isfinite(args.duration) and args.duration > 0):
        raise InputError(f"--duration must be a positive number of seconds, "
                         f"got {args.duration}")
    if not (math.isfinite(args.rate) and args.rate > 0):
        raise InputError(f"--rate must be a positive number of Hz, got {args.rate}")
    shortest = min_duration(obj)
    if args.duration < shortest:
        raise InputError(f"--duration {args.duration:g} s is too short for the {obj.name}: its "
                         f"{len(obj.grasps)} grasps, up to {obj.visits[1]} visits each and the "
                         f"transitions between them need at least {shortest:g} s")
    kw: dict = {} if args.raw else _conversion_kwargs(args)
    stream = simulate_stream(obj, seed=args.seed, duration=args.duration, rate=args.rate)
    if args.raw:
        write_raw_stream(out, stream)
        summary = _summary(args, out, stream.t, None, stream.label,
                           {"object": obj.name, "frames": len(stream), "raw": True})
        emit(args, summary, f"wrote {out}: raw stream of {obj.name}, {len(stream)} frames at "
                            f"{args.rate:g} Hz ({np.mean(stream.label == ''):.1%} transition)")
        return 0
    # through the CSV text: identical to ``simulate --raw`` followed by ``convert``
    stream = parse_raw_stream(format_raw_stream(stream), source=stream.source)
    poses, split, label = convert_stream(stream, seed=args.seed, **kw)
    write_demonstrations(out, poses, split, label)
    summary = _summary(args, out, poses, split, label, {"object": obj.name, "raw": False})
    emit(args, summary, f"wrote {out}: {len(poses)} demonstrations of {obj.name}")
    return 0


def run_convert(args) -> int:
    """Run ``graspplan demos convert``; returns the exit code."""
    from graspplan.learn.streams import DEFAULT_WRIST_TO_GRASP, convert_stream, read_raw_stream
    from graspplan.quaternion import parse_pose

    out = check_output_path(args.output, what="-o/--output")
    kw = _conversion_kwargs(args)
    t_sg = (DEFAULT_WRIST_TO_GRASP if args.wrist_to_grasp is None
            else parse_pose(args.wrist_to_grasp, what="--wrist-to-grasp"))
    stream = read_raw_stream(args.raw)
    poses, split, label = convert_stream(stream, wrist_to_grasp=t_sg, seed=args.seed, **kw)
    write_demonstrations(out, poses, split, label)
    summary = _summary(args, out, poses, split, label, {"frames": len(stream)})
    emit(args, summary, f"wrote {out}: {len(poses)} demonstrations from {len(stream)} frames "
                        f"of {args.raw}")
    return 0


def run_import_acronym(args) -> int:
    """Run ``graspplan demos import-acronym``; returns the exit code."""
    from graspplan.learn.acronym import read_acronym

    out = check_output_path(args.output, what="-o/--output")
    try:
        g = read_acronym(args.h5)
    except ImportError as e:
        raise InputError(str(e)) from None
    keep = g.success if args.successful_only else np.ones(len(g.poses), bool)
    if not keep.any():
        raise InputError(f"{args.h5}: no successful grasps to import")
    label = np.where(g.success, "success", "failure")[keep]
    write_demonstrations(out, g.poses[keep], None, label)
    summary = _summary(args, out, g.poses[keep], None, label,
                       {"source": str(args.h5), "grasps": len(g.poses),
                        "successful": int(g.success.sum())})
    emit(args, summary, f"wrote {out}: {int(keep.sum())} of {len(g.poses)} grasps "
                        f"({int(g.success.sum())} successful)")
    return 0
