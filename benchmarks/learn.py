"""Full-protocol model selection (M = 10, Ω = 80, 1000/250/250) vs scikit-learn, same run.

Ours: ``graspplan.learn.selection.select_model`` on 2 workers, wall time, median of --repeats.

Peer: scikit-learn's ``GaussianMixture`` (full covariance) on the same poses as 7-D vectors
with sign-canonical quaternions (w >= 0), doing *the same EM fits*: for every structure, the
same number of components, and for each restart the same number of EM iterations as ours took
(``max_iter = n_iter``, ``tol = 0``). Timing all 5200 sklearn fits would take minutes, so a
seeded sample of ``--sample`` restarts per structure is timed and extrapolated to all Ω
restarts of that structure (said in the output). sklearn is timed with its default k-means
initialisation (ours also starts from k-means) and with ``random_from_data``, its cheapest.

Run: ``.venv/bin/python benchmarks/learn.py`` (about a minute).
"""

from __future__ import annotations

import argparse
import statistics
import time
import warnings

import numpy as np


def hammer_like(n: int, rng: np.random.Generator) -> np.ndarray:
    """A hammer-like object: handle girdle + two head Watson clusters + ~4 % transitions."""
    from graspplan import quaternion as Q
    from graspplan.learn import PoseMixture

    axes = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0]])
    mix = PoseMixture.from_parameters(
        [0.4, 0.3, 0.3], [[0.0, 0, 0], [0.14, 0, 0.02], [0.14, 0, -0.02]],
        [np.diag([1e-3, 1e-5, 1e-5]), 2e-5 * np.eye(3), 2e-5 * np.eye(3)],
        ["girdle", "watson", "watson"], [axes, [0.7071, 0, -0.7071, 0], [0.7071, 0, 0.7071, 0]],
        [40.0, 150.0, 150.0])
    X, _ = mix.sample(n, rng)
    n_tr = int(0.04 * n)
    a, b = rng.integers(0, n, (2, n_tr))
    t = rng.random((n_tr, 1))
    trans = np.hstack([(1 - t) * X[a, :3] + t * X[b, :3],
                       Q.slerp(X[a, 3:], X[b, 3:], t[:, 0])])
    X[rng.choice(n, n_tr, replace=False)] = trans
    return X[rng.permutation(n)]


def sklearn_fit_time(Xc, m, n_iter, init, seed):
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.mixture import GaussianMixture

    gm = GaussianMixture(m, covariance_type="full", max_iter=max(int(n_iter), 1), tol=0.0,
                         init_params=init, n_init=1, random_state=seed, reg_covar=1e-7)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        t = time.perf_counter()
        gm.fit(Xc)
        return time.perf_counter() - t


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--sample", type=int, default=3, help="sklearn restarts timed per structure")
    ap.add_argument("--max-clusters", type=int, default=10)
    ap.add_argument("--restarts", type=int, default=80)
    args = ap.parse_args()

    from graspplan import quaternion as Q
    from graspplan.learn.selection import select_model

    rng = np.random.default_rng(0)
    X = hammer_like(1500, rng)
    train, val1, val2 = X[:1000], X[1000:1250], X[1250:]
    walls, res = [], None
    for _ in range(args.repeats):
        t = time.perf_counter()
        res = select_model(train, val1, val2, max_clusters=args.max_clusters,
                           restarts=args.restarts, weight_ratio=5.0, seed=0,
                           workers=args.workers)
        walls.append(time.perf_counter() - t)
    ours = statistics.median(walls)
    n_fits = res.fits
    iters = np.concatenate([r.n_iter for r in res.results])
    print(f"graspplan select_model: M={args.max_clusters}, Omega={args.restarts}, "
          f"{len(train)}/{len(val1)}/{len(val2)} samples, {args.workers} workers")
    print(f"  wall time       : median {ours:.2f} s over {args.repeats} runs "
          f"({', '.join(f'{w:.2f}' for w in walls)})")
    print(f"  EM fits         : {n_fits} ({iters.sum()} EM iterations, median "
          f"{np.median(iters):.0f}, max {iters.max()} per fit)")
    print(f"  selected        : {res.structure}, weights "
          f"{np.round(np.sort(res.model.weights_)[::-1], 3).tolist()}")

    Xc = np.hstack([train[:, :3], Q.canonical(train[:, 3:])])
    srng = np.random.default_rng(1)
    totals = {}
    for init in ("kmeans", "random_from_data"):
        total, timed = 0.0, 0
        for r in res.results:
            if r.restarts == 0:
                continue
            pick = srng.choice(r.restarts, size=min(args.sample, r.restarts), replace=False)
            ts = [sklearn_fit_time(Xc, r.structure.n_components, r.n_iter[i], init, int(i))
                  for i in pick]
            timed += len(ts)
            total += np.mean(ts) * r.restarts
        totals[init] = (total, timed)
    print("scikit-learn GaussianMixture(full), 7-D poses, same fits and iteration counts "
          f"(timed {totals['kmeans'][1]} fits per init, extrapolated to {n_fits}):")
    for init, (total, _) in totals.items():
        print(f"  init={init:17s}: {total:7.1f} s   ratio sklearn/graspplan = "
              f"{total / ours:5.1f}x")
    ok = ours <= 30.0
    print(f"target: <= 30 s wall -> {'met' if ok else 'NOT met'}; >= 50x faster than sklearn "
          f"-> {'met' if totals['kmeans'][0] / ours >= 50 else 'NOT met'} (k-means init), "
          f"{'met' if totals['random_from_data'][0] / ours >= 50 else 'NOT met'} "
          "(random_from_data init)")


if __name__ == "__main__":
    main()
