"""The robot's own trials of a model's clusters, and what it learns from them (``refine``).

:func:`run_cluster_trials` places the object at random on a table, asks the
:class:`~graspplan.selector.GraspSelector` for each cluster's feasible grasps there (reachable,
collision-free, as ``select`` returns them) and verifies a random choice of them in physics
(random, not the best-scored: the trials must cover the grasps ``select`` may return, the
tails of a cluster included, for the success model to learn where it holds).
:func:`experience` turns the trials into the model file's ``experience`` section
(docs/model-format.md): per cluster the trials, the hold and firm counts and rates with Wilson
95 % intervals, the reasons counted, whether a parallel jaw can execute the cluster (and why
not), whether it is *recommended* (executable, and a firm rate of :data:`MIN_FIRM` still
inside its interval: ``select`` offers only those unless asked), the success model
(:mod:`graspplan.sim.success`) and the log-density quantiles of the cluster's own samples that
``select``'s ranking uses (:mod:`graspplan.sim.ranking`).

**The stroke rule.** A cluster is executable when some trial got past the start (the grasp
pose is not in collision) **and** the object's width along its closing axis plus the
clearance the open pads need on both sides is below the stroke (the hand's open width)::

    width + 2 × stroke_clearance() < open width

The clearance per side (:func:`stroke_clearance`) is the depth of the pad's face in the hand
model (:data:`~graspplan.sim.hand.PAD_DEPTH`, 1.5 mm: the open pad's surface is known to that
depth) plus the depth a hand part may sink into the object before a trial calls the grasp pose
in collision (``Protocol.max_penetration``, 2 mm): an object that leaves less than that free
on either side is touched by an open pad as the hand arrives, and such a grasp closes on a
pad's edge or not at all. For the Panda (80 mm stroke) the rule admits objects up to 73 mm
across: the shipped cylinder (80 mm) and the spray bottle's body (90 mm) are "wider than the
stroke", whatever a few trials that touched a pad's edge did.
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from graspplan.sim.hand import PAD_DEPTH
from graspplan.sim.objects import ObjectBody
from graspplan.sim.protocol import Protocol, TrialResult
from graspplan.sim.ranking import executable_clusters, rank_by_experience
from graspplan.sim.success import RIDGE, firm_probability, pads_inside, success_model

__all__ = ["Trial", "table_placements", "run_cluster_trials", "experience", "wilson",
           "firm_probability", "rank_by_experience", "executable_clusters", "RIDGE",
           "MIN_FIRM", "TABLE_REGION", "SAMPLES_PER_TRIAL", "stroke_clearance", "closing_width",
           "chord"]

#: A cluster is *recommended* when the upper end of its firm rate's 95 % interval reaches this.
MIN_FIRM = 0.5
#: ``(xmin, xmax, ymin, ymax)`` [m]: where the object is placed, in front of the robot's base.
TABLE_REGION = (0.35, 0.6, -0.25, 0.25)
#: Samples the selector draws per trial wanted, at a placement (the trials are chosen among them).
SAMPLES_PER_TRIAL = 4


def stroke_clearance(protocol: Protocol | None = None) -> float:
    """[m] the clearance an open pad needs on each side of the object (the stroke rule):
    :data:`~graspplan.sim.hand.PAD_DEPTH` plus the protocol's ``max_penetration``.
    """
    P = Protocol() if protocol is None else protocol
    return PAD_DEPTH + P.max_penetration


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
    """Trials of each cluster at each placement: ``per_placement`` of the feasible grasps the
    selector finds among :data:`SAMPLES_PER_TRIAL` × ``per_placement`` samples (at least 16),
    chosen at random (all of them when fewer), verified. Returns the trials and, per cluster,
    the selector's rejections counted (why no grasp could be executed).
    """
    from graspplan.sim.verify import verify_grasps

    jobs: list[tuple[str, NDArray, float | None, int, NDArray]] = []
    rejected: dict[str, collections.Counter] = {c: collections.Counter() for c in clusters}
    for c in clusters:
        for k, pose in enumerate(placements):
            res = selector.select(pose, clusters=c, rng=rng, clearance=0,
                                  n_candidates=max(SAMPLES_PER_TRIAL * per_placement, 16))
            for why, n in res.rejected.get(c, {}).items():
                rejected[c][why] += n
            cands = res.candidates
            if len(cands) > per_placement:  # a random choice, in the selector's order
                pick = np.sort(rng.choice(len(cands), size=per_placement, replace=False))
                cands = [cands[i] for i in pick]
            for cand in cands:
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


def experience(model, trials: list[Trial], rejected: dict[str, collections.Counter], *,
               robot: str, hand_width: float, friction: float, seed: int,
               com=None, clearance: float | None = None, pad_half=None, menu=None,
               rng: np.random.Generator | None = None) -> dict:
    """The ``experience`` section of ``model`` from ``trials`` (see the module docstring).

    Parameters
    ----------
    model : graspplan.model.AffordanceModel
    trials : list of Trial
    rejected : dict
        Per cluster, the selector's rejections counted.
    robot : str
        The robot's name.
    hand_width : float
        [m] the hand's open width (the stroke).
    friction : float
        The trials' friction.
    seed : int
        The trials' seed (recorded).
    com : array_like of shape (3,), optional
        The object's centre of mass [m] (the success model's lever; the geometry's
        uniform-density centre by default).
    clearance : float, optional
        [m] the stroke rule's clearance per side (:func:`stroke_clearance` by default).
    pad_half : array_like of shape (2,), optional
        [m] a pad's half sizes (grasp x, z): the width is the widest under the pad
        (:func:`closing_width`; along the grasp's closing line only without).
    menu : graspplan.menu.GraspMenu, optional
        The model's menu: with ``rng``, each cluster's log-density quantiles
        (:func:`graspplan.sim.ranking.density_quantiles`; none without).
    rng : numpy.random.Generator, optional
        Draws the clusters' reference samples.

    Returns
    -------
    dict
    """
    from graspplan.sim.ranking import density_quantiles

    c_side = stroke_clearance() if clearance is None else float(clearance)
    if com is None:
        com = _default_com(model)
    out: dict = {"robot": robot, "friction": friction, "seed": seed, "target": "firm",
                 "stroke_mm": round(1000 * hand_width, 2),
                 "stroke_clearance_mm": round(1000 * c_side, 2), "clusters": {}}
    for c in model.clusters:
        ts = [t for t in trials if t.cluster == c.name]
        n = len(ts)
        holds = sum(t.result.holds for t in ts)
        firm = sum(t.result.firm for t in ts)
        reasons = collections.Counter(_reason_key(t.result) for t in ts if not t.result.firm)
        started = any(t.result.lost_phase != "start" for t in ts)
        width = closing_width(model, c, [t.grasp for t in ts], pad_half)
        fits = width is None or width + 2 * c_side < hand_width
        executable = bool(started and fits)
        entry: dict = {"trials": n, "holds": holds, "firm": firm,
                       "hold_rate": holds / n if n else 0.0, "hold_ci": list(wilson(holds, n)),
                       "firm_rate": firm / n if n else 0.0, "firm_ci": list(wilson(firm, n)),
                       "reasons": dict(sorted(reasons.items())), "executable": executable,
                       "reason": None,
                       "width_mm": None if width is None else round(1000 * width, 1)}
        # recommended: executable, and a firm hold at least MIN_FIRM of the time is still
        # plausible (the Wilson interval's upper end); select skips the others unless asked
        entry["recommended"] = bool(executable and wilson(firm, n)[1] >= MIN_FIRM)
        if not fits:
            assert width is not None
            entry["reason"] = (f"wider than the stroke ({1000 * (width + 2 * c_side):.0f} mm "
                               f"> {1000 * hand_width:.0f} mm: {1000 * width:.0f} mm across "
                               f"and {1000 * c_side:.1f} mm clearance each side)")
        elif not executable:
            if n:
                entry["reason"] = _reason_key(ts[0].result)
            elif rejected.get(c.name):
                entry["reason"] = "not reachable: " + rejected[c.name].most_common(1)[0][0]
            else:
                entry["reason"] = "no feasible grasp was found"
        if n >= 1:
            entry["success_model"] = success_model(
                c.mean, c.covariance, c.orientation.type == "girdle", com,
                np.array([t.grasp for t in ts]), [t.girdle_angle for t in ts],
                np.array([t.result.firm for t in ts], dtype=float),
                pads=[pads_inside(t.result) for t in ts], orientation=c.orientation.axes)
        if menu is not None and rng is not None:
            entry["log_density_quantiles"] = density_quantiles(menu, c.name, rng)
        out["clusters"][c.name] = entry
    return out


def _default_com(model) -> NDArray:
    """The uniform-density centre of mass (3,) of the model's geometry (the origin without)."""
    from graspplan.sim.objects import object_from_geometry

    geo = model.extra.get("geometry")
    if not geo:
        return np.zeros(3)
    return np.asarray(object_from_geometry(geo).com, dtype=float)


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


def closing_width(model, c, grasps=(), pad_half=None) -> float | None:
    """[m] the object's width along a cluster's closing axis, from the model's primitives.

    At each grasp, the object's extent along lines along its closing axis (grasp +y): from
    the first to the last point of a line inside any part (:func:`chord`), the largest over the
    line through the grasp point and, with ``pad_half`` (2,) [m] (a pad's half sizes in grasp
    x and z), the lines through the pad rectangle's corners and edge midpoints (what the open
    pads must clear); else (the lines miss the object) the extent of the part nearest the grasp
    point along that axis. The median over ``grasps`` (object frame, (n, 7)), or at the
    cluster's mean position and modal orientation (a girdle's first axis) without grasps.
    None without geometry.
    """
    from graspplan.quaternion import to_matrix
    from graspplan.sim.objects import object_from_geometry

    geo = model.extra.get("geometry")
    if not geo:
        return None
    obj = object_from_geometry(geo)
    g = np.asarray(grasps, dtype=float).reshape(-1, 7)
    if len(g) == 0:
        q = c.orientation.mode if c.orientation.type == "watson" else c.orientation.axes[0]
        g = np.concatenate([np.asarray(c.mean, dtype=float), np.asarray(q, dtype=float)])[None]
    hx, hz = (0.0, 0.0) if pad_half is None else (float(pad_half[0]), float(pad_half[1]))
    offsets = [(a * hx, b * hz) for a in (-1, 0, 1) for b in (-1, 0, 1)]
    widths = []
    for x in g:
        R = to_matrix(x[3:])
        y = R[:, 1]  # the closing axis in the object frame
        ws = [chord(obj.parts, x[:3] + a * R[:, 0] + b * R[:, 2], y) for a, b in offsets]
        w = max((v for v in ws if v is not None), default=None)
        if w is None:
            part = min(obj.parts, key=lambda p: float(np.linalg.norm(p.pose[:3] - x[:3])))
            w = _extent(part, y)
        widths.append(w)
    return float(np.median(widths))


def chord(parts, point: NDArray, y: NDArray, reach: float = 0.15,
          step: float = 2.5e-4) -> float | None:
    """[m] the extent along the line ``point + t y`` (``point`` (3,), ``y`` unit (3,)) of the
    points inside the primitive ``parts`` (box, cylinder, sphere; ``|t| <= reach``, every
    ``step``), None when the line misses them all (a mesh part never counts).
    """
    from graspplan.quaternion import to_matrix

    t = np.arange(-reach, reach + step / 2, step)
    pts = np.asarray(point, dtype=float)[None, :] + t[:, None] * np.asarray(y, float)[None, :]
    inside = np.zeros(len(t), dtype=bool)
    for p in parts:
        loc = (pts - p.pose[:3]) @ to_matrix(p.pose[3:])  # (k, 3) in the part's frame
        if p.kind == "box":
            inside |= np.all(np.abs(loc) <= p.size, axis=1)
        elif p.kind == "sphere":
            inside |= np.linalg.norm(loc, axis=1) <= p.size[0]
        elif p.kind == "cylinder":
            inside |= (np.hypot(loc[:, 0], loc[:, 1]) <= p.size[0]) & (
                np.abs(loc[:, 2]) <= p.size[1])
    if not inside.any():
        return None
    k = np.flatnonzero(inside)
    return float(t[k[-1]] - t[k[0]] + step)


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
