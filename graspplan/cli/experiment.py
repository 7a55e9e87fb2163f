"""``graspplan experiment [--trials 10] [--objects …] -o DIR``: the seed's Fig. 4 and Fig. 11."""

from __future__ import annotations

import math
import shlex
import sys
from pathlib import Path

from graspplan.cli import add_json_flag, check_output_path, emit
from graspplan.errors import InputError


def register(sub) -> None:
    """Add the ``experiment`` command to the ``graspplan`` subparsers."""
    from graspplan.learn.streams import DEFAULT_MAX_SPEED
    from graspplan.synthetic import OBJECTS
    from graspplan.synthetic.experiment import ExperimentSettings

    d = ExperimentSettings()

    p = sub.add_parser(
        "experiment", help="reproduce the seed's experiments (Fig. 4 and Fig. 11)",
        description="For each object and trial: the synthetic teacher, conversion, the seed's "
                    "model selection, and the score of the filtered and unfiltered winners "
                    "against the reference grasps. Writes Markdown/CSV tables and PNG charts.")
    p.add_argument("-o", "--output", required=True, help="folder for the results (created)")
    p.add_argument("--trials", type=int, default=10,
                   help="trials per object; trial t uses seed t (default %(default)s)")
    p.add_argument("--objects", nargs="+", default=None, metavar="OBJECT",
                   help=f"objects (default: all of {', '.join(OBJECTS)})")
    p.add_argument("--max-clusters", type=int, default=d.max_clusters, metavar="M",
                   help="largest number of clusters tried (default %(default)s)")
    p.add_argument("--restarts", type=int, default=d.restarts, metavar="R",
                   help="EM initialisations per structure (default %(default)s)")
    p.add_argument("--weight-ratio", type=float, default=d.weight_ratio, metavar="L",
                   help="the filtered winner drops structures whose max(w)/min(w) >= L "
                        "(a ratio of cluster weights, unitless; default %(default)s)")
    p.add_argument("--samples", type=int, default=d.samples, metavar="N",
                   help="frames kept per trial after conversion, split 2/3 : 1/6 : 1/6 into "
                        "train/val1/val2 (default %(default)s)")
    p.add_argument("--duration", type=float, default=d.duration, metavar="S",
                   help="teacher trial length [s] (default %(default)s)")
    p.add_argument("--max-speed", type=float, default=None, metavar="V",
                   help=f"dwell filter: drop frames where the hand moves faster than V [m/s] "
                        f"relative to the object (default {DEFAULT_MAX_SPEED:g})")
    p.add_argument("--no-dwell-filter", action="store_true",
                   help="keep transition frames (the seed's conversion; default: filter)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="worker processes for model selection (default: every CPU); the "
                        "results do not depend on it")
    p.add_argument("--no-plots", action="store_true",
                   help="tables only (default: also PNG charts)")
    p.add_argument("--redraw", action="store_true",
                   help="run no trial: redraw fig4.png and fig11.png of the -o folder from its "
                        "summary.json (default: run the experiment)")
    p.add_argument("-q", "--quiet", action="store_true",
                   help="no per-trial progress on stderr (default: shown)")
    add_json_flag(p)
    p.set_defaults(func=run)


def _command(args) -> str:
    """The command line that reproduces this run (every protocol setting spelled out)."""
    parts = ["graspplan", "experiment", "--trials", str(args.trials)]
    if args.objects:
        parts += ["--objects", *args.objects]
    parts += ["--max-clusters", str(args.max_clusters), "--restarts", str(args.restarts),
              "--weight-ratio", f"{args.weight_ratio:g}", "--samples", str(args.samples),
              "--duration", f"{args.duration:g}"]
    if args.no_dwell_filter:
        parts.append("--no-dwell-filter")
    elif args.max_speed is not None:
        parts += ["--max-speed", f"{args.max_speed:g}"]
    if args.no_plots:
        parts.append("--no-plots")
    parts += ["-o", args.output]
    return " ".join(shlex.quote(p) for p in parts)


def run(args) -> int:
    """Run ``graspplan experiment`` on parsed arguments; returns the exit code."""
    from graspplan.learn.streams import DEFAULT_MAX_SPEED
    from graspplan.synthetic import get_object
    from graspplan.synthetic.experiment import ExperimentSettings, run_experiment, write_report

    out = Path(args.output)
    if args.redraw:
        from graspplan.synthetic.experiment import redraw_figures

        files = redraw_figures(out)
        emit(args, {"output": str(out), "files": [str(f) for f in files]},
             f"redrew {', '.join(f.name for f in files)} in {out}")
        return 0
    if args.trials < 1:
        raise InputError(f"--trials must be >= 1, got {args.trials}")
    for name, v, lo in (("--max-clusters", args.max_clusters, 1), ("--restarts", args.restarts, 1),
                        ("--samples", args.samples, 6)):
        if v < lo:
            raise InputError(f"{name} must be >= {lo}, got {v}")
    if not args.weight_ratio > 1:
        raise InputError(f"--weight-ratio must be > 1, got {args.weight_ratio}")
    if args.no_dwell_filter and args.max_speed is not None:
        raise InputError("--max-speed and --no-dwell-filter exclude each other")
    if args.max_speed is not None and not args.max_speed > 0:
        raise InputError(f"--max-speed must be > 0, got {args.max_speed}")
    for o in args.objects or []:
        get_object(o)
    if not (math.isfinite(args.duration) and args.duration > 0):
        raise InputError(f"--duration must be a positive number of seconds, got {args.duration}")
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers must be >= 1, got {args.workers}")
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: exists and is not a folder")
    # the folder is made only when there is something to write in it: checked here, made below
    anchor = next(p for p in (out, *out.absolute().parents) if p.exists())
    if not anchor.is_dir():
        raise InputError(f"-o/--output {out}: {anchor} is not a folder")
    try:
        check_output_path(anchor / "summary.json")
    except InputError as e:
        raise InputError(f"-o/--output {out}: cannot write there ({e})") from None
    if not args.no_plots:
        from graspplan.viz.plots import pyplot

        try:
            pyplot()
        except ImportError as e:
            raise InputError(f"{e} (or pass --no-plots)") from None
    settings = ExperimentSettings(
        max_clusters=args.max_clusters, restarts=args.restarts, weight_ratio=args.weight_ratio,
        samples=args.samples, duration=args.duration,
        max_speed=None if args.no_dwell_filter else (
            DEFAULT_MAX_SPEED if args.max_speed is None else args.max_speed),
        workers=args.workers)
    verbose = not args.quiet and not args.json

    def progress(obj, trial, rows):
        if verbose:
            f, u = rows
            sys.stderr.write(f"  {obj:13s} trial {trial}: filtered {f['structure']:>6s} "
                             f"TP {f['tp']} FP {f['fp']} FN {f['fn']} | unfiltered "
                             f"{u['structure']:>6s} TP {u['tp']} FP {u['fp']} FN {u['fn']} "
                             f"({f['elapsed_s']:.1f} s)\n")
            sys.stderr.flush()

    result = run_experiment(args.objects, args.trials, settings, progress)
    command = _command(args)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(f"{out}: cannot create the folder: {e.strerror}") from None
    files = write_report(result, out, command=command, plots=not args.no_plots)
    from graspplan.synthetic.experiment import fig4_table

    f4 = fig4_table(result)
    summary = {"output": str(out), "files": [str(f) for f in files],
               "elapsed_s": round(result.elapsed, 1),
               "fig4": [{k: r[k] for k in ("object", "tp", "fp", "fn", "tpr", "prc", "fdr")}
                        for r in f4]}
    lines = [f"{r['object']:13s} TP {r['tp']:.2f}  FP {r['fp']:.2f}  FN {r['fn']:.2f}  "
             f"TPR {r['tpr']:.3f}  PRC {r['prc']:.3f}" for r in f4]
    lines.append(f"wrote {len(files)} files to {out} in {result.elapsed:.0f} s")
    emit(args, summary, "\n".join(lines))
    return 0
