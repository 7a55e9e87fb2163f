r"""The success model of ``refine``: the probability that a grasp of a cluster holds firmly.

A logistic regression of "holds firmly" on the cluster's own coordinates and on the lever of
the object's weight,

.. math::

    p(\text{firm} \mid s, φ, \ell) = σ(w_0 + w_1 s_1 + w_2 s_1^2 + w_3 s_2 + w_4 s_3
                                      + w_5 \ell / L + w_6 \cos φ + w_7 \sin φ)

with ``s`` the grasp position in the cluster's principal coordinates (``s_1`` along its
principal axis; each standardised by its 1-σ spread), ``φ`` a girdle's turn about its free
axis (Watson clusters: no φ terms) and ``ℓ`` the **lever**: the distance [m] of the object's
centre of mass from the grasp's closing axis (the line through the grasp point along grasp
+y), in units of :data:`LEVER_SCALE`. The lever is what a far-from-the-centre grasp fails by:
the weight's torque about the closing axis is resisted only by the pads' torsional friction,
and the object turning by θ in the hand moves its centre of mass by about ℓθ (the hammer's
handle grasps, 6–13 cm from its centre of mass, turn 6–10° and slip 10–35 mm; the firm limit
is 10 mm).

It is fitted by Newton's method with an L2 penalty (:data:`RIDGE`; the intercept's penalty
pulls it towards the logit of the cluster's posterior rate ``(firm + 1) / (trials + 2)``),
which keeps it near that rate when the trials are few. A model is stored in the experience
section with the names of its features (:data:`FEATURES`, :data:`GIRDLE_FEATURES`), so a file
written before the lever was a feature still evaluates with its own features.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspplan.errors import InputError

__all__ = ["FEATURES", "GIRDLE_FEATURES", "RIDGE", "LEVER_SCALE", "design_matrix",
           "fit_logistic", "levers", "principal_axes", "success_model", "firm_probability"]

#: The L2 penalty of the success model.
RIDGE = 1.0
#: [m] the unit of the lever feature.
LEVER_SCALE = 0.1
#: The features of every cluster's model, in order.
FEATURES = ("1", "s1", "s1^2", "s2", "s3", "lever")
#: The extra features of a girdle cluster's model.
GIRDLE_FEATURES = ("cos(phi)", "sin(phi)")


def principal_axes(cov: ArrayLike) -> tuple[NDArray, NDArray]:
    """A cluster's principal axes and spreads.

    Parameters
    ----------
    cov : array_like of shape (3, 3)
        The cluster's position covariance [m²].

    Returns
    -------
    axes : ndarray of shape (3, 3)
        Rows, largest spread first, each with its largest component positive (a stable sign).
    scales : ndarray of shape (3,)
        The 1-σ spreads [m].
    """
    ev, V = np.linalg.eigh(np.asarray(cov, dtype=float))
    axes = V[:, ::-1].T.copy()
    for k in range(3):
        if axes[k, np.argmax(np.abs(axes[k]))] < 0:
            axes[k] = -axes[k]
    return axes, np.sqrt(np.maximum(ev[::-1], 1e-12))


def levers(grasps: ArrayLike, com: ArrayLike) -> NDArray[np.float64]:
    """The distance [m] of the centre of mass from each grasp's closing axis.

    Parameters
    ----------
    grasps : array_like of shape (n, 7)
        Object-frame grasp poses ``[x y z qw qx qy qz]``.
    com : array_like of shape (3,)
        The object's centre of mass in the object frame [m].

    Returns
    -------
    ndarray of shape (n,)
    """
    from graspplan.quaternion import to_matrix

    g = np.atleast_2d(np.asarray(grasps, dtype=float))
    y = to_matrix(g[:, 3:])[..., :, 1]  # (n, 3) the closing axes
    r = np.asarray(com, dtype=float)[None, :] - g[:, :3]  # (n, 3)
    perp = r - np.sum(r * y, axis=1, keepdims=True) * y
    return np.linalg.norm(perp, axis=1)


def design_matrix(names, S: NDArray, phi: NDArray | None, lever: NDArray | None) -> NDArray:
    """The design matrix (n, len(names)) of the named features.

    Parameters
    ----------
    names : sequence of str
        Features of :data:`FEATURES` and :data:`GIRDLE_FEATURES`.
    S : ndarray of shape (n, 3)
        Standardised principal coordinates.
    phi : ndarray of shape (n,) or None
        A girdle's turn [rad] (needed by the φ features).
    lever : ndarray of shape (n,) or None
        [m] the levers (needed by ``"lever"``).
    """
    cols = []
    for f in names:
        if f == "1":
            cols.append(np.ones(len(S)))
        elif f == "s1":
            cols.append(S[:, 0])
        elif f == "s1^2":
            cols.append(S[:, 0] ** 2)
        elif f == "s2":
            cols.append(S[:, 1])
        elif f == "s3":
            cols.append(S[:, 2])
        elif f == "lever" and lever is not None:
            cols.append(np.asarray(lever) / LEVER_SCALE)
        elif f in GIRDLE_FEATURES and phi is not None:
            cols.append(np.cos(phi) if f == "cos(phi)" else np.sin(phi))
        else:
            raise InputError(f"experience: the success model's feature {f!r} is unknown or "
                             "has no value")
    return np.column_stack(cols)


def fit_logistic(X: NDArray, y: NDArray, ridge: float = RIDGE, iters: int = 50) -> NDArray:
    """L2-penalised logistic regression by Newton's method.

    Parameters
    ----------
    X : ndarray of shape (n, d)
        The design matrix, its first column the intercept's ones.
    y : ndarray of shape (n,)
        0 / 1 outcomes.
    ridge : float
        The L2 penalty; the intercept is pulled towards the logit of the rate's posterior
        mean ``(Σy + 1) / (n + 2)``, the other weights towards 0.
    iters : int
        At most this many Newton steps.

    Returns
    -------
    ndarray of shape (d,)
        The weights.
    """
    n, d = X.shape
    pen = np.full(d, ridge)
    rate = (y.sum() + 1) / (n + 2)  # the rate's posterior mean (uniform prior)
    prior = np.zeros(d)
    prior[0] = math.log(rate / (1 - rate))  # the intercept is pulled towards it
    w = prior.copy()
    for _ in range(iters):
        z = np.clip(X @ w, -30, 30)
        p = 1 / (1 + np.exp(-z))
        g = X.T @ (p - y) + pen * (w - prior)  # (d,)
        H = (X * (p * (1 - p))[:, None]).T @ X + np.diag(pen)  # (d, d)
        step = np.linalg.solve(H, g)
        w -= step
        if np.max(np.abs(step)) < 1e-8:
            break
    return w


def _coordinates(sm: dict, grasps: NDArray) -> NDArray:
    """Standardised principal coordinates (n, 3) of grasps (n, 7) under a stored model."""
    return ((grasps[:, :3] - np.asarray(sm["mean"])) @ np.asarray(sm["axes"]).T
            / np.asarray(sm["scales"]))


def success_model(mean: ArrayLike, cov: ArrayLike, girdle: bool, com: ArrayLike,
                  grasps: ArrayLike, angles, firm: ArrayLike, ridge: float = RIDGE) -> dict:
    """Fit the success model of one cluster on its trials (the experience entry's part).

    Parameters
    ----------
    mean : array_like of shape (3,)
        The cluster's mean position [m].
    cov : array_like of shape (3, 3)
        Its position covariance [m²].
    girdle : bool
        Whether it is a girdle cluster (φ features).
    com : array_like of shape (3,)
        The object's centre of mass [m] (object frame).
    grasps : array_like of shape (n, 7)
        The trials' object-frame grasps.
    angles : sequence of float or None, length n
        The trials' girdle turns [rad].
    firm : array_like of shape (n,)
        Whether each trial held firmly.
    ridge : float

    Returns
    -------
    dict
        ``{"kind", "features", "weights", "mean", "axes", "scales", "com", "lever_scale",
        "ridge"}``.
    """
    axes, sd = principal_axes(cov)
    names = list(FEATURES) + (list(GIRDLE_FEATURES) if girdle else [])
    sm = {"kind": "logistic", "features": names, "weights": [],
          "mean": [float(x) for x in np.asarray(mean, dtype=float)], "axes": axes.tolist(),
          "scales": [float(x) for x in sd], "com": [float(x) for x in np.asarray(com, float)],
          "lever_scale": LEVER_SCALE, "ridge": float(ridge)}
    g = np.atleast_2d(np.asarray(grasps, dtype=float))
    phi = np.array([0.0 if a is None else float(a) for a in angles]) if girdle else None
    X = design_matrix(names, _coordinates(sm, g), phi, levers(g, com))
    w = fit_logistic(X, np.asarray(firm, dtype=float), ridge)
    sm["weights"] = [float(x) for x in w]
    return sm


def firm_probability(entry: dict, grasp: ArrayLike, girdle_angle: float | None) -> float:
    """The probability that a grasp of a cluster holds firmly.

    Parameters
    ----------
    entry : dict
        The cluster's experience entry: its success model, else the rate's posterior mean
        ``(firm + 1) / (trials + 2)``.
    grasp : array_like of shape (7,)
        The object-frame grasp pose.
    girdle_angle : float or None
        Its girdle turn [rad].

    Returns
    -------
    float
    """
    sm = entry.get("success_model")
    if not sm:
        return (entry.get("firm", 0) + 1) / (entry.get("trials", 0) + 2)
    g = np.asarray(grasp, dtype=float)[None]
    names = sm.get("features")
    if names is None or len(names) != len(sm["weights"]):
        raise InputError("experience: a success model's weights do not match its features")
    phi = np.array([0.0 if girdle_angle is None else float(girdle_angle)])
    lever = levers(g, sm["com"]) if "com" in sm else None
    f = design_matrix(names, _coordinates(sm, g), phi, lever)[0]
    z = float(np.dot(f, sm["weights"]))
    return 1 / (1 + math.exp(-max(-30.0, min(30.0, z))))
