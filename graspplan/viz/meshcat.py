"""meshcat scenes: the robot, the object, its grasp clusters, candidates, the reach animated.

The viewer's server listens on **127.0.0.1 only** (see ``graspplan.viz._meshcat_server``); a
scene can be served live (``url``) and exported as one self-contained, animated HTML page
(:meth:`Scene.static_html`), which works offline.

Scene paths (used by the tests and by anyone scripting the page): ``robot/`` (Pinocchio's
MeshcatVisualizer of the full URDF, fingers included), ``object/geometry/<i>``,
``clusters/<name>/ellipsoid`` (1-σ position ellipsoid), ``clusters/<name>/orientation`` (a
girdle's ring about its free axis, or a Watson mean frame), ``candidates/<i>`` (gripper
markers), ``target`` and ``trajectory``.
"""

from __future__ import annotations

import atexit
import os
import re
import subprocess
import sys

import numpy as np
from numpy.typing import ArrayLike

from graspplan import quaternion as quat
from graspplan.errors import GraspPlanError, InputError

__all__ = ["LOOPBACK", "Scene", "start_server", "CLUSTER_COLORS", "color_int"]

LOOPBACK = "127.0.0.1"
#: One colour per cluster (tab10).
CLUSTER_COLORS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
                  "#7f7f7f", "#bcbd22", "#17becf"]


def color_int(c: str | int) -> int:
    """'#rrggbb' → 0xrrggbb."""
    if isinstance(c, int):
        return c
    if not re.fullmatch(r"#[0-9a-fA-F]{6}", c):
        raise InputError(f"colour {c!r} is not of the form '#rrggbb'")
    return int(c[1:], 16)


def _meshcat():
    try:
        import meshcat
        import meshcat.geometry as g
        import meshcat.transformations as tf
    except ImportError as e:  # pragma: no cover - meshcat is a dependency
        raise ImportError("the viewer needs meshcat: try 'pip install meshcat'") from e
    return meshcat, g, tf


def start_server(timeout: float = 20.0):
    """Start a loopback-only meshcat server; returns (process, zmq_url, web_url)."""
    # its own session (a Ctrl-C in the terminal reaches this process, which stops it); it
    # watches this process and exits as soon as it is gone, even after a SIGKILL
    proc = subprocess.Popen([sys.executable, "-u", "-m", "graspplan.viz._meshcat_server",
                             "--parent", str(os.getpid())],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True)
    urls: dict[str, str] = {}
    assert proc.stdout is not None and proc.stderr is not None  # both are pipes
    while len(urls) < 2:
        line = proc.stdout.readline().decode("utf-8").strip()
        if not line and proc.poll() is not None:
            err = proc.stderr.read().decode("utf-8", "replace")
            raise GraspPlanError(f"the meshcat server exited at start: {err.strip()[-500:]}")
        m = re.match(r"^(zmq_url|web_url)=(.*)$", line)
        if m:
            urls[m.group(1)] = m.group(2)

    def cleanup():
        if proc.poll() is None:
            proc.kill()
            proc.wait()

    atexit.register(cleanup)
    return proc, urls["zmq_url"], urls["web_url"]


def _pose_matrix(pose: ArrayLike) -> np.ndarray:
    return quat.pose_to_matrix(np.asarray(pose, float))


class Scene:
    """A meshcat scene on a private loopback server.

    Use as a context manager (the server stops on exit) or call :meth:`close`.
    """

    def __init__(self):
        meshcat, _, _ = _meshcat()
        self._proc, zmq_url, self.url = start_server()
        import contextlib
        import io

        with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints the URL
            self.vis = meshcat.Visualizer(zmq_url=zmq_url)
        self._robot_viz = None
        self._robot_map = None

    # ------------------------------------------------------------------ life cycle

    def close(self) -> None:
        """Stop the server (meshcat 0.3.2's ``Visualizer.close()`` is broken)."""
        proc, self._proc = self._proc, None
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def serve_until_interrupted(self) -> None:
        """Keep the live viewer up until Ctrl-C, then stop the server."""
        import time

        try:
            while True:
                time.sleep(3600)
        except KeyboardInterrupt as e:
            print("stopped", file=sys.stderr)
            if getattr(e, "signum", None) is not None:  # SIGTERM / SIGHUP: exit 128 + signal
                raise
        finally:
            self.close()

    def static_html(self) -> str:
        """The scene (and its animation) as one self-contained HTML page."""
        return self.vis.static_html()

    # ------------------------------------------------------------------ the robot

    def add_robot(self, robot, q: ArrayLike | None = None, *, fingers: str = "open",
                  full_meshes: bool = False) -> None:
        """The robot's visual meshes (full URDF, finger joints included) at its base pose.

        The mesh files are decimated (:mod:`graspplan.viz.meshes`, a page of ~2 MB for the
        Panda); ``full_meshes=True`` sends them whole, as Pinocchio does (~15 MB).
        """
        import pinocchio as pin
        from pinocchio.visualize import MeshcatVisualizer

        model, visual = pin.buildModelsFromUrdf(str(robot.urdf_path),
                                                package_dirs=robot.package_dirs,
                                                geometry_types=pin.GeometryType.VISUAL)
        from graspplan.robot.description import angle_model

        model = angle_model(model)  # one angle per continuous joint, as robot.model
        collision = pin.GeometryModel()
        cls = MeshcatVisualizer if full_meshes else _light_visualizer(MeshcatVisualizer)
        viz = cls(model, collision, visual)
        viz.initViewer(viewer=self.vis["robot"])
        viz.loadViewerModel(rootNodeName="panda" if robot.name == "panda" else robot.name)
        self.vis["robot"].set_transform(_pose_matrix(robot.base))
        # reduced q (the arm) → full q (arm + fingers)
        idx_arm = [model.joints[model.getJointId(n)].idx_q for n in robot.joint_names]
        grip = robot.gripper
        idx_f = [] if grip is None else [model.joints[model.getJointId(n)].idx_q
                                         for n in grip.joints]
        self._robot_viz = viz
        self._robot_map = (model, idx_arm, idx_f, grip)
        self.show_robot(robot.q_home if q is None else q, fingers=fingers)

    def _full_q(self, q, fingers) -> np.ndarray:
        import pinocchio as pin

        model, idx_arm, idx_f, grip = self._robot_map
        full = pin.neutral(model)
        full[idx_arm] = np.asarray(q, float)
        if grip is not None:
            if isinstance(fingers, str):
                vals = grip.open if fingers == "open" else grip.closed
            else:  # a fraction: 0 open … 1 closed
                f = float(fingers)
                vals = [(1 - f) * o + f * c for o, c in zip(grip.open, grip.closed)]
            full[idx_f] = vals
        return full

    def show_robot(self, q: ArrayLike, *, fingers="open") -> None:
        """Place the robot at configuration ``q`` (nq,) of the arm."""
        self._robot_viz.display(self._full_q(q, fingers))

    def animate_robot(self, ts: ArrayLike, qs: ArrayLike, fingers, *, fps: int = 30) -> None:
        """An animation of the arm through ``qs`` (n, nq) at times ``ts`` (n,) [s].

        ``fingers`` is a function of time returning 0 (open) … 1 (closed) or "open"/"closed".
        """
        from meshcat.animation import Animation

        ts = np.asarray(ts, float)
        qs = np.asarray(qs, float)
        anim = Animation(default_framerate=fps)
        viz = self._robot_viz
        root = viz.viewer
        frames = np.arange(0.0, ts[-1] + 1e-9, 1.0 / fps)
        for i, t in enumerate(frames):
            j = min(int(np.searchsorted(ts, t)), len(ts) - 1)
            with anim.at_frame(root, i) as frame:
                viz.viewer = frame
                viz.display(self._full_q(qs[j], fingers(t)))
        viz.viewer = root
        self.vis.set_animation(anim, play=True, repetitions=1)

    def animate_trial(self, hand, obj, frames: list, *, fps: int = 30) -> None:
        """The physics trial of :func:`graspplan.sim.protocol.run_trial` (its ``record``): the
        simulated hand (palm and jaws) and the object (its convex parts), under ``physics``.
        """
        from meshcat.animation import Animation

        _, g, tf = _meshcat()
        nodes = {"hand": (hand.palm, "#606060"), "jaw0": (hand.jaws[0].parts, "#303030"),
                 "jaw1": (hand.jaws[1].parts, "#303030"), "object": (obj.parts, "#b0a080")}
        for key, (parts, color) in nodes.items():
            node = self.vis["physics"][key]
            mat = g.MeshLambertMaterial(color=color_int(color), opacity=0.95)
            for i, p in enumerate(parts):
                geom, fix = _part_geometry(g, tf, p)
                node[str(i)].set_object(geom, mat)
                node[str(i)].set_transform(fix)
        anim = Animation(default_framerate=fps)
        t_end = frames[-1][0] if frames else 0.0
        times = np.arange(0.0, t_end + 1e-9, 1.0 / fps)
        ts = np.array([f[0] for f in frames])
        for i, t in enumerate(times):
            j = min(int(np.searchsorted(ts, t)), len(frames) - 1)
            with anim.at_frame(self.vis, i) as frame:
                for key, pose in zip(("hand", "jaw0", "jaw1", "object"), frames[j][2:]):
                    frame["physics"][key].set_transform(_pose_matrix(pose))
        if frames:
            for key, pose in zip(("hand", "jaw0", "jaw1", "object"), frames[-1][2:]):
                self.vis["physics"][key].set_transform(_pose_matrix(pose))
        self.vis.set_animation(anim, play=True, repetitions=1)

    # ------------------------------------------------------------------ the object and menu

    def add_object(self, geometry: list[dict], object_pose: ArrayLike,
                   color: str = "#b0a080") -> None:
        """Primitives (a model file's ``geometry``) in the object frame at ``object_pose``."""
        _, g, tf = _meshcat()
        node = self.vis["object"]
        node.set_transform(_pose_matrix(object_pose))
        for i, prim in enumerate(geometry or []):
            shape = prim.get("shape")
            if shape == "box":
                geom = g.Box([float(v) for v in prim["size"]])
                fix = np.eye(4)
            elif shape == "cylinder":
                geom = g.Cylinder(float(prim["length"]), float(prim["radius"]))
                fix = tf.rotation_matrix(np.pi / 2, [1, 0, 0])  # meshcat cylinders run along y
            elif shape == "sphere":
                geom = g.Sphere(float(prim["radius"]))
                fix = np.eye(4)
            else:
                raise InputError(f"geometry[{i}]: unknown shape {shape!r}; "
                                 "choose box, cylinder or sphere")
            pose = prim.get("pose", [0, 0, 0, 1, 0, 0, 0])
            mat = g.MeshLambertMaterial(color=color_int(prim.get("color", color)), opacity=0.9)
            node["geometry"][str(i)].set_object(geom, mat)
            node["geometry"][str(i)].set_transform(_pose_matrix(pose) @ fix)

    def add_clusters(self, model, object_pose: ArrayLike) -> dict[str, str]:
        """Each cluster's 1-σ ellipsoid and its orientation marker, one colour per cluster.

        Returns the colour of each cluster.
        """
        from graspplan.model import girdle_free_axis

        _, g, tf = _meshcat()
        T_wo = _pose_matrix(object_pose)
        colors = {}
        for i, c in enumerate(model.clusters):
            col = CLUSTER_COLORS[i % len(CLUSTER_COLORS)]
            colors[c.name] = col
            node = self.vis["clusters"][c.name]
            evals, evecs = np.linalg.eigh(c.covariance)
            if np.linalg.det(evecs) < 0:
                evecs[:, 0] *= -1
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = evecs, c.mean
            mat = g.MeshLambertMaterial(color=color_int(col), opacity=0.35, transparent=True)
            node["ellipsoid"].set_object(g.Ellipsoid(np.sqrt(np.maximum(evals, 1e-12))), mat)
            node["ellipsoid"].set_transform(T_wo @ T)
            line = g.LineBasicMaterial(color=color_int(col), linewidth=3)
            if c.orientation.type == "girdle":
                axis = girdle_free_axis(c.orientation.axes)[0]
                u = np.cross(axis, [1.0, 0, 0] if abs(axis[0]) < 0.9 else [0, 1.0, 0])
                u /= np.linalg.norm(u)
                v = np.cross(axis, u)
                r = max(0.03, 2 * np.sqrt(evals.max()) * 0.5)
                th = np.linspace(0, 2 * np.pi, 65)
                pts = c.mean[:, None] + r * (np.outer(u, np.cos(th)) + np.outer(v, np.sin(th)))
                node["orientation"].set_object(g.Line(g.PointsGeometry(pts), line))
                node["orientation"].set_transform(T_wo)
            else:
                T = np.eye(4)
                T[:3, :3] = quat.to_matrix(c.orientation.mode)
                T[:3, 3] = c.mean
                node["orientation"].set_object(_triad(g, 0.04, col))
                node["orientation"].set_transform(T_wo @ T)
        return colors

    # ------------------------------------------------------------------ grasps and paths

    def add_grasps(self, poses: ArrayLike, colors: list[str], *, path: str = "candidates",
                   size: float = 1.0) -> None:
        """Small parallel-gripper markers at grasp poses (n, 7) (world frame)."""
        _, g, _ = _meshcat()
        for i, (p, col) in enumerate(zip(np.atleast_2d(poses), colors)):
            node = self.vis[path][str(i)] if path != "target" else self.vis["target"]
            node.set_object(_gripper_marker(g, col, size))
            node.set_transform(_pose_matrix(p))

    def add_path(self, points: ArrayLike, color: str = "#000000") -> None:
        """A polyline through world points (n, 3): the planned grasp-frame path."""
        _, g, _ = _meshcat()
        pts = np.asarray(points, float).T
        self.vis["trajectory"].set_object(
            g.Line(g.PointsGeometry(pts), g.LineBasicMaterial(color=color_int(color))))

    def add_table(self, height: float, center=(0.5, 0.0), size=(0.8, 1.2),
                  thickness: float = 0.04) -> None:
        """A table top whose upper face is at ``height`` [m] (``table`` in the scene tree)."""
        _, g, tf = _meshcat()
        self.vis["table"].set_object(g.Box([size[0], size[1], thickness]),
                                     g.MeshLambertMaterial(color=0xd9cbb5))
        self.vis["table"].set_transform(tf.translation_matrix([center[0], center[1],
                                                               height - thickness / 2]))

    def hide_grid(self) -> None:
        """Hide meshcat's ground grid (a scene with a table has its own ground)."""
        self.vis["/Grid"].set_property("visible", False)

    def add_environment(self, scene, *, table_center=(0.3, 0.0), table_size=(1.6, 1.6),
                        color: str = "#8a8f99") -> None:
        """A :class:`graspplan.scene.Scene`'s table and obstacles (not its object).

        The table is drawn as a ``table_size`` [m] top centred at ``table_center`` (the scene's
        table is unbounded); each obstacle goes to ``obstacles/<name>``.
        """
        _, g, tf = _meshcat()
        if scene.table is not None:
            self.add_table(scene.table, center=table_center, size=table_size)
            self.hide_grid()
        for shape in scene.obstacles:
            node = self.vis["obstacles"][shape.name]
            mat = g.MeshLambertMaterial(color=color_int(color), opacity=0.85)
            fix = np.eye(4)
            if shape.kind == "box":
                geom = g.Box([float(v) for v in shape.size])
            elif shape.kind == "sphere":
                geom = g.Sphere(float(shape.radius))
            elif shape.kind in ("cylinder", "capsule"):
                geom = g.Cylinder(float(shape.length), float(shape.radius))
                fix = tf.rotation_matrix(np.pi / 2, [1, 0, 0])  # meshcat cylinders run along y
                if shape.kind == "capsule":  # the two end spheres
                    for end, z in (("a", 0.5), ("b", -0.5)):
                        node[end].set_object(g.Sphere(float(shape.radius)), mat)
                        node[end].set_transform(
                            tf.translation_matrix([0.0, 0.0, z * float(shape.length)]))
            else:  # mesh
                geom = g.ObjMeshGeometry.from_file(str(shape.file)) \
                    if str(shape.file).lower().endswith(".obj") \
                    else g.StlMeshGeometry.from_file(str(shape.file))
                fix = np.diag([shape.scale, shape.scale, shape.scale, 1.0])
            node.set_transform(_pose_matrix(shape.pose))
            node["shape"].set_object(geom, mat)
            node["shape"].set_transform(fix)


def _light_visualizer(base):
    """Pinocchio's MeshcatVisualizer class ``base`` with light mesh files: each file read once,
    with its colours, and decimated (:func:`graspplan.viz.meshes.light_visual_mesh`) instead of
    sent whole (the Panda's Collada files made a 15 MB page).
    """
    from pinocchio.visualize.meshcat_visualizer import hasMeshFileInfo

    _, g, _ = _meshcat()

    class LightMeshcatVisualizer(base):
        def loadViewerGeometryObject(self, geometry_object, geometry_type, color=None):
            if not hasMeshFileInfo(geometry_object):  # primitives: Pinocchio's own
                return super().loadViewerGeometryObject(geometry_object, geometry_type, color)
            rgba = np.asarray(geometry_object.meshColor if color is None else color, float)
            try:
                mesh = _light_mesh_for(geometry_object.meshPath, rgba, own_colors=(
                    color is None and not geometry_object.overrideMaterial))
            except GraspPlanError:  # a file this reader cannot read: Pinocchio sends it whole
                return super().loadViewerGeometryObject(geometry_object, geometry_type, color)
            node = self.viewer[self.getViewerNodeName(geometry_object, geometry_type)]
            mat = g.MeshPhongMaterial(color=0xFFFFFF, vertexColors=True,
                                      opacity=float(rgba[3]), shininess=30)
            node.set_object(g.TriangularMeshGeometry(mesh.vertices, mesh.faces, mesh.colors),
                            mat)

    return LightMeshcatVisualizer


def _light_mesh_for(path: str, rgba, *, own_colors: bool):
    """The cached light mesh of a visual mesh file (see :mod:`graspplan.viz.meshes`)."""
    from graspplan.viz.meshes import light_visual_mesh

    rgb = tuple(round(float(c), 6) for c in np.asarray(rgba, float)[:3])
    return light_visual_mesh(str(path), rgb, own_colors)


def _triad(g, length: float, color: str):
    """x (red), y (green), z (blue) axes as line segments."""
    pts = np.array([[0, 0, 0], [length, 0, 0], [0, 0, 0], [0, length, 0], [0, 0, 0],
                    [0, 0, length]], float).T
    cols = np.array([[1, 0, 0], [1, 0, 0], [0, 1, 0], [0, 1, 0], [0, 0, 1], [0, 0, 1]],
                    float).T
    return g.LineSegments(g.PointsGeometry(pts, cols), g.LineBasicMaterial(vertexColors=True))


def _gripper_marker(g, color: str, size: float = 1.0):
    """A 'U' in the grasp frame: fingers along +z at y = ±4 cm, a palm bar behind them."""
    s = 0.04 * size
    pts = np.array([[0, -s, -1.2 * s], [0, s, -1.2 * s],  # palm bar
                    [0, -s, -1.2 * s], [0, -s, 0.3 * s],  # finger 1
                    [0, s, -1.2 * s], [0, s, 0.3 * s],  # finger 2
                    [0, 0, -1.2 * s], [0, 0, -2.4 * s]], float).T  # wrist stub
    return g.LineSegments(g.PointsGeometry(pts),
                          g.LineBasicMaterial(color=color_int(color), linewidth=2))


def _part_geometry(g, tf, p):
    """A meshcat geometry and its fixed transform (4, 4) for a :class:`graspplan.sim.hand.Part`."""
    if p.kind == "mesh":
        from scipy.spatial import ConvexHull

        hull = ConvexHull(p.vertices)
        return g.TriangularMeshGeometry(np.asarray(p.vertices, float),
                                        np.asarray(hull.simplices, np.uint32)), np.eye(4)
    fix = _pose_matrix(p.pose)
    if p.kind == "box":
        return g.Box([float(2 * v) for v in p.size]), fix
    if p.kind == "sphere":
        return g.Sphere(float(p.size[0])), fix
    # cylinder / capsule (drawn as a cylinder): meshcat cylinders run along y
    return (g.Cylinder(float(2 * p.size[1]), float(p.size[0])),
            fix @ tf.rotation_matrix(np.pi / 2, [1, 0, 0]))
