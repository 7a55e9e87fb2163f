"""GraspMenu: learned affordance models served to planners.

A menu holds one or more objects' models (a file or a folder of them, e.g. ``models/``). It
lists the clusters, samples object-frame grasp poses from named clusters, scores poses (the
log-density under the menu and under each cluster), and classifies an observed hand pose: the
posterior over clusters, or ``"none"`` when the pose lies outside every cluster.

"Outside" is decided per cluster by a likelihood threshold: a pose belongs to cluster k only if
``log p_k(x) >= τ_k``, where ``τ_k`` is the ``outlier_quantile`` (default 0.5 %) quantile of
``log p_k`` over poses drawn from cluster k itself (seeded Monte Carlo, computed once per
model). Among the clusters a pose belongs to, the one with the highest posterior wins.

The posterior a classification reports is conditional on that test: over the clusters the pose
lies inside (renormalised), and zero for a pose outside every cluster ("none"). The mixture's
own posterior (:attr:`Classification.mixture_posterior`) always sums to 1, even for a pose a
metre away, where it only says which cluster's Gaussian tail is heaviest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspplan import quaternion as quat
from graspplan.errors import InputError, ModelFileError
from graspplan.learn.convert import to_mixture
from graspplan.learn.distributions import log_normalize
from graspplan.learn.mixture import check_poses, sample_cluster
from graspplan.model import (
    AffordanceModel,
    ClusterSpec,
    load_model,
    resolve_model_path,
    summarize_cluster,
)

__all__ = ["GraspMenu", "Classification", "NONE", "poses_to_world", "poses_to_object",
           "sample_cluster"]

#: The label of a pose that belongs to no cluster.
NONE = "none"


def poses_to_world(poses_object: ArrayLike, object_pose: ArrayLike) -> NDArray:
    """Object-frame poses (n, 7) or (7,) expressed in the world, for an object pose (7,)."""
    return quat.compose_poses(np.asarray(object_pose, float), np.asarray(poses_object, float))


def poses_to_object(poses_world: ArrayLike, object_pose: ArrayLike) -> NDArray:
    """World poses (n, 7) or (7,) expressed in the object frame, for an object pose (7,)."""
    return quat.compose_poses(quat.invert_pose(np.asarray(object_pose, float)),
                              np.asarray(poses_world, float))


@dataclass(frozen=True)
class Classification:
    """Which grasp each observed pose is."""

    labels: NDArray  #: (n,) cluster names, or "none"
    #: (n, n_clusters) posterior over the clusters the pose lies inside (rows sum to 1); a row
    #: of zeros for a "none" pose
    posterior: NDArray
    log_density: NDArray  #: (n,) log-density under the whole menu [per m³ per unit S³ area]
    inside: NDArray  #: (n, n_clusters) bool: log p_k(x) >= τ_k
    names: tuple[str, ...]  #: the cluster names, column order of ``posterior``
    #: (n, n_clusters) the mixture's posterior ignoring the outlier test (rows sum to 1)
    mixture_posterior: NDArray


class _Entry:
    """One object's model with its mixture and outlier thresholds (built lazily)."""

    def __init__(self, model: AffordanceModel, quantile: float):
        self.model = model
        self.mixture = to_mixture(model)
        self.names = tuple(model.names)
        self._quantile = quantile
        self._thresholds: NDArray | None = None

    def thresholds(self) -> NDArray:
        if self._thresholds is None:
            rng = np.random.default_rng(0x6EA5)
            mix = self.mixture
            tau = np.empty(len(self.names))
            for k in range(len(self.names)):
                X = sample_cluster(mix, k, 4000, rng)
                lp = mix.component_log_density(X)[:, k]
                tau[k] = np.quantile(lp, self._quantile)
            self._thresholds = tau
        return self._thresholds


class GraspMenu:
    """The grasp menus of one or more objects.

    Parameters
    ----------
    models : AffordanceModel or iterable of them
        Each object name must be unique.
    outlier_quantile : float
        Quantile of a cluster's own log-densities below which a pose is not of that cluster.
    """

    def __init__(self, models, *, outlier_quantile: float = 0.005):
        if isinstance(models, AffordanceModel):
            models = [models]
        self._entries: dict[str, _Entry] = {}
        if not 0 < outlier_quantile < 0.5:
            raise InputError(f"outlier_quantile must be in (0, 0.5), got {outlier_quantile}")
        for m in models:
            if m.object in self._entries:
                raise ModelFileError(f"{m.source}: object {m.object!r} is already in the menu "
                                     f"(from {self._entries[m.object].model.source})")
            self._entries[m.object] = _Entry(m, outlier_quantile)
        if not self._entries:
            raise InputError("a grasp menu needs at least one model")

    @classmethod
    def load(cls, path=None, **kwargs) -> GraspMenu:
        """A menu from a model file, a folder of ``*.json`` model files or a shipped model.

        Parameters
        ----------
        path : str, os.PathLike or None
            A file or folder (relative to the working folder), else the name of a shipped
            model (``"hammer"``); None (the default): every shipped model.
        **kwargs
            Passed to :class:`GraspMenu` (``outlier_quantile``).

        Returns
        -------
        GraspMenu
        """
        p = resolve_model_path(path)
        if p.is_dir():
            files = sorted(p.glob("*.json"))
            if not files:
                raise ModelFileError(f"{p}: no *.json model files in this folder")
            return cls([load_model(f) for f in files], **kwargs)
        return cls([load_model(p)], **kwargs)

    # ------------------------------------------------------------------ lookup

    @property
    def objects(self) -> list[str]:
        """The objects on the menu, sorted."""
        return sorted(self._entries)

    def _entry(self, obj: str | None) -> _Entry:
        if obj is None:
            if len(self._entries) == 1:
                return next(iter(self._entries.values()))
            raise InputError(f"this menu holds several objects; name one of: "
                             f"{', '.join(self.objects)}")
        try:
            return self._entries[obj]
        except KeyError:
            raise InputError(f"no object {obj!r} on the menu; available: "
                             f"{', '.join(self.objects)}") from None

    def model(self, obj: str | None = None) -> AffordanceModel:
        """The affordance model of ``obj`` (may be omitted when the menu holds one object)."""
        return self._entry(obj).model

    def cluster_specs(self, obj: str | None = None) -> tuple[ClusterSpec, ...]:
        """The per-cluster view of ``obj``, in the model file's order: each cluster's name,
        weight, position mean and covariance, orientation density (type, axes, concentration)
        and a girdle's free axis (:class:`~graspplan.model.ClusterSpec`). Planners read the
        clusters here, not in the fitted estimator.
        """
        return self._entry(obj).model.clusters

    def mixture(self, obj: str | None = None):
        """The fitted :class:`~graspplan.learn.PoseMixture` of ``obj``."""
        return self._entry(obj).mixture

    def cluster_names(self, obj: str | None = None) -> list[str]:
        """The cluster names of ``obj``, in the model file's order."""
        return list(self._entry(obj).names)

    def _indices(self, e: _Entry, clusters) -> list[int]:
        if clusters is None:
            return list(range(len(e.names)))
        if isinstance(clusters, str):
            clusters = [clusters]
        out = []
        for c in clusters:
            if c not in e.names:
                raise InputError(f"{e.model.object}: no cluster {c!r}; available: "
                                 f"{', '.join(e.names)}")
            out.append(e.names.index(c))
        return out

    # ------------------------------------------------------------------ listing

    def clusters(self, obj: str | None = None) -> list[dict]:
        """One row per cluster (:func:`graspplan.model.summarize_cluster`).

        Keys: name, type, weight, mean [m], spread [m] (1-σ, principal axes), concentration,
        free_axis (girdle, object frame), mode (Watson).
        """
        return [summarize_cluster(c) for c in self._entry(obj).model.clusters]

    # ------------------------------------------------------------------ sampling and scoring

    def sample(self, n: int, rng: np.random.Generator, *, clusters=None, obj: str | None = None):
        """Object-frame grasp poses from the named clusters (all by default), by weight.

        Parameters
        ----------
        n : int
        rng : numpy.random.Generator
        clusters : str or list of str, optional
        obj : str, optional

        Returns
        -------
        poses : ndarray of shape (n, 7)
        names : ndarray of shape (n,), the cluster of each pose
        """
        if n < 1:
            raise InputError(f"n must be >= 1, got {n}")
        e = self._entry(obj)
        idx = self._indices(e, clusters)
        w = e.mixture.weights_[idx]
        counts = rng.multinomial(n, w / w.sum())
        poses, names = [], []
        for k, c in zip(idx, counts):
            if c:
                poses.append(sample_cluster(e.mixture, k, int(c), rng))
                names += [e.names[k]] * int(c)
        return np.vstack(poses), np.array(names)

    def log_density(self, poses: ArrayLike, obj: str | None = None) -> NDArray:
        """log p(x) under the whole menu of ``obj``, shape (n,)."""
        return self._entry(obj).mixture.score_samples(np.atleast_2d(poses))

    def cluster_log_density(self, poses: ArrayLike, obj: str | None = None) -> NDArray:
        """log p_k(x) under each cluster (unweighted), shape (n, n_clusters)."""
        return self._entry(obj).mixture.component_log_density(np.atleast_2d(poses))

    def classify(self, poses: ArrayLike, obj: str | None = None) -> Classification:
        """Which grasp each observed object-frame hand pose is (or ``"none"``).

        Parameters
        ----------
        poses : array_like of shape (n, 7) or (7,)

        Returns
        -------
        Classification
        """
        e = self._entry(obj)
        X = check_poses(np.atleast_2d(poses), what="poses")
        mix = e.mixture
        lp = mix.component_log_density(X)  # (n, m)
        weighted = lp + np.log(mix.weights_)  # (n, m)
        mixture_post, log_density = log_normalize(weighted.copy(), axis=1)
        inside = lp >= e.thresholds()[None, :]
        post, _ = log_normalize(np.where(inside, weighted, -np.inf), axis=1)
        any_inside: list[bool] = np.any(inside, axis=1).tolist()
        best: list[int] = np.argmax(post, axis=1).tolist()
        labels: NDArray = np.empty(len(best), dtype=object)
        labels[:] = [e.names[b] if ok else NONE for b, ok in zip(best, any_inside)]
        return Classification(labels, post, log_density, inside, e.names, mixture_post)
