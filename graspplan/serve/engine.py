"""The work behind ``graspplan serve``'s endpoints, without any web framework.

An :class:`Engine` holds the grasp menu and the robots, loaded once, and answers one request at
a time with the command line's ``--json`` objects (plain, JSON-safe dicts). It is **not**
thread-safe: a :class:`~graspplan.robot.Robot` carries one ``pin.Data`` and its base pose, which
each request sets. The service therefore gives every worker process (or, with ``--workers 0``,
every thread) an engine of its own; the menu is only read once its outlier thresholds are
computed (:meth:`Engine.load` does that), so threads may share it. An engine's selectors keep
their collision checker between requests (one per thread, re-posed for each request's object
pose, answering as a fresh one would: see :mod:`graspplan.selector`).

The select-then-reach flow is :mod:`graspplan.engine`'s (the command line's and the demo's
too); validation is graspplan's own (:func:`graspplan.engine.check_pose`,
:func:`graspplan.engine.check_pregrasp_offset`, ``Robot.check_q``, the menu's lookups); every
:class:`~graspplan.errors.InputError` leaves as a :class:`FieldError` naming the request field
it is about.
"""

from __future__ import annotations

import math
import os
import re
from collections import OrderedDict
from collections.abc import Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from graspplan import engine as flow
from graspplan.errors import InputError
from graspplan.menu import GraspMenu, poses_to_object, poses_to_world
from graspplan.model import summarize_cluster

if TYPE_CHECKING:
    from graspplan.robot import Robot

__all__ = ["FieldError", "Engine", "empty_scene", "scene_from_request", "scene_from_file",
           "scene_state", "public_scene", "load_menu", "MESH_SUFFIXES"]

#: Mesh files a scene may name.
MESH_SUFFIXES = (".obj", ".stl")
_IDENTITY = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)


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
    """A pose (7,) from a list of 7 numbers or the CLI's ``"x y z qw qx qy qz"`` string
    (:func:`graspplan.engine.check_pose`), as a :class:`FieldError` about ``name``.
    """
    with field(name):
        return flow.check_pose(value, what=name)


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
    """The scene of a server started without ``--scene``: no table, no obstacles (version 0).

    The service's scene is ``{"scene": graspplan.scene.Scene, "version": int}``; a version is
    never changed, only replaced (``POST /scene``), so it can key caches.
    """
    from graspplan.scene import Scene

    return {"scene": Scene(), "version": 0}


def scene_from_file(path) -> dict:
    """The server's scene from its ``--scene`` TOML file (``docs/scene-format.md``; meshes
    relative to the file). Raises :class:`~graspplan.errors.SceneError` naming file and key.
    """
    from graspplan.scene import Scene

    return {"scene": Scene.load(path), "version": 0}


def _mesh_file(name, where: str, mesh_dir: Path | None) -> Path:
    """A mesh of a request: a plain file name inside the allow-listed ``mesh_dir`` (a request
    never names a path).
    """
    if not isinstance(name, str) or not name:
        raise FieldError(where, f"{where}: a mesh file name, got {name!r}")
    if mesh_dir is None:
        raise FieldError(where, f"{where}: mesh obstacles from a request need the server's "
                                f"--mesh-dir (a folder of allowed meshes)")
    if "\0" in name:
        raise FieldError(where, f"{where}: not a file name (it holds a NUL byte): {name!r}")
    if name != os.path.basename(name) or name in (".", "..") or "\\" in name:
        raise FieldError(where, f"{where}: a file name in the server's mesh folder, not a "
                                f"path: {name!r}")
    try:
        root = mesh_dir.resolve()
        p = (root / name).resolve()
    except (RuntimeError, OSError) as e:  # a symlink loop (RuntimeError before Python 3.13)
        raise FieldError(where, f"{where}: {name!r} cannot be resolved (a symlink loop?): "
                                f"{getattr(e, 'strerror', None) or e}") from None
    if p.parent != root:
        raise FieldError(where, f"{where}: {name!r} is not in the server's mesh folder")
    if p.suffix.lower() not in MESH_SUFFIXES:
        raise FieldError(where, f"{where}: a mesh is {' or '.join(MESH_SUFFIXES)}, got {name!r}")
    if not p.exists():
        raise FieldError(where, f"{where}: no mesh file {name!r} in the server's mesh folder")
    from graspplan._io import check_input_file

    with field(where):  # a FIFO, a device, a folder: refused before it is opened
        check_input_file(p, label=f"{where}: {name!r}")
    return p


_WHERE = re.compile(r"^(obstacles\[\d+\](?:\.\w+)?)")


def _obstacle_error(e: Exception, where: str, kind: str) -> FieldError:
    """A SceneError about ``{kind: [item]}`` as a FieldError about ``where`` (its key)."""
    msg = str(e).replace(f"{where}: {kind}[0]", where, 1).replace(f"{where}: name:",
                                                                  f"{where}.name:", 1)
    m = _WHERE.match(msg)
    return FieldError(m.group(1) if m else where, msg)


def scene_from_request(doc: dict, *, mesh_dir: Path | None, version: int) -> dict:
    """A validated scene from a ``POST /scene`` body (``table``, ``obstacles``): each obstacle
    goes through :meth:`graspplan.scene.Scene.from_dict` (its checks and messages), with the
    field named ``obstacles[i].key``; mesh files only by name from ``mesh_dir``.
    """
    from graspplan.errors import SceneError
    from graspplan.scene import Scene

    table = doc.get("table")
    if table is not None and not math.isfinite(table):
        raise FieldError("table", f"table: a finite height [m], got {table!r}")
    shapes = []
    names: dict[str, int] = {}  # obstacle name -> its index
    for i, o in enumerate(doc.get("obstacles") or []):
        where, kind = f"obstacles[{i}]", o.get("kind")
        item = {k: o[k] for k in ("pose", "name", "size", "radius", "length", "file", "scale")
                if o.get(k) is not None}
        item.setdefault("name", where)
        if isinstance(item.get("pose"), str):  # the CLI's "x y z qw qx qy qz" form
            item["pose"] = pose(item["pose"], f"{where}.pose").tolist()
        if kind == "mesh" and "file" in item:
            item["file"] = str(_mesh_file(item["file"], f"{where}.file", mesh_dir))
        try:
            shape = Scene.from_dict({kind: [item]}, source=where).obstacles[0]
        except SceneError as e:
            raise _obstacle_error(e, where, kind) from None
        if shape.name in names:
            raise FieldError(f"{where}.name", f"{where}.name: {shape.name!r} is already the "
                                              f"name of obstacles[{names[shape.name]}]")
        names[shape.name] = i
        shapes.append(shape)
    scene = Scene(table=None if table is None else float(table), obstacles=tuple(shapes),
                  source="POST /scene")
    return {"scene": scene, "version": int(version)}


def public_scene(d: dict) -> dict:
    """A scene's ``to_dict()`` with mesh files by name only (never the server's paths)."""
    out = dict(d)
    for key in ("obstacles", "object"):
        if key in out:
            out[key] = [{**s, "file": Path(s["file"]).name} if s.get("file") else s
                        for s in out[key]]
    return out


def scene_state(ctx: dict) -> dict:
    """What ``GET /scene`` shows: table, obstacles (meshes by name), version."""
    d = public_scene(ctx["scene"].to_dict())
    return {"table": d["table"], "obstacles": d["obstacles"], "version": ctx["version"]}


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
        Selectors and collision checkers kept per engine (one per robot, object, pre-grasp
        offset, scene version and table height).
    """

    def __init__(self, menu: GraspMenu, robots: Sequence[str], *, selector_cache: int = 32):
        from graspplan.robot import load_robot

        self.menu = menu
        self.robots: dict[str, Robot] = {}  # by Robot.name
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
        """The menu's objects, each with its model file name and cluster names (GET /objects)."""
        return {"objects": [{"object": o, "model": self.model_file(o),
                             "clusters": self.menu.cluster_names(o)}
                            for o in self.menu.objects]}

    def clusters(self, req: dict, scene=None) -> dict:
        """One object's clusters (GET /objects/NAME/clusters), with its model's file name: a
        :func:`~graspplan.model.summarize_cluster` row each (mean and spread in m).
        """
        obj = self._object(req.get("object"))
        return {"object": obj, "file": self.model_file(obj), "clusters":
                [summarize_cluster(c) for c in self.menu.model(obj).clusters]}

    def sample(self, req: dict, scene=None) -> dict:
        """``n`` grasp poses (n, 7) drawn from the object's clusters by weight, with each one's
        cluster name; in the world frame when the request gives ``object_pose``.
        """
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
        """Which grasp each hand pose (n, 7) is: labels, posterior (n, m), log_density (n,) and
        inside (n, m) over the object's m clusters.
        """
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
    def _cached(self, key, make):
        hit = self._selectors.get(key)
        if hit is None:
            hit = self._selectors[key] = make()
            while len(self._selectors) > self._cache_size:
                self._selectors.popitem(last=False)
        else:
            self._selectors.move_to_end(key)
        return hit

    def _selector(self, robot, obj: str, offset: float, ctx: dict, table: float | None):
        """The selector of a robot, object, pre-grasp offset and scene (version, table)."""
        key = ("selector", robot.name, tuple(robot.base), obj, offset, ctx["version"], table)
        return self._cached(key, lambda: flow.make_selector(self.menu, robot, obj=obj,
                                                            scene=ctx["scene"], table=table,
                                                            pregrasp_offset=offset))

    def _checker(self, robot, ctx: dict, table: float | None):
        """The collision checker of a robot at its base in a scene."""
        from graspplan.robot.collision import CollisionChecker

        scene = ctx["scene"] if table is None else ctx["scene"].with_table(table)
        key = ("checker", robot.name, tuple(robot.base), ctx["version"], table)
        return self._cached(key, lambda: CollisionChecker(robot, scene))

    def _setup(self, req: dict, scene: dict | None):
        """The robot (its base set from the request), the scene context and a table override."""
        base = _IDENTITY if req.get("base") is None else pose(req["base"], "base")
        with field("base"):  # the request's own robot: a worker's robots never move
            robot = self._robot(req.get("robot")).at_base(base)
        if scene is None or not req.get("scene", True):
            scene = {**empty_scene(), "version": -1}  # no scene: a key of its own
        table = req.get("table")
        if table is not None:
            if not (isinstance(table, (int, float)) and math.isfinite(table)):
                raise FieldError("table", f"table: a finite height [m], got {table!r}")
            table = float(table)
        return robot, scene, table

    def _offset(self, req: dict) -> float:
        with field("pregrasp_offset"):
            return flow.check_pregrasp_offset(req.get("pregrasp_offset", flow.PREGRASP_OFFSET))

    def _select(self, req: dict, robot, ctx: dict, table, clearance: int) -> flow.GraspChoice:
        obj = self._object(req.get("object"))
        obj_pose = pose(req.get("object_pose"), "object_pose")
        clusters = self._check_clusters(obj, req.get("clusters"))
        qc = None
        key = "q0" if req.get("q0") is not None else "q_current"  # q_current: the 0.1 name
        if req.get(key) is not None:
            with field(key):
                qc = robot.check_q(req[key], what=key, within_limits=True)
        sel = self._selector(robot, obj, self._offset(req), ctx, table)
        with field(None):
            return flow.select_grasps(sel, obj_pose, model=self.model_file(obj),
                                      clusters=clusters,
                                      n_candidates=int(req.get("candidates", 32)),
                                      q0=qc, seed=req.get("seed", 0),
                                      clearance=clearance)

    def select(self, req: dict, scene: dict | None = None) -> dict:
        """``graspplan select … --json``'s object (plus ``scene_version``)."""
        robot, ctx, table = self._setup(req, scene)
        top = int(req.get("n", 5))
        choice = self._select(req, robot, ctx, table,
                              clearance=top if req.get("clearance", True) else 0)
        out = choice.to_dict(top=top)
        out["scene"] = public_scene(out["scene"])
        return {**out, "scene_version": ctx["version"]}

    def reach(self, req: dict, scene: dict | None = None) -> dict:
        """``graspplan reach … --json``'s object (plus ``scene_version``): the move to the
        pre-grasp and the approach are collision-checked in the scene.
        """
        robot, ctx, table = self._setup(req, scene)
        has_target = req.get("target") is not None
        if has_target and req.get("object_pose") is not None:
            raise FieldError("target", "target: give either target or object_pose, not both")
        q0 = None
        if req.get("q0") is not None:
            with field("q0"):
                q0 = robot.check_q(req["q0"], what="q0", within_limits=True)
        rate = float(req.get("rate", 500.0))
        if not (math.isfinite(rate) and rate > 0):
            raise FieldError("rate", f"rate: must be a positive number of Hz, got {rate}")
        common: dict[str, Any] = {"q0": q0, "rate": rate, "seed": req.get("seed", 0)}
        if has_target:
            target = pose(req["target"], "target")
            offset = self._offset(req)
            checker = self._checker(robot, ctx, table)
            with field(None):
                result = flow.reach_target(robot, target, checker=checker,
                                           pregrasp_offset=offset, **common)
        elif req.get("object_pose") is not None:
            choice = self._select(req, robot, ctx, table, clearance=1)
            with field(None):  # drive to exactly the selected, collision-checked grasp
                result = flow.reach_grasp(choice, name=choice.obj,
                                          at=str(_floats(choice.object_pose)), **common)
        else:
            raise FieldError("target", 'target: reach needs a target, or an object_pose (and '
                                       'object) whose best feasible grasp is reached')
        return {**result.to_dict(include_trajectory=bool(req.get("trajectory", False))),
                "scene_version": ctx["version"]}


def load_menu(models) -> GraspMenu:
    """The menu of a model file or folder, with every object's outlier thresholds computed (so
    that it is only read afterwards).
    """
    menu = GraspMenu.load(models)
    for obj in menu.objects:
        menu.classify(np.array([[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]]), obj)
    return menu
