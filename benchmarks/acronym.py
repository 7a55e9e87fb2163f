"""ACRONYM Mug: does a learned grasp menu rank held-out successful grasps above failed ones.

Reads the real ACRONYM sample (CC BY-NC 4.0, not in this repository): ``--h5 FILE``, else
:func:`graspplan.learn.acronym.find_sample` (``$GRASPPLAN_ACRONYM``, a file or a folder); exits
with status 2 and says how to get it when it is missing. 60 % of the successful grasps train
both models, split 2/3 : 1/6 : 1/6 into train / val1 / val2 for graspplan's selection (the
seed's protocol: M = 10, Ω = 80, λ = 5); the baseline, scikit-learn's ``GaussianMixture`` (full
covariances, 1–10 components chosen by BIC, 7-D vectors ``[x y z qw qx qy qz]`` with ``qw >=
0``), is fitted on the same 60 %. The test set is the other 40 % of the successful grasps
(positives) and every failed grasp (negatives); the score is the model's log-density; the metric
is the ROC AUC.

The Panda gripper is symmetric under a half-turn about its approach axis, so with ``--symmetric``
(the default) every training grasp is also given turned by 180° about its grasp-frame z axis,
for both models alike (the same physical grasp). ``--no-symmetric`` turns that off.

Run: ``.venv/bin/python benchmarks/acronym.py``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np


def half_turn(poses):
    """Poses (n, 7) turned by 180° about their own grasp-frame z axis."""
    from graspplan import quaternion as quat

    out = np.array(poses, float)
    out[:, 3:] = quat.canonical(quat.multiply(out[:, 3:], np.array([0.0, 0, 0, 1])))
    return out


def sklearn_gmm(train, seed, max_components=10):
    from sklearn.mixture import GaussianMixture

    best, best_bic = None, np.inf
    for k in range(1, max_components + 1):
        g = GaussianMixture(k, covariance_type="full", n_init=5, random_state=seed,
                            reg_covar=1e-6).fit(train)
        b = g.bic(train)
        if b < best_bic:
            best, best_bic = g, b
    return best


def main(argv=None) -> int:
    from sklearn.metrics import roc_auc_score

    from graspplan import quaternion as quat
    from graspplan.learn.acronym import SAMPLE_HINT, find_sample, read_acronym
    from graspplan.learn.selection import select_model

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--h5", default=None, help="ACRONYM file (default: find_sample())")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--restarts", type=int, default=80)
    p.add_argument("--workers", type=int, default=None)
    p.add_argument("--no-symmetric", action="store_true")
    args = p.parse_args(argv)

    if args.h5 is None:
        sample = find_sample()
        if sample is None:
            print(f"benchmarks/acronym.py: the ACRONYM sample is missing: {SAMPLE_HINT}",
                  file=sys.stderr)
            return 2
        args.h5 = str(sample)
    g = read_acronym(args.h5)
    rng = np.random.default_rng(args.seed)
    pos = np.flatnonzero(g.success)
    neg = np.flatnonzero(~g.success)
    pos = pos[rng.permutation(len(pos))]
    n_fit = int(round(0.6 * len(pos)))
    fit, held = g.poses[pos[:n_fit]], g.poses[pos[n_fit:]]
    test = np.vstack([held, g.poses[neg]])
    y = np.r_[np.ones(len(held)), np.zeros(len(neg))]
    if not args.no_symmetric:
        fit = np.vstack([fit, half_turn(fit)])
    fit = fit[rng.permutation(len(fit))]
    n_v = len(fit) // 6
    train, val1, val2 = fit[:len(fit) - 2 * n_v], fit[len(fit) - 2 * n_v:len(fit) - n_v], \
        fit[len(fit) - n_v:]
    print(f"{Path(args.h5).name}: {len(g.poses)} grasps, {len(pos)} successful; fit on "
          f"{n_fit} successful" + ("" if args.no_symmetric else " (+ their half-turns)")
          + f"; test {len(held)} held-out successful vs {len(neg)} failed")

    t0 = time.perf_counter()
    res = select_model(train, val1, val2, restarts=args.restarts, seed=args.seed,
                       workers=args.workers)
    t_ours = time.perf_counter() - t0
    auc_ours = roc_auc_score(y, res.model.score_samples(test))

    t0 = time.perf_counter()
    X = fit.copy()
    X[:, 3:] = quat.canonical(X[:, 3:])
    T = test.copy()
    T[:, 3:] = quat.canonical(T[:, 3:])
    gmm = sklearn_gmm(X, args.seed)
    t_sk = time.perf_counter() - t0
    auc_sk = roc_auc_score(y, gmm.score_samples(T))

    print(f"graspplan  ({res.structure}, {res.structure.n_components} clusters, "
          f"{t_ours:5.1f} s): ROC AUC {auc_ours:.3f}")
    print(f"sklearn GMM ({gmm.n_components} components by BIC, 7-D, {t_sk:5.1f} s): "
          f"ROC AUC {auc_sk:.3f}")
    print(f"AUC difference (graspplan − sklearn): {auc_ours - auc_sk:+.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
