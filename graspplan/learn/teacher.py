"""A synthetic teacher: haptic exploration of the seed's four objects, as raw sensor streams.

The seed's glove data is not public. This module simulates its protocol (seed §3.1): a teacher
explores an object for about five minutes while two 6-DoF trackers — one on the back of the
hand, one on the object — report their world poses at 15 Hz. The teacher *dwells* in each of
the object's grasps several times (a few to ~20 s per visit, every grasp getting a similar share
of the time), moves the hand around while dwelling (sliding along a handle, rolling about a
symmetry axis, small re-adjustments), and lifts the hand off and re-approaches between grasps
(those transition frames are a few percent of the stream and carry an empty label). The object
is itself carried and turned in the world during the trial, so only the relative pose
``T_wo⁻¹ T_ws T_sg`` (:mod:`graspplan.learn.streams`) is a grasp.

Every object has a registry entry (:data:`OBJECTS`) with

- its *reference grasps* (:class:`ReferenceGrasp`): name, orientation type, the grasp frame
  (DESIGN.md: origin between the fingertips, +z approach palm → object, +y thumb → index
  finger) and how the hand varies in it; :func:`reference_model` turns them into the
  "ground-truth" clusters that :mod:`graspplan.learn.evaluation` scores learned models against;
- a simple geometry (boxes, cylinders, spheres in the object frame) for viewing, in the format
  of ``models/README.md``.

A girdle grasp's grasp point lies on the object's symmetry axis (the hand wraps around the
handle, the cap, the barrel) and the hand turns freely about that axis; a Watson grasp fixes
all six degrees of freedom up to the hand's placement scatter.

Noise model (per frame, per sensor): 1.5 mm position and 0.8° orientation, white. Hand
placement (per grasp): a per-visit offset plus a slow drift, 5–8 mm and 3–5° in total.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from graspplan import __version__
from graspplan import quaternion as quat
from graspplan.errors import InputError
from graspplan.learn.streams import (
    DEFAULT_MAX_SPEED,
    DEFAULT_WRIST_TO_GRASP,
    RawStream,
    convert_stream,
)
from graspplan.model import AffordanceModel, ClusterSpec, OrientationSpec

__all__ = [
    "ReferenceGrasp",
    "TeacherObject",
    "OBJECTS",
    "get_object",
    "reference_model",
    "simulate_stream",
    "simulate",
    "grasp_orientation",
    "SENSOR_NOISE",
]

#: Per-frame white noise of each tracker: position std [m], orientation std [rad].
SENSOR_NOISE = (0.0015, math.radians(0.8))


def grasp_orientation(approach, closing) -> NDArray:
    """The grasp frame's quaternion (wxyz) from its axes in the object frame.

    Parameters
    ----------
    approach : array_like of shape (3,)
        The grasp frame's +z (palm → object).
    closing : array_like of shape (3,)
        Its +y (thumb → index finger); made orthogonal to ``approach``.

    Returns
    -------
    ndarray of shape (4,)
    """
    z = np.asarray(approach, float)
    z = z / np.linalg.norm(z)
    y = np.asarray(closing, float)
    y = y - (y @ z) * z
    y = y / np.linalg.norm(y)
    x = np.cross(y, z)
    return quat.from_matrix(np.column_stack([x, y, z]))


@dataclass(frozen=True)
class ReferenceGrasp:
    """One grasp of an object, as the teacher performs it.

    The hand's pose in the object frame while dwelling in the grasp is

    ``position = center + s · slide_axis + δp``,
    ``orientation = R(free_axis, φ) ⊗ base ⊗ exp(δr)`` (girdle) or ``base ⊗ exp(δr)`` (Watson)

    with the slide ``s ∈ [−slide, slide]`` [m], the free angle φ in ``arc`` [rad] (girdle
    only; the grasp point lies on the free axis), the placement offset δp (isotropic,
    ``spread`` [m] std) and the hand-frame tilt δr (``tilt`` [rad] std per axis).
    """

    name: str
    type: str  #: "watson" or "girdle"
    center: tuple  #: (3,) [m] object frame
    base: tuple  #: (4,) wxyz: the grasp frame at s = 0, φ = 0
    free_axis: tuple = (0.0, 0.0, 1.0)  #: (3,) object frame (girdle)
    arc: tuple = (-math.pi, math.pi)  #: range of φ [rad] (girdle)
    slide_axis: tuple = (1.0, 0.0, 0.0)  #: (3,) object frame
    slide: float = 0.0  #: half-length of the slide [m]
    spread: float = 0.006  #: placement std [m]
    tilt: float = math.radians(4.0)  #: placement std per axis [rad]
    description: str = ""

    def __post_init__(self):
        if self.type not in ("watson", "girdle"):
            raise InputError(f"grasp {self.name}: type {self.type!r}; choose watson or girdle")

    @property
    def full_circle(self) -> bool:
        return self.arc[1] - self.arc[0] >= 2 * math.pi - 1e-9

    def axes(self) -> NDArray:
        """The orientation density's axes: (1, 4) Watson mode or (2, 4) girdle axes.

        The girdle's great circle ``cos θ u₁ + sin θ u₂`` with ``u₁ = base`` and
        ``u₂ = (0, a) ⊗ base`` is ``R(a, 2θ) ⊗ base``: every turn about the free axis a.
        """
        b = np.asarray(self.base, float)
        if self.type == "watson":
            return b[None]
        a = np.asarray(self.free_axis, float)
        a = a / np.linalg.norm(a)
        return np.vstack([b, quat.multiply(np.concatenate([[0.0], a]), b)])

    def covariance(self) -> NDArray:
        """Position covariance of the grasp region [m²], shape (3, 3).

        Placement scatter and tracker noise (isotropic) plus the uniform slide (variance
        slide²/3 along ``slide_axis``).
        """
        d = np.asarray(self.slide_axis, float)
        d = d / np.linalg.norm(d)
        noise = 2.0 * SENSOR_NOISE[0] ** 2 + (0.1 * SENSOR_NOISE[1]) ** 2
        return (self.spread ** 2 + noise) * np.eye(3) + (self.slide ** 2 / 3.0) * np.outer(d, d)

    def concentration(self) -> float:
        """Nominal concentration from the tilt and the tracker noise, k ≈ 2/σ²."""
        s2 = self.tilt ** 2 + 2.0 * SENSOR_NOISE[1] ** 2
        return float(2.0 / s2)


@dataclass(frozen=True)
class TeacherObject:
    """An object of the synthetic teacher: its grasps and geometry."""

    name: str
    grasps: tuple[ReferenceGrasp, ...]
    geometry: tuple[dict, ...]
    description: str = ""
    visits: tuple[int, int] = (2, 4)  #: visits per grasp, inclusive range
    extras: dict = field(default_factory=dict)

    @property
    def names(self) -> list[str]:
        return [g.name for g in self.grasps]

    def grasp(self, name: str) -> ReferenceGrasp:
        for g in self.grasps:
            if g.name == name:
                return g
        raise InputError(f"{self.name}: no grasp {name!r}; grasps: {', '.join(self.names)}")


# --------------------------------------------------------------------------- the objects

_X, _Y, _Z = np.eye(3)
_ROT_Y90 = tuple(float(v) for v in quat.from_axis_angle(_Y, math.pi / 2))  # local z → +x
_ID = (1.0, 0.0, 0.0, 0.0)


def _q(approach, closing) -> tuple:
    return tuple(float(v) for v in grasp_orientation(approach, closing))


def _pose(xyz, q=_ID) -> list:
    return [float(v) for v in xyz] + [float(v) for v in q]


def _cylinder() -> TeacherObject:
    r, h = 0.04, 0.20
    g = (
        ReferenceGrasp("cap-top", "girdle", (0, 0, 0.09), _q(-_Z, _X), free_axis=(0, 0, 1),
                       description="hand over the top cap, fingers around its rim; any turn "
                                   "about the axis"),
        ReferenceGrasp("cap-bottom", "girdle", (0, 0, -0.09), _q(_Z, _X), free_axis=(0, 0, 1),
                       description="hand under the bottom cap; any turn about the axis"),
        ReferenceGrasp("overhand", "girdle", (0, 0, 0), _q(-_X, _Y), free_axis=(0, 0, 1),
                       slide_axis=(0, 0, 1), slide=0.05,
                       description="wrapped around the side, the hand's +x up the axis; slides "
                                   "along and rolls about the axis"),
        ReferenceGrasp("underhand", "girdle", (0, 0, 0), _q(-_X, -_Y), free_axis=(0, 0, 1),
                       slide_axis=(0, 0, 1), slide=0.05,
                       description="wrapped around the side, the hand's +x down the axis"),
    )
    geo = ({"shape": "cylinder", "radius": r, "length": h, "pose": _pose((0, 0, 0)),
            "color": "#4f81bd"},)
    return TeacherObject("cylinder", g, geo, "a 20 cm × Ø8 cm cylinder, axis along z")


def _spray_bottle() -> TeacherObject:
    def side(sign):
        return _q(-sign * _Y, -sign * _X)

    g = (
        ReferenceGrasp("trigger", "watson", (0.0, 0, 0.20), _q(_X, -_Y), spread=0.005,
                       description="pistol grip around the neck, index finger on the trigger"),
        ReferenceGrasp("side-a", "watson", (0, 0, 0.09), side(+1), spread=0.008,
                       description="wrapped around the body from the +y side"),
        ReferenceGrasp("side-b", "watson", (0, 0, 0.09), side(-1), spread=0.008,
                       description="side-a turned 180° about the bottle's axis"),
        ReferenceGrasp("top-a", "watson", (0.015, 0, 0.24), _q(-_Z, _Y), spread=0.005,
                       description="fingertips around the head from above"),
        ReferenceGrasp("top-b", "watson", (0.015, 0, 0.24), _q(-_Z, -_Y), spread=0.005,
                       description="top-a turned 180° about the bottle's axis"),
        ReferenceGrasp("bottom-a", "watson", (0, 0, 0.01), _q(_Z, _Y), spread=0.006,
                       description="hand under the base, fingers up its sides"),
        ReferenceGrasp("bottom-b", "watson", (0, 0, 0.01), _q(_Z, -_Y), spread=0.006,
                       description="bottom-a turned 180° about the bottle's axis"),
    )
    geo = (
        {"shape": "cylinder", "radius": 0.045, "length": 0.18, "pose": _pose((0, 0, 0.09)),
         "color": "#9bbb59"},
        {"shape": "cylinder", "radius": 0.016, "length": 0.035, "pose": _pose((0, 0, 0.1975)),
         "color": "#eeeeee"},
        {"shape": "box", "size": [0.09, 0.04, 0.05], "pose": _pose((0.015, 0, 0.24)),
         "color": "#eeeeee"},
        {"shape": "box", "size": [0.012, 0.02, 0.04], "pose": _pose((0.045, 0, 0.195)),
         "color": "#c0504d"},
    )
    return TeacherObject("spray_bottle", g, geo,
                         "a spray bottle 27 cm tall, axis along z, nozzle toward +x")


def _hammer() -> TeacherObject:
    g = (
        ReferenceGrasp("handle", "girdle", (-0.07, 0, 0), _ID, free_axis=(1, 0, 0),
                       slide_axis=(1, 0, 0), slide=0.05,
                       description="wrapped around the handle (the hand's +x toward the "
                                   "head); slides along and rolls about the handle"),
        ReferenceGrasp("head-a", "watson", (0.14, 0, 0), _q(-_Z, _X), spread=0.005,
                       description="fingers around the head from the +z side"),
        ReferenceGrasp("head-b", "watson", (0.14, 0, 0), _q(_Z, _X), spread=0.005,
                       description="head-a turned 180° about the handle"),
    )
    geo = (
        {"shape": "cylinder", "radius": 0.015, "length": 0.285,
         "pose": _pose((-0.0175, 0, 0), _ROT_Y90), "color": "#8b5a2b"},
        {"shape": "box", "size": [0.03, 0.11, 0.03], "pose": _pose((0.14, 0, 0)),
         "color": "#7f7f7f"},
    )
    return TeacherObject("hammer", g, geo,
                         "a hammer 31 cm long: handle along x, head along y at x = 0.14 m")


def _heat_gun() -> TeacherObject:
    g = (
        ReferenceGrasp("handle", "watson", (-0.03, 0, -0.08), _q(_X, -_Y), spread=0.006,
                       description="pistol grip, palm behind the handle, the hand's +x up "
                                   "toward the trigger and body"),
        ReferenceGrasp("nozzle", "girdle", (0.125, 0, 0), _q(-_Z, -_Y), free_axis=(1, 0, 0),
                       slide_axis=(1, 0, 0), slide=0.025,
                       description="wrapped around the nozzle barrel; any roll about it"),
        ReferenceGrasp("top", "girdle", (-0.02, 0, 0), _q(-_Z, -_Y), free_axis=(1, 0, 0),
                       arc=(-math.radians(120), math.radians(120)), slide_axis=(1, 0, 0),
                       slide=0.03,
                       description="wrapped over the body from above; rolls about the body's "
                                   "axis as far as the handle allows (±120°)"),
    )
    geo = (
        {"shape": "cylinder", "radius": 0.035, "length": 0.18,
         "pose": _pose((-0.01, 0, 0), _ROT_Y90), "color": "#c0504d"},
        {"shape": "cylinder", "radius": 0.018, "length": 0.09,
         "pose": _pose((0.125, 0, 0), _ROT_Y90), "color": "#404040"},
        {"shape": "box", "size": [0.035, 0.03, 0.11], "pose": _pose((-0.03, 0, -0.09)),
         "color": "#404040"},
        {"shape": "box", "size": [0.01, 0.015, 0.02], "pose": _pose((0.0, 0, -0.045)),
         "color": "#f0a000"},
    )
    return TeacherObject("heat_gun", g, geo,
                         "a heat gun: barrel along x (nozzle at +x), handle down (−z)")


#: The seed's four objects, by name (sorted).
OBJECTS: dict[str, TeacherObject] = {o.name: o for o in sorted(
    (_cylinder(), _hammer(), _heat_gun(), _spray_bottle()), key=lambda o: o.name)}


def get_object(name: str) -> TeacherObject:
    """The registry entry ``name``; the error lists the available objects."""
    try:
        return OBJECTS[name]
    except KeyError:
        raise InputError(f"unknown object {name!r}; available: {', '.join(OBJECTS)}") from None


def reference_model(obj: TeacherObject | str):
    """The object's reference clusters as an :class:`~graspplan.model.AffordanceModel`.

    Weights are equal; each cluster carries its grasp's description. The geometry is the extra
    top-level key ``"geometry"``.
    """
    obj = get_object(obj) if isinstance(obj, str) else obj
    m = len(obj.grasps)
    clusters = tuple(
        ClusterSpec(g.name, 1.0 / m, np.asarray(g.center, float), g.covariance(),
                    OrientationSpec(g.type, quat.canonical(g.axes()), g.concentration()),
                    {"description": g.description})
        for g in obj.grasps)
    return AffordanceModel(obj.name, clusters, selection={"max_clusters": m, "restarts": 0,
                                                    "weight_ratio": None,
                                                    "criterion": "reference", "seed": None},
                           provenance={"teacher": "graspplan.learn.teacher",
                                       "graspplan": __version__},
                           extra={"geometry": [dict(p) for p in obj.geometry]})


# --------------------------------------------------------------------------- the simulator


def _ease(s):
    return 0.5 - 0.5 * np.cos(np.pi * np.clip(s, 0.0, 1.0))


def _knot_times(t0: float, t1: float, rng, lo=0.8, hi=2.2) -> NDArray:
    ts = [t0]
    while ts[-1] + hi < t1:
        ts.append(ts[-1] + rng.uniform(lo, hi))
    ts.append(t1)
    return np.array(ts)


def _interp(t, knots, values):
    """Eased (cosine) interpolation of ``values`` (k, d) at knots (k,) to times t (n,)."""
    i = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, len(knots) - 2)
    s = _ease((t - knots[i]) / (knots[i + 1] - knots[i]))[:, None]
    return values[i] * (1 - s) + values[i + 1] * s


def _slerp_path(t, knots, quats):
    i = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, len(knots) - 2)
    s = _ease((t - knots[i]) / (knots[i + 1] - knots[i]))
    return quat.slerp(quats[i], quats[i + 1], s)


def _exp(rotvec) -> NDArray:
    """Quaternions of rotation vectors (n, 3) [rad]."""
    rotvec = np.asarray(rotvec, float)
    ang = np.linalg.norm(rotvec, axis=-1)
    axis = np.where(ang[..., None] > 1e-12, rotvec / np.maximum(ang, 1e-12)[..., None],
                    np.array([1.0, 0.0, 0.0]))
    return quat.from_axis_angle(axis, ang)


def _dwell(g: ReferenceGrasp, t: NDArray, rng) -> NDArray:
    """Object-frame hand poses (n, 7) while dwelling in grasp g at times t (one visit)."""
    knots = _knot_times(t[0], t[-1] + 1e-6, rng)
    k = len(knots)
    # placement: a per-visit offset plus a slow drift (total std ≈ spread, tilt)
    off_p = rng.normal(0, 0.6 * g.spread, 3) + rng.normal(0, 0.8 * g.spread, (k, 3))
    off_r = rng.normal(0, 0.6 * g.tilt, 3) + rng.normal(0, 0.8 * g.tilt, (k, 3))
    d = np.asarray(g.slide_axis, float)
    d = d / np.linalg.norm(d)
    s = rng.uniform(-g.slide, g.slide, k) if g.slide > 0 else np.zeros(k)
    pos = (np.asarray(g.center, float) + _interp(t, knots, s[:, None]) * d
           + _interp(t, knots, off_p))
    q = quat.multiply(np.asarray(g.base, float), _exp(_interp(t, knots, off_r)))
    if g.type == "girdle":
        if g.full_circle:
            phi = rng.uniform(-np.pi, np.pi) + np.cumsum(rng.uniform(-2.5, 2.5, k))
        else:
            phi = rng.uniform(g.arc[0], g.arc[1], k)
        a = np.asarray(g.free_axis, float)
        a = a / np.linalg.norm(a)
        turn = quat.from_axis_angle(np.broadcast_to(a, (len(t), 3)),
                                    _interp(t, knots, phi[:, None])[:, 0])
        q = quat.multiply(turn, q)
    return np.hstack([pos, q])


def _transition(pa: NDArray, pb: NDArray, t: NDArray, t0: float, t1: float) -> NDArray:
    """Hand poses (n, 7) lifting off pose pa, and approaching pose pb, object frame."""
    s = (t - t0) / (t1 - t0)
    e = _ease(s)[:, None]
    za = quat.rotate(pa[3:], _Z)
    zb = quat.rotate(pb[3:], _Z)
    retreat = -(za * (1 - e) + zb * e) * 0.10 * np.sin(np.pi * s)[:, None]
    pos = pa[:3] * (1 - e) + pb[:3] * e + retreat
    q = quat.slerp(np.broadcast_to(pa[3:], (len(t), 4)), np.broadcast_to(pb[3:], (len(t), 4)),
                   e[:, 0])
    return np.hstack([pos, q])


def _schedule(obj: TeacherObject, duration: float, rng):
    """Visits (grasp index, dwell [s]) in order and the transition durations [s]."""
    n = len(obj.grasps)
    visits = rng.integers(obj.visits[0], obj.visits[1] + 1, n)
    order = np.repeat(np.arange(n), visits)
    for _ in range(100):  # shuffle until no grasp follows itself
        order = rng.permutation(order)
        if np.all(order[1:] != order[:-1]):
            break
    trans = rng.uniform(0.6, 1.4, len(order) - 1)
    share = rng.uniform(0.8, 1.2, n)
    share = share / share.sum() * (duration - trans.sum())
    dwell = np.empty(len(order))
    for gi in range(n):
        sel = np.flatnonzero(order == gi)
        dwell[sel] = share[gi] * rng.dirichlet(np.full(len(sel), 4.0))
    return order, dwell, trans


def _object_motion(t: NDArray, rng) -> NDArray:
    """World poses (n, 7) of the object: carried around a 0.6 m box and turned freely."""
    knots = _knot_times(t[0], t[-1] + 1e-6, rng, 2.5, 6.0)
    k = len(knots)
    pos = rng.uniform([0.2, -0.3, 0.7], [0.8, 0.3, 1.3], (k, 3))
    qs = [quat.random_uniform(rng)]
    for _ in range(k - 1):
        step = _exp(rng.normal(0, 0.6, 3))  # ~60° turns between knots
        qs.append(quat.multiply(step, qs[-1]))
    return np.hstack([_interp(t, knots, pos), _slerp_path(t, knots, np.array(qs))])


def _noisy(poses: NDArray, rng) -> NDArray:
    sp, sr = SENSOR_NOISE
    n = len(poses)
    out = poses.copy()
    out[:, :3] += rng.normal(0, sp, (n, 3))
    out[:, 3:] = quat.canonical(quat.multiply(poses[:, 3:], _exp(rng.normal(0, sr, (n, 3)))))
    return out


def simulate_stream(obj: TeacherObject | str, *, seed: int = 0, duration: float = 300.0,
                    rate: float = 15.0, wrist_to_grasp=DEFAULT_WRIST_TO_GRASP,
                    rng: np.random.Generator | None = None) -> RawStream:
    """A simulated haptic exploration of ``obj``: the raw world streams of both trackers.

    Parameters
    ----------
    obj : TeacherObject or str
    seed : int
        Seeds everything (with the object's name), unless ``rng`` is given.
    duration : float
        Length of the trial [s] (the seed's was about five minutes).
    rate : float
        Tracker rate [Hz].
    wrist_to_grasp : array_like of shape (7,)
        The wrist-sensor → grasp-frame transform the "glove" has.
    rng : numpy.random.Generator, optional

    Returns
    -------
    RawStream
        ``label`` holds the grasp the teacher was in, '' during transitions.
    """
    obj = get_object(obj) if isinstance(obj, str) else obj
    if not duration > 0 or not rate > 0:
        raise InputError(f"duration and rate must be > 0, got {duration}, {rate}")
    if rng is None:
        rng = np.random.default_rng(np.random.SeedSequence(
            seed, spawn_key=(zlib.crc32(obj.name.encode()),)))
    n = int(round(duration * rate))
    t = np.arange(n) / rate
    order, dwell, trans = _schedule(obj, duration, rng)
    poses = np.empty((n, 7))
    label = np.empty(n, dtype=object)
    bounds = [0.0]
    for i in range(len(order)):
        bounds.append(bounds[-1] + dwell[i])
        if i < len(trans):
            bounds.append(bounds[-1] + trans[i])
    bounds[-1] = t[-1] + 1.0 / rate
    edges = np.searchsorted(t, bounds)
    last = None
    for i, gi in enumerate(order):
        a, b = edges[2 * i], edges[2 * i + 1]
        if b > a:
            g = obj.grasps[gi]
            poses[a:b] = _dwell(g, t[a:b], rng)
            label[a:b] = g.name
        if last is not None:  # the transition before this visit
            ta, tb = edges[2 * i - 1], a
            if tb > ta:
                nxt = poses[a] if b > a else last
                poses[ta:tb] = _transition(last, nxt, t[ta:tb], bounds[2 * i - 1], bounds[2 * i])
                label[ta:tb] = ""
        if b > a:
            last = poses[b - 1].copy()
    poses[:, 3:] = quat.normalize(poses[:, 3:])
    t_wo = _object_motion(t, rng)
    t_wg = quat.compose_poses(t_wo, poses)
    t_ws = quat.compose_poses(t_wg, quat.invert_pose(np.asarray(wrist_to_grasp, float)))
    return RawStream(t, _noisy(t_ws, rng), _noisy(t_wo, rng), label,
                     source=f"<teacher {obj.name} seed={seed}>")


def simulate(obj: TeacherObject | str, *, seed: int = 0, n_samples: int | None = 1500,
             max_speed: float | None = DEFAULT_MAX_SPEED, **kwargs):
    """Object-frame demonstrations of ``obj``: :func:`simulate_stream` then
    :func:`~graspplan.learn.streams.convert_stream` (dwell filter, subsampling, split).

    Parameters
    ----------
    obj : TeacherObject or str
    seed : int
        Seeds the teacher, the subsampling and the split.
    n_samples : int or None
        Frames kept (None: every dwell frame).
    max_speed : float or None
        Dwell filter [m/s]; None keeps transitions.
    **kwargs
        Passed to :func:`simulate_stream` (duration, rate, wrist_to_grasp).

    Returns
    -------
    graspplan.learn.demos.Demonstrations
        With ``split`` and ``label`` columns.
    """
    from graspplan.learn.demos import Demonstrations
    from graspplan.learn.streams import format_raw_stream, parse_raw_stream

    stream = simulate_stream(obj, seed=seed, **kwargs)
    # through the CSV text, so that this equals ``simulate --raw`` followed by ``convert``
    stream = parse_raw_stream(format_raw_stream(stream), source=stream.source)
    poses, split, label = convert_stream(
        stream, wrist_to_grasp=kwargs.get("wrist_to_grasp", DEFAULT_WRIST_TO_GRASP),
        n_samples=n_samples, seed=seed, max_speed=max_speed)
    return Demonstrations(poses, split, label, source=stream.source)
