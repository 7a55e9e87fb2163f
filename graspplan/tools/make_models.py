"""Regenerate ``models/*.json`` (``make models``): teacher → ``graspplan learn`` → named clusters.

For each object of :data:`graspplan.synthetic.OBJECTS`:

1. ``graspplan demos simulate OBJECT --seed 0 -o OBJECT.csv`` (in a temporary folder),
2. ``graspplan learn OBJECT.csv -o OBJECT.json --object OBJECT --seed 0`` (the full protocol),
3. each learned cluster is named after the reference grasp it matches
   (:func:`graspplan.learn.evaluation.score_model`; an unmatched one is ``extra-N``), and the
   object's geometry and the commands are added as the extra keys ``geometry`` and ``teacher``.

The output is byte-identical from run to run (learning is deterministic for a seed and does not
depend on the number of workers).

Usage: ``python -m graspplan.tools.make_models [--out models] [--objects …] [--check]``.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import sys
import tempfile
from pathlib import Path

from graspplan.learn.evaluation import score_model
from graspplan.model import AffordanceModel, load_model
from graspplan.synthetic import OBJECTS, get_object, reference_model

__all__ = ["build_model", "main"]


def name_clusters(model: AffordanceModel, obj: str) -> AffordanceModel:
    """``model`` with clusters named after the reference grasps they match."""
    score = score_model(model, reference_model(obj))
    names = {i: n for i, n in score.pairs}
    extra = 0
    clusters = []
    for i, c in enumerate(model.clusters):
        if i in names:
            nm = names[i]
        else:
            extra += 1
            nm = f"extra-{extra}"
        clusters.append(dataclasses.replace(c, name=nm))
    return dataclasses.replace(model, clusters=tuple(clusters))


def build_model(obj: str, folder: Path, *, seed: int = 0, workers: int | None = None,
                restarts: int | None = None) -> AffordanceModel:
    """Simulate, learn (through the command line) and name one object's model."""
    from graspplan.cli import main as cli

    o = get_object(obj)
    demos = folder / f"{o.name}.csv"
    raw_json = folder / f"{o.name}.learned.json"
    sim = ["demos", "simulate", o.name, "--seed", str(seed), "-o", str(demos)]
    learn = ["learn", str(demos), "-o", str(raw_json), "--object", o.name, "--seed", str(seed),
             "-q"]
    if restarts:
        learn += ["--restarts", str(restarts)]
    # the number of workers does not change the result, so it is not recorded
    run_learn = learn + (["--workers", str(workers)] if workers else [])
    for argv in (sim, run_learn):
        with contextlib.redirect_stdout(io.StringIO()):
            rc = cli(argv + ["--json"])
        if rc:
            raise SystemExit(f"graspplan {' '.join(argv)} failed with exit code {rc}")
    model = name_clusters(load_model(raw_json), o.name)
    demo_name = demos.name
    extra = dict(model.extra)
    extra["geometry"] = [dict(g) for g in o.geometry]
    extra["teacher"] = {
        "description": o.description,
        "commands": ["graspplan " + " ".join(sim).replace(str(demos), demo_name),
                     "graspplan " + " ".join(learn).replace(str(demos), demo_name).replace(
                         str(raw_json), f"{o.name}.json")],
        "reference_grasps": [g.name for g in o.grasps],
    }
    return dataclasses.replace(model, extra=extra)


def main(argv=None) -> int:
    """Regenerate (or ``--check``) the shipped models; returns the exit code."""
    p = argparse.ArgumentParser(prog="python -m graspplan.tools.make_models",
                                description=__doc__.splitlines()[0])
    p.add_argument("--out", default="models", help="folder (default %(default)s)")
    p.add_argument("--objects", nargs="+", default=list(OBJECTS))
    p.add_argument("--workers", type=int, default=None)
    p.add_argument("--check", action="store_true",
                   help="do not write; exit 1 when a file would change")
    args = p.parse_args(argv)
    out = Path(args.out)
    if not out.is_dir():
        print(f"{out}: no such folder", file=sys.stderr)
        return 2
    changed = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.objects:
            model = build_model(name, Path(tmp), workers=args.workers)
            path = out / f"{name}.json"
            text = model.to_json()
            old = path.read_text(encoding="utf-8") if path.exists() else None
            if old != text:
                changed.append(path)
            if not args.check:
                model.save(path)
            print(f"{path}: {', '.join(model.names)}" + ("" if old != text or args.check
                                                          else " (unchanged)"))
    if args.check and changed:
        print("would change: " + ", ".join(map(str, changed)), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
