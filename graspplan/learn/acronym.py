r"""Real grasp data: ACRONYM's HDF5 files (Eppner, Mousavian & Fox, ICRA 2021) as grasp poses.

An ACRONYM file holds ``grasps/transforms`` (n, 4, 4), the object ← gripper transforms of a
Franka Panda parallel-jaw gripper (object mesh frame, metres), and
``grasps/qualities/flex/object_in_gripper`` (n,), 1 when the simulated grasp held the object.
The gripper frame has +z as the approach direction with the point between the fingertips
about :data:`PANDA_GRASP_DEPTH` along +z and the fingers closing along ±x. graspplan's grasp
frame (docs/model-format.md) has its origin between the fingertips and closes along +y, so

.. math::

    T_{og} = T_{o,\mathrm{gripper}} \; \mathrm{Trans}(0, 0, d) \; \mathrm{Rot}_z(90°).

Needs h5py (``pip install graspplan[acronym]``).
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from graspplan import quaternion as quat
from graspplan._io import read_input_bytes
from graspplan.errors import DemonstrationError
from graspplan.learn.demos import MAX_POSITION

__all__ = ["PANDA_GRASP_DEPTH", "GRIPPER_TO_GRASP", "AcronymGrasps", "read_acronym",
           "transforms_to_poses", "find_sample", "ACRONYM_ENV", "SAMPLE_HINT"]

#: Distance from the Panda gripper frame to the point between its fingertips, along +z [m].
PANDA_GRASP_DEPTH = 0.1034
#: Gripper frame → grasp frame ``[x y z qw qx qy qz]``: along +z, then 90° about z.
GRIPPER_TO_GRASP = np.array([0.0, 0.0, PANDA_GRASP_DEPTH, math.cos(math.pi / 4), 0.0, 0.0,
                             math.sin(math.pi / 4)])

_TRANSFORMS = "grasps/transforms"
_SUCCESS = "grasps/qualities/flex/object_in_gripper"


@dataclass(frozen=True)
class AcronymGrasps:
    """The grasps of one ACRONYM file, in graspplan's grasp frame."""

    poses: NDArray  #: (n, 7) object-frame grasp poses [x y z qw qx qy qz], qw >= 0
    success: NDArray  #: (n,) bool, simulated success
    object_file: str = ""  #: ``object/file``, the mesh
    scale: float = 1.0  #: ``object/scale``: mesh units × scale = metres
    source: str = ""
    sha256: str = ""


def transforms_to_poses(transforms, gripper_to_grasp=GRIPPER_TO_GRASP) -> NDArray:
    """Object ← gripper transforms (n, 4, 4) → object-frame grasp poses (n, 7)."""
    t = np.asarray(transforms, float)
    poses = quat.matrix_to_pose(t)
    out = quat.compose_poses(poses, np.asarray(gripper_to_grasp, float))
    out[:, 3:] = quat.canonical(quat.normalize(out[:, 3:]))
    return out


def _dataset(f, key: str, path):
    """``f[key]`` when it is an HDF5 dataset (not a group, not a link to nowhere)."""
    import h5py

    try:
        d = f[key]
    except (KeyError, OSError, ValueError) as e:
        raise DemonstrationError(f"{path}: {key}: cannot read ({e})") from None
    if not isinstance(d, h5py.Dataset):
        raise DemonstrationError(f"{path}: {key} must be a dataset, got a {type(d).__name__}")
    return d


def _numeric(f, key: str, path, kinds: str) -> NDArray:
    """The array of dataset ``key``; its dtype must be of one of numpy's ``kinds``."""
    d = _dataset(f, key, path)
    if d.dtype.kind not in kinds:
        raise DemonstrationError(f"{path}: {key} must hold numbers, got dtype {d.dtype}")
    try:
        a = np.asarray(d[()])
    except (OSError, ValueError, TypeError) as e:
        raise DemonstrationError(f"{path}: {key}: cannot read ({e})") from None
    return a


def read_acronym(path) -> AcronymGrasps:
    """Read an ACRONYM grasp file.

    Raises
    ------
    ImportError
        Without h5py.
    DemonstrationError
        Unreadable file, a missing dataset, wrong shapes, non-finite or non-rigid transforms
        (the message names the file, the dataset and the first bad grasp).
    """
    try:
        import h5py
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError("reading ACRONYM files needs h5py; try "
                          "'pip install graspplan[acronym]'") from e
    path = Path(path)
    raw = read_input_bytes(path, DemonstrationError)
    try:
        f = h5py.File(path, "r")
    except OSError as e:
        raise DemonstrationError(f"{path}: not an HDF5 file ({e})") from None
    with f:
        for key in (_TRANSFORMS, _SUCCESS):
            if key not in f:
                raise DemonstrationError(f"{path}: dataset {key!r} is missing (an ACRONYM file "
                                         f"has {_TRANSFORMS} and {_SUCCESS})")
        t = _numeric(f, _TRANSFORMS, path, "iuf").astype(float)
        s = _numeric(f, _SUCCESS, path, "biuf")
        obj = _dataset(f, "object/file", path)[()] if "object/file" in f else b""
        scale = 1.0
        if "object/scale" in f:
            sc = _numeric(f, "object/scale", path, "iuf")
            if sc.size != 1 or not np.isfinite(sc).all() or not float(sc.reshape(-1)[0]) > 0:
                raise DemonstrationError(f"{path}: object/scale must be one positive finite "
                                         f"number, got {sc.tolist()!r}"[:300])
            scale = float(sc.reshape(-1)[0])
    if t.ndim != 3 or t.shape[1:] != (4, 4) or len(t) == 0:
        raise DemonstrationError(f"{path}: {_TRANSFORMS} must have shape (n, 4, 4) with n >= 1, "
                                 f"got {t.shape}")
    if s.shape != (len(t),):
        raise DemonstrationError(f"{path}: {_SUCCESS} must have shape ({len(t)},), got {s.shape}")
    bad = ~np.all(np.isfinite(t.reshape(len(t), -1)), axis=1)
    if bad.any():
        raise DemonstrationError(f"{path}: {_TRANSFORMS}[{int(np.flatnonzero(bad)[0])}] holds "
                                 "NaN or inf")
    far = np.flatnonzero(np.abs(t[:, :3, 3]).max(axis=1) > MAX_POSITION)
    if far.size:
        i = int(far[0])
        raise DemonstrationError(f"{path}: {_TRANSFORMS}[{i}]: translation beyond "
                                 f"±{MAX_POSITION:g} m (positions are bounded)")
    rot = t[:, :3, :3]
    err = np.abs(rot @ np.swapaxes(rot, 1, 2) - np.eye(3)).max(axis=(1, 2))
    det = np.linalg.det(rot)
    bad = (err > 1e-4) | (det < 0) | np.any(np.abs(t[:, 3] - [0, 0, 0, 1]) > 1e-6, axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise DemonstrationError(f"{path}: {_TRANSFORMS}[{i}] is not a rigid transform "
                                 f"(|RRᵀ − I| = {err[i]:.2g}, det R = {det[i]:.3g})")
    if not np.all(np.isin(s, (0, 1))):
        raise DemonstrationError(f"{path}: {_SUCCESS} must hold 0/1 values")
    if isinstance(obj, np.ndarray) and obj.shape == ():
        obj = obj.item()
    if isinstance(obj, bytes):
        obj = obj.decode("utf-8", "replace")
    if not isinstance(obj, str):
        raise DemonstrationError(f"{path}: object/file must be a string, got {type(obj).__name__}")
    return AcronymGrasps(transforms_to_poses(t), s.astype(bool), str(obj), scale, str(path),
                         hashlib.sha256(raw).hexdigest())


# --------------------------------------------------------------------------- the sample

#: Environment variable naming the ACRONYM sample: an ``.h5`` file or a folder holding one.
ACRONYM_ENV = "GRASPPLAN_ACRONYM"
#: Where to get the sample when it is missing (it is CC BY-NC 4.0, so graspplan does not ship it).
SAMPLE_HINT = (
    f"set {ACRONYM_ENV} to an ACRONYM .h5 file or a folder of them, e.g. the Mug example "
    "'Mug_10f6e09036350e92b3f21f1137c3c347_0.0002682457830986903.h5' from "
    "https://github.com/NVlabs/acronym (folder data/examples/, CC BY-NC 4.0)")


def find_sample(environ=None) -> Path | None:
    """The ACRONYM sample file, or None when it is not on this machine.

    Looked up, in order: ``$GRASPPLAN_ACRONYM`` (a ``.h5`` file, or a folder: its first
    ``*.h5`` by name); then ``shared/data/acronym/`` in the folder that holds this checkout
    (a development layout, only when graspplan runs from a checkout). The data set is
    CC BY-NC 4.0 and not shipped; :data:`SAMPLE_HINT` says how to get it.

    Parameters
    ----------
    environ : mapping, optional
        The environment to read (default ``os.environ``).

    Returns
    -------
    Path or None

    Raises
    ------
    DemonstrationError
        ``$GRASPPLAN_ACRONYM`` is set but names no ``.h5`` file.
    """
    import os

    env = os.environ if environ is None else environ
    given = env.get(ACRONYM_ENV)
    if given:
        p = Path(given).expanduser()
        if p.is_file():
            return p
        if p.is_dir():
            files = sorted(p.glob("*.h5"))
            if files:
                return files[0]
        raise DemonstrationError(f"{ACRONYM_ENV}={given}: no such .h5 file, nor a folder "
                                 f"holding one")
    checkout = Path(__file__).resolve().parents[2]
    if (checkout / "pyproject.toml").is_file():
        files = sorted((checkout.parent / "shared" / "data" / "acronym").glob("*.h5"))
        if files:
            return files[0]
    return None
