"""The work behind ``graspplan serve``'s endpoints, without any web framework.

An :class:`Engine` holds the grasp menu and the robots, loaded once, and answers one request at
a time with the command line's ``--json`` objects (plain, JSON-safe dicts). It is **not**
thread-safe: a :class:`~graspplan.robot.Robot` carries one ``pin.Data`` and its base pose, and a
:class:`~graspplan.selector.GraspSelector` keeps per-call state. The service therefore gives every
worker process (or, with ``--workers 0``, every thread) an engine of its own; the menu is only
read once its outlier thresholds are computed (:meth:`Engine.load` does that), so threads may
share it.

Validation is graspplan's own (``check_target``, ``parse_pose``, ``Robot.check_q``, the menu's
lookups); every :class:`~graspplan.errors.InputError` leaves as a :class:`FieldError` naming the
request field it is about.
"""

from __future__ import annotations

import math
import os
import sys
from collections import OrderedDict
from collections.abc import Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from graspplan.errors import GraspPlanError, InputError
from graspplan.menu import GraspMenu, poses_to_object, poses_to_world
from graspplan.model import summarize_cluster
from graspplan.quaternion import parse_pose

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - python 3.10
    import tomli as tomllib

__all__ = ["FieldError", "Engine", "empty_scene", "scene_from_request", "scene_from_file",
           "scene_info", "MESH_SUFFIXES"]

#: Mesh files a scene may name.
MESH_SUFFIXES = (".obj", ".stl")
_IDENTITY = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
_SHAPE_KEYS = {"box": ("size",), "cylinder": ("radius", "length"), "capsule": ("radius", "length"),
               "sphere": ("radius",), "mesh": ("file",)}


class FieldError(InputError):
    """An :class:`InputError` about one request field (``field`` is None for the whole body)."""

    def __init__(self, field: str | None, message: str):
        self.field = field
        super().__init__(message)

    def __reduce__(self):  # picklable across the worker processes
        return (FieldError, (self.field, str(self)))


@contextmanager
def field(name: str | None):
    """Turn an InputError raised inside into a :class:`FieldError` about ``name``."""
    try:
        yield
    except FieldError:
        raise
    except InputError as e:
        msg = str(e)
        if name is not None and not msg.startswith(name):
            msg = f"{name}: {msg}"
        raise FieldError(name, msg) from None


def pose(value: Any, name: str) -> np.ndarray:
    """A pose (7,) from a list of 7 numbers or the CLI's ``"x y z qw qx qy qz"`` string."""
    from graspplan.robot.ik import check_target

    with field(name):
        if isinstance(value, str):
            return parse_pose(value, what=name)
        if not isinstance(value, (list, tuple)) or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            raise InputError("expected 7 numbers [x y z qw qx qy qz] (m, wxyz quaternion)")
        return check_target(value, what=name)


def _floats(a) -> list:
    return [_num(x) for x in np.asarray(a, float).ravel()]


def _num(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def _clusters(value) -> list[str] | None:
    if value is None:
        return None
    return [value] if isinstance(value, str) else list(value)


# ------------------------------------------------------------------------------------- scene
def empty_scene() -> dict:
    """The scene of a server started without ``--scene``: no table, no obstacles."""
    return {"table": None, "obstacles": [], "version": 0}


def _shape(doc: dict, where: str, *, mesh_dir: Path | None, base_dir: Path | None) -> dict:
    """One validated obstacle (a dict of plain values; a mesh's ``file`` resolved absolute)."""
    kind = doc.get("kind")
    if kind not in _SHAPE_KEYS:
        raise FieldError(f"{where}.kind", f"{where}.kind: one of {', '.join(_SHAPE_KEYS)}, "
                                          f"got {kind!r}")
    out = {"kind": kind, "name": doc.get("name") or where,
           "pose": [float(v) for v in pose(doc.get("pose"), f"{where}.pose")]}
    for key in _SHAPE_KEYS[kind]:
        if doc.get(key) is None:
            raise FieldError(f"{where}.{key}", f"{where}.{key}: required for a {kind}")
    if kind == "box":
        size = doc["size"]
        if (not isinstance(size, (list, tuple)) or len(size) != 3
                or not all(isinstance(v, (int, float)) and math.isfinite(v) and v > 0
                           for v in size)):
            raise FieldError(f"{where}.size", f"{where}.size: 3 positive extents [m], got {size!r}")
        out["size"] = [float(v) for v in size]
    for key in ("radius", "length"):
        if key in _SHAPE_KEYS[kind]:
            v = doc[key]
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise FieldError(f"{where}.{key}", f"{where}.{key}: a positive length [m], "
                                                   f"got {v!r}")
            out[key] = float(v)
    if kind == "mesh":
        out["file"] = str(_mesh_file(doc["file"], f"{where}.file", mesh_dir, base_dir))
        scale = doc.get("scale", 1.0)
        if not (isinstance(scale, (int, float)) and math.isfinite(scale) and scale > 0):
            raise FieldError(f"{where}.scale", f"{where}.scale: a positive factor, got {scale!r}")
        out["scale"] = float(scale)
    return out


def _mesh_file(name, where: str, mesh_dir: Path | None, base_dir: Path | None) -> Path:
    """A mesh file: from the server's own scene file (``base_dir``: its folder, any path), or a
    plain file name inside the allow-listed ``mesh_dir`` (a request never names a path)."""
    if not isinstance(name, str) or not name:
        raise FieldError(where, f"{where}: a mesh file name, got {name!r}")
    if base_dir is not None:
        p = (base_dir / name).resolve()
    else:
        if mesh_dir is None:
            raise FieldError(where, f"{where}: mesh obstacles from a request need the server's "
                                    f"--mesh-dir (a folder of allowed meshes)")
        if name != os.path.basename(name) or name in (".", "..") or "\\" in name:
            raise FieldError(where, f"{where}: a file name in the server's mesh folder, not a "
                                    f"path: {name!r}")
        root = mesh_dir.resolve()
        p = (root / name).resolve()
        if p.parent != root:
            raise FieldError(where, f"{where}: {name!r} is not in the server's mesh folder")
    if p.suffix.lower() not in MESH_SUFFIXES:
        raise FieldError(where, f"{where}: a mesh is {' or '.join(MESH_SUFFIXES)}, got {name!r}")
    if not p.is_file():
        raise FieldError(where, f"{where}: no mesh file {name!r}")
    return p


def scene_from_request(doc: dict, *, mesh_dir: Path | None, version: int) -> dict:
    """A validated scene from a ``POST /scene`` body (``table``, ``obstacles``)."""
    table = doc.get("table")
    if table is not None and not math.isfinite(table):
        raise FieldError("table", f"table: a finite height [m], got {table!r}")
    obstacles = [_shape(o, f"obstacles[{i}]", mesh_dir=mesh_dir, base_dir=None)
                 for i, o in enumerate(doc.get("obstacles") or [])]
    return {"table": None if table is None else float(table), "obstacles": obstacles,
            "version": int(version)}


def scene_from_file(path) -> dict:
    """A scene from a TOML file: ``table = Z`` and ``[[box]] size``, ``[[cylinder]]`` /
    ``[[capsule]] radius length``, ``[[sphere]] radius``, ``[[mesh]] file scale`` tables, each
    with ``pose`` (7 numbers or ``"x y z qw qx qy qz"``, world) and an optional ``name``.
    Mesh files are relative to the scene file's folder.

    Raises
    ------
    InputError
        Naming the file and the key.
    """
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as e:
        raise InputError(f"{path}: cannot read the scene file: {e.strerror}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise InputError(f"{path}: not valid TOML: {e}") from None
    unknown = set(doc) - {"table", *_SHAPE_KEYS}
    if unknown:
        raise InputError(f"{path}: unknown key(s) {', '.join(sorted(unknown))}; a scene has "
                         f"table and [[{']], [['.join(_SHAPE_KEYS)}]]")
    table = doc.get("table")
    if table is not None and not (isinstance(table, (int, float)) and math.isfinite(table)):
        raise InputError(f"{path}: table: a finite height [m], got {table!r}")
    obstacles = []
    for kind in _SHAPE_KEYS:
        entries = doc.get(kind, [])
        if not isinstance(entries, list):
            raise InputError(f"{path}: {kind}: use [[{kind}]] tables")
        for i, e in enumerate(entries):
            if not isinstance(e, dict):
                raise InputError(f"{path}: {kind}[{i}]: a table, got {e!r}")
            try:
                obstacles.append(_shape({**e, "kind": kind, "name": e.get("name") or
                                         f"{kind}[{i}]"}, f"{kind}[{i}]", mesh_dir=None,
                                        base_dir=path.parent))
            except InputError as err:
                raise InputError(f"{path}: {err}") from None
    return {"table": None if table is None else float(table), "obstacles": obstacles,
            "version": 0}


def scene_info(scene: dict) -> dict:
    """What a /select or /reach answer says about the scene it used."""
    return {"table": scene["table"], "obstacles": len(scene["obstacles"]),
            "version": scene["version"],
            # today's selector knows only a table height (its ``floor``); obstacles are stored
            # and served, and checked once the collision-aware selector is in
            "collision_checked": False}


def public_scene(scene: dict) -> dict:
    """The scene as ``GET /scene`` shows it: mesh files by name only (no server paths)."""
    obs = [{**o, "file": Path(o["file"]).name} if o["kind"] == "mesh" else dict(o)
           for o in scene["obstacles"]]
    return {"table": scene["table"], "obstacles": obs, "version": scene["version"]}


# ------------------------------------------------------------------------------------ engine
class Engine:
    """The menu and the robots of one worker, answering requests one at a time.

    Parameters
    ----------
    menu : GraspMenu
        Shared read-only between engines of one process (its thresholds computed).
    robots : sequence of str
        Robot names or ``.toml`` paths (the server's ``--robot``); requests name them by
        ``Robot.name`` only.
    selector_cache : int
        Selectors kept per engine (one per robot, object, base, table and pre-grasp offset).
    """

    def __init__(self, menu: GraspMenu, robots: Sequence[str], *, selector_cache: int = 32):
        from graspplan.robot import load_robot

        self.menu = menu
        self.robots = {}
        for r in robots:
            robot = load_robot(r)
            self.robots.setdefault(robot.name, robot)
        if not self.robots:
            raise InputError("the service needs at least one robot")
        self._selectors: OrderedDict = OrderedDict()
        self._cache_size = int(selector_cache)

    @classmethod
    def load(cls, models, robots: Sequence[str], **kwargs) -> Engine:
        """Load the menu (a model file or folder) and the robots; warm the menu's thresholds."""
        return cls(load_menu(models), robots, **kwargs)

    # ------------------------------------------------------------------ lookups
    def _object(self, name: str | None) -> str:
        with field("object"):
            return self.menu.model(name).object

    def _robot(self, name: str | None):
        if name is None:
            return next(iter(self.robots.values()))
        try:
            return self.robots[name]
        except KeyError:
            raise FieldError("robot", f"robot: {name!r} is not served here; available: "
                                      f"{', '.join(self.robots)}") from None

    def _check_clusters(self, obj: str, clusters) -> list[str] | None:
        clusters = _clusters(clusters)
        if clusters is not None:
            names = self.menu.cluster_names(obj)
            for c in clusters:
                if c not in names:
                    raise FieldError("clusters", f"clusters: {obj} has no cluster {c!r}; "
                                                 f"available: {', '.join(names)}")
        return clusters

    def model_file(self, obj: str) -> str:
        """The model's file name (never the server's path)."""
        return Path(self.menu.model(obj).source).name

    # ------------------------------------------------------------------ menu endpoints
    def objects(self, req=None, scene=None) -> dict:
        return {"objects": [{"object": o, "model": self.model_file(o),
                             "clusters": self.menu.cluster_names(o)}
                            for o in self.menu.objects]}

    def clusters(self, req: dict, scene=None) -> dict:
        obj = self._object(req.get("object"))
        return {"object": obj, "file": self.model_file(obj), "clusters":
                [summarize_cluster(c) for c in self.menu.model(obj).clusters]}

    def sample(self, req: dict, scene=None) -> dict:
        obj = self._object(req.get("object"))
        clusters = self._check_clusters(obj, req.get("clusters"))
        with field("n"):
            poses, names = self.menu.sample(int(req.get("n", 10)),
                                            np.random.default_rng(req.get("seed", 0)),
                                            clusters=clusters, obj=obj)
        frame = "object"
        if req.get("object_pose") is not None:
            poses = poses_to_world(poses, pose(req["object_pose"], "object_pose"))
            frame = "world"
        return {"object": obj, "frame": frame, "poses": [_floats(p) for p in poses],
                "clusters": [str(n) for n in names]}

    def classify(self, req: dict, scene=None) -> dict:
        obj = self._object(req.get("object"))
        rows = req.get("poses")
        if not isinstance(rows, list) or not rows:
            raise FieldError("poses", "poses: a non-empty list of poses [x y z qw qx qy qz]")
        for i, r in enumerate(rows):
            if not isinstance(r, (list, tuple)) or len(r) != 7:
                raise FieldError("poses", f"poses[{i}]: expected 7 numbers [x y z qw qx qy qz]")
        X = np.asarray(rows, dtype=float)
        with field("poses"):
            from graspplan.learn.mixture import check_poses

            X = check_poses(X, what="poses")
        if req.get("object_pose") is not None:
            X = poses_to_object(X, pose(req["object_pose"], "object_pose"))
        with field("poses"):
            c = self.menu.classify(X, obj)
        return {"object": obj, "names": list(c.names), "labels": [str(x) for x in c.labels],
                "posterior": [_floats(p) for p in c.posterior],
                "log_density": _floats(c.log_density),
                "inside": [[bool(b) for b in row] for row in c.inside]}

    # ------------------------------------------------------------------ robot endpoints
    def _selector(self, robot, obj: str, offset: float, floor: float | None):
        from graspplan.selector import GraspSelector

        key = (robot.name, obj, tuple(robot.base.tolist()), offset, floor)
        sel = self._selectors.get(key)
        if sel is None:  # its reach sphere is centred on the base at construction
            sel = GraspSelector(self.menu, robot, obj=obj, pregrasp_offset=offset, floor=floor)
            self._selectors[key] = sel
            while len(self._selectors) > self._cache_size:
                self._selectors.popitem(last=False)
        else:
            self._selectors.move_to_end(key)
        return sel

    def _setup(self, req: dict, scene: dict | None):
        """The robot (its base set from the request), the table height and the scene used."""
        robot = self._robot(req.get("robot"))
        base = _IDENTITY if req.get("base") is None else pose(req["base"], "base")
        with field("base"):
            robot.base = base
        scene = scene if (scene is not None and req.get("scene", True)) else empty_scene()
        table = req.get("table")
        if table is not None:
            if not (isinstance(table, (int, float)) and math.isfinite(table)):
                raise FieldError("table", f"table: a finite height [m], got {table!r}")
            table = float(table)
        else:
            table = scene["table"]
        return robot, table, scene

    def _select(self, req: dict, robot, table):
        obj = self._object(req.get("object"))
        obj_pose = pose(req.get("object_pose"), "object_pose")
        clusters = self._check_clusters(obj, req.get("clusters"))
        offset = float(req.get("pregrasp_offset", 0.10))
        if not (math.isfinite(offset) and offset >= 0):
            raise FieldError("pregrasp_offset", f"pregrasp_offset: must be >= 0 m, got {offset}")
        qc = None
        if req.get("q_current") is not None:
            with field("q_current"):
                qc = robot.check_q(req["q_current"], what="q_current", within_limits=True)
        sel = self._selector(robot, obj, offset, table)
        with field(None):
            res = sel.select(obj_pose, clusters=clusters,
                             n_candidates=int(req.get("candidates", 32)), q_current=qc,
                             rng=np.random.default_rng(req.get("seed", 0)))
        return obj, obj_pose, res

    def select(self, req: dict, scene: dict | None = None) -> dict:
        """``graspplan select … --json``'s object (plus ``scene``)."""
        robot, table, scene = self._setup(req, scene)
        obj, obj_pose, res = self._select(req, robot, table)
        return {"model": self.model_file(obj), "object": obj, "robot": robot.name,
                "object_pose": _floats(obj_pose), "base": _floats(robot.base),
                **res.to_dict(top=int(req.get("n", 5))), "scene": scene_info(scene)}

    def reach(self, req: dict, scene: dict | None = None) -> dict:
        """``graspplan reach … --json``'s object (plus ``scene``)."""
        from graspplan.robot.reach import reach

        robot, table, scene = self._setup(req, scene)
        has_target = req.get("target") is not None
        if has_target and req.get("object_pose") is not None:
            raise FieldError("target", "target: give either target or object_pose, not both")
        if has_target:
            target = pose(req["target"], "target")
            source = {"source": "target"}
        elif req.get("object_pose") is not None:
            obj, obj_pose, res = self._select(req, robot, table)
            if res.best is None:
                reasons = "; ".join(f"{k}: {v}" for k, v in res.unreachable.items())
                raise GraspPlanError(f"no reachable grasp of {obj} for the object at "
                                     f"{_floats(obj_pose)}: {reasons}")
            target = res.best.grasp_pose
            source = {"source": "model", "model": self.model_file(obj), "object": obj,
                      "object_pose": _floats(obj_pose), "selected": res.best.to_dict(),
                      "candidates": len(res.candidates)}
        else:
            raise FieldError("target", 'target: reach needs a target, or an object_pose (and '
                                       'object) whose best reachable grasp is reached')
        q0 = None
        if req.get("q0") is not None:
            with field("q0"):
                q0 = robot.check_q(req["q0"], what="q0", within_limits=True)
        rate = float(req.get("rate", 500.0))
        if not (math.isfinite(rate) and rate > 0):
            raise FieldError("rate", f"rate: must be a positive number of Hz, got {rate}")
        with field(None):
            rep = reach(robot, target, q0=q0, rate=rate,
                        pregrasp_offset=float(req.get("pregrasp_offset", 0.10)),
                        rng=np.random.default_rng(req.get("seed", 0)))
        return {"robot": robot.name, "target": _floats(target), **source,
                **rep.to_dict(include_trajectory=bool(req.get("trajectory", False))),
                "scene": scene_info(scene)}


def load_menu(models) -> GraspMenu:
    """The menu of a model file or folder, with every object's outlier thresholds computed (so
    that it is only read afterwards)."""
    menu = GraspMenu.load(models)
    for obj in menu.objects:
        menu.classify(np.array([[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]]), obj)
    return menu
