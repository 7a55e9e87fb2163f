r"""Batched EM for mixtures of Gaussian × (Watson | girdle) pose densities.

Many EM fits (restarts, structures of one size) run at once as array computations. The trick
that makes this fast: every component's log-density is *linear* in a fixed 20-feature map of a
pose,

.. math::

    \log \pi_k p(x \mid \mu_k, \Sigma_k) f_k(q)
      = c_k + (\Sigma_k^{-1}\mu_k)^T x - \tfrac12 x^T \Sigma_k^{-1} x + \kappa_k\, q^T A_k q,

with :math:`A_k = u_k u_k^T` (Watson) or :math:`u_{k1}u_{k1}^T + u_{k2}u_{k2}^T` (girdle). The
features are :math:`[x_i x_j\ (6),\ x\ (3),\ 1,\ q_i q_j\ (10)]` (off-diagonal products doubled),
so the E-step of B fits with m components each is one matrix product ``(B·m, 20) @ (20, N)``
followed by a log-sum-exp over m, and the M-step's sufficient statistics (counts, first and
second moments of x, the quaternion scatter) are one product ``(B·m, N) @ (N, 20)``. Restarts
that have converged leave the batch.

Positions are centred on the training mean before the feature map (better conditioning); the
caller adds the centre back.

Shapes: N samples, B fits in the batch, m components per fit.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from graspplan.errors import DegenerateComponentError
from graspplan.learn.distributions import (
    KAPPA_MAX,
    check_kappa_method,
    girdle_log_normalizer,
    log_normalize,
    watson_log_normalizer,
)

__all__ = [
    "N_FEATURES",
    "Params",
    "FitResult",
    "pose_features",
    "kmeans_init",
    "run_em",
    "estimate_log_prob",
    "score_batch",
    "n_parameters",
]

N_FEATURES = 20
_IU3 = np.triu_indices(3)  # (0,0),(0,1),(0,2),(1,1),(1,2),(2,2)
_IU4 = np.triu_indices(4)
# feature columns
_XX = slice(0, 6)
_X = slice(6, 9)
_ONE = 9
_QQ = slice(10, 20)
_LOG_2PI = float(np.log(2.0 * np.pi))


def _sym_expand_index(d: int):
    """Indices of the triu features filling a (d, d) matrix, and the 1/2 of doubled ones."""
    iu = np.triu_indices(d)
    pos = {(int(i), int(j)): k for k, (i, j) in enumerate(zip(*iu))}
    idx = np.array([pos[(min(i, j), max(i, j))] for i in range(d) for j in range(d)])
    half = np.array([1.0 if i == j else 0.5 for i in range(d) for j in range(d)])
    return idx, half


_EXPAND3 = _sym_expand_index(3)
_EXPAND4 = _sym_expand_index(4)


def _sym_from_features(f: NDArray, expand) -> NDArray:
    """Symmetric (K, d, d) matrices from triu features (K, d(d+1)/2).

    The features' off-diagonal entries are doubled (as in the pose features).
    """
    idx, half = expand
    d = int(round(np.sqrt(len(idx))))
    return (f[:, idx] * half).reshape(-1, d, d)


def _inv_logdet_sym3(c: NDArray):
    """Inverse and log-determinant of symmetric positive-definite 3×3 matrices (K, 3, 3).

    In closed form (adjugate / determinant): much faster than batched LAPACK for tiny matrices.

    Returns
    -------
    inv : ndarray of shape (K, 3, 3)
    logdet : ndarray of shape (K,)
    ok : ndarray of shape (K,), bool (determinant > 0)
    """
    a, b, cc = c[:, 0, 0], c[:, 0, 1], c[:, 0, 2]
    d, e, f = c[:, 1, 1], c[:, 1, 2], c[:, 2, 2]
    A = d * f - e * e
    B = cc * e - b * f
    C = b * e - cc * d
    det = a * A + b * B + cc * C
    D = a * f - cc * cc
    E = b * cc - a * e
    F = a * d - b * b
    inv = np.stack([A, B, C, B, D, E, C, E, F], axis=1).reshape(-1, 3, 3)
    ok = det > 0
    safe = np.where(ok, det, 1.0)
    inv /= safe[:, None, None]
    return inv, np.log(safe), ok


class Params(NamedTuple):
    """Parameters of B mixtures of m components (positions centred)."""

    weights: NDArray  #: (B, m) mixing weights, rows sum to 1
    means: NDArray  #: (B, m, 3) position means [m], centred
    covs: NDArray  #: (B, m, 3, 3) position covariances [m²]
    axes: NDArray  #: (B, m, 2, 4) orientation axes; row 1 is ignored for Watson components
    kappas: NDArray  #: (B, m) concentrations
    girdle: NDArray  #: (B, m) bool, True for girdle components

    def take(self, idx) -> Params:
        """The fits ``idx`` of the batch."""
        return Params(*(a[idx] for a in self))


class FitResult(NamedTuple):
    """The outcome of :func:`run_em` for a batch of B fits."""

    params: Params  #: final parameters
    log_likelihood: NDArray  #: (B,) mean train log-likelihood per sample of the final params
    n_iter: NDArray  #: (B,) M-steps performed
    converged: NDArray  #: (B,) bool


def _sym_features(v: NDArray, iu) -> NDArray:
    """Upper-triangle products v_i v_j, off-diagonal ones doubled: (N, d) → (N, d(d+1)/2)."""
    i, j = iu
    f = v[:, i] * v[:, j]
    f[:, i != j] *= 2.0
    return f


def pose_features(X: NDArray, center: NDArray) -> NDArray:
    """The 20-feature map of poses.

    Parameters
    ----------
    X : ndarray of shape (N, 7)
        Poses ``[x, y, z, qw, qx, qy, qz]`` with unit quaternions.
    center : ndarray of shape (3,)
        Subtracted from the positions.

    Returns
    -------
    ndarray of shape (N, 20), C-contiguous
    """
    x = X[:, :3] - center
    q = X[:, 3:7]
    n = len(X)
    f = np.empty((n, N_FEATURES))
    # reorder triu(3) = (00, 01, 02, 11, 12, 22) into (00, 11, 22, 01, 02, 12) is not needed:
    # the coefficient map below uses the same triu order.
    f[:, _XX] = _sym_features(x, _IU3)
    f[:, _X] = x
    f[:, _ONE] = 1.0
    f[:, _QQ] = _sym_features(q, _IU4)
    return f


def _log_normalizers(kappas: NDArray, girdle: NDArray) -> NDArray:
    """log F(k) by component type, shape of ``kappas``."""
    out = np.empty_like(kappas)
    out[girdle] = girdle_log_normalizer(kappas[girdle])
    out[~girdle] = watson_log_normalizer(kappas[~girdle])
    return out


def _coefficients(p: Params) -> NDArray:
    """The (B·m, 20) coefficient matrix of the linear log-density form (see module docstring)."""
    b, m = p.weights.shape
    inv, logdet, ok = _inv_logdet_sym3(p.covs.reshape(-1, 3, 3))
    if not np.all(ok):  # only with reg_covar = 0 and a cluster of < 4 distinct points
        raise DegenerateComponentError(
            "a position covariance became singular (a cluster collapsed onto fewer than 4 "
            "distinct positions); increase reg_covar or decrease n_components")
    prec = inv.reshape(b, m, 3, 3)
    logdet = logdet.reshape(b, m)
    pmu = np.einsum("bkij,bkj->bki", prec, p.means)  # (B, m, 3)
    with np.errstate(divide="ignore"):
        logw = np.log(p.weights)
    const = (logw - 0.5 * np.einsum("bki,bki->bk", p.means, pmu) - 0.5 * logdet
             - 1.5 * _LOG_2PI + _log_normalizers(p.kappas, p.girdle))
    u1 = p.axes[:, :, 0]
    u2 = p.axes[:, :, 1] * p.girdle[..., None]
    a = np.einsum("bki,bkj->bkij", u1, u1) + np.einsum("bki,bkj->bkij", u2, u2)  # (B, m, 4, 4)
    c = np.empty((b, m, N_FEATURES))
    c[..., _XX] = -0.5 * prec[..., _IU3[0], _IU3[1]]
    c[..., _X] = pmu
    c[..., _ONE] = const
    c[..., _QQ] = p.kappas[..., None] * a[..., _IU4[0], _IU4[1]]
    return c.reshape(b * m, N_FEATURES)


def estimate_log_prob(F: NDArray, p: Params) -> NDArray:
    """Weighted component log-densities log π_k p_k(X), shape (B, m, N)."""
    b, m = p.weights.shape
    return (_coefficients(p).astype(F.dtype, copy=False) @ F.T).reshape(b, m, len(F))


def _e_step(F: NDArray, p: Params):
    """Responsibilities (B, m, N) and per-sample log-likelihoods (B, N), computed in place.

    The (B, m, N) layout keeps N contiguous, so the log-sum-exp over m is a reduction over
    whole rows (fast) rather than over many short strided runs.
    """
    lp = estimate_log_prob(F, p)  # (B, m, N)
    return log_normalize(lp, axis=1, out=lp)  # (B, m, N), (B, N)


def _e_step_stats(F: NDArray, p: Params, block_elements: int = 1 << 19):
    """Mean log-likelihood per fit (B,) and the M-step's statistics (B·m, 20), streamed.

    The same E-step as :func:`_e_step`, over blocks of samples small enough for the
    ``(B, m, block)`` responsibilities to stay in cache; each block's responsibilities are
    folded into the sufficient statistics ``Σ_n t_nk f(x_n)`` at once and never stored whole.
    """
    b, m = p.weights.shape
    n = len(F)
    C = _coefficients(p).astype(F.dtype, copy=False)  # (B·m, 20)
    block = int(min(n, max(64, block_elements // (b * m))))
    stats = np.zeros((b * m, N_FEATURES))
    llsum = np.zeros(b)
    for s0 in range(0, n, block):
        Fb = F[s0:s0 + block]
        lp = (C @ Fb.T).reshape(b, m, len(Fb))
        lp, ll = log_normalize(lp, axis=1, out=lp)
        llsum += ll.sum(axis=1, dtype=float)
        stats += lp.reshape(b * m, len(Fb)) @ Fb
    return llsum / n, stats


def _top2_eigh(scat: NDArray):
    """Exact top two eigenpairs of symmetric 4×4 matrices (LAPACK).

    Returns (lam1, lam2) of shape (K,) and axes (K, 2, 4), largest first.
    """
    evals, evecs = np.linalg.eigh(scat)  # ascending
    return evals[:, 3], evals[:, 2], np.stack([evecs[:, :, 3], evecs[:, :, 2]], axis=1)


def _top2_subspace(scat: NDArray, axes_old: NDArray, steps: int = 2):
    """Top two eigenpairs of PSD 4×4 matrices by subspace iteration from the previous axes.

    Each step maps the 2-plane U to S U, orthonormalises it, and a Rayleigh–Ritz step on the
    2×2 projection gives the Ritz pairs. For a PSD S the Ritz values never decrease from those
    of the starting plane, so an M-step that uses them is a *generalised* M-step (the EM
    objective still never decreases); it converges to the exact eigenvectors as EM iterates.
    Much cheaper than a batched LAPACK ``eigh`` on many 4×4 matrices; used in the search phase.

    Parameters
    ----------
    scat : ndarray of shape (K, 4, 4)
    axes_old : ndarray of shape (K, 2, 4)

    Returns
    -------
    lam1, lam2 : ndarray of shape (K,)
    axes : ndarray of shape (K, 2, 4)
    """
    u = axes_old
    for _ in range(steps):
        y = np.einsum("kij,kaj->kai", scat, u)  # (K, 2, 4): S u₁, S u₂
        y1 = y[:, 0]
        y1 = y1 / np.maximum(np.linalg.norm(y1, axis=1, keepdims=True), 1e-300)
        y2 = y[:, 1] - np.sum(y1 * y[:, 1], axis=1, keepdims=True) * y1
        n2 = np.linalg.norm(y2, axis=1, keepdims=True)
        bad = n2[:, 0] < 1e-12  # S u₂ ∥ S u₁ (rank-1 S): re-orthogonalise the old u₂
        if np.any(bad):
            alt = u[bad, 1] - np.sum(y1[bad] * u[bad, 1], axis=1, keepdims=True) * y1[bad]
            y2[bad] = alt
            n2[bad] = np.linalg.norm(alt, axis=1, keepdims=True)
        y2 = y2 / np.maximum(n2, 1e-300)
        u = np.stack([y1, y2], axis=1)
    h = np.einsum("kai,kij,kbj->kab", u, scat, u)  # (K, 2, 2) Rayleigh–Ritz
    a, b, c = h[:, 0, 0], h[:, 0, 1], h[:, 1, 1]
    half = 0.5 * (a - c)
    r = np.sqrt(half * half + b * b)
    lam1 = 0.5 * (a + c) + r
    lam2 = 0.5 * (a + c) - r
    # rotation of the plane's basis onto the Ritz vectors: angle φ with tan 2φ = 2b / (a - c)
    phi = 0.5 * np.arctan2(b, half)
    cph, sph = np.cos(phi)[:, None], np.sin(phi)[:, None]
    v1 = cph * u[:, 0] + sph * u[:, 1]
    v2 = -sph * u[:, 0] + cph * u[:, 1]
    return lam1, lam2, np.stack([v1, v2], axis=1)


def _m_step(F, resp, p_old: Params, reg_covar, kappa_max, kappa_method,
            exact_axes: bool = True) -> Params:
    """M-step for a batch from responsibilities (B, m, N) (see :func:`_m_step_stats`)."""
    b, m, n = resp.shape
    s = (resp.reshape(b * m, n) @ F).astype(float)  # (B·m, 20) sufficient statistics
    return _m_step_stats(s, p_old, reg_covar, kappa_max, kappa_method, exact_axes)


def _m_step_stats(s, p_old: Params, reg_covar, kappa_max, kappa_method,
                  exact_axes: bool = True) -> Params:
    """M-step from the statistics s (B·m, 20): weights, Gaussians, axes, k.

    The axes are exact unless ``exact_axes=False``.
    """
    b, m = p_old.weights.shape
    nk = s[:, _ONE]
    empty = nk < 1e-6  # a component with (almost) no responsibility keeps its parameters
    safe = np.where(empty, 1.0, nk)
    mean = s[:, _X] / safe[:, None]
    second = _sym_from_features(s[:, _XX] / safe[:, None], _EXPAND3)  # E[x xᵀ]
    cov = second - mean[:, :, None] * mean[:, None, :]
    cov[:, [0, 1, 2], [0, 1, 2]] += reg_covar
    scat = _sym_from_features(s[:, _QQ] / safe[:, None], _EXPAND4)  # E[q qᵀ]
    if exact_axes:
        lam1, lam2, axes = _top2_eigh(scat)
    else:
        lam1, lam2, axes = _top2_subspace(scat, p_old.axes.reshape(-1, 2, 4))
    girdle = p_old.girdle.reshape(-1)
    watson_k, girdle_k = check_kappa_method(kappa_method)
    kap: NDArray = np.empty(b * m)
    kap[~girdle] = watson_k(lam1[~girdle], kappa_max)
    kap[girdle] = girdle_k(lam1[girdle] + lam2[girdle], kappa_max)

    old = p_old
    mean = np.where(empty[:, None], old.means.reshape(-1, 3), mean)
    cov = np.where(empty[:, None, None], old.covs.reshape(-1, 3, 3), cov)
    axes = np.where(empty[:, None, None], old.axes.reshape(-1, 2, 4), axes)
    kap = np.where(empty, old.kappas.reshape(-1), kap)
    w = np.maximum(nk, 1e-12).reshape(b, m)
    w = w / w.sum(axis=1, keepdims=True)
    return Params(w, mean.reshape(b, m, 3), cov.reshape(b, m, 3, 3),
                  axes.reshape(b, m, 2, 4), kap.reshape(b, m), old.girdle)


def _nearest(centers: NDArray, z: NDArray) -> NDArray:
    """One-hot (B, m, N) of each point's nearest centre; centres (B, m, d), points (N, d)."""
    b, m, _ = centers.shape
    c2 = np.einsum("bkd,bkd->bk", centers, centers)  # (B, m)
    # squared distance up to the per-point constant |z|², layout (B, m, N) (N contiguous)
    d = (centers.reshape(b * m, -1) @ z.T).reshape(b, m, len(z))
    d *= -2.0
    d += c2[..., None]
    best = d.min(axis=1)  # (B, N): a reduction over rows, fast in this layout
    onehot = (d == best[:, None, :]).astype(z.dtype)
    onehot /= onehot.sum(axis=1, keepdims=True)  # (measure-zero) ties split evenly
    return onehot


def kmeans_init(F: NDArray, X: NDArray, girdle: NDArray, rng: np.random.Generator, *,
                reg_covar: float, kappa_max: float = KAPPA_MAX, kappa_method: str = "exact",
                n_lloyd: int = 3, n_kmeans: int = 300, share: int = 1) -> Params:
    """Initial parameters for B fits: k-means (random distinct seeds) then one M-step.

    ``n_lloyd`` Lloyd iterations run on ``n_kmeans`` points drawn once for the batch. With
    ``share = s`` the B fits are s consecutive groups of B/s that reuse the same B/s k-means
    partitions (k-means does not depend on the component types, so every girdle count of one
    size can start from the same partitions: common random numbers across the structures).

    The k-means runs in a sign-invariant embedding: positions scaled by their overall spread,
    and a quaternion q as the upper triangle of q qᵀ (off-diagonals × √2), in which
    ``|e(p) - e(q)|² = 2 (1 - (pᵀq)²)``.

    Parameters
    ----------
    F : ndarray of shape (N, 20)
        Features of the training poses.
    X : ndarray of shape (N, 7)
        The training poses (centred positions are taken from ``F``).
    girdle : ndarray of shape (B, m), bool
    rng : numpy.random.Generator

    Returns
    -------
    Params
    """
    b, m = girdle.shape
    if share < 1 or b % share:
        raise ValueError(f"share={share} must divide the batch size {b}")
    bk = b // share  # k-means runs
    n = len(F)
    pos = F[:, _X].astype(float)
    spread = np.sqrt(np.mean(np.sum((pos - pos.mean(0)) ** 2, axis=1)) / 3.0) + 1e-12
    qq = F[:, _QQ].astype(float)
    off = _IU4[0] != _IU4[1]
    qq[:, off] *= 1.0 / np.sqrt(2.0)  # features hold 2 q_i q_j; embedding wants √2 q_i q_j
    z = np.hstack([pos / spread, qq]).astype(F.dtype)  # (N, 13)
    # m distinct seeds per fit
    seeds = np.argpartition(rng.random((bk, n)), m - 1, axis=1)[:, :m] if m < n else \
        np.broadcast_to(np.arange(n), (bk, n))  # (B/s, m) distinct per fit
    centers = z[seeds]  # (B, m, 13)
    # Lloyd iterations on a fixed subsample (cheaper; the seeds are data points anyway), then
    # one assignment of every point for the first M-step
    zs = z[np.sort(rng.choice(n, n_kmeans, replace=False))] if n > n_kmeans else z
    for _ in range(n_lloyd):
        onehot = _nearest(centers, zs)
        cnt = onehot.sum(axis=2)  # (B, m)
        newc = (onehot.reshape(bk * m, len(zs)) @ zs).reshape(bk, m, -1)
        ok = cnt > 0
        centers = np.where(ok[..., None], newc / np.maximum(cnt, 1)[..., None], centers)
    onehot = _nearest(centers, z)
    if share > 1:
        onehot = np.tile(onehot, (share, 1, 1))
    # the first M-step needs "old" parameters only for clusters that stay empty
    dummy = Params(
        weights=np.full((b, m), 1.0 / m),
        means=np.zeros((b, m, 3)),
        covs=np.broadcast_to(np.cov(pos.T) + reg_covar * np.eye(3), (b, m, 3, 3)).copy(),
        axes=np.broadcast_to(np.eye(4)[:2], (b, m, 2, 4)).copy(),
        kappas=np.zeros((b, m)),
        girdle=girdle,
    )
    return _m_step(F, onehot, dummy, reg_covar, kappa_max, kappa_method)


def run_em(F: NDArray, init: Params, *, tol: float = 1e-3, max_iter: int = 100,
           reg_covar: float = 1e-7, kappa_max: float = KAPPA_MAX,
           kappa_method: str = "exact", exact_axes: bool | None = None,
           callback=None) -> FitResult:
    """EM on a batch of fits from ``init`` until each converges or reaches ``max_iter``.

    A fit has converged when its mean log-likelihood per sample changed by less than ``tol``
    between two E-steps; it then leaves the batch. A fit whose likelihood is not finite stops
    with ``-inf``.

    Parameters
    ----------
    F : ndarray of shape (N, 20)
    init : Params with B fits
    exact_axes : bool, optional
        Exact eigen-decompositions in every M-step (default: when F is double precision);
        otherwise warm-started subspace iteration (a generalised M-step, see
        :func:`_top2_subspace`).
    callback : callable(iteration, Params, ll (B,)), optional
        Called after each E-step with the whole batch (used by tests).

    Returns
    -------
    FitResult
    """
    b = init.weights.shape[0]
    if exact_axes is None:
        exact_axes = F.dtype == np.float64
    params = Params(*(np.array(a, copy=True) for a in init))
    ll_out = np.full(b, -np.inf)
    n_iter = np.zeros(b, dtype=int)
    converged = np.zeros(b, dtype=bool)
    active = np.arange(b)
    prev = np.full(b, -np.inf)
    for it in range(max_iter + 1):
        p = params.take(active)
        llm, stats = _e_step_stats(F, p)  # (A,), (A·m, 20)
        if callback is not None:
            callback(it, p, llm)
        ll_out[active] = llm
        bad = ~np.isfinite(llm)
        done = bad | (np.abs(llm - prev[active]) < tol)
        converged[active[done & ~bad]] = True
        ll_out[active[bad]] = -np.inf
        if it == max_iter:
            break
        keep = ~done
        if not np.any(keep):
            break
        prev[active] = llm
        m = p.weights.shape[1]
        rows = (np.flatnonzero(keep)[:, None] * m + np.arange(m)).ravel()
        new = _m_step_stats(stats[rows], p.take(keep), reg_covar, kappa_max, kappa_method,
                            exact_axes=exact_axes)
        idx = active[keep]
        for dst, src in zip(params, new):
            dst[idx] = src
        n_iter[idx] += 1
        active = idx
    return FitResult(params, ll_out, n_iter, converged)


def n_parameters(girdle: NDArray) -> NDArray:
    """Free parameters ν: 9 per Gaussian + 4 per Watson + 5 per girdle + (m − 1) weights.

    Parameters
    ----------
    girdle : ndarray of shape (..., m), bool

    Returns
    -------
    ndarray of shape (...)
    """
    g = np.asarray(girdle, bool)
    m = g.shape[-1]
    return 9 * m + 4 * np.sum(~g, axis=-1) + 5 * np.sum(g, axis=-1) + (m - 1)


def score_batch(F: NDArray, p: Params):
    """Log-likelihood and classification terms of B fits on data F.

    Returns
    -------
    log_likelihood : ndarray of shape (B,)
        Total (summed) log-likelihood.
    map_log_resp : ndarray of shape (B,)
        Σ_n log max_k t_nk (≤ 0): minus the MAP classification entropy term of ICL.
    soft_entropy : ndarray of shape (B,)
        −Σ_n Σ_k t_nk log t_nk (≥ 0).
    """
    resp, ll = _e_step(F, p)
    total = ll.sum(axis=1, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        map_term = np.log(resp.max(axis=1)).sum(axis=1)
        ent = -np.sum(np.where(resp > 0, resp * np.log(resp), 0.0), axis=(1, 2))
    return total, map_term, ent
