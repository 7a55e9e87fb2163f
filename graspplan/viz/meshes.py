"""Light visual meshes for the viewer: a robot's mesh files read with their colours, decimated.

A static page embeds every mesh it shows, so the robots' visual meshes (the Panda's Collada files
hold ~30 000 triangles a link, 10 MB of XML) are read once per file (:func:`light_visual_mesh`,
cached per process), their triangles kept per material (a Collada file's own colours, or the
URDF's) and decimated by vertex clustering (:func:`cluster_vertices`): the vertices of each
material in one grid cell merge into their mean, and the triangles that collapse are dropped.
The cell grows until the mesh has at most :data:`MAX_FACES` triangles.

Collada files are read as meshcat's viewer draws them: the node transforms apply, ``up_axis`` does
not (the robots' files are ``Z_UP`` and in metres, as their URDFs expect). Other formats (STL,
OBJ) are read through coal (:func:`graspplan.sim.mesh.read_mesh`) in one colour.
"""

from __future__ import annotations

import functools
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from graspplan.errors import InputError

__all__ = ["MAX_FACES", "VisualMesh", "read_collada", "read_visual_mesh", "cluster_vertices",
           "decimate", "light_visual_mesh"]

#: At most this many triangles per mesh file on a page (the Panda: 11 files, ~1.4 MB in all).
MAX_FACES = 4000
_RGB = tuple[float, float, float]
#: The colour of a Collada material without a plain diffuse colour (e.g. a texture).
DEFAULT_RGB: _RGB = (0.7, 0.7, 0.7)


@dataclass(frozen=True)
class VisualMesh:
    """A triangle mesh with a colour per vertex.

    Attributes
    ----------
    vertices : ndarray, shape (n, 3)
        Positions in the mesh file's frame [its units].
    faces : ndarray of int, shape (m, 3)
        Vertex indices of each triangle (counter-clockwise seen from outside, as in the file).
    colors : ndarray, shape (n, 3)
        RGB in [0, 1] of each vertex (its material's diffuse colour).
    """

    vertices: NDArray[np.float64]
    faces: NDArray[np.int64]
    colors: NDArray[np.float64]

    @property
    def n_faces(self) -> int:
        """The number of triangles."""
        return int(len(self.faces))


def _floats(text: str | None) -> NDArray[np.float64]:
    return np.fromstring(text or "", dtype=float, sep=" ")


def _ref(el: ET.Element | None, attr: str) -> str:
    """An element's attribute without a leading '#' ("" when either is missing)."""
    return "" if el is None else (el.get(attr) or "").lstrip("#")


def _node_matrix(node: ET.Element, ns: str) -> NDArray[np.float64]:
    """The local transform (4, 4) of a Collada ``<node>``: its transform elements, in order."""
    T = np.eye(4)
    for el in node:
        tag = el.tag[len(ns):]
        v = _floats(el.text)
        if tag == "matrix":
            M = v.reshape(4, 4)
        elif tag == "translate":
            M = np.eye(4)
            M[:3, 3] = v[:3]
        elif tag == "scale":
            M = np.diag([*v[:3], 1.0])
        elif tag == "rotate":
            axis, ang = v[:3] / np.linalg.norm(v[:3]), math.radians(v[3])
            K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]],
                          [-axis[1], axis[0], 0]])
            M = np.eye(4)
            M[:3, :3] = np.eye(3) + math.sin(ang) * K + (1 - math.cos(ang)) * K @ K
        else:
            continue
        T = T @ M
    return T


def _triangles(prim: ET.Element, ns: str, tag: str) -> tuple[str, NDArray[np.int64]]:
    """(source id of the VERTEX input, triangle vertex indices (t, 3)) of a ``<triangles>`` or
    ``<polylist>`` (its polygons as fans).
    """
    inputs = prim.findall(f"{ns}input")
    stride = 1 + max(int(i.get("offset") or 0) for i in inputs)
    vin = next(i for i in inputs if i.get("semantic") == "VERTEX")
    p = np.fromstring(prim.findtext(f"{ns}p") or "", dtype=np.int64, sep=" ").reshape(-1, stride)
    idx = p[:, int(vin.get("offset") or 0)]
    if tag == "triangles":
        tris = idx.reshape(-1, 3)
    else:  # polylist: fan each polygon of vcount vertices
        counts = np.array((prim.findtext(f"{ns}vcount") or "").split(), dtype=np.int64)
        rows, start = [], 0
        for c in counts:
            rows += [(idx[start], idx[start + k], idx[start + k + 1]) for k in range(1, c - 1)]
            start += c
        tris = np.array(rows, dtype=np.int64).reshape(-1, 3)
    return _ref(vin, "source"), tris


def read_collada(path: str | Path) -> list[tuple[NDArray, NDArray, _RGB]]:
    """The triangles of a Collada file, one part per material instance.

    Parameters
    ----------
    path : str or Path
        A ``.dae`` file.

    Returns
    -------
    list of (vertices (n, 3), faces (m, 3), rgb)
        Vertices in the file's frame (node transforms and ``<unit>`` applied), each part's faces
        indexing its own vertices, ``rgb`` its material's diffuse colour in [0, 1].

    Raises
    ------
    InputError
        Naming the file: not XML, or no triangles.
    """
    try:
        root = ET.parse(str(path)).getroot()
    except (ET.ParseError, OSError) as e:
        raise InputError(f"mesh {path}: cannot read it as Collada: {e}") from None
    try:
        return _collada_parts(root, path)
    except (ValueError, IndexError, KeyError, StopIteration) as e:  # malformed arrays or inputs
        raise InputError(f"mesh {path}: a Collada file this reader does not understand: "
                         f"{type(e).__name__}: {e}") from None


def _collada_parts(root: ET.Element, path) -> list[tuple[NDArray, NDArray, _RGB]]:
    """:func:`read_collada` on the parsed document ``root``."""
    ns = root.tag[:root.tag.index("}") + 1] if root.tag.startswith("{") else ""
    unit = root.find(f"{ns}asset/{ns}unit")
    scale = float(unit.get("meter") or 1.0) if unit is not None else 1.0
    effects: dict[str, _RGB] = {}
    for eff in root.iter(f"{ns}effect"):
        c = eff.find(f".//{ns}diffuse/{ns}color")
        rgb = _floats(c.text)[:3] if c is not None else np.array(DEFAULT_RGB)
        effects[_ref(eff, "id")] = (float(rgb[0]), float(rgb[1]), float(rgb[2]))
    materials = {_ref(mat, "id"): effects.get(_ref(mat.find(f"{ns}instance_effect"), "url"),
                                              DEFAULT_RGB)
                 for mat in root.iter(f"{ns}material")}
    sources = {_ref(src, "id"): src for src in root.iter(f"{ns}source")}

    @functools.cache
    def positions(source_id: str) -> NDArray | None:  # only the sources a VERTEX input uses
        src = sources.get(source_id)
        acc = None if src is None else src.find(f".//{ns}accessor")
        if src is None or acc is None or acc.get("stride", "3") != "3":
            return None
        return _floats(src.findtext(f"{ns}float_array")).reshape(-1, 3)
    geometries: dict[str, list[tuple[str, NDArray, NDArray]]] = {}
    for geo in root.iter(f"{ns}geometry"):
        mesh = geo.find(f"{ns}mesh")
        if mesh is None:
            continue
        verts = {_ref(v, "id"): _ref(v.find(f"{ns}input[@semantic='POSITION']"), "source")
                 for v in mesh.findall(f"{ns}vertices")}
        prims = []
        for tag in ("triangles", "polylist"):
            for prim in mesh.findall(f"{ns}{tag}"):
                vid, tris = _triangles(prim, ns, tag)
                pos = positions(verts.get(vid, ""))
                if pos is not None and len(tris):
                    prims.append((prim.get("material", ""), pos, tris))
        geometries[_ref(geo, "id")] = prims

    parts: list[tuple[NDArray, NDArray, _RGB]] = []

    def visit(node: ET.Element, T: NDArray) -> None:
        T = T @ _node_matrix(node, ns)
        for inst in node.findall(f"{ns}instance_geometry"):
            bound = {_ref(b, "symbol"): _ref(b, "target")
                     for b in inst.iter(f"{ns}instance_material")}
            for symbol, pos, tris in geometries.get(_ref(inst, "url"), []):
                rgb = materials.get(bound.get(symbol, symbol), DEFAULT_RGB)
                used, local = np.unique(tris, return_inverse=True)
                v = pos[used] @ T[:3, :3].T + T[:3, 3]
                parts.append((scale * v, local.reshape(-1, 3), rgb))
        for child in node.findall(f"{ns}node"):
            visit(child, T)

    scenes = list(root.iter(f"{ns}visual_scene"))
    for scene in scenes:
        for node in scene.findall(f"{ns}node"):
            visit(node, np.eye(4))
    if not scenes:  # no scene graph: every geometry as it is
        for prims in geometries.values():
            for symbol, pos, tris in prims:
                used, local = np.unique(tris, return_inverse=True)
                parts.append((scale * pos[used], local.reshape(-1, 3),
                              materials.get(symbol, DEFAULT_RGB)))
    if not parts:
        raise InputError(f"mesh {path}: no triangles in its Collada scene")
    return parts


def read_visual_mesh(path: str | Path, rgb=DEFAULT_RGB, *, own_colors: bool = True
                     ) -> VisualMesh:
    """A mesh file as one :class:`VisualMesh` (not decimated).

    Parameters
    ----------
    path : str or Path
        A ``.dae``, ``.stl`` or ``.obj`` file.
    rgb : sequence of 3 floats
        The colour of a file without colours of its own (STL, OBJ), or of every triangle when
        ``own_colors`` is false (a URDF material overrides the file's).
    own_colors : bool
        Use a Collada file's material colours.

    Returns
    -------
    VisualMesh
    """
    rgb = tuple(float(c) for c in rgb[:3])
    if str(path).lower().endswith(".dae"):
        parts = read_collada(path)
    else:
        from graspplan.sim.mesh import read_mesh

        v, f = read_mesh(path)
        parts = [(v, f, rgb)]
    vs, fs, cs, n = [], [], [], 0
    for v, f, c in parts:
        vs.append(v)
        fs.append(f + n)
        cs.append(np.tile(c if own_colors else rgb, (len(v), 1)))
        n += len(v)
    return VisualMesh(np.concatenate(vs), np.concatenate(fs).astype(np.int64),
                      np.clip(np.concatenate(cs), 0.0, 1.0))


def cluster_vertices(vertices: NDArray, faces: NDArray, labels: NDArray, cell
                     ) -> tuple[NDArray, NDArray, NDArray]:
    """Vertex clustering: the vertices of one label in one grid cell merge into their mean.

    Parameters
    ----------
    vertices : ndarray, shape (n, 3)
    faces : ndarray of int, shape (m, 3)
    labels : ndarray of int, shape (n,)
        Vertices of different labels (materials) never merge.
    cell : float or ndarray, shape (n,)
        The grid's cell size [the vertices' units], > 0: one for all, or each vertex's (the
        vertices of one label must share theirs).

    Returns
    -------
    vertices : ndarray, shape (k, 3)
        The cluster means.
    faces : ndarray of int, shape (l, 3)
        The triangles whose three corners fall in three different clusters, each once (a
        triangle and its duplicates or reorderings of the same corners).
    inverse : ndarray of int, shape (n,)
        The cluster of each input vertex.
    """
    cell = np.broadcast_to(np.asarray(cell, float), (len(vertices),))[:, None]
    ijk = np.floor((vertices - vertices.min(axis=0)) / cell).astype(np.int64)
    n = ijk.max(axis=0) + 1
    key = ijk[:, 0] + n[0] * (ijk[:, 1] + n[1] * (ijk[:, 2] + n[2] * np.asarray(labels, np.int64)))
    _, inverse, counts = np.unique(key, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    sums = np.zeros((len(counts), 3))
    np.add.at(sums, inverse, vertices)
    out_v = sums / counts[:, None]
    f = inverse[faces]
    keep = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])
    f = f[keep]
    k = np.sort(f, axis=1)
    m = len(out_v)
    _, first = np.unique((k[:, 0] * m + k[:, 1]) * m + k[:, 2], return_index=True)
    return out_v, f[np.sort(first)], inverse


def decimate(mesh: VisualMesh, max_faces: int = MAX_FACES) -> VisualMesh:
    """``mesh`` with at most ``max_faces`` triangles (itself when it has no more).

    The cell of :func:`cluster_vertices` starts at 1/200 of the bounding box's diagonal and grows
    toward where the triangle count (about 1 / cell²) would meet ``max_faces``, by at least 5 %
    a step, until the mesh is small enough; a material's cell never exceeds 1/4 of its own
    bounding box's diagonal, so that a small part (a badge, a light) stays. Vertices no triangle
    uses are dropped.

    Parameters
    ----------
    mesh : VisualMesh
    max_faces : int
        At least 1.

    Returns
    -------
    VisualMesh
    """
    if mesh.n_faces <= max_faces:
        return mesh
    _, labels = np.unique(mesh.colors, axis=0, return_inverse=True)
    labels = labels.reshape(-1)
    diag = float(np.linalg.norm(np.ptp(mesh.vertices, axis=0))) or 1.0
    part_diag = np.array([np.linalg.norm(np.ptp(mesh.vertices[labels == k], axis=0))
                          for k in range(int(labels.max()) + 1)])
    cap = np.maximum(part_diag, 1e-9 * diag)[labels] / 4
    cell = diag / 200
    while True:
        v, f, inverse = cluster_vertices(mesh.vertices, mesh.faces, labels,
                                         np.minimum(cell, cap))
        if len(f) <= max_faces:
            break
        cell *= max(1.05, 0.97 * math.sqrt(len(f) / max_faces))
    colors = np.zeros((len(v), 3))
    colors[inverse] = mesh.colors  # one label per cluster: one colour
    used, local = np.unique(f, return_inverse=True)
    return VisualMesh(v[used], local.reshape(-1, 3).astype(np.int64), colors[used])


@functools.lru_cache(maxsize=256)
def light_visual_mesh(path: str, rgb: _RGB = DEFAULT_RGB,
                      own_colors: bool = True, max_faces: int = MAX_FACES) -> VisualMesh:
    """:func:`read_visual_mesh` then :func:`decimate`, once per file and colour (cached).

    Parameters
    ----------
    path : str
        The mesh file.
    rgb : tuple of 3 floats
        See :func:`read_visual_mesh`.
    own_colors : bool
        See :func:`read_visual_mesh`.
    max_faces : int
        See :func:`decimate`.

    Returns
    -------
    VisualMesh
        Shared between callers: do not modify its arrays.
    """
    return decimate(read_visual_mesh(path, rgb, own_colors=own_colors), max_faces)
