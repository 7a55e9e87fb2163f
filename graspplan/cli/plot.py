"""``graspplan plot MODEL.json [--demos CSV] -o fig.png``: positions and palm directions."""

from __future__ import annotations

from graspplan.cli import add_json_flag, check_output_path, emit
from graspplan.errors import InputError


def register(sub) -> None:
    """Add the ``plot`` command to the ``graspplan`` subparsers."""
    p = sub.add_parser(
        "plot", help="draw a model: position ellipsoids and palm directions",
        description="Left: grasp positions with each cluster's 1-sigma ellipsoid and the "
                    "object's geometry; right: palm directions on the unit sphere with girdle "
                    "circles and Watson mean directions; one colour per cluster.")
    p.add_argument("model", help="affordance-model JSON file, or a shipped model's name "
                                 "(graspplan menu NAME lists one)")
    p.add_argument("-o", "--output", required=True, help="PNG file to write")
    p.add_argument("--demos", default=None, help="demonstrations CSV to draw as well")
    p.add_argument("--title", default=None)
    add_json_flag(p)
    p.set_defaults(func=run)


def run(args) -> int:
    """Run ``graspplan plot`` on parsed arguments; returns the exit code."""
    from graspplan.learn.demos import read_demonstrations
    from graspplan.model import load_model, resolve_model_path
    from graspplan.viz.plots import plot_model

    out = check_output_path(args.output, what="-o/--output")
    if out.suffix.lower() != ".png":
        raise InputError(f"{out}: the figure is written as PNG; name it *.png")
    model = load_model(resolve_model_path(args.model))
    demos = read_demonstrations(args.demos).poses if args.demos else None
    try:
        plot_model(model, out, demos=demos, title=args.title)
    except ImportError as e:
        raise InputError(str(e)) from None
    emit(args, {"output": str(out), "clusters": len(model.clusters),
                "demonstrations": 0 if demos is None else len(demos)}, f"wrote {out}")
    return 0
