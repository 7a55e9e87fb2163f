"""``graspplan menu MODEL.json``: the clusters of a model as a table."""

from __future__ import annotations

from graspplan.cli import add_json_flag, emit
from graspplan.model import (
    format_table,
    load_model,
    resolve_model_path,
    shipped_models,
    summarize_cluster,
)


def register(sub) -> None:
    """Add the ``menu`` command to the ``graspplan`` subparsers."""
    p = sub.add_parser("menu", help="list the grasps (clusters) of an affordance model",
                       description="List the clusters of an affordance model: type, weight, "
                                   "mean position [m], 1-sigma spread [m], concentration and "
                                   "a girdle's free rotation axis (object frame).")
    p.add_argument("model", help="affordance-model JSON file, or the name of a shipped model "
                                 f"({', '.join(shipped_models())})")
    add_json_flag(p)
    p.set_defaults(func=run)


def _vec(v, fmt="{:+.3f}"):
    return "-" if v is None else "(" + " ".join(fmt.format(x) for x in v) + ")"


def run(args) -> int:
    """Run ``graspplan menu`` on parsed arguments; returns the exit code."""
    path = resolve_model_path(args.model)
    model = load_model(path)
    rows = [summarize_cluster(c) for c in model.clusters]
    obj = {"object": model.object, "file": str(path), "clusters": rows}
    text_rows = [{
        "name": r["name"], "type": r["type"], "weight": f"{r['weight']:.3f}",
        "mean": _vec(r["mean"]), "spread": _vec([1e3 * s for s in r["spread"]], "{:.1f}") + " mm",
        "kappa": f"{r['concentration']:.1f}",
        "axis": _vec(r["free_axis"], "{:+.2f}") if r["free_axis"] else "-",
    } for r in rows]
    cols = [("name", "name"), ("type", "type"), ("weight", "weight"), ("mean", "mean [m]"),
            ("spread", "1-sigma spread"), ("kappa", "kappa"), ("axis", "free axis (girdle)")]
    head = f"{model.object}: {len(rows)} grasp{'s' if len(rows) != 1 else ''} ({path})"
    emit(args, obj, head + "\n" + format_table(text_rows, cols))
    return 0
