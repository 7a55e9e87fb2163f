"""The robot file (``robots/NAME.toml``): its schema, where it is found, and the Pinocchio models
it describes.

A robot file names a URDF inside the installed ``example-robot-data`` package (or an absolute
path), the tool frame, the fixed tool→grasp-frame transform, the joints to lock, the home
configuration, the joint velocity / acceleration / jerk limits and the gripper
(``robots/README.md`` lists the keys). :func:`load_description` reads and validates one file
(every key named in its errors), builds the reduced Pinocchio model (locked joints removed,
continuous joints as one angle: :func:`angle_model`) and caches it per file and modification
time: a :class:`RobotDescription` is shared by every :class:`~graspplan.robot.robot.Robot`
loaded from the file, and never mutated.
"""

from __future__ import annotations

import importlib.metadata
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from graspplan._io import check_input_file, parse_toml, read_input_bytes, read_input_text
from graspplan.errors import RobotConfigError, UnknownRobotError
from graspplan.resources import data_dir
from graspplan.validate import is_number, show

__all__ = [
    "ROBOTS_DIR",
    "ROBOT_PATH_ENV",
    "MAX_JOINTS",
    "MAX_URDF_JOINTS",
    "MAX_URDF_LINKS",
    "MAX_ROBOT_FILE_BYTES",
    "MAX_URDF_BYTES",
    "GripperSpec",
    "CartesianLimits",
    "RobotDescription",
    "available_robots",
    "robot_file",
    "read_robot_file",
    "load_description",
    "check_urdf",
    "resolve_srdf",
    "per_joint_limits",
    "example_robot_data_dir",
    "angle_model",
    "continuous_joints",
    "resolve_frame",
]

#: The shipped ``robots/`` folder (checkout or wheel, see :mod:`graspplan.resources`).
ROBOTS_DIR = data_dir("robots")

#: Extra folders of robot files (``os.pathsep``-separated), searched before :data:`ROBOTS_DIR`.
ROBOT_PATH_ENV = "GRASPPLAN_ROBOT_PATH"

_REQUIRED_KEYS = ("name", "urdf", "tool_frame", "home")

#: [bytes] The largest robot file (TOML) read.
MAX_ROBOT_FILE_BYTES = 1 << 20
#: [bytes] The largest URDF / SRDF read (the Panda's URDF is ~20 kB).
MAX_URDF_BYTES = 16 << 20
#: The most ``<joint>`` elements (fixed ones included) and ``<link>`` elements a URDF may have,
#: checked before Pinocchio reads it.
MAX_URDF_JOINTS = 256
MAX_URDF_LINKS = 256
#: The most movable joints of a robot (after ``locked_joints``): the IK, the batched
#: kinematics and the controller allocate (batch, 6, nq) Jacobians and (nq, nq) systems.
MAX_JOINTS = 64


# The robot file's schema: each known key (and each key of a known table) has a check that
# raises RobotConfigError naming it. To add a key, add it here (``_KEYS`` or a table's dict).
def _check_str(key: str, v, path) -> None:
    if not isinstance(v, str) or not v.strip():
        raise RobotConfigError(f"{path}: {key} must be a non-empty string, got {show(v)}")


def _check_text(key: str, v, path) -> None:
    if not isinstance(v, str):
        raise RobotConfigError(f"{path}: {key} must be a string, got {show(v)}")


def _check_num(key: str, v, path) -> None:
    if not is_number(v) or not math.isfinite(v):
        raise RobotConfigError(f"{path}: {key} must be a finite number, got {show(v)}")


def _check_positive(key: str, v, path) -> None:
    _check_num(key, v, path)
    if not float(v) > 0:
        raise RobotConfigError(f"{path}: {key} must be a positive number, got {show(v)}")


def _check_numbers(key: str, v, path, n: int | None = None) -> None:
    if not isinstance(v, list) or not v:
        raise RobotConfigError(f"{path}: {key} must be a list of numbers, got {show(v)}")
    for i, x in enumerate(v):
        if not is_number(x) or not math.isfinite(x):
            raise RobotConfigError(f"{path}: {key}[{i}] must be a finite number, got {show(x)}")
    if n is not None and len(v) != n:
        raise RobotConfigError(f"{path}: {key} must have {n} numbers, got {len(v)}")


def _check_num_or_numbers(key: str, v, path) -> None:
    if isinstance(v, list):
        _check_numbers(key, v, path)
    else:
        _check_num(key, v, path)


def _check_strings(key: str, v, path, *, empty: bool = False) -> None:
    if not isinstance(v, list) or not (v or empty):
        raise RobotConfigError(f"{path}: {key} must be a list of names, got {show(v)}")
    for i, x in enumerate(v):
        _check_str(f"{key}[{i}]", x, path)


def _table(fields: dict, *, extra=None):
    """A check for a TOML table with known ``fields`` (key → check); ``extra`` checks every
    other key (``None``: other keys are refused).
    """
    def check(key: str, v, path) -> None:
        if not isinstance(v, dict):
            raise RobotConfigError(f"{path}: [{key}] must be a table, got {show(v)}")
        for k, x in v.items():
            f = fields.get(k, extra)
            if f is None:
                raise RobotConfigError(f"{path}: unknown key {key}.{k}; known keys: "
                                       f"{', '.join(sorted(fields)) or '(none)'}")
            f(f"{key}.{k}", x, path)
    return check


_KEYS: dict = {
    "name": _check_str,
    "description": lambda k, v, p: _check_text(k, v, p),
    "urdf": _check_str,
    "tool_frame": _check_str,
    "home": _check_numbers,
    "tool_to_grasp": _table({
        "position": lambda k, v, p: _check_numbers(k, v, p, 3),
        "quat_wxyz": lambda k, v, p: _check_numbers(k, v, p, 4)}),
    "locked_joints": _table({}, extra=_check_num),
    "limits": _table({k: _check_num_or_numbers for k in ("velocity", "acceleration", "jerk")}),
    "cartesian": _table({k: _check_num for k in (
        "linear_velocity", "linear_acceleration", "linear_jerk", "angular_velocity",
        "angular_acceleration", "angular_jerk")}),
    "gripper": _table({"joints": _check_strings, "open": _check_numbers,
                       "closed": _check_numbers,
                       "finger_links": lambda k, v, p: _check_strings(k, v, p, empty=True),
                       "finger_geometries": lambda k, v, p: _check_strings(k, v, p, empty=True),
                       "force": lambda k, v, p: _check_positive(k, v, p)}),
    "srdf": _check_str,
}
_KNOWN_KEYS = set(_KEYS)


def _validate_cfg(cfg: dict, path) -> None:
    """Every key of a robot file: its type and shape (the counts against the URDF come later)."""
    for k, v in cfg.items():
        _KEYS[k](k, v, path)
    g = cfg.get("gripper")
    if g is not None:
        n = [len(g.get(k, ())) for k in ("joints", "open", "closed")]
        if not n[0] == n[1] == n[2]:
            raise RobotConfigError(f"{path}: gripper.joints, gripper.open and gripper.closed "
                                   f"must have the same length, got {n[0]}, {n[1]} and {n[2]}")



# --------------------------------------------------------------------------------------------
# Pinocchio boundary: continuous joints as one angle
# --------------------------------------------------------------------------------------------
_UNBOUNDED = {"RUBX": pin.JointModelRX, "RUBY": pin.JointModelRY, "RUBZ": pin.JointModelRZ}
_UNBOUNDED_UNALIGNED = "RevoluteUnboundedUnaligned"


def _short(jm) -> str:
    return jm.shortname().replace("JointModel", "")


def continuous_joints(model: pin.Model) -> list[int]:
    """The ids of the model's continuous (revolute-unbounded, ``(cos, sin)``) joints."""
    return [j for j in range(1, model.njoints)
            if _short(model.joints[j]) in (*_UNBOUNDED, _UNBOUNDED_UNALIGNED)]


def _joint_axis(jm) -> NDArray[np.float64]:
    """A 1-DoF joint's motion subspace at rest, ``[v; ω]`` (6,) (the axis of a revolute
    joint is its angular part; the generic ``JointModel`` does not expose ``axis``).
    """
    jd = jm.createData()
    jm.calc(jd, np.concatenate([[1.0, 0.0] if jm.nq == 2 else [0.0] * jm.nq]))
    return np.asarray(jd.S, dtype=float).reshape(6, -1)[:, 0]


def angle_model(model: pin.Model) -> pin.Model:
    """The same kinematic tree with each continuous joint as a revolute joint of one angle.

    Pinocchio's continuous joint (``JointModelRUB*``) has two coordinates ``(cos θ, sin θ)``
    (``nq = 2, nv = 1``); here it becomes the revolute joint about the same axis
    (``JointModelR*`` / ``JointModelRevoluteUnaligned``) whose one coordinate is ``θ``, with
    position limits ``−inf … +inf`` and the same velocity and effort limits. Joint, body and frame
    indices are the same as in ``model``, so a ``GeometryModel`` built for ``model`` is valid
    for the returned one; kinematics, Jacobians and dynamics are identical at ``θ`` and at
    ``(cos θ, sin θ)``. ``model`` itself is returned when it has no continuous joint.

    Parameters
    ----------
    model : pinocchio.Model

    Returns
    -------
    pinocchio.Model
        ``nq == nv`` when every joint of ``model`` is 1-DoF.
    """
    cont = set(continuous_joints(model))
    if not cont:
        return model
    new = pin.Model()
    new.name = model.name
    new.gravity = model.gravity
    for j in range(1, model.njoints):
        jm = model.joints[j]
        if j in cont:
            short = _short(jm)
            jn = _UNBOUNDED[short]() if short in _UNBOUNDED else \
                pin.JointModelRevoluteUnaligned(_joint_axis(jm)[3:])
            lo, hi = np.array([-np.inf]), np.array([np.inf])
        else:
            jn = jm
            lo = model.lowerPositionLimit[jm.idx_q:jm.idx_q + jm.nq]
            hi = model.upperPositionLimit[jm.idx_q:jm.idx_q + jm.nq]
        sv = slice(jm.idx_v, jm.idx_v + jm.nv)
        jid = new.addJoint(model.parents[j], jn, model.jointPlacements[j], model.names[j],
                           model.effortLimit[sv], model.velocityLimit[sv], lo, hi)
        new.appendBodyToJoint(jid, model.inertias[j], pin.SE3.Identity())
    for f in list(model.frames)[1:]:
        new.addFrame(pin.Frame(f), False)  # the joints' inertias already hold the bodies'
    for name in ("armature", "rotorInertia", "rotorGearRatio", "friction", "damping"):
        setattr(new, name, np.array(getattr(model, name)))
    return new


def resolve_frame(model: pin.Model, name: str, *, what: str = "tool_frame") -> int:
    """The id of frame ``name``: a link (BODY) frame first, else an operational frame, else the
    one frame of that name.

    Raises
    ------
    RobotConfigError
        When no frame, or several frames of one type, are named so; the message lists the
        candidates (the frames of that name with their types, or the link frames).
    """
    same = [(i, f) for i, f in enumerate(model.frames) if f.name == name]
    for ftype in (pin.FrameType.BODY, pin.FrameType.OP_FRAME):
        hits = [i for i, f in same if f.type == ftype]
        if len(hits) == 1:
            return hits[0]
        if len(hits) > 1:
            break
    if len(same) == 1:
        return same[0][0]
    if same:
        cands = ", ".join(f"{f.name} ({str(f.type).rsplit('.', 1)[-1]}, frame {i})"
                          for i, f in same)
        raise RobotConfigError(f"{what} {name!r} matches several frames: {cands}")
    links = [f.name for f in model.frames if f.type == pin.FrameType.BODY]
    ops = [f.name for f in model.frames if f.type == pin.FrameType.OP_FRAME]
    raise RobotConfigError(f"{what} {name!r} is not a frame of the model; links: "
                           f"{', '.join(links)}" + (f"; other frames: {', '.join(ops)}"
                                                    if ops else ""))


def example_robot_data_dir() -> Path:
    """The ``share`` folder of the installed example-robot-data (Pinocchio's ``package_dirs``).

    URDF meshes are ``package://example-robot-data/robots/...``, resolved against this folder.
    """
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError as e:  # pragma: no cover - a dependency
        raise RobotConfigError(
            "example-robot-data is not installed; try 'pip install example-robot-data'"
        ) from e
    return Path(str(dist.locate_file("cmeel.prefix/share")))


# --------------------------------------------------------------------------------------------
# Registry
# --------------------------------------------------------------------------------------------
def _search_dirs() -> list[Path]:
    extra = [Path(p) for p in os.environ.get(ROBOT_PATH_ENV, "").split(os.pathsep) if p]
    return [*extra, ROBOTS_DIR]


def available_robots() -> list[str]:
    """The names of the robot files (``NAME.toml``) on the search path, sorted."""
    names: set[str] = set()
    for d in _search_dirs():
        if d.is_dir():
            names.update(p.stem for p in d.glob("*.toml"))
    return sorted(names)


def robot_file(name_or_path: str | os.PathLike) -> Path:
    """The robot file of a registered name or a path to a ``.toml`` file.

    Raises
    ------
    UnknownRobotError
        Listing the available names.
    """
    s = str(name_or_path)
    if s.endswith(".toml") or os.sep in s:
        p = check_input_file(s, label=f"robot file {s}", error=RobotConfigError,
                             max_bytes=MAX_ROBOT_FILE_BYTES, missing="does not exist")
        try:
            return p.resolve()
        except (RuntimeError, OSError) as e:  # pragma: no cover - stat above followed it
            raise RobotConfigError(f"robot file {s}: cannot resolve: {e}") from None
    for d in _search_dirs():
        p = d / f"{s}.toml"
        if p.is_file():
            return p.resolve()
    raise UnknownRobotError(s, available_robots())


# --------------------------------------------------------------------------------------------
# Parsing the TOML file
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class GripperSpec:
    """The gripper's finger joints and their open / closed values, and its finger geometry.

    ``finger_links`` (link names) and ``finger_geometries`` (collision-geometry names, for
    fingers that share a link with other geometry) are the collision shapes that may touch the
    grasped object (:mod:`graspplan.robot.collision`).
    """

    joints: tuple[str, ...]
    open: tuple[float, ...]
    closed: tuple[float, ...]
    finger_links: tuple[str, ...] = ()
    finger_geometries: tuple[str, ...] = ()
    #: [N] the force each finger closes with (``[gripper] force``; physics verification,
    #: :mod:`graspplan.sim`); None when the robot file gives none.
    force: float | None = None


@dataclass(frozen=True)
class CartesianLimits:
    """Limits of the Cartesian reference trajectory (SI: m, rad, s)."""

    linear_velocity: float = 0.5  # [m/s]
    linear_acceleration: float = 2.0  # [m/s^2]
    linear_jerk: float = 20.0  # [m/s^3]
    angular_velocity: float = 1.5  # [rad/s]
    angular_acceleration: float = 6.0  # [rad/s^2]
    angular_jerk: float = 60.0  # [rad/s^3]

    def __post_init__(self):
        for k, v in self.__dict__.items():
            if not (np.isfinite(v) and v > 0):
                raise RobotConfigError(f"cartesian.{k} must be a positive number, got {v!r}")


def read_robot_file(path: Path) -> dict[str, Any]:
    """The robot file's keys, each checked for its type and shape (the schema ``_KEYS``).

    Raises
    ------
    RobotConfigError
        For a file that is not UTF-8 TOML, a missing or unknown key, or a bad value.
    """
    text, _ = read_input_text(path, RobotConfigError, max_bytes=MAX_ROBOT_FILE_BYTES,
                              hint="; a robot file is UTF-8 TOML")
    cfg = parse_toml(text, RobotConfigError, str(path))
    for k in _REQUIRED_KEYS:
        if k not in cfg:
            raise RobotConfigError(f"{path}: missing key {k!r}")
    unknown = set(cfg) - _KNOWN_KEYS
    if unknown:
        raise RobotConfigError(
            f"{path}: unknown key(s) {sorted(unknown)}; known keys: {sorted(_KNOWN_KEYS)}"
        )
    _validate_cfg(cfg, path)
    return cfg


def _resolve_urdf(urdf: str, path: Path) -> Path:
    p = Path(urdf)
    if not p.is_absolute():
        p = example_robot_data_dir() / "example-robot-data" / "robots" / urdf
    if not p.exists():
        raise RobotConfigError(f"{path}: urdf {urdf!r} not found (looked at {p})")
    return check_input_file(p, label=f"{path}: urdf {urdf!r}", error=RobotConfigError,
                            max_bytes=MAX_URDF_BYTES)


_URDF_CHECKED: dict[tuple[str, float, str], None] = {}


def check_urdf(urdf: Path, path: Path | None = None) -> None:
    """What Pinocchio and coal would misread in a URDF, refused before they read it.

    The counts of joints and links (:data:`MAX_URDF_JOINTS`, :data:`MAX_URDF_LINKS`), and every
    collision mesh: it must exist and be a regular file of at most
    :data:`graspplan.scene.MAX_MESH_BYTES` (a missing one would leave the robot with kinematics
    only, failing later in the collision checker), and its vertices finite
    (:func:`graspplan.scene.check_mesh_file`; COLLADA files: no ``nan`` / ``inf`` in their float
    arrays). Checked once per URDF file and modification time.

    Raises
    ------
    RobotConfigError
        Naming the robot file, the URDF, the link and the mesh.
    """
    import xml.etree.ElementTree as ET

    from graspplan.scene import MAX_MESH_BYTES, check_mesh_file

    who = f"{path}: urdf {urdf}" if path is not None else f"urdf {urdf}"
    try:
        key = (str(urdf), urdf.stat().st_mtime, str(path))
    except OSError as e:
        raise RobotConfigError(f"{who}: cannot read: {e.strerror or e}") from None
    if key in _URDF_CHECKED:
        return
    try:
        root = ET.parse(urdf).getroot()
    except (ET.ParseError, OSError) as e:
        raise RobotConfigError(f"{who}: not a valid URDF (XML): {e}") from None
    joints, links = root.findall("joint"), root.findall("link")
    for what, items, bound in (("joints", joints, MAX_URDF_JOINTS),
                               ("links", links, MAX_URDF_LINKS)):
        if len(items) > bound:
            raise RobotConfigError(f"{who}: {len(items)} {what}; a robot has at most {bound}")
    share = example_robot_data_dir()
    for link in links:
        for col in link.findall("collision"):
            for mesh in col.iter("mesh"):
                name = mesh.get("filename") or ""
                where = f"{who}: link {link.get('name')}: collision mesh {name!r}"
                if name.startswith("package://"):
                    p = share / name[len("package://"):]
                elif name.startswith("file://"):
                    p = Path(name[len("file://"):])
                else:
                    p = Path(name) if Path(name).is_absolute() else urdf.parent / name
                if not name or not (p.exists() or p.is_symlink()):
                    raise RobotConfigError(f"{where} not found (looked at {p})")
                if p.suffix.lower() in (".stl", ".obj"):
                    check_mesh_file(p, where, error=RobotConfigError)
                else:
                    data = read_input_bytes(p, RobotConfigError, max_bytes=MAX_MESH_BYTES)
                    bad = _nonfinite_float_array(data)
                    if bad:
                        raise RobotConfigError(f"{where}: {bad}")
    _URDF_CHECKED[key] = None


def _nonfinite_float_array(data: bytes) -> str | None:
    """A COLLADA file's first ``<float_array>`` holding ``nan`` or ``inf`` (None: none)."""
    import re

    for m in re.finditer(rb"<float_array([^>]*)>([^<]*)<", data):
        if re.search(rb"(?i)(?<![a-z])(nan|inf)", m.group(2)):
            ident = re.search(rb'id="([^"]*)"', m.group(1))
            label = ident.group(1).decode("utf-8", "replace") if ident else "?"
            return f"float_array {label!r} holds a non-finite value (NaN or inf)"
    return None


def resolve_srdf(srdf: str, path: Path) -> Path:
    """An SRDF beside the robot file, else inside example-robot-data's ``robots/`` folder."""
    p = Path(srdf)
    if not p.is_absolute():
        local = path.parent / srdf
        p = local if local.is_file() else example_robot_data_dir() / "example-robot-data" / \
            "robots" / srdf
    if not p.exists():
        raise RobotConfigError(f"{path}: srdf {srdf!r} not found (looked beside the robot file "
                               f"and at {p})")
    return check_input_file(p, label=f"{path}: srdf {srdf!r}", error=RobotConfigError,
                            max_bytes=MAX_URDF_BYTES)


def per_joint_limits(value: Any, n: int, key: str, path: Path) -> NDArray[np.float64] | None:
    """A scalar or a list of ``n`` positive limits; ``None`` when absent."""
    if value is None:
        return None
    arr = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy() if np.ndim(value) == 0 \
        else np.asarray(value, dtype=float)
    if arr.shape != (n,):
        raise RobotConfigError(f"{path}: {key} has {arr.size} values, the robot has {n} joints")
    if not np.all(np.isfinite(arr) & (arr > 0)):
        raise RobotConfigError(f"{path}: {key} must be positive and finite, got {arr.tolist()}")
    return arr


# --------------------------------------------------------------------------------------------
# Cached Pinocchio models
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RobotDescription:
    """A robot file read and built: what every :class:`~graspplan.robot.robot.Robot` loaded
    from one file shares (never mutated).
    """

    path: Path
    cfg: dict
    urdf: Path
    full_model: pin.Model
    native_model: pin.Model  # the reduced model as Pinocchio reads the URDF ((cos, sin) joints)
    model: pin.Model  # the same with one angle per continuous joint (angle_model)
    tool_id: int
    locked_ids: tuple[int, ...]
    q_full_ref: NDArray[np.float64]


_CACHE: dict[tuple[str, float], RobotDescription] = {}


def load_description(path: Path) -> RobotDescription:
    """The robot file at ``path`` read, validated and built (cached per file and modification
    time).

    Raises
    ------
    RobotConfigError
        Naming the file, the key and the value (or the URDF's problem).
    """
    try:
        key = (str(path), path.stat().st_mtime)
    except OSError as e:
        raise RobotConfigError(f"{path}: cannot read: {e.strerror or e}") from None
    hit = _CACHE.get(key)
    if hit is not None:
        return hit
    cfg = read_robot_file(path)
    urdf = _resolve_urdf(str(cfg["urdf"]), path)
    check_urdf(urdf, path)
    try:
        full = pin.buildModelFromUrdf(str(urdf))
    except (RuntimeError, ValueError) as e:
        raise RobotConfigError(f"{path}: Pinocchio cannot read {urdf}: {e}") from None
    locked = cfg.get("locked_joints", {})
    q_ref = pin.neutral(full)
    ids = []
    for jname, val in locked.items():
        if not full.existJointName(jname):
            raise RobotConfigError(
                f"{path}: locked joint {jname!r} not in the URDF; joints: {list(full.names)[1:]}"
            )
        jid = full.getJointId(jname)
        jm, val = full.joints[jid], float(val)
        if jid in continuous_joints(full):
            q_ref[jm.idx_q:jm.idx_q + 2] = [np.cos(val), np.sin(val)]
        elif jm.nq != 1:
            raise RobotConfigError(f"{path}: locked joint {jname!r} is not a 1-DoF joint")
        else:
            q_ref[jm.idx_q] = val
        ids.append(jid)
    native = pin.buildReducedModel(full, ids, q_ref) if ids else full.copy()
    for j in range(1, native.njoints):
        if native.joints[j].nv == 1 and not np.linalg.norm(_joint_axis(native.joints[j])) > 1e-9:
            raise RobotConfigError(f"{path}: joint {native.names[j]!r} of {urdf.name} has a zero "
                                   "axis (<axis xyz=\"0 0 0\"/>): it cannot move")
    if native.nv > MAX_JOINTS:
        raise RobotConfigError(f"{path}: {native.nv} movable joints (after locked_joints); a "
                               f"robot has at most {MAX_JOINTS}")
    model = angle_model(native)
    if model.nq != model.nv or any(model.joints[j].nq != 1 for j in range(1, model.njoints)):
        bad = [f"{model.names[j]} ({_short(model.joints[j])})" for j in range(1, model.njoints)
               if model.joints[j].nq != 1]
        raise RobotConfigError(f"{path}: only 1-DoF joints (revolute, continuous, prismatic) "
                               f"are supported; not {', '.join(bad)}")
    g = cfg.get("gripper")
    for jname in [] if g is None else g.get("joints", []):
        if not full.existJointName(jname):
            raise RobotConfigError(f"{path}: gripper.joints: {jname!r} is not a joint of the "
                                   f"URDF; joints: {list(full.names)[1:]}")
        if full.joints[full.getJointId(jname)].nq != 1:
            raise RobotConfigError(f"{path}: gripper.joints: {jname!r} is not a 1-DoF joint")
    try:
        tool_id = resolve_frame(model, str(cfg["tool_frame"]))
    except RobotConfigError as e:
        raise RobotConfigError(f"{path}: {e}") from None
    built = RobotDescription(path, cfg, urdf, full, native, model, tool_id, tuple(ids), q_ref)
    _CACHE[key] = built
    return built
