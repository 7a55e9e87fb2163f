"""``graspplan demo``: the main job end to end with defaults.

Today: demonstrations of a hammer from the synthetic teacher → ``learn`` (the seed's full
protocol) → the grasp menu. Files go to ``--out`` (default ``out/``).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from graspplan.cli import add_json_flag, emit
from graspplan.errors import InputError


def register(sub) -> None:
    p = sub.add_parser("demo", help="run the main job end to end with defaults",
                       description="Simulate a teacher demonstrating a hammer, learn its grasp "
                                   "affordances with the seed's full protocol and print the "
                                   "grasp menu.")
    p.add_argument("--out", default="out", help="folder for the files (default %(default)s)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=int, default=None)
    add_json_flag(p)
    p.set_defaults(func=run)


def _hammer_demonstrations(seed: int) -> np.ndarray:
    """1500 object-frame hand poses of a hammer (handle girdle, two head grasps)."""
    try:  # the full teacher, when installed
        from graspplan.learn.teacher import simulate  # type: ignore[attr-defined]

        return simulate("hammer", seed=seed).poses
    except ImportError:
        pass
    from graspplan.learn import PoseMixture

    rng = np.random.default_rng(seed)
    mix = PoseMixture.from_parameters(
        [0.4, 0.3, 0.3], [[0.0, 0, 0], [0.14, 0, 0.02], [0.14, 0, -0.02]],
        [np.diag([1e-3, 1e-5, 1e-5]), 2e-5 * np.eye(3), 2e-5 * np.eye(3)],
        ["girdle", "watson", "watson"],
        [[[1.0, 0, 0, 0], [0, 1.0, 0, 0]], [0.7071, 0, -0.7071, 0], [0.7071, 0, 0.7071, 0]],
        [40.0, 150.0, 150.0])
    X, _ = mix.sample(1500, rng)
    return X[rng.permutation(len(X))]


def run(args) -> int:
    from graspplan.cli import main as cli_main
    from graspplan.learn.demos import write_demonstrations

    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(f"{out}: cannot create the output folder: {e.strerror}") from None
    t0 = time.perf_counter()
    demos = write_demonstrations(out / "hammer_demos.csv", _hammer_demonstrations(args.seed))
    model = out / "hammer.json"
    learn = ["learn", str(demos), "-o", str(model), "--object", "hammer", "--seed",
             str(args.seed)] + (["--workers", str(args.workers)] if args.workers else [])
    if args.json:
        learn += ["--json", "-q"]
    if not args.json:
        print(f"1. demonstrations: {demos}", flush=True)
        print("2. learning (M = 10 clusters, 80 restarts, 65 structures) ...", flush=True)
    rc = cli_main(learn) if not args.json else _quiet(cli_main, learn)
    if rc:
        return rc
    if not args.json:
        print("3. the grasp menu:", flush=True)
        return cli_main(["menu", str(model)])
    emit(args, {"demonstrations": str(demos), "model": str(model),
                "elapsed_s": round(time.perf_counter() - t0, 3)})
    return 0


def _quiet(fn, argv):
    saved = sys.stdout
    try:
        sys.stdout = open("/dev/null", "w")  # noqa: SIM115
        return fn(argv)
    finally:
        sys.stdout.close()
        sys.stdout = saved
