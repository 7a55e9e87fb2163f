"""A synthetic teacher: haptic exploration of the seed's four objects, as raw sensor streams.

The seed's glove data is not public. This module simulates its protocol (seed §3.1): a teacher
explores an object for about five minutes while two 6-DoF trackers — one on the back of the
hand, one on the object — report their world poses at 15 Hz. The teacher *dwells* in each of
the object's grasps several times (a few to ~20 s per visit, every grasp getting a similar share
of the time), moves the hand around while dwelling (sliding along a handle, rolling about a
symmetry axis, small re-adjustments), and lifts the hand off and re-approaches between grasps
(those transition frames are a few percent of the stream and carry an empty label). The object
is itself carried and turned in the world during the trial, so only the relative pose
``T_wo⁻¹ T_ws T_sg`` (:mod:`graspplan.learn.streams`) is a grasp. The objects and their
reference grasps are in :mod:`graspplan.synthetic.objects`.

Noise model (per frame, per sensor): 1.5 mm position and 0.8° orientation, white. Hand
placement (per grasp): a per-visit offset plus a slow drift, 5–8 mm and 3–5° in total.
"""

from __future__ import annotations

import zlib

import numpy as np
from numpy.typing import NDArray

from graspplan import quaternion as quat
from graspplan.errors import InputError
from graspplan.learn.streams import (
    DEFAULT_MAX_SPEED,
    DEFAULT_WRIST_TO_GRASP,
    RawStream,
    convert_stream,
)
from graspplan.synthetic.objects import SENSOR_NOISE, ReferenceGrasp, TeacherObject, get_object

__all__ = ["simulate_stream", "simulate", "SENSOR_NOISE"]

_Z = np.array([0.0, 0.0, 1.0])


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
    """Object-frame demonstrations of ``obj``: a simulated stream, converted.

    :func:`simulate_stream`, then :func:`~graspplan.learn.streams.convert_stream` (dwell filter,
    subsampling, split).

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
