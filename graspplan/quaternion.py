"""Pure helpers on unit quaternions, **w, x, y, z** order, broadcasting over leading axes.

A unit quaternion ``q`` and ``-q`` are the same rotation. Every function here takes and returns
scalar-first quaternions; conversion to scipy (scalar-last) or Pinocchio (``xyzw`` coeffs)
happens only inside the two ``*_xyzw`` helpers.

Poses are 7-vectors ``[x, y, z, qw, qx, qy, qz]`` (metres, unit quaternion).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspplan.errors import InputError

__all__ = [
    "UNIT_TOLERANCE",
    "normalize",
    "check_unit",
    "canonical",
    "multiply",
    "conjugate",
    "rotate",
    "to_matrix",
    "from_matrix",
    "from_axis_angle",
    "angle_between",
    "slerp",
    "random_uniform",
    "to_xyzw",
    "from_xyzw",
    "pose_to_matrix",
    "matrix_to_pose",
    "compose_poses",
    "invert_pose",
    "turn_about_axis",
    "parse_pose",
]

#: Quaternions whose norm is within this of 1 are renormalised silently; others are rejected.
UNIT_TOLERANCE = 1e-3


def normalize(q: ArrayLike) -> NDArray[np.float64]:
    """Scale quaternions to unit norm.

    Parameters
    ----------
    q : array_like of shape (..., 4)

    Returns
    -------
    ndarray of shape (..., 4)
    """
    q = np.asarray(q, dtype=float)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(n == 0):
        raise InputError("a zero quaternion has no rotation")
    return q / n


def check_unit(q: ArrayLike, *, what: str = "quaternion", tol: float = UNIT_TOLERANCE):
    """Renormalise quaternions within ``tol`` of unit norm; reject the others by row.

    Parameters
    ----------
    q : array_like of shape (4,) or (n, 4)
    what : str
        Named in the error message (a file name, an argument name).
    tol : float
        Largest accepted ``| |q| - 1 |``.

    Returns
    -------
    ndarray of the input's shape, unit norm.

    Raises
    ------
    InputError
        Naming the first offending row (0-based) and its norm.
    """
    q = np.asarray(q, dtype=float)
    if q.shape[-1] != 4:
        raise InputError(f"{what}: a quaternion has 4 components (w, x, y, z), got {q.shape[-1]}")
    if not np.all(np.isfinite(q)):
        raise InputError(f"{what}: quaternion contains NaN or inf")
    n = np.linalg.norm(q, axis=-1)
    bad = np.flatnonzero(np.abs(np.atleast_1d(n) - 1.0) > tol)
    if bad.size:
        i = int(bad[0])
        norm = float(np.atleast_1d(n)[i])
        where = f" row {i}" if q.ndim > 1 else ""
        raise InputError(
            f"{what}:{where} quaternion norm {norm:.6g} is not within {tol:g} of 1 "
            f"({bad.size} such row{'s' if bad.size > 1 else ''})"
        )
    return q / n[..., None]


def canonical(q: ArrayLike) -> NDArray[np.float64]:
    """Pick the representative with ``w >= 0`` (ties broken by the first nonzero component).

    Parameters
    ----------
    q : array_like of shape (..., 4)

    Returns
    -------
    ndarray of shape (..., 4)
    """
    q = np.asarray(q, dtype=float)
    # first nonzero component's sign decides
    nz = np.abs(q) > 1e-15
    first = np.argmax(nz, axis=-1)
    s = np.sign(np.take_along_axis(q, first[..., None], axis=-1))
    s[s == 0] = 1.0
    return q * s


def multiply(p: ArrayLike, q: ArrayLike) -> NDArray[np.float64]:
    """Hamilton product ``p ⊗ q`` (rotation ``q`` first, then ``p``).

    Parameters
    ----------
    p, q : array_like of shape (..., 4), broadcast together

    Returns
    -------
    ndarray of shape (..., 4)
    """
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    pw, px, py, pz = np.moveaxis(p, -1, 0)
    qw, qx, qy, qz = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ],
        axis=-1,
    )


def conjugate(q: ArrayLike) -> NDArray[np.float64]:
    """The inverse rotation of a unit quaternion, shape (..., 4)."""
    q = np.array(q, dtype=float)
    q[..., 1:] *= -1.0
    return q


def rotate(q: ArrayLike, v: ArrayLike) -> NDArray[np.float64]:
    """Rotate vectors by unit quaternions.

    Parameters
    ----------
    q : array_like of shape (..., 4)
    v : array_like of shape (..., 3), broadcast against ``q``

    Returns
    -------
    ndarray of shape (..., 3)
    """
    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def to_matrix(q: ArrayLike) -> NDArray[np.float64]:
    """Rotation matrices of unit quaternions.

    Parameters
    ----------
    q : array_like of shape (..., 4)

    Returns
    -------
    ndarray of shape (..., 3, 3)
    """
    q = np.asarray(q, dtype=float)
    w, x, y, z = np.moveaxis(q, -1, 0)
    r = np.empty(q.shape[:-1] + (3, 3))
    r[..., 0, 0] = 1 - 2 * (y * y + z * z)
    r[..., 0, 1] = 2 * (x * y - w * z)
    r[..., 0, 2] = 2 * (x * z + w * y)
    r[..., 1, 0] = 2 * (x * y + w * z)
    r[..., 1, 1] = 1 - 2 * (x * x + z * z)
    r[..., 1, 2] = 2 * (y * z - w * x)
    r[..., 2, 0] = 2 * (x * z - w * y)
    r[..., 2, 1] = 2 * (y * z + w * x)
    r[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return r


def from_matrix(r: ArrayLike) -> NDArray[np.float64]:
    """Unit quaternions (``w >= 0``) of rotation matrices, shape (..., 3, 3) → (..., 4)."""
    from scipy.spatial.transform import Rotation

    r = np.asarray(r, dtype=float)
    lead = r.shape[:-2]
    xyzw = Rotation.from_matrix(r.reshape(-1, 3, 3)).as_quat()
    return canonical(from_xyzw(xyzw).reshape(lead + (4,)))


def from_axis_angle(axis: ArrayLike, angle: ArrayLike) -> NDArray[np.float64]:
    """Quaternions of a rotation by ``angle`` [rad] about ``axis`` (normalised here).

    Parameters
    ----------
    axis : array_like of shape (..., 3)
    angle : array_like of shape (...)

    Returns
    -------
    ndarray of shape (..., 4)
    """
    axis = np.asarray(axis, dtype=float)
    axis = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    half = 0.5 * np.asarray(angle, dtype=float)[..., None]
    return np.concatenate([np.cos(half) * np.ones(axis.shape[:-1] + (1,)), np.sin(half) * axis],
                          axis=-1)


def angle_between(p: ArrayLike, q: ArrayLike) -> NDArray[np.float64]:
    """Rotation angle [rad] from ``p`` to ``q`` in ``[0, π]``, sign-invariant.

    Parameters
    ----------
    p, q : array_like of shape (..., 4)

    Returns
    -------
    ndarray of shape (...)
    """
    d = np.abs(np.sum(np.asarray(p, float) * np.asarray(q, float), axis=-1))
    return 2.0 * np.arccos(np.clip(d, 0.0, 1.0))


def slerp(p: ArrayLike, q: ArrayLike, t: ArrayLike) -> NDArray[np.float64]:
    """Spherical linear interpolation along the shorter arc, ``t`` in [0, 1].

    Parameters
    ----------
    p, q : array_like of shape (..., 4)
    t : array_like of shape (...)

    Returns
    -------
    ndarray of shape (..., 4)
    """
    p = np.asarray(p, float)
    q = np.asarray(q, float)
    t = np.asarray(t, float)[..., None]
    d = np.sum(p * q, axis=-1, keepdims=True)
    q = np.where(d < 0, -q, q)
    d = np.abs(d)
    theta = np.arccos(np.clip(d, -1.0, 1.0))
    s = np.sin(theta)
    small = s < 1e-9
    with np.errstate(invalid="ignore", divide="ignore"):
        a = np.where(small, 1.0 - t, np.sin((1.0 - t) * theta) / np.where(small, 1.0, s))
        b = np.where(small, t, np.sin(t * theta) / np.where(small, 1.0, s))
    return normalize(a * p + b * q)


def random_uniform(rng: np.random.Generator, size: int | tuple[int, ...] = ()) -> NDArray:
    """Uniformly distributed unit quaternions (Haar measure), shape ``size + (4,)``."""
    size = (size,) if isinstance(size, int) else tuple(size)
    g = rng.standard_normal(size + (4,))
    return g / np.linalg.norm(g, axis=-1, keepdims=True)


def to_xyzw(q: ArrayLike) -> NDArray[np.float64]:
    """wxyz → xyzw (the order of scipy and of Pinocchio's coeffs), shape (..., 4)."""
    q = np.asarray(q, float)
    return np.concatenate([q[..., 1:], q[..., :1]], axis=-1)


def from_xyzw(q: ArrayLike) -> NDArray[np.float64]:
    """xyzw → wxyz, shape (..., 4)."""
    q = np.asarray(q, float)
    return np.concatenate([q[..., 3:], q[..., :3]], axis=-1)


def pose_to_matrix(pose: ArrayLike) -> NDArray[np.float64]:
    """Homogeneous transforms of poses ``[x, y, z, qw, qx, qy, qz]``, (..., 7) → (..., 4, 4)."""
    pose = np.asarray(pose, float)
    t = np.zeros(pose.shape[:-1] + (4, 4))
    t[..., :3, :3] = to_matrix(pose[..., 3:7])
    t[..., :3, 3] = pose[..., :3]
    t[..., 3, 3] = 1.0
    return t


def matrix_to_pose(t: ArrayLike) -> NDArray[np.float64]:
    """Poses ``[x, y, z, qw, qx, qy, qz]`` (``qw >= 0``) of transforms, (..., 4, 4) → (..., 7)."""
    t = np.asarray(t, float)
    return np.concatenate([t[..., :3, 3], from_matrix(t[..., :3, :3])], axis=-1)


def compose_poses(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """``a ∘ b`` of poses (..., 7): the pose b expressed in a's parent frame."""
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    pos = a[..., :3] + rotate(a[..., 3:7], b[..., :3])
    quat = multiply(a[..., 3:7], b[..., 3:7])
    return np.concatenate([pos, quat], axis=-1)


def invert_pose(a: ArrayLike) -> NDArray[np.float64]:
    """Inverse of poses (..., 7)."""
    a = np.asarray(a, float)
    qi = conjugate(a[..., 3:7])
    return np.concatenate([-rotate(qi, a[..., :3]), qi], axis=-1)


def turn_about_axis(poses: ArrayLike, axis: ArrayLike, angles: ArrayLike) -> NDArray[np.float64]:
    """Poses turned about an axis of their parent frame through their own origin (a girdle sweep).

    The orientation of each pose is rotated by each angle about ``axis`` (expressed in the
    poses' parent frame, e.g. the object frame); the positions are unchanged.

    Parameters
    ----------
    poses : array_like of shape (n, 7)
        ``[x y z qw qx qy qz]``.
    axis : array_like of shape (3,)
        Normalised here.
    angles : array_like of shape (m,)
        [rad].

    Returns
    -------
    ndarray of shape (n, m, 7)
        ``out[i, j]`` is pose ``i`` turned by ``angles[j]``.
    """
    x = np.asarray(poses, float)
    th = np.asarray(angles, float)
    n, m = x.shape[0], th.shape[0]
    r = from_axis_angle(np.broadcast_to(np.asarray(axis, float), (m, 3)), th)  # (m, 4)
    q = multiply(r[None, :, :], x[:, None, 3:])  # (n, m, 4)
    return np.concatenate([np.broadcast_to(x[:, None, :3], (n, m, 3)), q], axis=2)


def parse_pose(text: str, *, what: str = "pose") -> NDArray[np.float64]:
    """Parse ``"x y z qw qx qy qz"`` (spaces or commas) into a unit-quaternion pose (7,).

    Raises
    ------
    InputError
        When the text does not hold 7 finite numbers or the quaternion is not unit (1e-3).
    """
    parts = text.replace(",", " ").split()
    if len(parts) != 7:
        raise InputError(
            f"{what}: expected 7 numbers 'x y z qw qx qy qz' (metres, wxyz quaternion), "
            f"got {len(parts)}: {text!r}"
        )
    try:
        vals = np.array([float(p) for p in parts])
    except ValueError as e:
        raise InputError(f"{what}: not a number in {text!r}: {e}") from None
    if not np.all(np.isfinite(vals)):
        raise InputError(f"{what}: NaN or inf in {text!r}")
    vals[3:] = check_unit(vals[3:], what=what)
    return vals
