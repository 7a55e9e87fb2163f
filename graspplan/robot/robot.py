"""Robots from ``robots/NAME.toml``: a Pinocchio model of the arm and its grasp frame.

A robot file names a URDF inside the installed ``example-robot-data`` package (or an absolute
path), the tool frame, the fixed tool→grasp-frame transform (the grasp frame of
docs/model-format.md: origin between the fingers, +z approach, +y closing direction), the joints
to lock, the home configuration and the joint velocity / acceleration / jerk limits.
``robots/README.md`` lists the keys.

Conventions: poses are ``[x, y, z, qw, qx, qy, qz]`` (metres, **wxyz**); Pinocchio's ``xyzw``
coefficients never leave this module. Every pose and Jacobian is expressed in the *world* frame,
which is the robot's base frame moved by :attr:`Robot.base` (identity by default).

Configurations are one number per joint everywhere (robot files, ``--q``, JSON, the API): a
continuous joint (Pinocchio's ``(cos θ, sin θ)`` joint) is its angle ``θ``. :attr:`Robot.model`
is Pinocchio's model with each continuous joint rebuilt as the revolute joint about the same
axis (:func:`~graspplan.robot.description.angle_model`: unbounded limits, the same indices,
identical kinematics and dynamics), so every Pinocchio call of the package takes the angles
directly; :attr:`Robot.native_model` and :meth:`Robot.to_pinocchio` /
:meth:`Robot.from_pinocchio` are the bridge to Pinocchio's own representation.

The robot file itself (its schema, lookup and the Pinocchio models it describes) is
:mod:`graspplan.robot.description`.
"""

from __future__ import annotations

import copy
import os
import threading
import warnings
from functools import cached_property
from pathlib import Path

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from graspplan.errors import InputError, RobotConfigError
from graspplan.quaternion import check_unit, from_xyzw, to_xyzw
from graspplan.robot.description import (
    CartesianLimits,
    GripperSpec,
    RobotDescription,
    continuous_joints,
    example_robot_data_dir,
    load_description,
    per_joint_limits,
    resolve_srdf,
    robot_file,
)
from graspplan.robot.turns import nearest_equivalent

__all__ = ["Robot", "load_robot", "pose_to_se3", "se3_to_pose"]

# --------------------------------------------------------------------------------------------
# Pinocchio boundary: wxyz poses <-> pin.SE3
# --------------------------------------------------------------------------------------------
def pose_to_se3(pose: ArrayLike) -> pin.SE3:
    """A pose ``[x, y, z, qw, qx, qy, qz]`` (7,) as a Pinocchio ``SE3``."""
    pose = np.asarray(pose, dtype=float)
    xyzw = to_xyzw(pose[3:7])
    return pin.XYZQUATToSE3(np.concatenate([pose[:3], xyzw]))


def se3_to_pose(m: pin.SE3) -> NDArray[np.float64]:
    """A Pinocchio ``SE3`` as a pose ``[x, y, z, qw, qx, qy, qz]`` (7,), ``qw >= 0``."""
    xyzq = pin.SE3ToXYZQUAT(m)
    quat = from_xyzw(xyzq[3:7])
    if quat[0] < 0:
        quat = -quat
    return np.concatenate([xyzq[:3], quat])


def _readonly(a: ArrayLike) -> NDArray[np.float64]:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


_NO_SRDF_WARNED: set[str] = set()


def _warn_no_srdf(path: Path) -> None:
    """Warn once per robot file that names no SRDF (only adjacent links are then left out of
    the self-collision check, so links that always touch would block every motion).
    """
    if str(path) in _NO_SRDF_WARNED:
        return
    _NO_SRDF_WARNED.add(str(path))
    warnings.warn(f"{path}: no 'srdf' key: the self-collision check leaves out only the "
                  f"adjacent links; to disable the pairs that never or always touch (MoveIt's "
                  f"way), run 'python -m graspplan.tools.disabled_pairs {path} -o ROBOT.srdf' "
                  f"and name it as 'srdf'", UserWarning, stacklevel=4)


def load_robot(name_or_path: str | os.PathLike) -> Robot:
    """Load a robot by registered name (``available_robots()``) or a ``.toml`` path.

    The Pinocchio model is cached per file, so repeated calls are cheap; each returned
    :class:`Robot` has its own ``pin.Data`` and base pose.

    Raises
    ------
    UnknownRobotError
        For a name that is not registered (the message lists the available ones).
    RobotConfigError
        For a file that is unreadable or inconsistent with its URDF.
    """
    return Robot(load_description(robot_file(name_or_path)))


# --------------------------------------------------------------------------------------------
# The robot
# --------------------------------------------------------------------------------------------
class Robot:
    """A fixed-base arm with a grasp frame, built through Pinocchio.

    Attributes
    ----------
    name : str
    description : str
    model : pinocchio.Model
        The reduced (locked joints removed) kinematic model, one coordinate per joint: a
        continuous joint is a revolute joint of unbounded angle (:func:`angle_model`), so
        ``model.nq == model.nv == nq``. :attr:`native_model` is Pinocchio's own (``(cos, sin)``
        pairs). This robot's copy (it holds the grasp frame); do not modify.
    data : pinocchio.Data
        A workspace of :attr:`model`, one per thread.
    nq, nv : int
        The number of joints: one coordinate (an angle or a length) each, ``nq == nv``
        (Pinocchio's own count, with two per continuous joint, is ``native_model.nq``).
    joint_names : list of str, length nq
    q_min, q_max : ndarray of shape (nq,)
        Position limits [rad or m] (read-only); ``-inf`` / ``inf`` for a continuous joint.
    continuous : ndarray of bool, shape (nq,)
        The continuous (unbounded revolute) joints.
    v_max, a_max, j_max : ndarray of shape (nv,)
        Velocity, acceleration and jerk limits (read-only).
    q_home : ndarray of shape (nq,)
    tool_frame : str
    tool_to_grasp : ndarray of shape (7,)
        The grasp frame in the tool frame, ``[x y z qw qx qy qz]``.
    cartesian_limits : CartesianLimits
    gripper : GripperSpec or None
    srdf_path : Path or None
        The SRDF holding the disabled self-collision pairs (the file's ``srdf`` key).
    tool_frame_id : int
        The tool frame's id in :attr:`model` (:func:`resolve_frame`: a link first).
    grasp_frame_id : int
        The Pinocchio frame added for the grasp frame (``"graspplan_grasp"``).
    source : pathlib.Path
        The robot file it was loaded from (read-only).
    """

    #: The name of the Pinocchio frame added at the grasp frame.
    GRASP_FRAME = "graspplan_grasp"

    def __init__(self, built: RobotDescription):
        #: The robot file read and built (:class:`~graspplan.robot.description.RobotDescription`,
        #: shared by every robot loaded from the file; read-only).
        self.spec = built
        cfg, path = built.cfg, built.path
        model = built.model.copy()
        tool = str(cfg["tool_frame"])
        tool_id = built.tool_id
        t2g = cfg.get("tool_to_grasp", {})
        pos = np.asarray(t2g.get("position", [0.0, 0.0, 0.0]), dtype=float)
        quat = np.asarray(t2g.get("quat_wxyz", [1.0, 0.0, 0.0, 0.0]), dtype=float)
        if pos.shape != (3,):
            raise RobotConfigError(f"{path}: tool_to_grasp.position needs 3 numbers")
        try:
            quat = check_unit(quat, what=f"{path}: tool_to_grasp.quat_wxyz")
        except InputError as e:
            raise RobotConfigError(str(e)) from None
        self.tool_to_grasp = _readonly(np.concatenate([pos, quat]))
        tool_frame = model.frames[tool_id]
        placement = tool_frame.placement * pose_to_se3(self.tool_to_grasp)
        frame = pin.Frame(self.GRASP_FRAME, tool_frame.parentJoint, tool_id, placement,
                          pin.FrameType.OP_FRAME)
        #: The tool frame's id in :attr:`model` (a link frame first: :func:`resolve_frame`).
        self.tool_frame_id = tool_id
        self.grasp_frame_id = model.addFrame(frame)
        self.model = model
        self._local = threading.local()  # each thread's pin.Data (see :attr:`data`)

        self.name = str(cfg["name"])
        self.description = str(cfg.get("description", ""))
        self.tool_frame = tool
        self.nq = model.nq
        self.nv = model.nv
        self.joint_names = [model.names[i] for i in range(1, model.njoints)]
        cont = np.zeros(self.nq, bool)
        for j in continuous_joints(built.native_model):
            cont[model.joints[j].idx_q] = True
        cont.setflags(write=False)
        #: Continuous (unbounded revolute) joints, bool (nq,): limits −inf … +inf.
        self.continuous = cont
        self.q_min = _readonly(model.lowerPositionLimit)
        self.q_max = _readonly(model.upperPositionLimit)
        finite = np.isfinite(self.q_min) & np.isfinite(self.q_max)
        if not np.all((finite & (self.q_min < self.q_max)) | cont):
            raise RobotConfigError(f"{path}: the URDF's position limits are missing or empty")

        lim = cfg.get("limits", {})
        v = per_joint_limits(lim.get("velocity"), self.nv, "limits.velocity", path)
        if v is None:
            v = np.asarray(model.velocityLimit, dtype=float)
            if not np.all(v > 0):
                raise RobotConfigError(
                    f"{path}: the URDF has no velocity limits; set limits.velocity"
                )
        a = per_joint_limits(lim.get("acceleration"), self.nv, "limits.acceleration", path)
        jerk = per_joint_limits(lim.get("jerk"), self.nv, "limits.jerk", path)
        if a is None or jerk is None:
            raise RobotConfigError(f"{path}: limits.acceleration and limits.jerk are required")
        self.v_max, self.a_max, self.j_max = _readonly(v), _readonly(a), _readonly(jerk)

        home = np.asarray(cfg["home"], dtype=float)  # a continuous joint: any angle
        if home.shape != (self.nq,):
            raise RobotConfigError(f"{path}: home has {home.size} values, the robot has {self.nq}")
        if np.any(home < self.q_min) or np.any(home > self.q_max):
            raise RobotConfigError(f"{path}: home {home.tolist()} is outside the joint limits")
        self.q_home = _readonly(home)

        try:
            self.cartesian_limits = CartesianLimits(**cfg.get("cartesian", {}))
        except TypeError as e:
            raise RobotConfigError(f"{path}: [cartesian]: {e}") from None
        g = cfg.get("gripper")
        self.gripper = None if g is None else GripperSpec(
            tuple(g.get("joints", ())), tuple(map(float, g.get("open", ()))),
            tuple(map(float, g.get("closed", ()))),
            tuple(map(str, g.get("finger_links", ()))),
            tuple(map(str, g.get("finger_geometries", ()))),
            None if g.get("force") is None else float(g["force"]),
        )
        srdf = cfg.get("srdf")
        #: The SRDF with the disabled collision pairs (``srdf`` key), or None.
        self.srdf_path = None if srdf is None else resolve_srdf(str(srdf), path)
        if srdf is None:
            _warn_no_srdf(path)
        self._base = _readonly([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
        self._base_se3: pin.SE3 | None = None  # None: identity (skip the product)

    # ------------------------------------------------------------------ per-call workspace
    @property
    def data(self) -> pin.Data:
        """A ``pin.Data`` workspace of :attr:`model`, one per thread (created on first use).

        Pinocchio writes its results into a ``Data``; one per thread keeps concurrent callers
        of one robot (the service's worker threads, say) from overwriting each other's.
        """
        d = getattr(self._local, "data", None)
        if d is None:
            d = self._local.data = self.model.createData()
        return d

    # ---------------------------------------------------------------------------- base pose
    @property
    def base(self) -> NDArray[np.float64]:
        """The robot base in the world, ``[x y z qw qx qy qz]`` (7,); identity by default.

        Read-only: :meth:`at_base` gives the same robot standing elsewhere (a robot shared by
        several callers never moves under one of them).
        """
        return self._base

    @base.setter
    def base(self, pose: ArrayLike) -> None:
        warnings.warn("setting Robot.base moves the robot for every holder of this object; "
                      "use robot = robot.at_base(pose) (the setter goes in 0.3)",
                      DeprecationWarning, stacklevel=2)
        self._set_base(pose)

    def at_base(self, pose: ArrayLike) -> Robot:
        """The same robot with its base at ``pose`` ``[x y z qw qx qy qz]`` (7,) in the world.

        Cheap: the Pinocchio model and the robot file are shared (read-only); the base and the
        :attr:`data` workspaces are the new robot's own.

        Raises
        ------
        InputError
            When ``pose`` is not 7 finite numbers with a unit quaternion.
        """
        new = copy.copy(self)
        new._local = threading.local()
        new._set_base(pose)
        return new

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        del state["_local"]  # the workspaces are per process and thread
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._local = threading.local()

    def _set_base(self, pose: ArrayLike) -> None:
        pose = np.asarray(pose, dtype=float)
        if pose.shape != (7,) or not np.all(np.isfinite(pose)):
            raise InputError(f"base: expected 7 finite numbers [x y z qw qx qy qz], got {pose!r}")
        pose = np.concatenate([pose[:3], check_unit(pose[3:], what="base")])
        self._base = _readonly(pose)
        identity = np.allclose(pose, [0, 0, 0, 1, 0, 0, 0], atol=0.0)
        self._base_se3 = None if identity else pose_to_se3(pose)

    @property
    def base_is_identity(self) -> bool:
        """Whether the base pose is the identity (the world frame is the base frame)."""
        return self._base_se3 is None

    @property
    def base_se3(self) -> pin.SE3:
        """The base pose as ``pin.SE3``."""
        return pin.SE3.Identity() if self._base_se3 is None else self._base_se3

    def world_to_base(self, m: pin.SE3) -> pin.SE3:
        """A world-frame transform expressed in the robot's base frame."""
        return m if self._base_se3 is None else self._base_se3.actInv(m)

    # ---------------------------------------------------------------------------- kinematics
    def check_q(self, q: ArrayLike, *, what: str = "q", within_limits: bool = False):
        """Validate a configuration: shape (nq,), finite, optionally inside the limits.

        Returns
        -------
        ndarray of shape (nq,)

        Raises
        ------
        InputError
            Naming the joint that is out of its limits.
        """
        q = np.asarray(q, dtype=float)
        if q.shape != (self.nq,):
            raise InputError(
                f"{what}: {self.name} has {self.nq} joints ({', '.join(self.joint_names)}), "
                f"got {q.size} value{'s' if q.size != 1 else ''}"
            )
        if not np.all(np.isfinite(q)):
            raise InputError(f"{what}: NaN or inf in {q.tolist()}")
        if within_limits:
            bad = np.flatnonzero((q < self.q_min - 1e-9) | (q > self.q_max + 1e-9))
            if bad.size:
                i = int(bad[0])
                raise InputError(
                    f"{what}: joint {self.joint_names[i]} = {q[i]:.6g} is outside its limits "
                    f"[{self.q_min[i]:.6g}, {self.q_max[i]:.6g}]"
                    + (f" ({bad.size} joints out of limits)" if bad.size > 1 else "")
                )
        return q

    def fk_se3(self, q: ArrayLike) -> pin.SE3:
        """The grasp frame in the world for configuration ``q`` (nq,), as ``pin.SE3``."""
        q = np.asarray(q, dtype=float)
        pin.forwardKinematics(self.model, self.data, q)
        m = pin.updateFramePlacement(self.model, self.data, self.grasp_frame_id)
        return pin.SE3(m) if self._base_se3 is None else self._base_se3 * m

    def fk(self, q: ArrayLike) -> NDArray[np.float64]:
        """The grasp-frame pose ``[x y z qw qx qy qz]`` (7,) in the world for ``q`` (nq,)."""
        return se3_to_pose(self.fk_se3(q))

    def jacobian(self, q: ArrayLike) -> NDArray[np.float64]:
        """The grasp-frame Jacobian, shape (6, nv), in ``LOCAL_WORLD_ALIGNED``.

        Rows are ``[v; ω]``: the linear velocity of the grasp-frame origin and the angular
        velocity, both in world axes (``v = J q̇``).
        """
        q = np.asarray(q, dtype=float)
        J = pin.computeFrameJacobian(
            self.model, self.data, q, self.grasp_frame_id, pin.LOCAL_WORLD_ALIGNED
        ).reshape(6, -1)  # Pinocchio gives a one-joint robot's as (6,)
        if self._base_se3 is not None:
            R = self._base_se3.rotation
            J = np.vstack([R @ J[:3], R @ J[3:]])
        return J

    def random_configuration(self, rng: np.random.Generator, size: int | None = None):
        """Uniform configurations inside the joint limits, shape (nq,) or (size, nq); a
        continuous joint's angle uniform in (−π, π].
        """
        shape = (self.nq,) if size is None else (size, self.nq)
        if not self.continuous.any():
            return rng.uniform(self.q_min, self.q_max, size=shape)
        c = self.continuous
        q = rng.uniform(np.where(c, -np.pi, self.q_min), np.where(c, np.pi, self.q_max),
                        size=shape)
        return np.where(c, -q, q)  # [−π, π) → (−π, π]

    def wrap(self, q: ArrayLike, q_ref: ArrayLike | None = None) -> NDArray[np.float64]:
        """The continuous joints' angles wrapped to ``(−π, π]``, or to ``(q_ref − π, q_ref + π]``
        (the equivalent nearest ``q_ref``); the other joints unchanged. Shape (..., nq).
        """
        return nearest_equivalent(q, 0.0 if q_ref is None else q_ref, self.continuous)

    # ------------------------------------------------------------ the Pinocchio boundary
    @property
    def native_model(self) -> pin.Model:
        """The reduced model as Pinocchio builds it from the URDF: a continuous joint has two
        coordinates ``(cos θ, sin θ)`` (``native_model.nq >= nq``). graspplan itself computes on
        :attr:`model` (one angle per joint); use :meth:`to_pinocchio` / :meth:`from_pinocchio`
        to exchange configurations with code written for the native model.
        """
        return self.spec.native_model

    @cached_property
    def _native_layout(self) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.bool_]]:
        """Per joint: its coordinate in :attr:`native_model` (the cosine's, for a continuous
        joint), its angle's in :attr:`model`, and whether it is continuous (two native
        coordinates for one angle).
        """
        nat = self.spec.native_model
        rows = [(nat.joints[j].idx_q, self.model.joints[j].idx_q,
                 nat.joints[j].nq == 2 and self.model.joints[j].nq == 1)
                for j in range(1, nat.njoints)]
        i_nat, i_ang, cont = (np.array(c) for c in zip(*rows))
        return i_nat.astype(np.intp), i_ang.astype(np.intp), cont.astype(bool)

    def to_pinocchio(self, q: ArrayLike) -> NDArray[np.float64]:
        """Angles (..., nq) → configurations of :attr:`native_model` (..., native_model.nq)."""
        q = np.asarray(q, dtype=float)
        i_nat, i_ang, cont = self._native_layout
        out = np.empty(q.shape[:-1] + (self.spec.native_model.nq,))
        out[..., i_nat[~cont]] = q[..., i_ang[~cont]]
        out[..., i_nat[cont]] = np.cos(q[..., i_ang[cont]])
        out[..., i_nat[cont] + 1] = np.sin(q[..., i_ang[cont]])
        return out

    def from_pinocchio(self, q_pin: ArrayLike) -> NDArray[np.float64]:
        """Configurations of :attr:`native_model` (..., native_model.nq) → angles (..., nq); a
        continuous joint's angle in (−π, π].
        """
        q_pin = np.asarray(q_pin, dtype=float)
        i_nat, i_ang, cont = self._native_layout
        out = np.empty(q_pin.shape[:-1] + (self.nq,))
        out[..., i_ang[~cont]] = q_pin[..., i_nat[~cont]]
        out[..., i_ang[cont]] = np.arctan2(q_pin[..., i_nat[cont] + 1], q_pin[..., i_nat[cont]])
        return self.wrap(out)

    def clip(self, q: ArrayLike) -> NDArray[np.float64]:
        """``q`` clipped into the joint limits, shape (..., nq)."""
        return np.clip(np.asarray(q, dtype=float), self.q_min, self.q_max)

    def limit_margin(self, q: ArrayLike) -> float:
        """The smallest distance of ``q`` (nq,) to a joint limit [rad or m] (negative: outside)."""
        q = np.asarray(q, dtype=float)
        return float(np.min(np.minimum(q - self.q_min, self.q_max - q)))

    # ---------------------------------------------------------------------------- viewer
    @property
    def source(self) -> Path:
        """The robot file (``robots/NAME.toml`` or the path given) this robot was loaded from."""
        return self.spec.path

    @property
    def urdf_path(self) -> Path:
        """The URDF file."""
        return self.spec.urdf

    @property
    def package_dirs(self) -> list[str]:
        """Pinocchio ``package_dirs`` resolving the URDF's ``package://`` mesh paths."""
        return [str(example_robot_data_dir())]

    @cached_property
    def visual_model(self) -> pin.GeometryModel:
        """The visual meshes (``pin.GeometryModel``) of the reduced model, loaded on first use."""
        b = self.spec
        full, visual = pin.buildModelsFromUrdf(
            str(b.urdf), package_dirs=self.package_dirs, geometry_types=pin.GeometryType.VISUAL
        )
        if b.locked_ids:
            _, (visual,) = pin.buildReducedModel(full, [visual], list(b.locked_ids), b.q_full_ref)
        return visual

    def __repr__(self) -> str:
        return f"Robot({self.name!r}, nq={self.nq}, tool_frame={self.tool_frame!r})"
