"""Whole turns of continuous joints: the one rule for "the short way round".

A continuous (unbounded revolute) joint reaches the same pose at ``θ`` and ``θ + 2πk``. Every
place that moves an angle by whole turns uses these functions, with one tie rule: a difference
of exactly half a turn is taken as ``+π`` (differences land in ``(−π, π]``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["whole_turns", "wrap_difference", "nearest_equivalent", "short_way"]

_TWO_PI = 2.0 * np.pi


def whole_turns(d: ArrayLike) -> NDArray[np.float64]:
    """The whole turns ``k`` (integer-valued floats, shape of ``d``) with ``d + 2πk`` in
    ``(−π, π]``: ``2πk`` is an exact multiple of a turn, so adding it to an angle moves the
    angle and nothing else. (``k = ⌊(π − d) / 2π⌋``.)
    """
    return np.floor((np.pi - np.asarray(d, dtype=float)) / _TWO_PI)


def wrap_difference(d: ArrayLike) -> NDArray[np.float64]:
    """Angle differences ``d`` (any shape) moved by whole turns into ``(−π, π]``.

    ``wrap_difference(π) == π`` and ``wrap_difference(−π) == π`` (the tie rule).
    """
    d = np.asarray(d, dtype=float)
    return d + _TWO_PI * whole_turns(d)


def nearest_equivalent(q: ArrayLike, q_ref: ArrayLike,
                       continuous: ArrayLike) -> NDArray[np.float64]:
    """``q`` (..., nq) with each continuous joint's angle moved by whole turns to the equivalent
    nearest ``q_ref`` (broadcast against ``q``): in ``(q_ref − π, q_ref + π]``; the other
    joints unchanged.

    Parameters
    ----------
    q : array_like of shape (..., nq)
    q_ref : array_like broadcastable to ``q``
    continuous : array_like of bool, shape (nq,)
        The continuous joints (``Robot.continuous``).
    """
    q = np.array(q, dtype=float)
    c = np.asarray(continuous, bool)
    if not c.any():
        return q
    ref = np.asarray(q_ref, dtype=float)
    return np.where(c, ref + wrap_difference(q - ref), q)


def short_way(path: ArrayLike, continuous: ArrayLike | None) -> NDArray[np.float64]:
    """Waypoints with each continuous joint's angle moved by whole turns to the equivalent
    nearest the previous waypoint's (the short way round), shape (k, nq) like ``path``.

    Parameters
    ----------
    path : array_like of shape (k, nq)
    continuous : array_like of bool, shape (nq,), or None
        The continuous (unbounded) joints (``Robot.continuous``); None: none.

    Returns
    -------
    ndarray of shape (k, nq)
        The first waypoint unchanged; ``−π < Δq <= π`` between consecutive waypoints on every
        continuous joint; the other joints unchanged.
    """
    w = np.array(path, dtype=float)
    if continuous is None or not np.any(continuous) or len(w) < 2:
        return w
    c = np.asarray(continuous, bool)
    d = wrap_difference(np.diff(w[:, c], axis=0))
    w[1:, c] = w[0, c] + np.cumsum(d, axis=0)
    return w
