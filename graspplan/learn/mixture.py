"""PoseMixture: a mixture of Gaussian-position × (Dimroth-Watson | girdle)-orientation clusters.

The estimator follows scikit-learn's mixtures: ``__init__`` only stores hyperparameters, ``fit``
sets attributes ending in ``_``. Poses are rows ``[x, y, z, qw, qx, qy, qz]`` (metres, unit
wxyz quaternions; q and −q are the same rotation).

Example
-------
>>> import numpy as np
>>> from graspplan.learn import PoseMixture
>>> rng = np.random.default_rng(0)
>>> truth = PoseMixture(2, n_girdle=1)  # doctest: +SKIP
"""

from __future__ import annotations

import inspect
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspplan import quaternion as quat
from graspplan.errors import ConvergenceWarning, InputError, NotFittedError
from graspplan.learn import _batch_em as bem
from graspplan.learn.distributions import (
    KAPPA_MAX,
    check_kappa_method,
    log_normalize,
    sample_gaussian,
    sample_girdle,
    sample_watson,
)

__all__ = ["PoseMixture", "check_poses", "sample_cluster", "icl_from_terms", "ORIENTATION_TYPES"]

ORIENTATION_TYPES = ("watson", "girdle")


def check_poses(X: ArrayLike, *, what: str = "poses", min_samples: int = 1) -> NDArray:
    """Validate poses: shape (n, 7), finite, quaternions within 1e-3 of unit (renormalised).

    Parameters
    ----------
    X : array_like of shape (n_samples, 7)
    what : str
        Named in error messages.
    min_samples : int

    Returns
    -------
    ndarray of shape (n_samples, 7), float64, unit quaternions

    Raises
    ------
    InputError
        Naming the first bad row.
    """
    X = np.array(X, dtype=float, copy=True)
    if X.ndim != 2 or X.shape[1] != 7:
        raise InputError(f"{what}: expected shape (n_samples, 7) [x y z qw qx qy qz], "
                         f"got {X.shape}")
    if len(X) < min_samples:
        raise InputError(f"{what}: need at least {min_samples} samples, got {len(X)}")
    bad = ~np.all(np.isfinite(X), axis=1)
    if np.any(bad):
        raise InputError(f"{what}: row {int(np.flatnonzero(bad)[0])} holds NaN or inf "
                         f"({int(bad.sum())} such rows)")
    X[:, 3:] = quat.check_unit(X[:, 3:], what=what)
    return X


@dataclass(frozen=True)
class _Fitted:
    params: bem.Params  # B = 1
    center: NDArray


class PoseMixture:
    """Mixture of Gaussian × Dimroth-Watson and Gaussian × girdle pose clusters, fitted by EM.

    Parameters
    ----------
    n_components : int
        Number of clusters m.
    n_girdle : int
        How many of them have a girdle orientation density (the first ``n_girdle``); the
        others are Dimroth-Watson.
    tol : float
        Convergence threshold on the change of the mean log-likelihood per sample.
    max_iter : int
        EM iterations per initialisation.
    n_init : int
        Initialisations (run as one batch); the best by training likelihood is kept.
    reg_covar : float
        Added to the diagonal of each position covariance [m²].
    kappa_max : float
        Upper clip of the concentrations.
    kappa_method : {"exact", "approx"}
        How the M-step solves for k: the exact moment equation (default) or the closed-form
        z-only approximation (see :func:`graspplan.learn.distributions.watson_kappa_approx`).
    random_state : int, numpy.random.Generator or None
    warm_start : bool
        Start ``fit`` from the previous solution (``n_init`` is then 1).

    Attributes
    ----------
    weights_ : ndarray of shape (n_components,)
    means_ : ndarray of shape (n_components, 3)
    covariances_ : ndarray of shape (n_components, 3, 3)
    orientation_types_ : tuple of str, length n_components
    axes_ : ndarray of shape (n_components, 2, 4)
        ``axes_[k, 0]`` is a Watson mode; ``axes_[k]`` spans a girdle's great circle. The second
        row of a Watson component is the next scatter eigenvector (unused by the density).
    kappas_ : ndarray of shape (n_components,)
    converged_ : bool
    n_iter_ : int
    lower_bound_ : float
        Mean training log-likelihood per sample of the final parameters.
    """

    def __init__(self, n_components: int = 1, *, n_girdle: int = 0, tol: float = 1e-3,
                 max_iter: int = 100, n_init: int = 1, reg_covar: float = 1e-7,
                 kappa_max: float = KAPPA_MAX, kappa_method: str = "exact",
                 random_state=None, warm_start: bool = False):
        self.n_components = n_components
        self.n_girdle = n_girdle
        self.tol = tol
        self.max_iter = max_iter
        self.n_init = n_init
        self.reg_covar = reg_covar
        self.kappa_max = kappa_max
        self.kappa_method = kappa_method
        self.random_state = random_state
        self.warm_start = warm_start

    # ------------------------------------------------------------------ scikit-learn contract

    @classmethod
    def _get_param_names(cls) -> list[str]:
        sig = inspect.signature(cls.__init__)
        return sorted(p.name for p in sig.parameters.values()
                      if p.name != "self" and p.kind != p.VAR_KEYWORD)

    def get_params(self, deep: bool = True) -> dict[str, Any]:
        """The hyperparameters (the arguments of ``__init__``), as scikit-learn's estimators.

        Parameters
        ----------
        deep : bool
            Accepted for scikit-learn compatibility (no parameter is itself an estimator).

        Returns
        -------
        dict
        """
        return {name: getattr(self, name) for name in self._get_param_names()}

    def set_params(self, **params) -> PoseMixture:
        """Set hyperparameters by name (scikit-learn's contract); unknown names are errors.

        Returns
        -------
        self
        """
        valid = self._get_param_names()
        for name, value in params.items():
            if name not in valid:
                raise InputError(f"PoseMixture has no parameter {name!r}; valid: "
                                 f"{', '.join(valid)}")
            setattr(self, name, value)
        return self

    def __repr__(self) -> str:
        default = type(self)()
        changed = [f"{k}={v!r}" for k, v in self.get_params().items()
                   if k == "n_components" or not _same(v, getattr(default, k))]
        return f"PoseMixture({', '.join(changed)})"

    # ------------------------------------------------------------------ construction

    @classmethod
    def from_parameters(cls, weights, means, covariances, orientation_types, axes, kappas,
                        **kwargs) -> PoseMixture:
        """A fitted mixture from explicit parameters (e.g. a model file or a teacher).

        Parameters
        ----------
        weights : array_like of shape (m,)
        means : array_like of shape (m, 3)
        covariances : array_like of shape (m, 3, 3)
        orientation_types : sequence of {"watson", "girdle"}, length m
        axes : sequence of m arrays of shape (1, 4) or (4,) (Watson) or (2, 4) (girdle)
        kappas : array_like of shape (m,)
        """
        types = tuple(orientation_types)
        m = len(types)
        for t in types:
            if t not in ORIENTATION_TYPES:
                raise InputError(f"orientation type {t!r}; choose one of {ORIENTATION_TYPES}")
        ax = np.zeros((m, 2, 4))
        for k, (t, a) in enumerate(zip(types, axes)):
            a = np.atleast_2d(np.asarray(a, float))
            if t == "watson":
                ax[k, 0] = quat.normalize(a[0])
            else:
                if a.shape != (2, 4):
                    raise InputError(f"girdle cluster {k}: axes must have shape (2, 4)")
                u1 = quat.normalize(a[0])
                u2 = a[1] - (a[1] @ u1) * u1
                ax[k] = np.vstack([u1, quat.normalize(u2)])
        w = np.asarray(weights, float)
        girdle = np.array([t == "girdle" for t in types])
        params = bem.Params(
            weights=(w / w.sum())[None], means=np.asarray(means, float)[None],
            covs=np.asarray(covariances, float)[None], axes=ax[None],
            kappas=np.asarray(kappas, float)[None], girdle=girdle[None])
        return cls.from_batch_params(params, np.zeros(3), converged=True, n_iter=0,
                                     lower_bound=np.nan, **kwargs)

    @classmethod
    def from_batch_params(cls, params: bem.Params, center: ArrayLike, *, converged: bool,
                          n_iter: int, lower_bound: float, **kwargs) -> PoseMixture:
        """A fitted mixture from one fit of a batched EM run (model selection uses this).

        Parameters
        ----------
        params : graspplan.learn._batch_em.Params
            One fit (batch size B = 1), positions relative to ``center``.
        center : array_like of shape (3,)
            The centre the positions were taken relative to [m].
        converged, n_iter, lower_bound
            Become ``converged_``, ``n_iter_`` and ``lower_bound_``.
        **kwargs
            Other hyperparameters (``tol``, ``max_iter``, …).

        Returns
        -------
        PoseMixture
            With ``n_components`` and ``n_girdle`` set from ``params``.
        """
        girdle = np.asarray(params.girdle[0], bool)
        obj = cls(len(girdle), n_girdle=int(girdle.sum()), **kwargs)
        obj._store_fit(params, center, converged=converged, n_iter=n_iter,
                       lower_bound=lower_bound)
        return obj

    def _girdle_mask(self) -> NDArray:
        m, g = int(self.n_components), int(self.n_girdle)
        if m < 1:
            raise InputError(f"n_components must be >= 1, got {m}")
        if not 0 <= g <= m:
            raise InputError(f"n_girdle must be in [0, n_components={m}], got {g}")
        return np.arange(m) < g

    def _store_fit(self, params: bem.Params, center, *, converged, n_iter, lower_bound):
        self._fitted = _Fitted(params, np.asarray(center, float))
        self.weights_ = params.weights[0].copy()
        self.means_ = params.means[0] + center
        self.covariances_ = params.covs[0].copy()
        self.orientation_types_ = tuple("girdle" if g else "watson" for g in params.girdle[0])
        self.axes_ = quat.canonical(params.axes[0])
        self.kappas_ = params.kappas[0].copy()
        self.converged_ = bool(converged)
        self.n_iter_ = int(n_iter)
        self.lower_bound_ = float(lower_bound)

    def _check_fitted(self) -> _Fitted:
        f = getattr(self, "_fitted", None)
        if f is None:
            raise NotFittedError("this PoseMixture is not fitted yet: call fit(X) first")
        return f

    # ------------------------------------------------------------------ fitting

    def fit(self, X: ArrayLike, y=None) -> PoseMixture:
        """Fit by EM (``n_init`` initialisations batched together).

        Parameters
        ----------
        X : array_like of shape (n_samples, 7)

        Returns
        -------
        self
        """
        girdle = self._girdle_mask()
        m = len(girdle)
        X = check_poses(X, min_samples=max(m, 2))
        check_kappa_method(self.kappa_method)
        if not self.reg_covar >= 0:
            raise InputError(f"reg_covar must be >= 0, got {self.reg_covar}")
        rng = np.random.default_rng(self.random_state)
        prev = getattr(self, "_fitted", None)
        if self.warm_start and prev is not None:
            center = prev.center
            F = bem.pose_features(X, center)
            init = prev.params
        else:
            center = X[:, :3].mean(axis=0)
            F = bem.pose_features(X, center)
            b = max(int(self.n_init), 1)
            init = bem.kmeans_init(F, X, np.broadcast_to(girdle, (b, m)).copy(), rng,
                                   reg_covar=self.reg_covar, kappa_max=self.kappa_max,
                                   kappa_method=self.kappa_method)
        res = bem.run_em(F, init, tol=self.tol, max_iter=self.max_iter,
                         reg_covar=self.reg_covar, kappa_max=self.kappa_max,
                         kappa_method=self.kappa_method)
        best = int(np.argmax(res.log_likelihood))
        if not np.isfinite(res.log_likelihood[best]):
            raise InputError("EM failed: every initialisation gave a non-finite likelihood; "
                             "check the data or increase reg_covar")
        if not res.converged[best] and self.max_iter > 1:
            warnings.warn(
                f"EM did not converge in max_iter={self.max_iter} iterations (tol={self.tol}); "
                "increase max_iter or tol, or check the data", ConvergenceWarning, stacklevel=2)
        self._store_fit(res.params.take([best]), center, converged=res.converged[best],
                         n_iter=res.n_iter[best], lower_bound=res.log_likelihood[best])
        return self

    def fit_predict(self, X: ArrayLike, y=None) -> NDArray:
        """Fit, then the most likely cluster of each sample, shape (n_samples,)."""
        return self.fit(X).predict(X)

    # ------------------------------------------------------------------ inference

    def _log_prob(self, X: ArrayLike) -> NDArray:
        """Weighted log-densities log π_k p_k(x), shape (n_samples, n_components)."""
        f = self._check_fitted()
        X = check_poses(X)
        return bem.estimate_log_prob(bem.pose_features(X, f.center), f.params)[0].T

    def score_samples(self, X: ArrayLike) -> NDArray:
        """Log-density of each pose under the mixture, shape (n_samples,)."""
        return log_normalize(self._log_prob(X), axis=1)[1]

    def score(self, X: ArrayLike, y=None) -> float:
        """Mean log-likelihood per sample."""
        return float(np.mean(self.score_samples(X)))

    def predict_proba(self, X: ArrayLike) -> NDArray:
        """Posterior cluster probabilities, shape (n_samples, n_components)."""
        return log_normalize(self._log_prob(X), axis=1)[0]

    def predict(self, X: ArrayLike) -> NDArray:
        """Most likely cluster of each sample, shape (n_samples,)."""
        return np.argmax(self._log_prob(X), axis=1)

    def component_log_density(self, X: ArrayLike) -> NDArray:
        """Unweighted log p_k(x) of each pose under each cluster, (n_samples, n_components)."""
        return self._log_prob(X) - np.log(self.weights_)

    def sample(self, n_samples: int = 1, rng: np.random.Generator | None = None):
        """Draw poses from the fitted mixture.

        Parameters
        ----------
        n_samples : int
        rng : numpy.random.Generator, optional
            Defaults to one seeded from ``random_state``.

        Returns
        -------
        X : ndarray of shape (n_samples, 7)
            Quaternions sign-canonical (w >= 0).
        labels : ndarray of shape (n_samples,)
        """
        self._check_fitted()
        if n_samples < 1:
            raise InputError(f"n_samples must be >= 1, got {n_samples}")
        rng = np.random.default_rng(self.random_state) if rng is None else rng
        counts = rng.multinomial(n_samples, self.weights_)
        xs, labels = [], []
        for k, c in enumerate(counts):
            if c == 0:
                continue
            xs.append(sample_cluster(self, k, int(c), rng))
            labels.append(np.full(c, k))
        return np.vstack(xs), np.concatenate(labels)

    # ------------------------------------------------------------------ criteria

    def _n_parameters(self) -> int:
        """Free parameters ν = 9 m + 4 n_watson + 5 n_girdle + (m − 1)."""
        return int(bem.n_parameters(self._check_fitted().params.girdle[0]))

    def bic(self, X: ArrayLike) -> float:
        """Bayesian information criterion, −2 log L + ν log n (lower is better)."""
        X = check_poses(X)
        return float(-2.0 * self.score_samples(X).sum() + self._n_parameters() * np.log(len(X)))

    def icl(self, X: ArrayLike, *, form: str = "map") -> float:
        """Integrated completed likelihood (Biernacki, Celeux & Govaert 2000), lower is better.

        ``icl = −2 [log L − ½ ν log n − EC]`` = BIC + 2 EC, with the classification entropy
        ``EC = −Σ_n log t_{n,ẑ_n}`` for the MAP labels ẑ (``form="map"``, Biernacki's ICL-BIC)
        or ``EC = −Σ_n Σ_k t_nk log t_nk`` (``form="soft"``).

        Parameters
        ----------
        X : array_like of shape (n_samples, 7)
        form : {"map", "soft"}
        """
        f = self._check_fitted()
        X = check_poses(X)
        total, map_term, ent = bem.score_batch(bem.pose_features(X, f.center), f.params)
        return float(icl_from_terms(total[0], map_term[0], ent[0], self._n_parameters(),
                                    len(X), form))


def sample_cluster(mixture: PoseMixture, k: int, n: int, rng: np.random.Generator) -> NDArray:
    """Poses drawn from cluster ``k`` of a fitted mixture alone.

    Parameters
    ----------
    mixture : PoseMixture
        Fitted.
    k : int
        The cluster (component) index.
    n : int
        How many poses.
    rng : numpy.random.Generator

    Returns
    -------
    ndarray of shape (n, 7)
        ``[x, y, z, qw, qx, qy, qz]`` in the mixture's frame, quaternions sign-canonical
        (w >= 0).
    """
    mixture._check_fitted()
    pos = sample_gaussian(mixture.means_[k], mixture.covariances_[k], n, rng)
    if mixture.orientation_types_[k] == "girdle":
        q = sample_girdle(mixture.axes_[k], mixture.kappas_[k], n, rng)
    else:
        q = sample_watson(mixture.axes_[k, 0], mixture.kappas_[k], n, rng)
    return np.hstack([pos, quat.canonical(q)])


def _same(a, b) -> bool:
    try:
        return bool(a is b or a == b)
    except (TypeError, ValueError):
        return False


def icl_from_terms(total_ll, map_term, soft_entropy, n_params, n_samples, form="map"):
    """ICL (lower is better) from ``graspplan.learn._batch_em.score_batch``'s terms."""
    if form == "map":
        ec = -np.asarray(map_term)
    elif form == "soft":
        ec = np.asarray(soft_entropy)
    else:
        raise InputError(f"unknown ICL form {form!r}; choose 'map' or 'soft'")
    return -2.0 * (np.asarray(total_ll) - 0.5 * np.asarray(n_params) * np.log(n_samples) - ec)
