"""The planning scene as data: a table, obstacles and the grasped object (world frame, SI, wxyz).

A scene file is TOML (``docs/scene-format.md``)::

    table = 0.0                            # optional: a table top at this height [m]
    [[box]]
    name = "shelf"                         # optional; used in reasons
    size = [0.4, 0.6, 0.02]                # full extents [m]
    pose = [0.5, 0.0, 0.35, 1, 0, 0, 0]    # x y z qw qx qy qz (world)
    [[cylinder]]                           # radius, length (along the local z axis), pose
    [[sphere]]                             # radius, pose
    [[capsule]]                            # radius, length (of the cylindrical part, local z), pose
    [[mesh]]                               # file (relative to the scene file), pose, scale = 1.0

Every value is validated; a bad one raises :class:`graspplan.errors.SceneError` (an
:class:`~graspplan.errors.InputError`, exit 2 on the command line) whose message names the file
and the key, e.g. ``scene.toml: box[1].size: must be 3 positive numbers [m], got [0.4, 0, 0.1]``.

This module is pure data (no Pinocchio, no coal):
:class:`graspplan.robot.collision.CollisionChecker` turns a :class:`Scene` into collision geometry.
"""

from __future__ import annotations

import builtins
import math
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspplan import quaternion as quat
from graspplan.errors import InputError, SceneError
from graspplan.validate import is_number, show

__all__ = ["SHAPE_KINDS", "MESH_SUFFIXES", "MAX_MESH_BYTES", "MAX_SCENE_BYTES", "MAX_SHAPES",
           "Shape", "Scene", "load_scene", "check_mesh_file", "mesh_problem"]

#: The shape kinds of a scene file (each a ``[[kind]]`` array of tables).
SHAPE_KINDS = ("box", "cylinder", "sphere", "capsule", "mesh")

#: Mesh file types (read by coal's mesh loader).
MESH_SUFFIXES = (".obj", ".stl")

#: [bytes] The largest mesh file graspplan reads (scene meshes, ``--object-mesh``, a model's
#: ``object_mesh``, a robot's collision meshes): checked before the file is read.
MAX_MESH_BYTES = 64 << 20
#: [bytes] The largest scene TOML file.
MAX_SCENE_BYTES = 4 << 20
#: The most shapes a scene may hold (a file, ``POST /scene`` and :class:`Scene` alike).
MAX_SHAPES = 1000

#: The keys each shape kind takes (``name`` is optional everywhere, ``scale`` for meshes).
_SHAPE_KEYS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    # kind: (required, optional)
    "box": (("size", "pose"), ("name", "support")),
    "cylinder": (("radius", "length", "pose"), ("name", "support")),
    "sphere": (("radius", "pose"), ("name", "support")),
    "capsule": (("radius", "length", "pose"), ("name", "support")),
    "mesh": (("file", "pose"), ("name", "scale", "support")),
}
_TOP_KEYS = ("table", *SHAPE_KINDS)
_IDENTITY = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
_QUAT_TOL = 1e-3


# --------------------------------------------------------------------------------------------
# Validation helpers: each returns a clean value or raises SceneError naming `where`
# --------------------------------------------------------------------------------------------
def _positive(v: Any, where: str, what: str = "a positive number [m]") -> float:
    if not is_number(v) or not math.isfinite(v) or v <= 0:
        raise SceneError(f"{where}: must be {what}, got {show(v)}")
    return float(v)


def _size(v: Any, where: str) -> NDArray[np.float64]:
    ok = (isinstance(v, (list, tuple, np.ndarray)) and len(v) == 3
          and all(is_number(x) and math.isfinite(x) and x > 0 for x in v))
    if not ok:
        raise SceneError(f"{where}: must be 3 positive numbers [m], got {show(v)}")
    return _readonly(v)


def check_pose(v: Any, where: str) -> NDArray[np.float64]:
    """7 finite numbers ``x y z qw qx qy qz``; the quaternion renormalised within 1e-3."""
    ok = (isinstance(v, (list, tuple, np.ndarray)) and len(v) == 7
          and all(is_number(x) and math.isfinite(x) for x in v))
    if not ok:
        raise SceneError(
            f"{where}: must be 7 finite numbers [x y z qw qx qy qz] (m, wxyz), got {show(v)}"
        )
    p = np.asarray(v, dtype=float)
    n = float(np.linalg.norm(p[3:]))
    if abs(n - 1.0) > _QUAT_TOL:
        raise SceneError(
            f"{where}: the quaternion {show(list(v[3:]))} has norm {n:.6g}; "
            f"a unit quaternion (w, x, y, z) within {_QUAT_TOL:g} is required"
        )
    p[3:] /= n
    return _readonly(p)


def _name(v: Any, where: str) -> str:
    if not isinstance(v, str) or not v.strip():
        raise SceneError(f"{where}: must be a non-empty string, got {show(v)}")
    return v


def _mesh_file(v: Any, where: str, base_dir: Path | None) -> Path:
    if not isinstance(v, (str, os.PathLike)) or not str(v):
        raise SceneError(f"{where}: must be a file name (OBJ or STL), got {show(v)}")
    if "\0" in str(v):
        raise SceneError(f"{where}: {str(v)!r} is not a file name (it holds a NUL byte)")
    p = Path(v).expanduser()
    if not p.is_absolute():
        p = (base_dir or Path.cwd()) / p
    try:
        p = p.resolve()
    except (RuntimeError, OSError) as e:  # a symlink loop (RuntimeError before Python 3.13)
        raise SceneError(f"{where}: mesh {str(v)!r} cannot be resolved (a symlink loop?): "
                         f"{getattr(e, 'strerror', None) or e}") from None
    if p.suffix.lower() not in MESH_SUFFIXES:
        raise SceneError(f"{where}: {str(v)!r} is not an OBJ or STL file")
    check_mesh_file(p, where, shown=str(v))
    return p


def check_mesh_file(path: str | os.PathLike, where: str, *, shown: str | None = None,
                    error: type[InputError] = SceneError) -> Path:
    """Refuse a mesh file that coal would misread: every mesh that enters graspplan.

    The file must be a regular file of at most :data:`MAX_MESH_BYTES`; its vertices finite (a
    NaN or inf vertex gives NaN bounding volumes, and the obstacle is silently never hit), its
    faces in range and not all degenerate (:func:`mesh_problem`).

    Parameters
    ----------
    path : path-like
        An OBJ or STL file.
    where : str
        The key that named it, for the message (``"scene.toml: mesh[0].file"``).
    shown : str, optional
        The name as the user wrote it (default: ``path``).
    error : type of InputError
        ``SceneError`` (default) or e.g. ``RobotConfigError``.

    Raises
    ------
    InputError
        Of type ``error``: naming the file and the first bad vertex or face.
    """
    from graspplan._io import check_input_file

    p = Path(path)
    name = str(path) if shown is None else shown
    if not p.exists() and not p.is_symlink():
        raise error(f"{where}: mesh {name!r} not found (looked at {p})")
    check_input_file(p, label=f"{where}: mesh {name!r}", error=error, max_bytes=MAX_MESH_BYTES)
    try:
        st = p.stat()
        key = (str(p.resolve()), st.st_size, st.st_mtime_ns)
    except (OSError, RuntimeError):  # pragma: no cover - checked just above
        key = None
    if key is not None and key in _GOOD_MESHES:  # a selector re-places its object mesh often
        return p
    try:
        with open(p, "rb") as f:
            data = f.read(MAX_MESH_BYTES + 1)
    except OSError as e:
        raise error(f"{where}: cannot read mesh {name!r}: {e.strerror}") from None
    problem = ("larger than the mesh bound" if len(data) > MAX_MESH_BYTES
               else mesh_problem(data, p.suffix.lower()))
    if problem:
        raise error(f"{where}: mesh {name!r} is unreadable: {problem}")
    if key is not None:
        if len(_GOOD_MESHES) > 256:
            _GOOD_MESHES.clear()
        _GOOD_MESHES.add(key)
    return p


#: The meshes checked and found good: (real path, size, mtime in ns).
_GOOD_MESHES: set[tuple[str, int, int]] = set()


def _first(mask: Any) -> int:
    return int(np.flatnonzero(mask)[0])


def _triangle_problem(tris: NDArray[np.float64], what: str) -> str | None:
    """Non-finite or all-degenerate triangles (n, 3, 3); ``what(i)`` names triangle ``i``."""
    bad = ~np.isfinite(tris).all(axis=(1, 2))
    if bad.any():
        i = _first(bad)
        return f"{what.format(i + 1)} has a non-finite vertex {show(tris[i].tolist())}"
    area2 = np.linalg.norm(np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]), axis=1)
    if not (area2 > 0).any():
        return f"all {len(tris)} triangles are degenerate (zero area)"
    return None


_STL_VERTEX = re.compile(rb"^[ \t]*vertex[ \t]+(\S+)[ \t]+(\S+)[ \t]+(\S+)", re.MULTILINE)
_STL_RECORD = np.dtype([("normal", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])


def mesh_problem(data: bytes, suffix: str) -> str | None:
    """Why ``data`` is not a usable OBJ / STL mesh (None when it is fine).

    Checked: the header (an STL's triangle count against its length), every vertex value
    (finite), every face (an OBJ face has 3 or more vertices, each index in range) and that
    not every triangle is degenerate. The problem names the first bad triangle (STL) or line
    (OBJ) and its values.
    """
    if suffix == ".stl":
        if data[:5].lower() == b"solid" and b"facet" in data[:4096]:
            return _ascii_stl_problem(data)
        if len(data) < 84:
            return "too short for an STL file"
        n = int.from_bytes(data[80:84], "little")
        if n == 0:
            return "an STL file without triangles"
        if len(data) < 84 + 50 * n:
            return f"a binary STL header announces {n} triangles, the file is too short"
        tris = np.frombuffer(data, _STL_RECORD, count=n, offset=84)["v"].astype(float)
        return _triangle_problem(tris, "triangle {}")
    return _obj_problem(data.decode("utf-8", errors="replace"))


def _line_of(data: bytes, pos: int) -> int:
    return data.count(b"\n", 0, pos) + 1


def _ascii_stl_problem(data: bytes) -> str | None:
    matches = list(_STL_VERTEX.finditer(data))
    if not matches or len(matches) % 3:
        return (f"an ASCII STL file needs 3 'vertex' lines per facet, got {len(matches)}")
    vals = np.empty((len(matches), 3))
    for i, m in enumerate(matches):
        try:
            vals[i] = [float(t) for t in m.groups()]
        except ValueError:
            return f"line {_line_of(data, m.start())}: not a vertex: {m.group(0).strip()!r}"
    bad = ~np.isfinite(vals).all(axis=1)
    if bad.any():
        m = matches[_first(bad)]
        return (f"line {_line_of(data, m.start())}: a non-finite vertex "
                f"{m.group(0).decode('ascii', 'replace').strip()!r}")
    return _triangle_problem(vals.reshape(-1, 3, 3), "facet {}")


def _obj_problem(text: str) -> str | None:
    verts: list[tuple[float, float, float]] = []
    faces: list[tuple[int, int, int]] = []
    for lineno, line in enumerate(text.splitlines(), 1):
        if line.startswith(("v ", "v\t")):
            tok = line.split()
            try:
                xyz = (float(tok[1]), float(tok[2]), float(tok[3]))
            except (ValueError, IndexError):
                return f"line {lineno}: a vertex needs 3 numbers, got {line.strip()!r}"
            if not all(map(math.isfinite, xyz)):
                return f"line {lineno}: a non-finite vertex {line.strip()!r}"
            verts.append(xyz)
        elif line.startswith(("f ", "f\t")):
            tok = line.split()[1:]
            idx = []
            for t in tok:
                try:
                    k = int(t.split("/", 1)[0])
                except ValueError:
                    return f"line {lineno}: a face holds vertex indices, got {line.strip()!r}"
                k = k + len(verts) + 1 if k < 0 else k  # negative: relative to the last vertex
                if not 1 <= k <= len(verts):
                    return (f"line {lineno}: face vertex {t!r} is not one of the "
                            f"{len(verts)} vertices defined before it")
                idx.append(k - 1)
            if len(idx) < 3:
                return f"line {lineno}: a face needs 3 or more vertices, got {line.strip()!r}"
            faces.extend((idx[0], idx[j], idx[j + 1]) for j in range(1, len(idx) - 1))
    if not (verts and faces):
        return "an OBJ file needs vertices ('v') and faces ('f')"
    return _triangle_problem(np.asarray(verts)[np.asarray(faces)], "face {}")


def _readonly(a: ArrayLike) -> NDArray[np.float64]:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


# --------------------------------------------------------------------------------------------
# Shapes and scenes
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Shape:
    """One rigid primitive in the world frame.

    Attributes
    ----------
    kind : str
        One of :data:`SHAPE_KINDS`.
    pose : ndarray of shape (7,)
        ``[x y z qw qx qy qz]`` of the shape's centre in the world (m, wxyz), read-only.
    name : str
        Used in reasons ("panda_link7 hits shelf"): the file's ``name`` or ``kind[i]``.
    size : ndarray of shape (3,) or None
        Box: full extents along its local x, y, z [m].
    radius : float or None
        Cylinder, sphere, capsule [m].
    length : float or None
        Cylinder: full length along the local z axis; capsule: length of the cylindrical part
        (between the two hemisphere centres) along local z [m].
    file : Path or None
        Mesh (OBJ / STL), an absolute path.
    scale : float
        Mesh: a uniform scale applied to the file's vertices.
    support : bool
        The robot stands on it (a pedestal): the links fixed to the robot's base may touch it,
        as they may touch the table.
    """

    kind: str
    pose: NDArray[np.float64]
    name: str
    size: NDArray[np.float64] | None = None
    radius: float | None = None
    length: float | None = None
    file: Path | None = None
    scale: float = 1.0
    support: bool = False

    def __post_init__(self):
        where = self.name or self.kind
        if self.kind not in SHAPE_KINDS:
            raise SceneError(f"{where}: unknown shape kind {self.kind!r}; "
                             f"choose one of {', '.join(SHAPE_KINDS)}")
        object.__setattr__(self, "pose",
                           check_pose(np.asarray(self.pose).tolist(), f"{where}.pose"))
        if self.kind == "box":
            size = self.size.tolist() if isinstance(self.size, np.ndarray) else self.size
            object.__setattr__(self, "size", _size(size, f"{where}.size"))
        if self.kind in ("cylinder", "sphere", "capsule"):
            object.__setattr__(self, "radius", _positive(self.radius, f"{where}.radius"))
        if self.kind in ("cylinder", "capsule"):
            object.__setattr__(self, "length", _positive(self.length, f"{where}.length"))
        if self.kind == "mesh":
            if self.file is None:
                raise SceneError(f"{where}.file: a mesh needs a file")
            object.__setattr__(self, "file", Path(self.file))
            check_mesh_file(self.file, f"{where}.file")  # also a Shape built in code (cached)
            object.__setattr__(self, "scale", _positive(self.scale, f"{where}.scale",
                                                         "a positive number"))
        if not isinstance(self.support, (bool, np.bool_)):
            raise SceneError(f"{where}.support: must be true or false, got {show(self.support)}")
        object.__setattr__(self, "support", bool(self.support))

    @property
    def bounding_radius(self) -> float:
        """The radius of a sphere about the shape's centre that holds it [m] (meshes: inf)."""
        if self.kind == "box":
            assert self.size is not None  # validated in __post_init__
            return float(np.linalg.norm(self.size) / 2)
        if self.kind == "mesh":
            return math.inf
        assert self.radius is not None  # validated in __post_init__
        if self.kind == "sphere":
            return float(self.radius)
        assert self.length is not None
        if self.kind == "cylinder":
            return float(math.hypot(self.radius, self.length / 2))
        return float(self.radius + self.length / 2)  # capsule

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Shape) and self.to_dict() == other.to_dict()

    def __hash__(self) -> int:
        return hash(repr(self.to_dict()))

    def moved(self, transform: ArrayLike) -> Shape:
        """The shape with its pose composed on the left by ``transform`` (7,)."""
        return replace(self, pose=quat.compose_poses(np.asarray(transform, float), self.pose))

    def to_dict(self) -> dict[str, Any]:
        """A JSON-safe description: ``kind``, ``name``, ``pose`` and the kind's dimensions."""
        d: dict[str, Any] = {"kind": self.kind, "name": self.name,
                             "pose": [float(v) for v in self.pose]}
        if self.size is not None:
            d["size"] = [float(v) for v in self.size]
        if self.radius is not None:
            d["radius"] = float(self.radius)
        if self.length is not None:
            d["length"] = float(self.length)
        if self.file is not None:
            d["file"] = str(self.file)
            d["scale"] = float(self.scale)
        if self.support:
            d["support"] = True
        return d


def _shape_from_table(kind: str, doc: Any, where: str, default_name: str,
                      base_dir: Path | None, *, extra_ok: Sequence[str] = ()) -> Shape:
    """One ``[[kind]]`` table → a :class:`Shape` (pose as given, i.e. in the table's frame)."""
    if not isinstance(doc, Mapping):
        raise SceneError(f"{where}: must be a table of keys, got {show(doc)}")
    required, optional = _SHAPE_KEYS[kind]
    known = (*required, *optional, *extra_ok)
    unknown = sorted(set(doc) - set(known))
    if unknown:
        raise SceneError(f"{where}.{unknown[0]}: unknown key for a {kind}; "
                         f"keys: {', '.join(known)}")
    for k in required:
        if k not in doc:
            raise SceneError(f"{where}.{k}: missing (a {kind} needs {', '.join(required)})")
    name = _name(doc["name"], f"{where}.name") if "name" in doc else default_name
    pose = check_pose(doc["pose"], f"{where}.pose")
    kw: dict[str, Any] = {}
    if kind == "box":
        kw["size"] = _size(doc["size"], f"{where}.size")
    if kind in ("cylinder", "sphere", "capsule"):
        kw["radius"] = _positive(doc["radius"], f"{where}.radius")
    if kind in ("cylinder", "capsule"):
        kw["length"] = _positive(doc["length"], f"{where}.length")
    if kind == "mesh":
        kw["file"] = _mesh_file(doc["file"], f"{where}.file", base_dir)
        if "scale" in doc:
            kw["scale"] = _positive(doc["scale"], f"{where}.scale", "a positive number")
    if "support" in doc:
        if not isinstance(doc["support"], bool):
            raise SceneError(f"{where}.support: must be true or false, got {show(doc['support'])}")
        kw["support"] = doc["support"]
    return Shape(kind=kind, pose=pose, name=name, **kw)


@dataclass(frozen=True, eq=False)
class Scene:
    """A planning scene in the world frame: a table top, obstacles and the grasped object.

    Attributes
    ----------
    table : float or None
        The height of a table top [m]: a box under the whole workspace whose top is at this
        height (the links fixed to the robot's base may touch it). ``None``: no table.
    obstacles : tuple of Shape
        Shapes no robot link may touch.
    object : tuple of Shape
        The grasped object's shapes (world frame): only the fingers may touch them, and they
        may sink into them by at most the checker's ``max_finger_penetration``.
    source : str
        Where the scene came from (a file name), used in messages.
    object_pose : ndarray of shape (7,) or None
        The object frame in the world that :meth:`with_object` / :meth:`with_object_mesh`
        placed the object at (None when the object shapes were given directly); it lets a
        checker move the object (``CollisionChecker.set_object_pose``).
    """

    table: float | None = None
    obstacles: tuple[Shape, ...] = ()
    object: tuple[Shape, ...] = field(default=())
    source: str = "<scene>"
    object_pose: NDArray[np.float64] | None = None

    def __post_init__(self):
        if self.table is not None:
            if not is_number(self.table) or not math.isfinite(self.table):
                raise SceneError(f"{self.source}: table: must be a height [m], "
                                 f"got {show(self.table)}")
            object.__setattr__(self, "table", float(self.table))
        for what in ("obstacles", "object"):  # each bounded (the object: a model's geometry)
            n = len(getattr(self, what))
            if n > MAX_SHAPES:
                raise SceneError(f"{self.source}: {n} shapes; a scene holds at most "
                                 f"{MAX_SHAPES} ({what})")
        for what in ("obstacles", "object"):
            shapes = tuple(getattr(self, what))
            for s in shapes:
                if not isinstance(s, Shape):
                    raise SceneError(f"{self.source}: {what}: expected Shape, got {s!r}")
            object.__setattr__(self, what, shapes)
        if self.object_pose is not None:
            object.__setattr__(self, "object_pose", check_pose(
                np.asarray(self.object_pose, dtype=float).tolist(), f"{self.source}: object_pose"))

    def __eq__(self, other: builtins.object) -> bool:  # `object` is a field here
        return isinstance(other, Scene) and self.to_dict() == other.to_dict()

    def __hash__(self) -> int:
        return hash(repr(self.to_dict()))

    # ------------------------------------------------------------------------ construction
    @classmethod
    def load(cls, path: str | os.PathLike) -> Scene:
        """Read a scene TOML file (mesh files are relative to its folder).

        Raises
        ------
        SceneError
            Naming the file and the key.
        """
        from graspplan._io import parse_toml, read_input_text

        p = Path(path)
        src = str(path)
        text, _ = read_input_text(p, SceneError, max_bytes=MAX_SCENE_BYTES,
                                  missing="scene file not found", label=src,
                                  hint="; a scene file is UTF-8 TOML")
        doc = parse_toml(text, SceneError, src)
        return cls.from_dict(doc, source=src, base_dir=p.resolve().parent)

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any], *, source: str = "<dict>",
                  base_dir: str | os.PathLike | None = None) -> Scene:
        """A scene from the parsed TOML document (``table`` and ``[[kind]]`` arrays).

        Parameters
        ----------
        doc : mapping
            ``{"table": z, "box": [{...}, ...], "cylinder": [...], ...}``.
        source : str
            Named in error messages.
        base_dir : path, optional
            Folder that relative mesh files are resolved against (default: the working folder).
        """
        if not isinstance(doc, Mapping):
            raise SceneError(f"{source}: a scene is a table of keys, got {show(doc)}")
        unknown = sorted(set(doc) - set(_TOP_KEYS))
        if unknown:
            raise SceneError(f"{source}: {unknown[0]}: unknown key; "
                             f"keys: {', '.join(_TOP_KEYS)}")
        table = doc.get("table")
        if table is not None and (not is_number(table) or not math.isfinite(table)):
            raise SceneError(f"{source}: table: must be a height [m], got {show(table)}")
        bd = Path(base_dir) if base_dir is not None else None
        for kind in SHAPE_KINDS:
            items = doc.get(kind, [])
            if isinstance(items, Mapping):
                raise SceneError(f"{source}: {kind}: must be an array of tables "
                                 f"([[{kind}]]), got a single table ([{kind}])")
            if not isinstance(items, (list, tuple)):
                raise SceneError(f"{source}: {kind}: must be an array of tables "
                                 f"([[{kind}]]), got {show(items)}")
        n = sum(len(doc.get(kind, ())) for kind in SHAPE_KINDS)
        if n > MAX_SHAPES:  # before any shape is built
            raise SceneError(f"{source}: {n} shapes; a scene holds at most {MAX_SHAPES}")
        shapes = []
        first: dict[str, str] = {}  # name -> the entry that used it first
        for kind in SHAPE_KINDS:
            for i, item in enumerate(doc.get(kind, [])):
                where = f"{source}: {kind}[{i}]"
                shape = _shape_from_table(kind, item, where, f"{kind}[{i}]", bd)
                if shape.name == "table":
                    raise SceneError(f"{source}: name: 'table' is reserved for the table top "
                                     f"({kind}[{i}])")
                if shape.name in first:
                    raise SceneError(f"{source}: name: {shape.name!r} is used by more than one "
                                     f"shape ({first[shape.name]} and {kind}[{i}])")
                first[shape.name] = f"{kind}[{i}]"
                shapes.append(shape)
        return cls(table=None if table is None else float(table), obstacles=tuple(shapes),
                   source=source)

    # ------------------------------------------------------------------------ edits
    def with_table(self, z: float | None) -> Scene:
        """The scene with the table top at ``z`` [m] (``None``: no table)."""
        return replace(self, table=z)

    def with_obstacles(self, shapes: Sequence[Shape]) -> Scene:
        """The scene with ``shapes`` added to its obstacles."""
        return replace(self, obstacles=(*self.obstacles, *shapes))

    def with_object(self, geometry: Sequence[Mapping[str, Any]] | None,
                    object_pose: ArrayLike) -> Scene:
        """The scene with the grasped object replaced by a model file's ``geometry``.

        Parameters
        ----------
        geometry : sequence of dict
            The model file's ``geometry`` list: ``{"shape": "box", "size": [...], "pose": [...]}``,
            ``{"shape": "cylinder", "radius": r, "length": l, "pose": [...]}`` (axis: the local z
            axis, as the viewer draws it), ``{"shape": "sphere", "radius": r}``, also
            ``"capsule"``; ``pose`` (object frame, default identity), optional ``name`` and
            ``color`` (ignored).
        object_pose : array_like of shape (7,)
            The object frame in the world ``[x y z qw qx qy qz]``.

        Raises
        ------
        SceneError
            Naming ``geometry[i].key``.
        """
        T_wo = check_pose(np.asarray(object_pose, dtype=float).tolist()
                     if isinstance(object_pose, np.ndarray) else object_pose,
                     f"{self.source}: object_pose")
        if geometry is None:
            geometry = []
        if isinstance(geometry, (str, bytes, Mapping)) or not isinstance(geometry, Sequence):
            raise SceneError(f"geometry: must be a list of shapes, got {show(geometry)}")
        shapes = []
        for i, prim in enumerate(geometry):
            where = f"geometry[{i}]"
            if not isinstance(prim, Mapping):
                raise SceneError(f"{where}: must be a table of keys, got {show(prim)}")
            kind = prim.get("shape")
            if kind not in ("box", "cylinder", "sphere", "capsule"):
                raise SceneError(f"{where}.shape: unknown shape {kind!r}; "
                                 "choose box, cylinder, sphere or capsule")
            doc = {k: v for k, v in prim.items() if k not in ("shape", "color")}
            if "support" in doc:
                raise SceneError(f"{where}.support: the grasped object cannot support the robot")
            doc.setdefault("pose", list(_IDENTITY))
            s = _shape_from_table(kind, doc, where, f"object[{i}]", None)
            shapes.append(s.moved(T_wo))
        return replace(self, object=tuple(shapes), object_pose=T_wo)

    def with_object_mesh(self, file: str | os.PathLike, object_pose: ArrayLike, *,
                         scale: float = 1.0) -> Scene:
        """The scene with the grasped object replaced by a mesh (OBJ / STL) at ``object_pose``.

        The mesh's vertices are in the object frame (times ``scale``).
        """
        T_wo = check_pose(np.asarray(object_pose, dtype=float).tolist()
                     if isinstance(object_pose, np.ndarray) else object_pose, "object_pose")
        path = _mesh_file(file, "object mesh", None)
        sc = _positive(scale, "object mesh scale", "a positive number")
        return replace(self, object=(Shape("mesh", T_wo, "object", file=path, scale=sc),),
                       object_pose=T_wo)

    # ------------------------------------------------------------------------ export
    def to_dict(self) -> dict[str, Any]:
        """A JSON-safe description: ``table``, ``obstacles`` and ``object`` (lists of shapes)."""
        return {"source": self.source, "table": self.table,
                "obstacles": [s.to_dict() for s in self.obstacles],
                "object": [s.to_dict() for s in self.object],
                "object_pose": None if self.object_pose is None
                else [float(v) for v in self.object_pose]}


def load_scene(path: str | os.PathLike) -> Scene:
    """:meth:`Scene.load`."""
    return Scene.load(path)
