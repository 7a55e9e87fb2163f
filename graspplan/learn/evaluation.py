"""Scoring a learned model against an object's reference grasps (seed §3.3), and bootstrap tests.

Matching rule
-------------
A learned cluster k *matches* a reference grasp r when all of these hold:

1. **Position.** The learned Gaussian covers the reference region: the reference mean lies
   within ``mahalanobis`` (default 3) standard deviations of the learned Gaussian, and the
   learned mean lies within ``mahalanobis`` standard deviations of the reference region
   (Mahalanobis distances under the learned and the reference covariance respectively).
2. **Orientation type.** Both are Watson or both are girdle.
3. **Orientation.** Watson: the learned mode is within ``angle`` (default 20°) of the reference
   mode (rotation angle, sign-invariant). Girdle: the learned great circle lies within ``angle``
   of the reference one: every rotation on one circle is within ``angle`` of the other circle,
   ``2 arccos σ_min(U Vᵀ) <= angle`` for the (2, 4) axes U, V (the largest principal angle
   between the two planes of S³, as a rotation angle).

Matches are then paired one-to-one, maximising the number of pairs (ties broken by the
smallest summed distance, Hungarian algorithm). A paired learned cluster is a true positive;
an unpaired learned cluster — a spurious one, or the second half of a split grasp — is a false
positive; an unpaired reference grasp is a false negative. ``TPR = TP / (TP + FN)``,
``PRC = TP / (TP + FP)``, ``FDR = FP / (TP + FP) = 1 − PRC``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspplan import quaternion as quat
from graspplan.errors import InputError

__all__ = [
    "MATCH_ANGLE",
    "MATCH_MAHALANOBIS",
    "Score",
    "match_matrix",
    "score_model",
    "girdle_distance",
    "paired_bootstrap",
    "clusters_of",
]

#: Default orientation tolerance of the matching rule [rad].
MATCH_ANGLE = math.radians(20.0)
#: Default position tolerance of the matching rule [standard deviations].
MATCH_MAHALANOBIS = 3.0


@dataclass(frozen=True)
class _C:
    name: str
    type: str
    mean: NDArray
    cov: NDArray
    axes: NDArray  # (1, 4) or (2, 4)


def clusters_of(model) -> list:
    """Normalise a model to a list of clusters (name, type, mean, covariance, axes).

    Accepts an :class:`~graspplan.model.AffordanceModel`, a fitted
    :class:`~graspplan.learn.PoseMixture` or a list of :class:`~graspplan.model.ClusterSpec`.
    """
    if hasattr(model, "clusters"):
        model = model.clusters
    if hasattr(model, "weights_"):
        out = []
        for k in range(model.n_components):
            t = model.orientation_types_[k]
            ax = model.axes_[k] if t == "girdle" else model.axes_[k, :1]
            out.append(_C(f"c{k}", t, np.asarray(model.means_[k]),
                          np.asarray(model.covariances_[k]), np.asarray(ax)))
        return out
    return [_C(c.name, c.orientation.type, np.asarray(c.mean), np.asarray(c.covariance),
               np.atleast_2d(c.orientation.axes)) for c in model]


def _mahalanobis(x: NDArray, mean: NDArray, cov: NDArray) -> float:
    d = x - mean
    return float(np.sqrt(d @ np.linalg.solve(cov, d)))


def girdle_distance(u: ArrayLike, v: ArrayLike) -> float:
    """Largest rotation angle [rad] between two great circles of S³ spanned by (2, 4) axes.

    ``2 arccos σ_min(U Vᵀ)`` with orthonormalised U and V: 0 for the same circle, π when a
    rotation on one is a half-turn away from the other circle.
    """
    def orth(a):
        a = np.asarray(a, float)
        q, _ = np.linalg.qr(a.T)
        return q.T

    s = np.linalg.svd(orth(u) @ orth(v).T, compute_uv=False)
    return float(2.0 * np.arccos(np.clip(s.min(), 0.0, 1.0)))


def _orientation_distance(a: _C, b: _C) -> float:
    if a.type != b.type:
        return math.inf
    if a.type == "watson":
        return float(quat.angle_between(a.axes[0], b.axes[0]))
    return girdle_distance(a.axes, b.axes)


def match_matrix(learned, reference, *, angle: float = MATCH_ANGLE,
                 mahalanobis: float = MATCH_MAHALANOBIS):
    """Which learned clusters match which reference grasps (the module's rule).

    Returns
    -------
    ok : ndarray of shape (n_learned, n_reference) of bool
    cost : ndarray of shape (n_learned, n_reference)
        Summed normalised distances ``d_ref/m + d_learned/m + angle_dist/angle`` (inf where
        the types differ).
    """
    L, R = clusters_of(learned), clusters_of(reference)
    ok = np.zeros((len(L), len(R)), bool)
    cost = np.full((len(L), len(R)), np.inf)
    for i, a in enumerate(L):
        for j, r in enumerate(R):
            d_in_ref = _mahalanobis(a.mean, r.mean, r.cov)
            d_in_learned = _mahalanobis(r.mean, a.mean, a.cov)
            d_ang = _orientation_distance(a, r)
            cost[i, j] = d_in_ref / mahalanobis + d_in_learned / mahalanobis + d_ang / angle
            ok[i, j] = d_in_ref <= mahalanobis and d_in_learned <= mahalanobis and d_ang <= angle
    return ok, cost


@dataclass(frozen=True)
class Score:
    """A contingency table of a learned model against the reference grasps."""

    tp: int
    fp: int
    fn: int
    pairs: tuple = ()  #: ((learned index, reference name), ...) true positives
    false_positives: tuple = ()  #: learned indices without a reference grasp
    false_negatives: tuple = ()  #: reference names nobody learned
    details: dict = field(default_factory=dict)

    @property
    def tpr(self) -> float:
        """True-positive rate (recall), TP / (TP + FN)."""
        return self.tp / (self.tp + self.fn) if self.tp + self.fn else float("nan")

    @property
    def prc(self) -> float:
        """Precision, TP / (TP + FP)."""
        return self.tp / (self.tp + self.fp) if self.tp + self.fp else float("nan")

    @property
    def fdr(self) -> float:
        """False-discovery rate, FP / (TP + FP)."""
        return self.fp / (self.tp + self.fp) if self.tp + self.fp else float("nan")

    def to_dict(self) -> dict:
        """The counts and rates as a JSON-safe dict."""
        return {"tp": self.tp, "fp": self.fp, "fn": self.fn, "tpr": self.tpr,
                "prc": self.prc, "fdr": self.fdr,
                "pairs": [[int(i), n] for i, n in self.pairs],
                "false_positives": [int(i) for i in self.false_positives],
                "false_negatives": list(self.false_negatives)}


def score_model(learned, reference, *, angle: float = MATCH_ANGLE,
                mahalanobis: float = MATCH_MAHALANOBIS) -> Score:
    """Score a learned model against reference grasps by the module's matching rule.

    Parameters
    ----------
    learned : AffordanceModel, PoseMixture or list of ClusterSpec
    reference : AffordanceModel or list of ClusterSpec
        E.g. :func:`graspplan.synthetic.reference_model`.
    angle : float
        Orientation tolerance [rad].
    mahalanobis : float
        Position tolerance [standard deviations].

    Returns
    -------
    Score
    """
    from scipy.optimize import linear_sum_assignment

    if not angle > 0 or not mahalanobis > 0:
        raise InputError(f"angle and mahalanobis must be > 0, got {angle}, {mahalanobis}")
    ok, cost = match_matrix(learned, reference, angle=angle, mahalanobis=mahalanobis)
    names = [c.name for c in clusters_of(reference)]
    n_l, n_r = ok.shape
    big = 1e6
    c = np.where(ok, np.where(np.isfinite(cost), cost, big), big)
    rows, cols = linear_sum_assignment(c)
    pairs = tuple((int(i), names[j]) for i, j in zip(rows, cols) if ok[i, j])
    got_l = {i for i, _ in pairs}
    got_r = {n for _, n in pairs}
    fps = tuple(i for i in range(n_l) if i not in got_l)
    fns = tuple(n for n in names if n not in got_r)
    return Score(len(pairs), len(fps), len(fns), pairs, fps, fns,
                 {"match": ok.tolist()})


def paired_bootstrap(a: ArrayLike, b: ArrayLike, *, n_boot: int = 10000,
                     rng: np.random.Generator) -> dict:
    """Paired bootstrap test of ``mean(a − b) = 0``.

    Resamples the paired differences ``d = a − b`` with replacement; the two-sided p-value is
    the share of bootstrap means of the *centred* differences ``d − mean(d)`` (the null
    hypothesis) at least as far from 0 as the observed mean, ``(1 + #) / (1 + n_boot)``. The
    95 % interval is the percentile interval of the bootstrap means of d.

    Parameters
    ----------
    a, b : array_like of shape (n_trials,)
    n_boot : int
    rng : numpy.random.Generator

    Returns
    -------
    dict with keys mean_a, mean_b, diff, ci_low, ci_high, p
    """
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    if a.shape != b.shape or a.ndim != 1 or len(a) < 1:
        raise InputError(f"need two equal-length 1-D samples, got {a.shape} and {b.shape}")
    d = a - b
    obs = float(d.mean())
    idx = rng.integers(0, len(d), (n_boot, len(d)))
    boot = d[idx].mean(axis=1)
    null = (d - obs)[idx].mean(axis=1)
    tol = 1e-12
    if np.all(np.abs(d - obs) < tol):  # no spread: the test is degenerate
        p = 1.0 if abs(obs) < tol else 1.0 / (1 + n_boot)
    else:
        p = float((1 + np.sum(np.abs(null) >= abs(obs) - tol)) / (1 + n_boot))
    return {"mean_a": float(a.mean()), "mean_b": float(b.mean()), "diff": obs,
            "ci_low": float(np.percentile(boot, 2.5)), "ci_high": float(np.percentile(boot, 97.5)),
            "p": p}
