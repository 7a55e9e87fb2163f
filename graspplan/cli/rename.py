"""``graspplan rename MODEL.json c0=handle c1=head …``: name a model's clusters."""

from __future__ import annotations

from pathlib import Path

from graspplan.cli import add_json_flag, check_output_path, emit
from graspplan.errors import InputError
from graspplan.model import load_model


def register(sub) -> None:
    """Add the ``rename`` command to the ``graspplan`` subparsers."""
    p = sub.add_parser(
        "rename", help="rename the clusters of a model file (e.g. c0=handle)",
        description="Give a model's clusters names (a learned model calls them c0, c1, … in "
                    "order of decreasing weight; 'graspplan menu MODEL.json' lists them). The "
                    "file is rewritten atomically (never half-written); the clusters keep "
                    "their order and every other key.")
    p.add_argument("model", help="affordance-model JSON file")
    p.add_argument("renames", nargs="+", metavar="OLD=NEW",
                   help="a cluster's current name and its new name, e.g. c0=handle")
    p.add_argument("-o", "--output", default=None,
                   help="write the renamed model here (default: rewrite MODEL.json in place)")
    add_json_flag(p)
    p.set_defaults(func=run)


def parse_renames(items: list[str]) -> dict[str, str]:
    """``["c0=handle", …]`` → ``{"c0": "handle", …}``; InputError naming a malformed item."""
    out: dict[str, str] = {}
    for item in items:
        old, sep, new = item.partition("=")
        old, new = old.strip(), new.strip()
        if not sep or not old or not new:
            raise InputError(f"{item!r}: expected OLD=NEW, e.g. c0=handle")
        if old in out:
            raise InputError(f"{old!r} is renamed twice ({old}={out[old]}, {item})")
        out[old] = new
    return out


def run(args) -> int:
    """Run ``graspplan rename`` on parsed arguments; returns the exit code."""
    mapping = parse_renames(args.renames)
    out = Path(args.output or args.model)
    check_output_path(out)
    model = load_model(args.model)
    renamed = model.renamed(mapping)
    renamed.save(out)
    names = [c.name for c in renamed.clusters]
    emit(args, {"output": str(out), "object": renamed.object, "clusters": names,
                "renamed": mapping},
         f"{renamed.object}: {', '.join(f'{o} -> {n}' for o, n in mapping.items())}; "
         f"wrote {out}")
    return 0
