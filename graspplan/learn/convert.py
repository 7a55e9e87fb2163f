"""Between the model file and the estimator: :class:`AffordanceModel` ↔ :class:`PoseMixture`.

The model file (:mod:`graspplan.model`) is pure data and imports no learning code; these two
functions are the only bridge, so the dependency runs one way (``learn`` → ``model``).
"""

from __future__ import annotations

from collections.abc import Sequence

from graspplan import __version__
from graspplan import quaternion as quat
from graspplan.deprecation import renamed
from graspplan.errors import ModelFileError
from graspplan.learn.mixture import PoseMixture
from graspplan.model import AffordanceModel, ClusterSpec, OrientationSpec

__all__ = ["to_mixture", "from_mixture"]


def to_mixture(model: AffordanceModel, **kwargs) -> PoseMixture:
    """A fitted :class:`PoseMixture` with the model's clusters (same order).

    Parameters
    ----------
    model : AffordanceModel
    **kwargs
        Hyperparameters of the mixture (``tol``, ``random_state``, …).

    Returns
    -------
    PoseMixture
    """
    cs = model.clusters
    return PoseMixture.from_parameters(
        [c.weight for c in cs], [c.mean for c in cs], [c.covariance for c in cs],
        [c.orientation.type for c in cs], [c.orientation.axes for c in cs],
        [c.orientation.concentration for c in cs], **kwargs)


def from_mixture(mixture: PoseMixture, *, obj: str | None = None,
                 names: Sequence[str] | None = None, selection: dict | None = None,
                 provenance: dict | None = None, extra: dict | None = None,
                 order: str = "weight", object: str | None = None) -> AffordanceModel:
    """An affordance model from a fitted mixture.

    Parameters
    ----------
    mixture : PoseMixture
        Fitted.
    obj : str
        The object's name (the menu's key; ``obj`` as everywhere in the API).
    names : sequence of str, optional
        Cluster names, matched to the clusters in the output order (by decreasing weight by
        default); ``c0``, ``c1``, … when omitted.
    selection, provenance, extra : dict, optional
        The file's ``selection`` (merged over neutral defaults), ``provenance`` and extra
        top-level keys.
    order : {"weight", "fit"}
        ``"weight"``: clusters sorted by decreasing weight (ties by index); ``"fit"``: the
        mixture's component order.

    object : str, optional
        Deprecated spelling of ``obj`` (0.1).

    Returns
    -------
    AffordanceModel
    """
    obj = renamed("from_mixture", "object", object, "obj", obj)
    if obj is None:
        raise ModelFileError("from_mixture: obj (the object's name) is required")
    m = len(mixture.weights_)
    if order not in ("weight", "fit"):
        raise ModelFileError(f"unknown cluster order {order!r}; choose 'weight' or 'fit'")
    idx = list(range(m))
    if order == "weight":
        idx.sort(key=lambda k: (-mixture.weights_[k], k))
    names = list(names) if names is not None else [f"c{i}" for i in range(m)]
    if len(names) != m or len(set(names)) != m or not all(isinstance(n, str) and n
                                                          for n in names):
        raise ModelFileError(f"need {m} distinct non-empty cluster names, got {names}")
    clusters = []
    for name, k in zip(names, idx):
        t = mixture.orientation_types_[k]
        ax = mixture.axes_[k] if t == "girdle" else mixture.axes_[k, :1]
        clusters.append(ClusterSpec(
            name=name, weight=float(mixture.weights_[k]), mean=mixture.means_[k],
            covariance=0.5 * (mixture.covariances_[k] + mixture.covariances_[k].T),
            orientation=OrientationSpec(t, quat.canonical(ax), float(mixture.kappas_[k]))))
    sel = {"max_clusters": m, "restarts": 1, "weight_ratio": None, "criterion": "none",
           "seed": None}
    sel.update(selection or {})
    return AffordanceModel(object=obj, clusters=tuple(clusters), selection=sel,
                           provenance=dict(provenance or {"graspplan": __version__}),
                           extra=dict(extra or {}))
