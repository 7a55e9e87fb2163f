r"""The success model of ``refine``: the probability that a grasp of a cluster holds firmly.

**Two factors** (a model written by this version, ``kind = "logistic-product"``): a firm hold
needs the contact to land inside both pads *and* the object not to move in the hand, and the
two fail for different reasons, so each has its own L2-penalised logistic regression,

.. math::

    p(\text{firm}) = σ(w_\text{pads} \cdot f_\text{pads}) \; σ(w_\text{hold} \cdot f_\text{hold}),

the first fitted on the trials that closed on the object with the target "the centre of
pressure at least the protocol's ``pad_margin`` inside each pad" (:func:`pads_inside`), the
second on the others (the contact inside, or the trial lost before the pads were measured)
with the target "firm".

*Why two factors.* A single logistic adds the features' contributions to one logit, so a
grasp with a short lever (far into the region where the object never turns in the hand) gets a
probability near 1 whatever its contact: the refine trials of the hammer's handle showed 22 of
96 contacts on a pad's edge, all of them grasps whose handle axis sat more than 8 mm towards
the finger tips (the pad's half length is 9.25 mm), and the handle grasps ``select`` returned
after a refine with the single model failed on exactly those (7 edge of 76). A contact on a
pad's edge is a separate failure, so it is a separate factor, and its probability multiplies.

The hold factor's features (:data:`FEATURES`) are the cluster's own coordinates and the
**lever**: ``s`` the grasp position in the cluster's principal coordinates (``s1`` along its
principal axis; each standardised by its 1-σ spread), and ``ℓ`` the distance [m] of the
object's centre of mass from the grasp's closing axis (the line through the grasp point along
grasp +y), in units of :data:`LEVER_SCALE`. The lever is what a far-from-the-centre grasp
fails by: the weight's torque about the closing axis is resisted only by the pads' torsional
friction, and the object turning by θ in the hand moves its centre of mass by about ℓθ (the
hammer's handle grasps, 6–13 cm from its centre of mass, turn 6–10° and slip 10–35 mm; the firm
limit is 10 mm). A girdle cluster adds ``cos θ, sin θ`` (:data:`GIRDLE_FEATURES`).

The pads factor's features (:data:`PAD_FEATURES`) say where the contact lands on the pads, so
they are expressed **in the grasp's own frame** (x along the pad's width, y closing, z the
approach):

- ``depth`` (and its square): the grasp point's offset from the cluster's mean along the
  grasp's own approach axis, standardised by the cluster's spread along that axis
  (``sqrt(zᵀ Σ z)``). The object's surface under the pads moves along the pad by as much (on
  the hammer's handle the centre of pressure's offset along the pad follows the depth of the
  handle's axis with correlation 0.985), and the principal coordinates ``s`` cannot say it: a
  girdle turns the approach axis about the object, so the depth is a product of the position
  and the turn. The square lets both ends of the pad fail.
- ``lateral`` (and its square): the same along the pad's width (grasp x).
- a girdle: ``cos θ, sin θ`` with θ the hand's turn about the free axis **measured from the
  pose** (``θ = 2 atan2(q·u₂, q·u₁)`` for the girdle ``q(ψ) = cos ψ u₁ + sin ψ u₂``). The
  selector's ``girdle_angle`` is the turn it applied to a sample that was already anywhere on
  the circle, so it says nothing about where the hand is (:data:`LEGACY_GIRDLE_FEATURES`
  ``cos(phi)``, ``sin(phi)`` of older files use it, and still evaluate so).
- a Watson cluster: ``tilt_x``, ``tilt_z`` (and their squares): the rotation from the mode
  about the grasp's x and z axes, in units of :data:`TILT_SCALE`: the closing axis tipped
  towards the approach or along the pad's width, so that a flat face meets the pads on one
  edge first.

Each factor is fitted by Newton's method with an L2 penalty (:data:`RIDGE`; the intercept's
penalty pulls it towards the logit of the factor's posterior rate ``(k + 1) / (n + 2)``), which
keeps it near that rate when the trials are few. A model is stored in the experience section
with the names of its features, so a file written before (``kind = "logistic"``: one factor
over ``1, s1, s1^2, s2, s3, lever`` and, for a girdle, ``cos(phi), sin(phi)``; or without the
lever) still evaluates with its own features.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspplan.errors import InputError

__all__ = ["FEATURES", "GIRDLE_FEATURES", "LEGACY_GIRDLE_FEATURES", "PAD_FEATURES",
           "PAD_GIRDLE_FEATURES", "PAD_WATSON_FEATURES", "RIDGE", "LEVER_SCALE", "TILT_SCALE",
           "design_matrix", "fit_logistic", "levers", "principal_axes", "grasp_frame_offsets",
           "girdle_turns", "mode_tilts", "pads_inside", "success_model", "firm_probability"]

#: The L2 penalty of the success model.
RIDGE = 1.0
#: [m] the unit of the lever feature.
LEVER_SCALE = 0.1
#: [rad] the unit of the tilt features (5°).
TILT_SCALE = math.radians(5.0)
#: The hold factor's features of every cluster, in order.
FEATURES = ("1", "s1", "s1^2", "s2", "s3", "lever")
#: The hold factor's extra features of a girdle cluster (θ from the pose).
GIRDLE_FEATURES = ("cos(theta)", "sin(theta)")
#: The girdle features of a file written before the pads factor (φ: the selector's turn).
LEGACY_GIRDLE_FEATURES = ("cos(phi)", "sin(phi)")
#: The pads factor's features of every cluster, in order.
PAD_FEATURES = ("1", "depth", "depth^2", "lateral", "lateral^2")
#: The pads factor's extra features of a girdle cluster.
PAD_GIRDLE_FEATURES = ("cos(theta)", "sin(theta)")
#: The pads factor's extra features of a Watson cluster.
PAD_WATSON_FEATURES = ("tilt_x", "tilt_x^2", "tilt_z", "tilt_z^2")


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


def grasp_frame_offsets(grasps: ArrayLike, mean: ArrayLike, cov: ArrayLike
                        ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Each grasp point's offset from the cluster's mean in the grasp's own frame, and the
    cluster's spread along the grasp's axes.

    Parameters
    ----------
    grasps : array_like of shape (n, 7)
        Object-frame grasp poses.
    mean : array_like of shape (3,)
        The cluster's mean position [m].
    cov : array_like of shape (3, 3)
        Its position covariance [m²].

    Returns
    -------
    offsets : ndarray of shape (n, 3)
        [m] along the grasp's x (the pad's width), y (closing) and z (approach) axes.
    spreads : ndarray of shape (n, 3)
        [m] the cluster's 1-σ spread along the same axes (``sqrt(aᵀ Σ a)``).
    """
    from graspplan.quaternion import to_matrix

    g = np.atleast_2d(np.asarray(grasps, dtype=float))
    R = to_matrix(g[:, 3:])  # (n, 3, 3): columns are the grasp's axes in the object frame
    d = g[:, :3] - np.asarray(mean, dtype=float)[None, :]
    off = np.einsum("nji,nj->ni", R, d)
    C = np.asarray(cov, dtype=float)
    var = np.einsum("nji,jk,nki->ni", R, C, R)
    return off, np.sqrt(np.maximum(var, 1e-12))


def girdle_turns(grasps: ArrayLike, axes: ArrayLike) -> NDArray[np.float64]:
    """[rad] the hand's turn about a girdle's free axis, from each pose: ``2 atan2(q·u₂,
    q·u₁)`` for the girdle ``q(ψ) = cos ψ u₁ + sin ψ u₂`` (``axes`` (2, 4)); well defined for
    either sign of ``q``.
    """
    q = np.atleast_2d(np.asarray(grasps, dtype=float))[:, 3:]
    u = np.asarray(axes, dtype=float)
    a, b = q @ u[0], q @ u[1]
    s = np.where(a < 0, -1.0, 1.0)  # q and −q are one rotation
    return 2 * np.arctan2(s * b, s * a)


def mode_tilts(grasps: ArrayLike, mode: ArrayLike) -> NDArray[np.float64]:
    """[rad] each pose's rotation from a Watson mode (4,) as a rotation vector (n, 3) in the
    mode's (grasp) frame: components about x (the pad's width), y (closing) and z (approach).
    """
    from graspplan.quaternion import conjugate, multiply

    q = np.atleast_2d(np.asarray(grasps, dtype=float))[:, 3:]
    r = multiply(conjugate(np.asarray(mode, dtype=float))[None, :], q)  # mode⁻¹ ⊗ q
    r = np.where(r[:, :1] < 0, -r, r)
    v = r[:, 1:]
    s = np.linalg.norm(v, axis=1)
    ang = 2 * np.arctan2(s, r[:, 0])
    k = np.where(s > 1e-12, ang / np.maximum(s, 1e-12), 2.0)
    return v * k[:, None]


def pads_inside(result, margin: float | None = None) -> bool | None:
    """Whether a trial's centre of pressure lies at least ``margin`` (the protocol's
    ``pad_margin`` by default) inside both pads at the end of the close; None when a pad
    was not measured (the trial ended before, or a jaw touched nothing).
    """
    if margin is None:
        from graspplan.sim.protocol import Protocol

        margin = Protocol().pad_margin
    ins = np.asarray(result.pad_inside, dtype=float)
    if ins.shape != (2,) or not np.all(np.isfinite(ins)):
        return None
    return bool(ins.min() >= margin)


def design_matrix(names, S: NDArray, phi: NDArray | None, lever: NDArray | None, *,
                  offsets: tuple[NDArray, NDArray] | None = None, theta: NDArray | None = None,
                  tilt: NDArray | None = None) -> NDArray:
    """The design matrix (n, len(names)) of the named features.

    Parameters
    ----------
    names : sequence of str
        Features of :data:`FEATURES`, :data:`GIRDLE_FEATURES`, :data:`LEGACY_GIRDLE_FEATURES`,
        :data:`PAD_FEATURES`, :data:`PAD_WATSON_FEATURES`.
    S : ndarray of shape (n, 3)
        Standardised principal coordinates.
    phi : ndarray of shape (n,) or None
        The selector's girdle turn [rad] (the legacy φ features).
    lever : ndarray of shape (n,) or None
        [m] the levers (needed by ``"lever"``).
    offsets : (ndarray (n, 3), ndarray (n, 3)), optional
        :func:`grasp_frame_offsets` (needed by ``depth`` and ``lateral``).
    theta : ndarray of shape (n,), optional
        :func:`girdle_turns` (needed by the θ features).
    tilt : ndarray of shape (n, 3), optional
        :func:`mode_tilts` [rad] (needed by the tilt features).
    """
    known = set(FEATURES + GIRDLE_FEATURES + LEGACY_GIRDLE_FEATURES + PAD_FEATURES
                + PAD_WATSON_FEATURES)
    cols = []
    for f in names:
        base, _, power = str(f).partition("^")
        v = None
        if f not in known:
            pass
        elif base == "1":
            v = np.ones(len(S))
        elif base in ("s1", "s2", "s3"):
            v = S[:, int(base[1]) - 1]
        elif base == "lever" and lever is not None:
            v = np.asarray(lever) / LEVER_SCALE
        elif f in LEGACY_GIRDLE_FEATURES and phi is not None:
            v = np.cos(phi) if f == "cos(phi)" else np.sin(phi)
        elif f in GIRDLE_FEATURES and theta is not None:
            v = np.cos(theta) if f == "cos(theta)" else np.sin(theta)
        elif base in ("depth", "lateral") and offsets is not None:
            k = 2 if base == "depth" else 0
            v = offsets[0][:, k] / offsets[1][:, k]
        elif base in ("tilt_x", "tilt_z") and tilt is not None:
            v = tilt[:, 0 if base == "tilt_x" else 2] / TILT_SCALE
        if v is None:
            raise InputError(f"experience: the success model's feature {f!r} is unknown or "
                             "has no value")
        cols.append(v ** 2 if power == "2" else v)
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


def _design(sm: dict, names, grasps: NDArray, phi: NDArray | None) -> NDArray:
    """The design matrix of ``names`` for grasps (n, 7) under a stored model ``sm``."""
    lever = levers(grasps, sm["com"]) if "com" in sm else None
    offsets = theta = tilt = None
    if any(f.split("^")[0] in ("depth", "lateral") for f in names):
        A, s = np.asarray(sm["axes"], dtype=float), np.asarray(sm["scales"], dtype=float)
        offsets = grasp_frame_offsets(grasps, sm["mean"], A.T @ np.diag(s ** 2) @ A)
    orient = sm.get("orientation")
    if orient is not None and any(f in GIRDLE_FEATURES for f in names):
        theta = girdle_turns(grasps, orient)
    if orient is not None and any(f.startswith("tilt_") for f in names):
        tilt = mode_tilts(grasps, orient[0])
    return design_matrix(names, _coordinates(sm, grasps), phi, lever, offsets=offsets,
                         theta=theta, tilt=tilt)


def success_model(mean: ArrayLike, cov: ArrayLike, girdle: bool, com: ArrayLike,
                  grasps: ArrayLike, angles, firm: ArrayLike, ridge: float = RIDGE, *,
                  pads=None, orientation: ArrayLike | None = None) -> dict:
    """Fit the success model of one cluster on its trials (the experience entry's part).

    Parameters
    ----------
    mean : array_like of shape (3,)
        The cluster's mean position [m].
    cov : array_like of shape (3, 3)
        Its position covariance [m²].
    girdle : bool
        Whether it is a girdle cluster.
    com : array_like of shape (3,)
        The object's centre of mass [m] (object frame).
    grasps : array_like of shape (n, 7)
        The trials' object-frame grasps.
    angles : sequence of float or None, length n
        The trials' girdle turns [rad] (the selector's; only the single-factor model without
        ``pads`` uses them, as ``cos(phi)``, ``sin(phi)``).
    firm : array_like of shape (n,)
        Whether each trial held firmly.
    ridge : float
    pads : sequence of bool or None, length n, optional
        Per trial :func:`pads_inside`. With ``pads`` and ``orientation``, the two-factor model
        (``kind = "logistic-product"``, the module docstring); without, the single logistic of
        older versions (``kind = "logistic"``).
    orientation : array_like of shape (2, 4) or (1, 4), optional
        The girdle's axes, or the Watson mode.

    Returns
    -------
    dict
        ``{"kind", "features", "weights", "mean", "axes", "scales", "com", "lever_scale",
        "ridge"}`` (single factor), or ``{"kind", "factors": [{"target", "features",
        "weights"}, …], "orientation", "tilt_scale", "mean", …}`` (two factors).
    """
    axes, sd = principal_axes(cov)
    sm: dict = {"kind": "logistic",
                "mean": [float(x) for x in np.asarray(mean, dtype=float)], "axes": axes.tolist(),
                "scales": [float(x) for x in sd], "com": [float(x) for x in np.asarray(com, float)],
                "lever_scale": LEVER_SCALE, "ridge": float(ridge)}
    g = np.atleast_2d(np.asarray(grasps, dtype=float))
    y = np.asarray(firm, dtype=float)
    if pads is None or orientation is None:
        names = list(FEATURES) + (list(LEGACY_GIRDLE_FEATURES) if girdle else [])
        phi = np.array([0.0 if a is None else float(a) for a in angles]) if girdle else None
        w = fit_logistic(_design(sm, names, g, phi), y, ridge)
        return {"kind": "logistic", "features": names, "weights": [float(x) for x in w],
                **{k: v for k, v in sm.items() if k != "kind"}}
    o = np.atleast_2d(np.asarray(orientation, dtype=float))
    sm.update(kind="logistic-product", orientation=o.tolist(), tilt_scale=TILT_SCALE)
    pk = list(pads)
    if len(pk) != len(g):
        raise InputError(f"success_model: {len(pk)} pad outcomes for {len(g)} trials")
    measured = np.array([p is not None for p in pk], dtype=bool)
    inside = np.array([bool(p) for p in pk], dtype=float)
    pad_names = list(PAD_FEATURES) + list(PAD_GIRDLE_FEATURES if girdle else PAD_WATSON_FEATURES)
    hold_names = list(FEATURES) + (list(GIRDLE_FEATURES) if girdle else [])
    factors = []
    if measured.any():
        w = fit_logistic(_design(sm, pad_names, g[measured], None), inside[measured], ridge)
        factors.append({"target": "pads", "features": pad_names,
                        "weights": [float(x) for x in w]})
    rest = np.array([p is not False for p in pk], dtype=bool)  # inside, or not measured
    if rest.any():
        w = fit_logistic(_design(sm, hold_names, g[rest], None), y[rest], ridge)
        factors.append({"target": "firm", "features": hold_names,
                        "weights": [float(x) for x in w]})
    else:  # every contact on a pad's edge: no trial says how the rest holds (p = 1/2)
        factors.append({"target": "firm", "features": ["1"], "weights": [0.0]})
    sm["factors"] = factors
    return sm


def _sigmoid(z: float) -> float:
    return 1 / (1 + math.exp(-max(-30.0, min(30.0, z))))


def firm_probability(entry: dict, grasp: ArrayLike, girdle_angle: float | None) -> float:
    """The probability that a grasp of a cluster holds firmly.

    Parameters
    ----------
    entry : dict
        The cluster's experience entry: its success model (one factor or two), else the
        rate's posterior mean ``(firm + 1) / (trials + 2)``.
    grasp : array_like of shape (7,)
        The object-frame grasp pose.
    girdle_angle : float or None
        The selector's girdle turn [rad] (only a single-factor model's ``cos(phi)``,
        ``sin(phi)`` use it).

    Returns
    -------
    float
    """
    sm = entry.get("success_model")
    if not sm:
        return (entry.get("firm", 0) + 1) / (entry.get("trials", 0) + 2)
    g = np.asarray(grasp, dtype=float)[None]
    phi = np.array([0.0 if girdle_angle is None else float(girdle_angle)])
    factors = sm.get("factors")
    if factors is None:
        factors = [{"features": sm.get("features"), "weights": sm.get("weights")}]
    p = 1.0
    for fac in factors:
        names, w = fac.get("features"), fac.get("weights")
        if names is None or w is None or len(names) != len(w):
            raise InputError("experience: a success model's weights do not match its features")
        p *= _sigmoid(float(np.dot(_design(sm, names, g, phi)[0], w)))
    return p
