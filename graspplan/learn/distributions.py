r"""Densities on unit quaternions (S³, wxyz) and the regularised Gaussian on positions.

Two antipodally symmetric orientation densities, both with respect to the surface measure of S³
(area :math:`2\pi^2`), so that they integrate to one over the sphere:

.. math::

    f_W(q; u, k) = F(k) \exp\bigl(k (u^T q)^2\bigr), \qquad
    F(k) = \frac{1}{2\pi^2 \, {}_1F_1(\tfrac12; 2; k)}, \quad
    {}_1F_1(\tfrac12; 2; k) = e^{k/2}\,[I_0(k/2) - I_1(k/2)]

(Dimroth-Watson, bipolar: every rotational DoF constrained) and

.. math::

    f_G(q; u_1, u_2, k) = \bar F(k) \exp\bigl(k [(u_1^T q)^2 + (u_2^T q)^2]\bigr), \qquad
    \bar F(k) = \frac{k}{2\pi^2 (e^k - 1)}

(girdle: mass concentrated on the great circle spanned by :math:`u_1, u_2`, i.e. any rotation
about one fixed axis). Under the uniform distribution on S³, :math:`t = (u^T q)^2` is
Beta(½, 3/2) and :math:`t = (u_1^T q)^2 + (u_2^T q)^2` is uniform on [0, 1]; the densities of
:math:`t` are those times :math:`e^{kt}`, which gives the moment equations of the MLE:

.. math::

    E_k[(u^T q)^2] = \frac{I_1(k/2)}{k\,[I_0(k/2) - I_1(k/2)]} = \lambda_1 \quad\text{(Watson)},
    \qquad E_k[t] = \frac{1}{1 - e^{-k}} - \frac{1}{k} = \lambda_1 + \lambda_2 \quad\text{(girdle)}

with :math:`\lambda_1 \ge \lambda_2` the top eigenvalues of the weighted scatter
:math:`\sum_n w_n q_n q_n^T / \sum_n w_n`, whose top eigenvector(s) are the axes.

Everything is computed with exponentially scaled Bessel functions (:func:`scipy.special.ive`) and
``expm1`` so it stays finite and accurate from :math:`k = 0` to :math:`k = 10^6` and beyond.
"""

from __future__ import annotations

import functools

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import special

from graspplan.errors import InputError

__all__ = [
    "LOG_SPHERE_AREA",
    "KAPPA_MAX",
    "watson_log_normalizer",
    "girdle_log_normalizer",
    "watson_mean_t",
    "girdle_mean_t",
    "watson_kappa",
    "girdle_kappa",
    "watson_kappa_approx",
    "girdle_kappa_approx",
    "KAPPA_METHODS",
    "watson_logpdf",
    "girdle_logpdf",
    "fit_watson",
    "fit_girdle",
    "sample_watson",
    "sample_girdle",
    "gaussian_logpdf",
    "fit_gaussian",
    "sample_gaussian",
    "orthonormal_complement",
    "log_normalize",
]

#: log of the surface area of S³, log(2π²).
LOG_SPHERE_AREA = float(np.log(2.0 * np.pi**2))
#: Default upper bound on concentrations (a collapsed cluster would otherwise have k = ∞).
KAPPA_MAX = 1e6


# --------------------------------------------------------------------------- normalisers

# Large-x asymptotic series of sqrt(2 pi x) e^{-x} I_nu(x) = sum_j (-1)^j a_j(nu) x^{-j}
# (Abramowitz & Stegun 9.7.1), for nu = 1, and of the difference I0 - I1, whose leading term
# cancels: sqrt(2 pi x) e^{-x} (I0 - I1) = sum_{j>=1} d_j x^{-j}. Used for x >= _X_ASYMPTOTIC,
# where 5 terms are exact to double precision and the direct difference would lose digits.
_X_ASYMPTOTIC = 500.0
_I1_SERIES = np.array([1.0, -3 / 8, -15 / 128, -315 / 3072, -14175 / 98304, -1091475 / 3932160])
_D_SERIES = np.array([0.0, 1 / 2, 3 / 16, 540 / 3072, 25200 / 98304, 1984500 / 3932160])


def _poly_inv(coef, x):
    """sum_j coef[j] x^{-j} by Horner's rule in 1/x."""
    y = 1.0 / x
    acc = np.zeros_like(x)
    for c in coef[::-1]:
        acc = acc * y + c
    return acc


def _scaled_i0_minus_i1(x):
    """e^{-x} (I0(x) - I1(x)) for x >= 0, accurate for every x (shape preserved)."""
    x = np.asarray(x, dtype=float)
    big = x >= _X_ASYMPTOTIC
    xs = np.where(big, 1.0, x)
    xb = np.where(big, x, _X_ASYMPTOTIC)
    direct = special.ive(0, xs) - special.ive(1, xs)
    asym = _poly_inv(_D_SERIES, xb) / np.sqrt(2 * np.pi * xb)
    return np.where(big, asym, direct)


def _watson_ratio(x):
    """I1(x) / (I0(x) - I1(x)) for x > 0 (shape preserved)."""
    x = np.asarray(x, dtype=float)
    big = x >= _X_ASYMPTOTIC
    xs = np.where(big, 1.0, x)
    xb = np.where(big, x, _X_ASYMPTOTIC)
    direct = special.ive(1, xs) / (special.ive(0, xs) - special.ive(1, xs))
    asym = _poly_inv(_I1_SERIES, xb) / _poly_inv(_D_SERIES, xb)
    return np.where(big, asym, direct)



def watson_log_normalizer(kappa: ArrayLike) -> NDArray[np.float64]:
    r"""log F(k) of the Dimroth-Watson density on S³, :math:`-\log 2\pi^2 - \log {}_1F_1(½;2;k)`.

    Parameters
    ----------
    kappa : array_like of shape (...), k >= 0

    Returns
    -------
    ndarray of shape (...)
    """
    k = np.asarray(kappa, dtype=float)
    # 1F1(1/2; 2; k) = e^{k/2}(I0(k/2) - I1(k/2)) = e^{k} * e^{-x}(I0(x) - I1(x)), x = k/2
    log_hyp = k + np.log(_scaled_i0_minus_i1(0.5 * k))
    return -LOG_SPHERE_AREA - log_hyp


def girdle_log_normalizer(kappa: ArrayLike) -> NDArray[np.float64]:
    r"""log F̄(k) of the girdle density on S³, :math:`\log k - \log(e^k - 1) - \log 2\pi^2`.

    Parameters
    ----------
    kappa : array_like of shape (...), k >= 0

    Returns
    -------
    ndarray of shape (...)
    """
    k = np.asarray(kappa, dtype=float)
    small = k < 1e-8
    ks = np.where(small, 1.0, k)
    # log(k / (e^k - 1)) = log k - k - log(1 - e^{-k})
    big = np.log(ks) - ks - np.log(-np.expm1(-ks))
    return np.where(small, -0.5 * k, big) - LOG_SPHERE_AREA


# --------------------------------------------------------------------------- moment functions


def watson_mean_t(kappa: ArrayLike) -> NDArray[np.float64]:
    r""":math:`E_k[(u^Tq)^2]` under the Watson density, increasing from 1/4 (k = 0) to 1.

    Parameters
    ----------
    kappa : array_like of shape (...), k >= 0

    Returns
    -------
    ndarray of shape (...)
    """
    k = np.asarray(kappa, dtype=float)
    small = k < 1e-6
    ks = np.where(small, 1.0, k)
    return np.where(small, 0.25 + k / 16.0, _watson_ratio(0.5 * ks) / ks)


def girdle_mean_t(kappa: ArrayLike) -> NDArray[np.float64]:
    r""":math:`E_k[t]` under the girdle density: :math:`1/(1 - e^{-k}) - 1/k`, from 1/2 to 1.

    Parameters
    ----------
    kappa : array_like of shape (...), k >= 0

    Returns
    -------
    ndarray of shape (...)
    """
    k = np.asarray(kappa, dtype=float)
    small = k < 1e-3
    ks = np.where(small, 1.0, k)
    return np.where(small, 0.5 + k / 12.0 - k**3 / 720.0, -1.0 / np.expm1(-ks) - 1.0 / ks)


# --------------------------------------------------------------------------- exact k from moments


class _MomentInverse:
    """Invert an increasing moment function m(k) on [0, ∞) → [lo, 1).

    A table in the coordinates ``u = log(m - lo) - log(1 - m)`` and ``s = log k`` gives a first
    guess by linear interpolation (relative error ~1e-7 with 20 000 nodes); one Newton step on
    the exact m(k) (with the table slope as the derivative) polishes it to ~1e-12. Vectorised.
    """

    def __init__(self, fun, lo: float, *, k_min=1e-6, k_max=1e8, n=20000):
        self.fun = fun
        self.lo = lo
        s = np.linspace(np.log(k_min), np.log(k_max), n)
        m = fun(np.exp(s))
        with np.errstate(divide="ignore", invalid="ignore"):
            u = np.log(m - lo) - np.log1p(-m)
        keep = np.concatenate([[True], np.diff(u) > 0])  # strictly increasing for np.interp
        self.s, self.u = s[keep], u[keep]
        self.k_min = k_min
        self.m_min = float(fun(k_min))
        self.m_max = float(fun(k_max))

    def __call__(self, m: ArrayLike, k_max: float, newton_steps: int = 1) -> NDArray:
        m = np.asarray(m, dtype=float)
        out_shape = m.shape
        m = np.atleast_1d(m).astype(float)
        lo = self.lo
        # tiny anisotropy: the moment function is linear near 0
        slope0 = (self.m_min - lo) / self.k_min
        k = np.zeros_like(m)
        near0 = m <= self.m_min
        k[near0] = np.maximum(m[near0] - lo, 0.0) / slope0
        far = m >= self.m_max
        k[far] = np.inf
        mid = ~(near0 | far)
        if np.any(mid):
            mm = m[mid]
            u = np.log(mm - lo) - np.log1p(-mm)
            s = np.interp(u, self.u, self.s)
            for _ in range(newton_steps):
                ks = np.exp(s)
                f = self.fun(ks)
                # d m / d s from the exact function by the table's local slope in (u, s):
                # du/dm = 1/(m-lo) + 1/(1-m); ds/du from the table.
                dsdu = np.interp(u, self.u[1:], np.diff(self.s) / np.diff(self.u))
                dudm = 1.0 / (f - lo) + 1.0 / (1.0 - f)
                s = s + (mm - f) * dudm * dsdu
            k[mid] = np.exp(s)
        return np.minimum(k, k_max).reshape(out_shape)


@functools.cache
def _watson_inverse() -> _MomentInverse:
    return _MomentInverse(watson_mean_t, 0.25)


@functools.cache
def _girdle_inverse() -> _MomentInverse:
    return _MomentInverse(girdle_mean_t, 0.5)


def watson_kappa(lam1: ArrayLike, kappa_max: float = KAPPA_MAX) -> NDArray[np.float64]:
    r"""Exact Watson MLE of k: the root of :math:`E_k[(u^Tq)^2] = \lambda_1`.

    Parameters
    ----------
    lam1 : array_like of shape (...)
        Top eigenvalue of the normalised scatter, in [1/4, 1].
    kappa_max : float
        Upper clip (a collapsed cluster has λ₁ = 1 and k = ∞).

    Returns
    -------
    ndarray of shape (...), in [0, kappa_max]
    """
    return _watson_inverse()(np.clip(lam1, 0.25, 1.0), kappa_max)


def girdle_kappa(lam12: ArrayLike, kappa_max: float = KAPPA_MAX) -> NDArray[np.float64]:
    r"""Exact girdle MLE of k: the root of :math:`E_k[t] = \lambda_1 + \lambda_2`.

    Parameters
    ----------
    lam12 : array_like of shape (...)
        Sum of the two top eigenvalues of the normalised scatter, in [1/2, 1].
    kappa_max : float
        Upper clip.

    Returns
    -------
    ndarray of shape (...), in [0, kappa_max]
    """
    return _girdle_inverse()(np.clip(lam12, 0.5, 1.0), kappa_max)


def watson_kappa_approx(lam1: ArrayLike, kappa_max: float = KAPPA_MAX) -> NDArray[np.float64]:
    r"""Closed-form approximation of the Watson k from :math:`z = 1 - \lambda_1` alone.

    The seed paper approximates k from z only (its appendix, which we could not consult). We use
    the leading term of the large-concentration expansion on S³,
    :math:`1 - E_k[(u^Tq)^2] = 3/(2k) + O(k^{-2})`, i.e. :math:`\hat k = 3/(2z)`. Its error
    against the exact root is tabulated by ``benchmarks/kappa_approx.py`` and bounded in the
    tests: large for k below ~3, within 10 % above. A documented option
    (``kappa_method="approx"``), never the default.
    """
    z = np.maximum(1.0 - np.asarray(lam1, dtype=float), 1.5 / kappa_max)
    return np.minimum(1.5 / z, kappa_max)


def girdle_kappa_approx(lam12: ArrayLike, kappa_max: float = KAPPA_MAX) -> NDArray[np.float64]:
    r"""Closed-form approximation of the girdle k from :math:`z = 1 - \lambda_1 - \lambda_2`.

    The leading term of :math:`1 - E_k[t] = 1/k - e^{-k}/(1 - e^{-k})`, i.e. :math:`\hat k = 1/z`:
    exact to double precision for k > 40, poor for small k (at k = 0 it gives 2). A documented
    option, never the default.
    """
    z = np.maximum(1.0 - np.asarray(lam12, dtype=float), 1.0 / kappa_max)
    return np.minimum(1.0 / z, kappa_max)


#: name → (watson solver, girdle solver): the exact default and the seed-style approximation.
KAPPA_METHODS = {
    "exact": (watson_kappa, girdle_kappa),
    "approx": (watson_kappa_approx, girdle_kappa_approx),
}


def check_kappa_method(name: str):
    """The (watson, girdle) k solvers named ``name``; raise listing the valid names."""
    try:
        return KAPPA_METHODS[name]
    except KeyError:
        raise InputError(
            f"unknown kappa_method {name!r}; choose one of {sorted(KAPPA_METHODS)}"
        ) from None


# --------------------------------------------------------------------------- log-densities


def watson_logpdf(quats: ArrayLike, mode: ArrayLike, kappa: float) -> NDArray[np.float64]:
    """Log-density of the Dimroth-Watson distribution on S³.

    Parameters
    ----------
    quats : array_like of shape (n_samples, 4) or (4,)
        Unit quaternions (wxyz).
    mode : array_like of shape (4,)
        Unit mode u (±u are the same).
    kappa : float
        Concentration, >= 0.

    Returns
    -------
    ndarray of shape (n_samples,) or ()
    """
    q = np.asarray(quats, float)
    t = (q @ np.asarray(mode, float)) ** 2
    return watson_log_normalizer(kappa) + kappa * t


def girdle_logpdf(quats: ArrayLike, axes: ArrayLike, kappa: float) -> NDArray[np.float64]:
    """Log-density of the girdle distribution on S³.

    Parameters
    ----------
    quats : array_like of shape (n_samples, 4) or (4,)
    axes : array_like of shape (2, 4)
        Orthonormal u₁, u₂ spanning the great circle.
    kappa : float

    Returns
    -------
    ndarray of shape (n_samples,) or ()
    """
    q = np.asarray(quats, float)
    p = q @ np.asarray(axes, float).T
    return girdle_log_normalizer(kappa) + kappa * np.sum(p**2, axis=-1)


# --------------------------------------------------------------------------- MLE


def _weighted_scatter(quats, weights):
    q = np.asarray(quats, float)
    w = np.ones(len(q)) if weights is None else np.asarray(weights, float)
    if q.ndim != 2 or q.shape[1] != 4:
        raise InputError(f"quaternions must have shape (n_samples, 4), got {q.shape}")
    if w.shape != (len(q),) or np.any(w < 0) or w.sum() <= 0:
        raise InputError("weights must be non-negative, one per sample, with a positive sum")
    return (q * w[:, None]).T @ q / w.sum()


def fit_watson(quats, weights=None, *, kappa_max=KAPPA_MAX, kappa_method="exact"):
    """Weighted MLE of a Watson density.

    Parameters
    ----------
    quats : array_like of shape (n_samples, 4)
    weights : array_like of shape (n_samples,), optional
    kappa_max : float
    kappa_method : {"exact", "approx"}

    Returns
    -------
    mode : ndarray of shape (4,)
        Top eigenvector of the scatter, sign-canonical (w >= 0).
    kappa : float
    """
    evals, evecs = np.linalg.eigh(_weighted_scatter(quats, weights))
    mode = evecs[:, 3]
    mode = mode * (1.0 if mode[np.argmax(np.abs(mode) > 1e-12)] >= 0 else -1.0)
    solver = check_kappa_method(kappa_method)[0]
    return mode, float(solver(evals[3], kappa_max))


def fit_girdle(quats, weights=None, *, kappa_max=KAPPA_MAX, kappa_method="exact"):
    """Weighted MLE of a girdle density (the parameters as :func:`fit_watson`).

    Returns ``(axes, kappa)``: the scatter's two top eigenvectors, shape (2, 4), and the
    concentration.
    """
    evals, evecs = np.linalg.eigh(_weighted_scatter(quats, weights))
    solver = check_kappa_method(kappa_method)[1]
    return evecs[:, [3, 2]].T.copy(), float(solver(evals[3] + evals[2], kappa_max))


# --------------------------------------------------------------------------- samplers


def orthonormal_complement(vectors: ArrayLike) -> NDArray[np.float64]:
    """An orthonormal basis of the complement of the span of orthonormal rows.

    Parameters
    ----------
    vectors : array_like of shape (k, d)

    Returns
    -------
    ndarray of shape (d - k, d)
    """
    v = np.atleast_2d(np.asarray(vectors, float))
    k, d = v.shape
    # full QR of the (d, k) matrix: the last d - k columns span the complement
    qmat, _ = np.linalg.qr(v.T, mode="complete")
    return qmat[:, k:].T


def sample_watson(mode, kappa: float, n_samples: int, rng: np.random.Generator) -> NDArray:
    """Exact samples of a Watson density on S³ (k >= 0).

    Rejection from an angular central Gaussian envelope (Kent, Ganeiber & Mardia 2018, the
    Bingham case with A = k (I - u uᵀ)); the acceptance rate stays above ~50 % for every k.

    Parameters
    ----------
    mode : array_like of shape (4,)
    kappa : float
    n_samples : int
    rng : numpy.random.Generator

    Returns
    -------
    ndarray of shape (n_samples, 4)
    """
    u = np.asarray(mode, float)
    u = u / np.linalg.norm(u)
    k = float(kappa)
    if k < 0 or not np.isfinite(k):
        raise InputError(f"Watson concentration must be finite and >= 0, got {kappa}")
    basis = np.vstack([u, orthonormal_complement(u[None])])  # (4, 4) rows: u, v1, v2, v3
    # b solves 1/b + 3/(b + 2k) = 1  <=>  b² + (2k - 4) b - 2k = 0 (stable positive root)
    bb, cc = 2.0 * k - 4.0, 2.0 * k
    disc = np.sqrt(bb * bb + 4.0 * cc)
    b = (2.0 * cc / (bb + disc)) if bb > 0 else ((-bb + disc) / 2.0)
    if k == 0:
        b = 4.0
    lam = np.array([0.0, k, k, k])
    omega = 1.0 + 2.0 * lam / b  # diagonal of Ω in the basis
    log_m = -(4.0 - b) / 2.0 + 2.0 * np.log(4.0 / b)
    out = np.empty((0, 4))
    while len(out) < n_samples:
        need = n_samples - len(out)
        m = int(need * 2.2) + 8
        y = rng.standard_normal((m, 4)) / np.sqrt(omega)
        x = y / np.linalg.norm(y, axis=1, keepdims=True)
        xax = np.sum(lam * x * x, axis=1)
        xox = np.sum(omega * x * x, axis=1)
        log_ratio = -xax + 2.0 * np.log(xox) - log_m
        acc = np.log(rng.random(m)) < log_ratio
        out = np.vstack([out, x[acc][:need]])
    return out @ basis


def sample_girdle(axes, kappa: float, n_samples: int, rng: np.random.Generator) -> NDArray:
    """Exact samples of a girdle density on S³ (k >= 0).

    In the coordinates ``q = √t (cos φ u₁ + sin φ u₂) + √(1-t) (cos ψ v₁ + sin ψ v₂)`` the
    uniform measure on S³ makes t uniform on [0, 1] and φ, ψ uniform angles, independent; the
    girdle reweights t by e^{kt}, a truncated exponential sampled by inverting its CDF.

    Parameters
    ----------
    axes : array_like of shape (2, 4)
    kappa : float
    n_samples : int
    rng : numpy.random.Generator

    Returns
    -------
    ndarray of shape (n_samples, 4)
    """
    a = np.asarray(axes, float)
    a1 = a[0] / np.linalg.norm(a[0])
    a2 = a[1] - (a[1] @ a1) * a1
    a2 = a2 / np.linalg.norm(a2)
    v = orthonormal_complement(np.vstack([a1, a2]))
    k = float(kappa)
    if k < 0 or not np.isfinite(k):
        raise InputError(f"girdle concentration must be finite and >= 0, got {kappa}")
    uu = rng.random(n_samples)
    if k < 1e-10:
        t = uu
    else:
        # inverse CDF of p(t) ∝ e^{kt} on [0,1]: t = 1 + log(U + (1-U) e^{-k}) / k
        t = 1.0 + np.log(uu + (1.0 - uu) * np.exp(-k)) / k
    t = np.clip(t, 0.0, 1.0)
    phi = rng.uniform(0, 2 * np.pi, n_samples)
    psi = rng.uniform(0, 2 * np.pi, n_samples)
    st, ct = np.sqrt(t)[:, None], np.sqrt(1.0 - t)[:, None]
    return (st * (np.cos(phi)[:, None] * a1 + np.sin(phi)[:, None] * a2)
            + ct * (np.cos(psi)[:, None] * v[0] + np.sin(psi)[:, None] * v[1]))


# --------------------------------------------------------------------------- Gaussian


def gaussian_logpdf(x: ArrayLike, mean: ArrayLike, cov: ArrayLike) -> NDArray[np.float64]:
    """Log-density of a 3-D (any-D) Gaussian.

    Parameters
    ----------
    x : array_like of shape (n_samples, d)
    mean : array_like of shape (d,)
    cov : array_like of shape (d, d), positive definite

    Returns
    -------
    ndarray of shape (n_samples,)
    """
    x = np.atleast_2d(np.asarray(x, float))
    d = x.shape[1]
    chol = np.linalg.cholesky(np.asarray(cov, float))
    z = np.linalg.solve(chol, (x - np.asarray(mean, float)).T)
    return (-0.5 * np.sum(z * z, axis=0) - np.sum(np.log(np.diag(chol)))
            - 0.5 * d * np.log(2 * np.pi))


def fit_gaussian(x: ArrayLike, weights=None, *, reg_covar: float = 1e-7):
    """Weighted MLE of a Gaussian with ``reg_covar`` [m²] added to the covariance's diagonal.

    Parameters
    ----------
    x : array_like of shape (n_samples, d)
    weights : array_like of shape (n_samples,), optional
    reg_covar : float

    Returns
    -------
    mean : ndarray of shape (d,)
    cov : ndarray of shape (d, d)
    """
    x = np.asarray(x, float)
    w = np.ones(len(x)) if weights is None else np.asarray(weights, float)
    sw = w.sum()
    mean = w @ x / sw
    dx = x - mean
    cov = (dx * w[:, None]).T @ dx / sw + reg_covar * np.eye(x.shape[1])
    return mean, cov


def sample_gaussian(mean, cov, n_samples: int, rng: np.random.Generator) -> NDArray:
    """Samples of a Gaussian, shape (n_samples, d)."""
    chol = np.linalg.cholesky(np.asarray(cov, float))
    return np.asarray(mean, float) + rng.standard_normal((n_samples, len(chol))) @ chol.T


# --------------------------------------------------------------------------- log-sum-exp


def log_normalize(log_p: NDArray, axis: int = -1, *, out: NDArray | None = None):
    """Normalise log-weights along ``axis``: the posterior and the log-sum-exp, stably.

    The one log-sum-exp of graspplan's mixtures (E-steps, scores, posteriors, the menu's
    classifier). Slices that are ``-inf`` throughout give a zero posterior and ``-inf``.

    Parameters
    ----------
    log_p : ndarray of shape (..., m, ...)
        Log-weights, e.g. ``log π_k p_k(x_n)``.
    axis : int
        The axis summed over (the components).
    out : ndarray, optional
        Where to write the posterior; pass ``log_p`` itself to work in place (no copy).

    Returns
    -------
    posterior : ndarray of the shape of ``log_p``
        ``exp(log_p − logsumexp)``: sums to 1 along ``axis``.
    log_norm : ndarray of ``log_p``'s shape without ``axis``
        ``log Σ exp(log_p)`` along ``axis``.
    """
    mx = np.max(log_p, axis=axis, keepdims=True)
    mx[~np.isfinite(mx)] = 0.0
    p = np.subtract(log_p, mx, out=out)
    np.exp(p, out=p)
    tot = p.sum(axis=axis, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        np.divide(p, tot, out=p, where=tot > 0)  # an all -inf slice stays 0
        log_norm = mx + np.log(tot)
    return p, np.squeeze(log_norm, axis=axis)
