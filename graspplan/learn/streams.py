r"""Raw demonstration streams (seed §3.1): world poses of a wrist and an object sensor → grasps.

During a demonstration two 6-DoF trackers report their poses in the world frame at ~15 Hz:
one on the back of the teacher's hand (the *wrist* sensor) and one on the object. A grasp pose
in the object frame is

.. math::

    T_{og}(t) = T_{wo}(t)^{-1} \, T_{ws}(t) \, T_{sg}

with ``T_sg`` the fixed transform from the wrist sensor to the grasp frame (docs/model-format.md:
origin between the fingertips of thumb and index finger, +z the approach direction, +y
thumb → index).

Raw CSV format (header required, one row per frame, SI units, wxyz quaternions)::

    t,wrist_x,wrist_y,wrist_z,wrist_qw,wrist_qx,wrist_qy,wrist_qz,
      object_x,object_y,object_z,object_qw,object_qx,object_qy,object_qz[,label]

``t`` is the time stamp [s] (strictly increasing); ``label`` (optional) names the reference
grasp the teacher was in (empty while moving between grasps). The stream is then subsampled
(the seed kept 1500 of its ~4500 frames) and split 1000/250/250.

Dwell filter (not in the seed): before subsampling, frames where the grasp point moves faster
than ``max_speed`` (default 0.08 m/s) relative to the object are dropped. The hand is still
relative to the object while it holds it (sliding along a handle or rolling about an axis moves
the grasp point slowly), and fast while it lifts off and re-approaches between grasps; those
transition frames would otherwise have to be absorbed by the grasp clusters, because the
weight-ratio filter of model selection forbids a small "background" cluster. The speed is a
centred difference over ±2 frames (±0.13 s at 15 Hz), which averages out tracker noise.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspplan import quaternion as quat
from graspplan._io import atomic_write_text, read_input_text
from graspplan.errors import DemonstrationError, InputError
from graspplan.learn.demos import (
    MAX_CSV_BYTES,
    MAX_POSITION,
    SEED_SPLIT,
    SPLITS,
    check_positions,
    csv_rows,
    csv_table,
    parse_number_cells,
)

__all__ = [
    "RAW_COLUMNS",
    "DEFAULT_WRIST_TO_GRASP",
    "RawStream",
    "read_raw_stream",
    "parse_raw_stream",
    "format_raw_stream",
    "write_raw_stream",
    "stream_to_object_frame",
    "subsample_indices",
    "grasp_speed",
    "dwell_mask",
    "DEFAULT_MAX_SPEED",
    "split_labels",
    "convert_stream",
]

_WRIST = ("wrist_x", "wrist_y", "wrist_z", "wrist_qw", "wrist_qx", "wrist_qy", "wrist_qz")
_OBJECT = ("object_x", "object_y", "object_z", "object_qw", "object_qx", "object_qy",
           "object_qz")
#: Required columns of a raw stream, in order.
RAW_COLUMNS = ("t",) + _WRIST + _OBJECT

#: Default wrist-sensor → grasp-frame transform ``[x y z qw qx qy qz]`` (sensor frame): the
#: sensor sits on the back of the hand, 3 cm behind the palm and 9 cm from the grasp point;
#: its axes are those of the grasp frame turned 90° about +z (sensor x = grasp y).
DEFAULT_WRIST_TO_GRASP = np.array(
    [0.02, -0.03, 0.09, math.cos(math.pi / 4), 0.0, 0.0, -math.sin(math.pi / 4)])


#: The largest time stamp [s] of a raw stream (about 30 years).
MAX_TIME = 1e9

#: Default dwell-filter threshold on the grasp point's speed relative to the object [m/s].
DEFAULT_MAX_SPEED = 0.08


@dataclass(frozen=True)
class RawStream:
    """A raw demonstration stream: time stamps and the two sensors' world poses."""

    t: NDArray  #: (n_frames,) [s], strictly increasing
    wrist: NDArray  #: (n_frames, 7) T_ws: wrist sensor in the world
    object: NDArray  #: (n_frames, 7) T_wo: object sensor in the world
    label: NDArray | None = None  #: (n_frames,) reference grasp name or '' (transition)
    source: str = "<memory>"
    sha256: str = ""

    def __len__(self) -> int:
        return len(self.t)

    @property
    def rate(self) -> float:
        """Mean frame rate [Hz]."""
        return float((len(self.t) - 1) / (self.t[-1] - self.t[0])) if len(self.t) > 1 else 0.0


def read_raw_stream(path: str | Path) -> RawStream:
    """Read and validate a raw stream CSV (see the module docstring).

    Raises
    ------
    DemonstrationError
        Naming the file, the line and the column of the first problem.
    """
    text, sha = read_input_text(path, DemonstrationError, max_bytes=MAX_CSV_BYTES)
    return parse_raw_stream(text, source=str(path), sha256=sha)


def parse_raw_stream(text: str, *, source: str = "<text>", sha256: str = "") -> RawStream:
    """Parse raw stream CSV text (see :func:`read_raw_stream`)."""
    header, data = csv_table(csv_rows(text, source), source=source, required=RAW_COLUMNS,
                             optional=("label",))
    idx = [header.index(c) for c in RAW_COLUMNS]
    i_label = header.index("label") if "label" in header else None
    rows: list[list[float]] = []
    labels: list[str] = []
    for line, row in data:
        vals = parse_number_cells(row, header, RAW_COLUMNS, idx, source, line)
        check_positions(vals[1:4], _WRIST[:3], source, f"line {line}")
        check_positions(vals[8:11], _OBJECT[:3], source, f"line {line}")
        if not abs(vals[0]) <= MAX_TIME:
            raise DemonstrationError(f"{source}: line {line}, column t: {vals[0]:g} s is "
                                     f"beyond ±{MAX_TIME:g} s")
        for name, sl in (("wrist", slice(4, 8)), ("object", slice(11, 15))):
            n = math.sqrt(sum(v * v for v in vals[sl]))
            if abs(n - 1.0) > quat.UNIT_TOLERANCE:
                raise DemonstrationError(
                    f"{source}: line {line}: {name} quaternion has norm {n:.6g}, not within "
                    f"{quat.UNIT_TOLERANCE:g} of 1")
        if rows and not vals[0] > rows[-1][0]:
            raise DemonstrationError(f"{source}: line {line}, column t: time {vals[0]!r} "
                                     f"does not increase (previous {rows[-1][0]!r})")
        rows.append(vals)
        if i_label is not None:
            labels.append(row[i_label].strip())
    if not rows:
        raise DemonstrationError(f"{source}: no data rows after the header")
    a = np.array(rows, dtype=float)
    wrist, obj = a[:, 1:8].copy(), a[:, 8:15].copy()
    wrist[:, 3:] = quat.normalize(wrist[:, 3:])
    obj[:, 3:] = quat.normalize(obj[:, 3:])
    return RawStream(a[:, 0].copy(), wrist, obj,
                     np.array(labels, dtype=object) if i_label is not None else None,
                     source, sha256)


def format_raw_stream(stream: RawStream) -> str:
    """CSV text of a raw stream (repr floats: a read gives back the same numbers)."""
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(list(RAW_COLUMNS) + (["label"] if stream.label is not None else []))
    for i in range(len(stream)):
        row = [repr(float(stream.t[i]))] + [repr(float(v)) for v in stream.wrist[i]] + [
            repr(float(v)) for v in stream.object[i]]
        if stream.label is not None:
            row.append(str(stream.label[i]))
        w.writerow(row)
    return out.getvalue()


def write_raw_stream(path, stream: RawStream) -> Path:
    """Write a raw stream CSV atomically."""
    return atomic_write_text(path, format_raw_stream(stream))


def stream_to_object_frame(wrist: ArrayLike, object_pose: ArrayLike,
                           wrist_to_grasp: ArrayLike = DEFAULT_WRIST_TO_GRASP) -> NDArray:
    """Grasp poses in the object frame, ``T_og = T_wo⁻¹ ∘ T_ws ∘ T_sg``.

    Parameters
    ----------
    wrist : array_like of shape (n, 7)
        Wrist-sensor poses in the world, T_ws.
    object_pose : array_like of shape (n, 7)
        Object-sensor poses in the world, T_wo.
    wrist_to_grasp : array_like of shape (7,)
        The fixed wrist-sensor → grasp-frame transform T_sg.

    Returns
    -------
    ndarray of shape (n, 7)
        ``[x y z qw qx qy qz]`` with ``qw >= 0``.
    """
    wrist = np.asarray(wrist, float)
    object_pose = np.asarray(object_pose, float)
    t_sg = np.asarray(wrist_to_grasp, float)
    if t_sg.shape != (7,):
        raise InputError(f"wrist_to_grasp must be 7 numbers [x y z qw qx qy qz], got shape "
                         f"{t_sg.shape}")
    t_sg = np.concatenate([t_sg[:3], quat.check_unit(t_sg[3:], what="wrist_to_grasp")])
    t_wg = quat.compose_poses(wrist, t_sg)
    t_og = quat.compose_poses(quat.invert_pose(object_pose), t_wg)
    t_og[:, 3:] = quat.canonical(quat.normalize(t_og[:, 3:]))
    return t_og


def grasp_speed(t: ArrayLike, poses: ArrayLike, half_window: int = 2) -> NDArray:
    """Speed of the grasp point in the object frame [m/s], centred difference over ±k frames.

    Parameters
    ----------
    t : array_like of shape (n,)
        Time stamps [s], increasing.
    poses : array_like of shape (n, 7)
        Object-frame grasp poses.
    half_window : int
        k (frames on each side; clipped at the ends).

    Returns
    -------
    ndarray of shape (n,)
    """
    t = np.asarray(t, float)
    p = np.asarray(poses, float)[:, :3]
    n = len(t)
    if n < 2:
        return np.zeros(n)
    i = np.arange(n)
    i0 = np.clip(i - half_window, 0, n - 1)
    i1 = np.clip(i + half_window, 0, n - 1)
    return np.linalg.norm(p[i1] - p[i0], axis=1) / (t[i1] - t[i0])


def dwell_mask(t: ArrayLike, poses: ArrayLike, max_speed: float | None = DEFAULT_MAX_SPEED,
               half_window: int = 2) -> NDArray:
    """Frames where the hand dwells in a grasp: grasp speed below ``max_speed`` [m/s].

    ``max_speed=None`` keeps every frame.

    Returns
    -------
    ndarray of shape (n,) of bool
    """
    n = len(np.asarray(t))
    if max_speed is None:
        return np.ones(n, bool)
    if not max_speed > 0:
        raise InputError(f"max_speed must be > 0 m/s (or None for no dwell filter), "
                         f"got {max_speed}")
    return grasp_speed(t, poses, half_window) < max_speed


def subsample_indices(n_frames: int, n_samples: int, rng: np.random.Generator) -> NDArray:
    """``n_samples`` distinct frame indices drawn uniformly at random, in time order.

    Raises
    ------
    InputError
        When the stream has fewer frames than requested.
    """
    if n_samples > n_frames:
        raise InputError(f"cannot keep {n_samples} samples of a stream of {n_frames} frames")
    return np.sort(rng.choice(n_frames, size=n_samples, replace=False))


def split_labels(n_samples: int, rng: np.random.Generator,
                 sizes: tuple[int, int, int] | None = None) -> NDArray:
    """A random assignment of ``n_samples`` rows to train/val1/val2.

    ``sizes`` defaults to the seed's 1000/250/250 for 1500 rows, else 2/3, 1/6, 1/6.

    Returns
    -------
    ndarray of shape (n_samples,) of str
    """
    if sizes is None:
        if n_samples == sum(SEED_SPLIT):
            sizes = SEED_SPLIT
        else:
            v = n_samples // 6
            sizes = (n_samples - 2 * v, v, v)
    if sum(sizes) != n_samples or min(sizes) < 1:
        raise InputError(f"split sizes {sizes} do not partition {n_samples} samples into "
                         "three non-empty sets")
    names = np.repeat(np.array(SPLITS), sizes)
    return names[rng.permutation(n_samples)]


def convert_stream(stream: RawStream, *, wrist_to_grasp: ArrayLike = DEFAULT_WRIST_TO_GRASP,
                   n_samples: int | None = sum(SEED_SPLIT), seed: int = 0,
                   max_speed: float | None = DEFAULT_MAX_SPEED):
    """A raw stream → object-frame demonstrations, dwell-filtered, subsampled and split.

    Parameters
    ----------
    stream : RawStream
    wrist_to_grasp : array_like of shape (7,)
    n_samples : int or None
        Frames kept (uniformly at random among the dwell frames, in time order); None keeps
        every dwell frame.
    seed : int
        Seeds the subsampling and the split.
    max_speed : float or None
        Dwell filter threshold [m/s] (see the module docstring); None turns it off.

    Returns
    -------
    poses : ndarray of shape (n, 7)
    split : ndarray of shape (n,) of str
    label : ndarray of shape (n,) of str, or None
    """
    poses = stream_to_object_frame(stream.wrist, stream.object, wrist_to_grasp)
    far = np.flatnonzero(~np.all(np.abs(poses[:, :3]) <= MAX_POSITION, axis=1))
    if far.size:
        i = int(far[0])
        raise DemonstrationError(
            f"{stream.source}: frame {i} (t = {stream.t[i]:g} s): the grasp lies "
            f"{np.abs(poses[i, :3]).max():g} m from the object, beyond ±{MAX_POSITION:g} m "
            "(positions are bounded)")
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(0x5AB,)))
    still = np.flatnonzero(dwell_mask(stream.t, poses, max_speed))
    if n_samples is None:
        idx = still
    else:
        if n_samples > len(still):
            raise InputError(
                f"{stream.source}: {len(still)} of {len(poses)} frames pass the dwell filter "
                f"(grasp speed < {max_speed} m/s), fewer than the {n_samples} samples asked "
                "for; record a longer stream, ask for fewer samples or relax the filter")
        idx = still[subsample_indices(len(still), n_samples, rng)]
    split = split_labels(len(idx), rng)
    label = None if stream.label is None else np.asarray(stream.label, dtype=object)[idx]
    return poses[idx], split, label
