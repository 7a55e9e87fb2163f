"""Meshes for MuJoCo: reading a triangle mesh and its convex decomposition (coacd), cached.

MuJoCo collides a mesh geom through the mesh's convex hull, so a concave object (a mug, a jaw
that is one mesh with its housing) needs a convex decomposition: :func:`convex_parts` runs
`coacd <https://github.com/SarahWeiii/CoACD>`_ on the mesh and returns its convex parts.

The decomposition is cached on disk by the SHA-256 of the mesh's **content** (its vertices and
triangles as read, plus the decomposition parameters), so renaming or copying a file reuses it
and editing it does not. The cache folder is ``$GRASPPLAN_CACHE_DIR/convex`` when the variable
is set, else ``$XDG_CACHE_HOME/graspplan/convex`` (``~/.cache/graspplan/convex``); each entry is
one ``.npz`` written atomically (a temporary file renamed into place), so concurrent workers
never read a half-written entry. The parts are in the mesh's own units: the caller scales.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from graspplan.errors import InputError

__all__ = ["CACHE_ENV", "cache_dir", "read_mesh", "mesh_digest", "convex_parts",
           "hull_volume_centroid"]

#: Environment variable overriding the cache folder.
CACHE_ENV = "GRASPPLAN_CACHE_DIR"

#: coacd's parameters used here (part of the cache key): concavity threshold, at most 24 parts,
#: at most 64 vertices per part, seeded.
COACD_PARAMS = {"threshold": 0.05, "max_convex_hull": 24, "max_ch_vertex": 64, "seed": 0,
                "preprocess_resolution": 30, "resolution": 1000, "mcts_iterations": 60,
                "mcts_nodes": 12}
#: The same for the jaws of a hand (:mod:`graspplan.sim.hand`): at most 8 coarser parts.
COACD_HAND_PARAMS = {"threshold": 0.08, "max_convex_hull": 8, "max_ch_vertex": 48, "seed": 0,
                     "preprocess_resolution": 20, "resolution": 500, "mcts_iterations": 30,
                     "mcts_nodes": 8}


def cache_dir() -> Path:
    """The folder holding cached convex decompositions (created on first write)."""
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env) / "convex"
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg else Path.home() / ".cache"
    return base / "graspplan" / "convex"


def read_mesh(path: str | os.PathLike) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """The vertices (n, 3) and triangles (m, 3) of a mesh file (any format coal / assimp reads:
    OBJ, STL, DAE, PLY), in the file's units.

    Raises
    ------
    InputError
        Naming the file: missing, unreadable, or without triangles.
    """
    import coal

    p = Path(path)
    if not p.is_file():
        raise InputError(f"mesh {p}: " + ("is not a regular file" if p.exists()
                                          else "does not exist"))
    try:
        bvh = coal.MeshLoader().load(str(p), np.ones(3))
    except Exception as e:  # coal raises bare RuntimeError / ValueError
        raise InputError(f"mesh {p}: cannot read it: {e}") from None
    return bvh_arrays(bvh, str(p))


def bvh_arrays(bvh, what: str) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """A coal BVH mesh's vertices (n, 3) and triangles (m, 3); ``what`` names it in errors."""
    n, m = int(bvh.num_vertices), int(bvh.num_tris)
    if n == 0 or m == 0:
        raise InputError(f"mesh {what}: has no triangles")
    v = np.array([bvh.vertex(i) for i in range(n)], dtype=float).reshape(n, 3)
    t = np.empty((m, 3), dtype=np.int64)
    for i in range(m):
        tri = bvh.tri_indices(i)
        t[i] = [tri[0], tri[1], tri[2]]
    if not np.all(np.isfinite(v)):
        raise InputError(f"mesh {what}: non-finite vertex coordinates")
    return v, t


def mesh_digest(vertices: NDArray, triangles: NDArray, params: dict | None = None) -> str:
    """SHA-256 (hex) of a mesh's content and of the decomposition parameters (the cache key)."""
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(vertices, dtype="<f8").tobytes())
    h.update(np.ascontiguousarray(triangles, dtype="<i8").tobytes())
    h.update(repr(sorted((params or COACD_PARAMS).items())).encode())
    return h.hexdigest()


def _decompose(vertices: NDArray, triangles: NDArray, params: dict) -> list[NDArray[np.float64]]:
    """coacd's convex parts, computed in a child process (:mod:`graspplan.sim._coacd`)."""
    import json
    import subprocess
    import sys

    try:
        import importlib.util

        found = importlib.util.find_spec("coacd") is not None
    except (ImportError, ValueError):  # pragma: no cover
        found = False
    if not found:
        raise ImportError("physics verification of a mesh needs coacd; try 'pip install "
                          "graspplan[sim]'")
    with tempfile.TemporaryDirectory(prefix="graspplan-coacd-") as tmp:
        src, dst = Path(tmp) / "in.npz", Path(tmp) / "out.npz"
        np.savez(src, vertices=np.asarray(vertices, float), triangles=np.asarray(triangles, int))
        res = subprocess.run([sys.executable, "-m", "graspplan.sim._coacd", str(src), str(dst),
                              json.dumps(params)], capture_output=True, text=True)
        if res.returncode != 0 or not dst.is_file():
            raise InputError(f"coacd failed on the mesh (exit {res.returncode}): "
                             f"{res.stderr.strip()[-300:]}")
        with np.load(dst) as z:
            counts, flat = z["counts"], z["vertices"]
    return [a.copy() for a in np.split(flat, np.cumsum(counts)[:-1])] if counts.size else []


def convex_parts(vertices: NDArray, triangles: NDArray, *, quality: str = "object"
                 ) -> list[NDArray[np.float64]]:
    """The convex parts of a mesh: a list of vertex arrays (k_i, 3), each part the convex hull
    of its vertices, in the mesh's units; computed by coacd once per mesh content, then read
    from the cache (:func:`cache_dir`).

    Parameters
    ----------
    vertices : ndarray of shape (n, 3)
    triangles : ndarray of shape (m, 3)
    quality : {"object", "hand"}
        ``COACD_PARAMS`` (an object) or ``COACD_HAND_PARAMS`` (a jaw of the hand: fewer,
        coarser parts, computed faster).
    """
    params = COACD_PARAMS if quality == "object" else COACD_HAND_PARAMS
    key = mesh_digest(vertices, triangles, params)
    path = cache_dir() / f"{key}.npz"
    if path.is_file():
        try:
            with np.load(path) as z:
                counts = z["counts"]
                flat = z["vertices"]
            return [a.copy() for a in np.split(flat, np.cumsum(counts)[:-1])]
        except (OSError, ValueError, KeyError):
            pass  # a damaged entry: compute it again and replace it
    parts = _decompose(vertices, triangles, params)
    if not parts:  # coacd found nothing usable: the mesh's own hull
        parts = [np.asarray(vertices, dtype=float)]
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=".npz", dir=path.parent)
        try:
            with os.fdopen(fd, "wb") as f:
                np.savez(f, counts=np.array([len(p) for p in parts]),
                         vertices=np.vstack(parts))
            os.replace(tmp, path)
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
    except OSError:
        pass  # an unwritable cache only costs time
    return parts


def hull_volume_centroid(points: NDArray) -> tuple[float, NDArray[np.float64]]:
    """Volume [units³] and centroid (3,) of the convex hull of ``points`` (k, 3)."""
    from scipy.spatial import ConvexHull

    hull = ConvexHull(points)
    c0 = points[hull.vertices].mean(axis=0)
    tri = points[hull.simplices]  # (f, 3, 3)
    vol = np.abs(np.einsum("ij,ij->i", tri[:, 0] - c0,
                           np.cross(tri[:, 1] - c0, tri[:, 2] - c0))) / 6.0  # (f,)
    cen = (tri.sum(axis=1) + c0) / 4.0  # (f, 3)
    v = float(vol.sum())
    return v, (vol @ cen) / v if v > 0 else c0
