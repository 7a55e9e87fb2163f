"""``graspplan learn DEMOS.csv -o MODEL.json``: the seed's model selection, end to end."""

from __future__ import annotations

import math
import sys
from pathlib import Path

from graspplan import __version__
from graspplan.cli import (
    MAX_WORKERS,
    add_json_flag,
    bounded_float,
    bounded_int,
    check_output_path,
    emit,
    seed_int,
)
from graspplan.errors import InputError
from graspplan.learn.convert import from_mixture
from graspplan.learn.demos import read_demonstrations, split_demonstrations
from graspplan.learn.distributions import KAPPA_METHODS
from graspplan.learn.selection import DEFAULTS, select_model

#: Bounds of the command line (the seed's 65 structures for M = 10; 230 for M = 20).
MAX_CLUSTERS = 20
MAX_RESTARTS = 1000
MAX_WEIGHT_RATIO = 1e6


def register(sub) -> None:
    """Add the ``learn`` command to the ``graspplan`` subparsers."""
    p = sub.add_parser(
        "learn", help="learn an affordance model from demonstrations",
        description="Fit every mixture structure with up to M clusters (each count of girdle "
                    "vs Watson components), R restarts each, pick the best restart by ICL on "
                    "val1, compare structures by ICL on val2 and drop those whose weight ratio "
                    "max/min >= L.")
    p.add_argument("demos", help="demonstrations CSV: x,y,z [m], qw,qx,qy,qz (unit, wxyz), "
                                 "optional split and label columns (docs/model-format.md); "
                                 "positions within ±1000 m")
    p.add_argument("-o", "--output", required=True, help="model JSON file to write (required)")
    p.add_argument("--max-clusters", type=bounded_int(1, MAX_CLUSTERS, name="max-clusters"),
                   default=DEFAULTS["max_clusters"], metavar="M",
                   help=f"largest number of clusters tried, 1 … {MAX_CLUSTERS} (default "
                        "%(default)s)")
    p.add_argument("--restarts", type=bounded_int(1, MAX_RESTARTS, name="restarts"),
                   default=DEFAULTS["restarts"], metavar="R",
                   help=f"EM initialisations per structure, 1 … {MAX_RESTARTS} (default "
                        "%(default)s)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--weight-ratio", type=bounded_float(1, MAX_WEIGHT_RATIO, lo_open=True,
                                                        name="weight-ratio"),
                   default=DEFAULTS["weight_ratio"], metavar="L",
                   help=f"discard structures with max(w)/min(w) >= L (a ratio of cluster "
                        f"weights, unitless), a finite number in (1, {MAX_WEIGHT_RATIO:g}] "
                        "(default %(default)s)")
    g.add_argument("--no-filter", action="store_true",
                   help="turn the weight-ratio filter off (default: on)")
    p.add_argument("--seed", type=seed_int, default=0,
                   help="seeds the split and every EM initialisation, 0 … 2**63-1 (default "
                        "%(default)s)")
    p.add_argument("--workers", type=bounded_int(1, MAX_WORKERS, name="workers"), default=None,
                   metavar="N",
                   help=f"worker processes, 1 … {MAX_WORKERS} (default: every CPU); the result "
                        "does not depend on it")
    p.add_argument("--object", default=None, metavar="NAME",
                   help="the object's name in the model file and on the menu (default: the "
                        "demonstrations file's stem, e.g. 'mug' for mug.csv)")
    p.add_argument("--object-mesh", default=None, metavar="FILE",
                   help="the object's mesh (OBJ / STL, object frame; e.g. the one 'demos "
                        "import-acronym' reports), kept in the model for the collision checks "
                        "(default: none)")
    p.add_argument("--mesh-scale", type=bounded_float(0.0, 1e6, lo_open=True, name="mesh-scale"),
                   default=1.0, metavar="S",
                   help="mesh units times S = metres (default %(default)s)")
    p.add_argument("--names", nargs="+", default=None, metavar="NAME",
                   help="cluster names in order of decreasing weight (default c0, c1, …; "
                        "fewer names than clusters leave the rest as c<i>); 'graspplan rename' "
                        "renames them later")
    p.add_argument("--kappa-method", choices=sorted(KAPPA_METHODS), default="exact",
                   help="how EM solves for concentrations (default %(default)s)")
    p.add_argument("--icl-form", choices=("map", "soft"), default="map",
                   help="classification-entropy term of ICL (default %(default)s)")
    p.add_argument("-q", "--quiet", action="store_true",
                   help="no progress line on stderr (default: shown on a terminal)")
    add_json_flag(p)
    p.set_defaults(func=run)


class _Progress:
    """One updating line on stderr: structures done and the best ICL so far."""

    def __init__(self, enabled: bool):
        self.enabled = enabled

    def __call__(self, done, total, result, best):
        if not self.enabled:
            return
        b = "-" if best is None else f"{best.icl_val2:.1f} ({best.structure})"
        sys.stderr.write(f"\r  structures {done:3d}/{total}  best ICL(val2) {b}   ")
        sys.stderr.flush()

    def close(self):
        if self.enabled:
            sys.stderr.write("\n")


def run(args) -> int:
    """Run ``graspplan learn`` on parsed arguments; returns the exit code."""
    out = Path(args.output)
    check_output_path(out)
    if args.max_clusters < 1:
        raise InputError(f"--max-clusters must be >= 1, got {args.max_clusters}")
    if args.restarts < 1:
        raise InputError(f"--restarts must be >= 1, got {args.restarts}")
    ratio = None if args.no_filter else args.weight_ratio
    if ratio is not None and not (math.isfinite(ratio) and ratio > 1):
        raise InputError(f"--weight-ratio must be > 1, got {ratio}")
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers must be >= 1, got {args.workers}")
    if args.names is not None and len(set(args.names)) != len(args.names):
        raise InputError(f"--names must be distinct, got {' '.join(args.names)}")
    extra = None
    if args.object_mesh is not None:
        extra = {"object_mesh": object_mesh_entry(args.object_mesh, args.mesh_scale, out)}
    demos = read_demonstrations(args.demos)
    train, val1, val2 = split_demonstrations(demos, seed=args.seed)
    progress = _Progress(sys.stderr.isatty() and not args.quiet and not args.json)
    try:
        res = select_model(train, val1, val2, max_clusters=args.max_clusters,
                           restarts=args.restarts, weight_ratio=ratio, seed=args.seed,
                           workers=args.workers, kappa_method=args.kappa_method,
                           icl_form=args.icl_form, progress=progress)
    finally:
        progress.close()
    skipped = [r for r in res.results if r.skipped]
    selection = {
        "max_clusters": args.max_clusters, "restarts": args.restarts, "weight_ratio": ratio,
        "criterion": "ICL", "seed": args.seed, "icl_form": args.icl_form,
        "kappa_method": args.kappa_method, "structure": str(res.structure),
        "structures": res.table(),
    }
    provenance = {
        "samples": {"train": len(train), "val1": len(val1), "val2": len(val2)},
        "sha256": demos.sha256, "demonstrations": Path(args.demos).name,
        "graspplan": __version__,
    }
    name = args.object or Path(args.demos).stem
    m = res.structure.n_components
    if args.names is not None and len(args.names) > m:
        raise InputError(f"--names gives {len(args.names)} names but {m} clusters were learned "
                         "(nothing written; name them with 'graspplan rename')")
    names = None if args.names is None else [*args.names, *(f"c{i}" for i in range(
        len(args.names), m))]
    model = from_mixture(res.model, obj=name, names=names, selection=selection,
                         provenance=provenance, extra=extra)
    model.save(out)
    summary = {
        "output": str(out), "object": name, "structure": str(res.structure),
        "clusters": res.structure.n_components, "girdle": res.structure.n_girdle,
        "watson": res.structure.n_watson,
        "icl_val2": res.results[[r.structure for r in res.results].index(res.structure)].icl_val2,
        "fits": res.fits, "elapsed_s": round(res.elapsed, 3),
        "skipped": [{"structure": str(r.structure), "reason": r.skipped} for r in skipped],
        "filtered": sum(r.filtered for r in res.results),
        "weights": [c.weight for c in model.clusters],
    }
    lines = [f"learned {name}: {res.structure.n_components} clusters "
             f"({res.structure.n_girdle} girdle, {res.structure.n_watson} Watson) from "
             f"{len(train)}/{len(val1)}/{len(val2)} samples in {res.elapsed:.1f} s "
             f"({res.fits} EM fits, {summary['filtered']} structures filtered)",
             f"wrote {out}"]
    if skipped:
        lines.append(f"skipped {len(skipped)} structures with too few training samples "
                     f"(e.g. {skipped[0].structure}: {skipped[0].skipped})")
    emit(args, summary, "\n".join(lines))
    return 0


def object_mesh_entry(file, scale: float, model_path: Path) -> dict:
    """The model file's ``object_mesh`` entry: the mesh's path relative to the model's folder
    (absolute when it is on another branch of the file system) and its scale.

    Raises
    ------
    InputError
        When the mesh is not a readable OBJ / STL file (the scene's check).
    """
    import os

    from graspplan.scene import Scene

    sc = Scene().with_object_mesh(file, [0, 0, 0, 1, 0, 0, 0], scale=scale)  # validates it
    mesh = sc.object[0].file  # resolved (a symlink loop was a clean error above)
    assert mesh is not None
    folder = model_path.resolve().parent
    try:
        rel = os.path.relpath(mesh, folder)
    except ValueError:  # pragma: no cover - another drive (Windows)
        rel = str(mesh)
    return {"file": rel, "scale": float(scale)}

