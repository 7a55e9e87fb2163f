r"""The robot's own trials of a model's clusters, and what it learns from them (``refine``).

:func:`run_cluster_trials` places the object at random on a table, asks the
:class:`~graspplan.selector.GraspSelector` for each cluster's feasible grasps there (reachable,
collision-free, as ``select`` returns them) and verifies each in physics. :func:`experience`
turns the trials into the model file's ``experience`` section (docs/model-format.md): per
cluster the trials, the hold and firm counts and rates with Wilson 95 % intervals, the reasons
counted, whether any trial could execute the cluster (and why not), whether it is
*recommended* (executable, and a firm rate of :data:`MIN_FIRM` still inside its interval:
``select`` offers only those unless asked), and a **success model**:
a logistic regression of "holds firmly" on the cluster's own coordinates,

.. math::

    p(\text{firm} \mid s, φ) = σ(w_0 + w_1 s_1 + w_2 s_1^2 + w_3 s_2 + w_4 s_3
                                 + w_5 \cos φ + w_6 \sin φ)

with ``s`` the grasp position in the cluster's principal coordinates (``s_1`` along its
principal axis; each standardised by its 1-σ spread) and ``φ`` a girdle's turn about its free
axis (Watson clusters: no φ terms), fitted by
Newton's method with an L2 penalty (:data:`RIDGE`; the intercept's penalty pulls it towards
the logit of the cluster's posterior rate ``(firm + 1) / (trials + 2)``), which keeps it near
that rate when the trials are few. :func:`firm_probability` evaluates it for ``select``.
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspplan.errors import InputError
from graspplan.sim.objects import ObjectBody
from graspplan.sim.protocol import Protocol, TrialResult

__all__ = ["Trial", "table_placements", "run_cluster_trials", "experience", "wilson",
           "firm_probability", "rank_by_experience", "executable_clusters", "RIDGE",
           "MIN_FIRM", "TABLE_REGION"]

#: The L2 penalty of the success model.
RIDGE = 1.0
#: A cluster is *recommended* when the upper end of its firm rate's 95 % interval reaches this.
MIN_FIRM = 0.5
#: ``(xmin, xmax, ymin, ymax)`` [m]: where the object is placed, in front of the robot's base.
TABLE_REGION = (0.35, 0.6, -0.25, 0.25)


@dataclass(frozen=True)
class Trial:
    """One trial: the cluster, the object-frame grasp (7,), the girdle turn [rad] (or None),
    the placement index and the physics result.
    """

    cluster: str
    grasp: NDArray[np.float64]
    girdle_angle: float | None
    placement: int
    result: TrialResult


def resting_offset(obj: ObjectBody) -> float:
    """[m] the height of the object frame above a table it rests on upright (−min z)."""
    return -float(min(p.points()[:, 2].min() for p in obj.parts))


def table_placements(obj: ObjectBody, rng: np.random.Generator, k: int, table: float = 0.0,
                     region: tuple[float, float, float, float] = TABLE_REGION) -> NDArray:
    """``k`` object poses (k, 7) upright on a table at height ``table``: uniform in ``region``,
    a uniform heading about world z.
    """
    from graspplan.quaternion import from_axis_angle

    x = rng.uniform(region[0], region[1], k)
    y = rng.uniform(region[2], region[3], k)
    yaw = rng.uniform(-math.pi, math.pi, k)
    z = np.full(k, table + resting_offset(obj))
    q = from_axis_angle(np.tile([0.0, 0.0, 1.0], (k, 1)), yaw)  # (k, 4)
    return np.column_stack([x, y, z, q])


def run_cluster_trials(selector, obj: ObjectBody, robot: str, clusters: list[str],
                       placements: NDArray, per_placement: int, rng: np.random.Generator, *,
                       executor=None, protocol: Protocol | None = None
                       ) -> tuple[list[Trial], dict[str, collections.Counter]]:
    """The feasible grasps of each cluster at each placement (at most ``per_placement``),
    verified. Returns the trials and, per cluster, the selector's rejections counted (why no
    grasp could be executed).
    """
    from graspplan.sim.verify import verify_grasps

    jobs: list[tuple[str, NDArray, float | None, int, NDArray]] = []
    rejected: dict[str, collections.Counter] = {c: collections.Counter() for c in clusters}
    for c in clusters:
        for k, pose in enumerate(placements):
            res = selector.select(pose, clusters=c, n_candidates=max(2 * per_placement, 8),
                                  rng=rng, clearance=0)
            for why, n in res.rejected.get(c, {}).items():
                rejected[c][why] += n
            for cand in res.candidates[:per_placement]:
                jobs.append((c, np.asarray(cand.object_frame_pose), cand.girdle_angle, k, pose))
    trials: list[Trial] = []
    by_pose: dict[int, list[int]] = collections.defaultdict(list)
    for i, j in enumerate(jobs):
        by_pose[j[3]].append(i)
    results: dict[int, TrialResult] = {}
    for k, idx in sorted(by_pose.items()):
        grasps = np.array([jobs[i][1] for i in idx])
        for i, r in zip(idx, verify_grasps(robot, obj, grasps, placements[k],
                                           protocol=protocol, executor=executor)):
            results[i] = r
    for i, (c, g, ang, k, _) in enumerate(jobs):
        trials.append(Trial(c, g, ang, k, results[i]))
    return trials, rejected


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The Wilson score interval of ``k`` successes in ``n`` trials (95 % by default)."""
    if n == 0:
        return 0.0, 1.0
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return max(0.0, c - h), min(1.0, c + h)


FEATURES = ("1", "s1", "s1^2", "s2", "s3")
GIRDLE_FEATURES = ("cos(phi)", "sin(phi)")


def _features(S: NDArray, phi: NDArray | None) -> NDArray:
    """Design matrix (n, 5) or (n, 7) of :data:`FEATURES` (+ :data:`GIRDLE_FEATURES`) from the
    standardised principal coordinates ``S`` (n, 3) and a girdle's turn ``φ`` (n,) [rad].
    """
    s1, s2, s3 = S[:, 0], S[:, 1], S[:, 2]
    cols = [np.ones_like(s1), s1, s1 * s1, s2, s3]
    if phi is not None:
        cols += [np.cos(phi), np.sin(phi)]
    return np.column_stack(cols)


def _principal(cov: NDArray) -> tuple[NDArray, NDArray]:
    """A cluster's principal axes (3, 3) (rows, largest spread first, each with its largest
    component positive, for a stable sign) and 1-σ spreads (3,) [m].
    """
    ev, V = np.linalg.eigh(cov)
    axes = V[:, ::-1].T.copy()
    for k in range(3):
        if axes[k, np.argmax(np.abs(axes[k]))] < 0:
            axes[k] = -axes[k]
    return axes, np.sqrt(np.maximum(ev[::-1], 1e-12))


def _fit_logistic(X: NDArray, y: NDArray, ridge: float = RIDGE, iters: int = 50) -> NDArray:
    """L2-penalised logistic regression weights (d,) by Newton's method; the intercept is
    pulled towards the logit of the rate's posterior mean ``(Σy + 1) / (n + 2)``.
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


def _coordinates(model_cluster, grasps: NDArray, angles) -> tuple[NDArray, NDArray | None]:
    """(S (n, 3), φ (n,) or None) of object-frame grasps (n, 7): the positions in the
    cluster's standardised principal coordinates, a girdle's turn.
    """
    axes, sd = _principal(model_cluster.covariance)
    S = (np.asarray(grasps)[:, :3] - model_cluster.mean) @ axes.T / sd
    if model_cluster.orientation.type != "girdle":
        return S, None
    phi = np.array([0.0 if a is None else float(a) for a in angles])
    return S, phi


def experience(model, trials: list[Trial], rejected: dict[str, collections.Counter], *,
               robot: str, hand_width: float, friction: float, seed: int) -> dict:
    """The ``experience`` section of ``model`` from ``trials`` (see the module docstring)."""
    out: dict = {"robot": robot, "friction": friction, "seed": seed, "target": "firm",
                 "clusters": {}}
    for c in model.clusters:
        ts = [t for t in trials if t.cluster == c.name]
        n = len(ts)
        holds = sum(t.result.holds for t in ts)
        firm = sum(t.result.firm for t in ts)
        reasons = collections.Counter(_reason_key(t.result) for t in ts if not t.result.firm)
        executable = any(t.result.lost_phase != "start" for t in ts)
        entry: dict = {"trials": n, "holds": holds, "firm": firm,
                       "hold_rate": holds / n if n else 0.0, "hold_ci": list(wilson(holds, n)),
                       "firm_rate": firm / n if n else 0.0, "firm_ci": list(wilson(firm, n)),
                       "reasons": dict(sorted(reasons.items())), "executable": executable,
                       "reason": None}
        # recommended: executable, and a firm hold at least MIN_FIRM of the time is still
        # plausible (the Wilson interval's upper end); select skips the others unless asked
        entry["recommended"] = bool(executable and wilson(firm, n)[1] >= MIN_FIRM)
        if not executable:
            width = _width_along_closing(model, c)
            if width is not None and width > hand_width:
                entry["reason"] = (f"wider than the stroke ({1000 * width:.0f} mm > "
                                   f"{1000 * hand_width:.0f} mm)")
            elif n:
                entry["reason"] = _reason_key(ts[0].result)
            elif rejected.get(c.name):
                entry["reason"] = "not reachable: " + rejected[c.name].most_common(1)[0][0]
            else:
                entry["reason"] = "no feasible grasp was found"
        if n >= 1:
            S, phi = _coordinates(c, np.array([t.grasp for t in ts]),
                                  [t.girdle_angle for t in ts])
            y = np.array([t.result.firm for t in ts], dtype=float)
            w = _fit_logistic(_features(S, phi), y)
            axes, sd = _principal(c.covariance)
            entry["success_model"] = {
                "kind": "logistic",
                "features": list(FEATURES) + (list(GIRDLE_FEATURES) if phi is not None else []),
                "weights": [float(x) for x in w],
                "mean": [float(x) for x in c.mean], "axes": axes.tolist(),
                "scales": [float(x) for x in sd], "ridge": RIDGE}
        out["clusters"][c.name] = entry
    return out


def firm_probability(entry: dict, grasp: ArrayLike, girdle_angle: float | None) -> float:
    """The probability that a grasp (7,) of a cluster holds firmly, from its experience
    ``entry``: the success model, else the rate's posterior mean ``(firm + 1) / (trials + 2)``.
    """
    sm = entry.get("success_model")
    if not sm:
        return (entry.get("firm", 0) + 1) / (entry.get("trials", 0) + 2)
    g = np.asarray(grasp, dtype=float)
    S = (g[:3] - np.asarray(sm["mean"])) @ np.asarray(sm["axes"]).T / np.asarray(sm["scales"])
    girdle = len(sm["weights"]) == len(FEATURES) + len(GIRDLE_FEATURES)
    phi = np.array([0.0 if girdle_angle is None else float(girdle_angle)]) if girdle else None
    f = _features(S[None], phi)[0]
    if len(f) != len(sm["weights"]):
        raise InputError("experience: a success model's weights do not match its features")
    z = float(np.dot(f, sm["weights"]))
    return 1 / (1 + math.exp(-max(-30.0, min(30.0, z))))


def _reason_key(r: TrialResult) -> str:
    """A short reason of a trial that is not firm (counted in ``experience``)."""
    if r.reason is None:
        return "moved in the hand"
    for key, short in (("in collision", "in collision at the grasp pose"),
                       ("edge", "contact on a pad's edge"),
                       ("closed on nothing", "a jaw closed on nothing"),
                       ("neither jaw", "closed on nothing"), ("fell", "dropped"),
                       ("lost jaw", "slipped out")):
        if key in r.reason:
            return short
    return r.reason[:40]


def _width_along_closing(model, c) -> float | None:
    """[m] the object's extent along a cluster's closing axis at its mean grasp, from the
    model's primitives (the part nearest the grasp point); None without geometry.
    """
    from graspplan.quaternion import to_matrix
    from graspplan.sim.objects import object_from_geometry

    geo = model.extra.get("geometry")
    if not geo:
        return None
    obj = object_from_geometry(geo)
    R = to_matrix(c.orientation.mode if c.orientation.type == "watson" else c.orientation.axes[0])
    y = R[:, 1]  # the closing axis in the object frame
    best, width = math.inf, None
    for p in obj.parts:
        d = float(np.linalg.norm(p.pose[:3] - c.mean))
        if d < best:
            best, width = d, _extent(p, y)
    return width


def _extent(p, y: NDArray) -> float:
    """[m] the extent of a primitive part along the unit direction ``y`` (3,)."""
    from graspplan.quaternion import to_matrix

    if p.kind == "mesh":
        proj = p.points() @ y
        return float(proj.max() - proj.min())
    R = to_matrix(p.pose[3:])
    yl = R.T @ y  # the direction in the part's frame
    if p.kind == "box":
        return float(2 * np.abs(yl) @ p.size)
    if p.kind == "sphere":
        return float(2 * p.size[0])
    r, hl = float(p.size[0]), float(p.size[1])  # cylinder: axis local z
    return 2 * (r * math.sqrt(max(0.0, 1 - yl[2] ** 2)) + hl * abs(yl[2]))


def executable_clusters(exp: dict, names: list[str]) -> list[str]:
    """The clusters of ``names`` that ``select`` offers by default: the *recommended* ones
    (executable, and firm at least :data:`MIN_FIRM` of the time is plausible), else the
    executable ones, else all.
    """
    cl = exp.get("clusters", {})
    rec = [n for n in names if cl.get(n, {}).get("recommended",
                                                  cl.get(n, {}).get("executable", True))]
    exe = [n for n in names if cl.get(n, {}).get("executable", True)]
    return rec or exe or list(names)


def rank_by_experience(candidates: list, exp: dict, log_density: NDArray
                       ) -> tuple[list, list[dict]]:
    """Candidates re-ranked by the probability of a firm hold times the density (``select``
    with an experienced model); returns them and, per candidate, ``{"p_firm", "density",
    "rank_score"}``.

    Parameters
    ----------
    candidates : list of graspplan.selector.Candidate
    exp : dict
        The model's ``experience`` section.
    log_density : ndarray of shape (n_candidates,)
        The menu's log-density of each candidate's object-frame pose.
    """
    cl = exp.get("clusters", {})
    rows = []
    for c, ld in zip(candidates, log_density):
        e = cl.get(c.cluster)
        p = 0.5 if e is None else firm_probability(e, c.object_frame_pose, c.girdle_angle)
        dens = float(np.exp(ld))
        rows.append((c, {"p_firm": p, "density": dens, "rank_score": p * dens}))
    order = sorted(range(len(rows)), key=lambda i: -rows[i][1]["rank_score"])
    return [rows[i][0] for i in order], [rows[i][1] for i in order]
