"""Joint-space paths: the one densifier.

A path is waypoints ``(k, nq)`` joined by straight joint segments. Every place that checks a
path between its waypoints (the certificate's dense form, the planner's dense re-check, the
checker's straight motions) samples it with :func:`densify`, each with its own measure of how
many pieces a segment needs (:func:`pieces`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["pieces", "densify"]


def pieces(lengths: ArrayLike, resolution: float) -> NDArray[np.int64]:
    """The number of equal pieces (>= 1) each segment of length ``lengths`` (k − 1,) needs so
    that no piece is longer than ``resolution`` (same unit), shape (k − 1,).
    """
    L = np.asarray(lengths, dtype=float)
    return np.maximum(1, np.ceil(L / float(resolution))).astype(np.int64)


def densify(path: ArrayLike, counts: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """The path with segment ``i`` cut into ``counts[i]`` equal pieces.

    Parameters
    ----------
    path : array_like of shape (k, nq)
    counts : array_like of int, shape (k − 1,)
        Pieces per segment, each >= 1 (:func:`pieces`).

    Returns
    -------
    qs : ndarray of shape (1 + sum(counts), nq)
        The first waypoint, then each segment's states up to and including its end (every
        waypoint appears once, exactly).
    segment : ndarray of int, shape (1 + sum(counts),)
        The segment each state ends or lies on (0 for the first waypoint).
    """
    P = np.atleast_2d(np.asarray(path, dtype=float))
    n = np.asarray(counts, dtype=np.int64)
    if n.shape != (max(len(P) - 1, 0),) or np.any(n < 1):
        raise ValueError(f"counts must be {len(P) - 1} integers >= 1, got {n.tolist()}")
    rows, seg = [P[:1]], [np.zeros(1, dtype=np.int64)]
    for i, (a, b, m) in enumerate(zip(P[:-1], P[1:], n)):
        s = np.arange(1, m + 1) / m
        piece = a + s[:, None] * (b - a)
        piece[-1] = b  # the waypoint itself, bit for bit
        rows.append(piece)
        seg.append(np.full(m, i, dtype=np.int64))
    return np.vstack(rows), np.concatenate(seg)

