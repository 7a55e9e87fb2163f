"""Many trials on an executor: :func:`verify_grasps`, results in input order.

The grasps are cut into fixed chunks of :data:`CHUNK` (independent of the number of workers),
each chunk builds (or reuses, per process) the MuJoCo world of the robot's hand and the object
and runs :func:`graspplan.sim.protocol.run_trial` on each grasp from a freshly reset state; a
trial depends only on its inputs, so the results are the same bytes whatever the executor and
its number of workers (:mod:`graspplan.parallel`).
"""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import Executor

import numpy as np
from numpy.typing import ArrayLike

from graspplan.errors import InputError
from graspplan.quaternion import compose_poses
from graspplan.sim.objects import ObjectBody
from graspplan.sim.protocol import Protocol, TrialResult, run_trial

__all__ = ["verify_grasps", "CHUNK"]

#: Grasps per work unit.
CHUNK = 16

_WORLDS: dict[tuple, object] = {}


def _world(robot: str, obj: ObjectBody):
    """The world of ``robot``'s hand and ``obj``, built once per process and object content
    (a worker receives a fresh copy of ``obj`` with every chunk).
    """
    import hashlib
    import pickle

    from graspplan.sim.hand import hand_model
    from graspplan.sim.world import build_world

    key = (robot, hashlib.sha256(pickle.dumps(obj)).hexdigest())
    w = _WORLDS.get(key)
    if w is None:
        if len(_WORLDS) > 8:
            _WORLDS.clear()
        w = build_world(hand_model(robot), obj)
        _WORLDS[key] = w
    return w


def _chunk(robot: str, obj: ObjectBody, grasps_world: np.ndarray, object_pose: np.ndarray,
           protocol: Protocol) -> list[TrialResult]:
    w = _world(robot, obj)
    return [run_trial(w, g, object_pose, protocol) for g in grasps_world]


def verify_grasps(robot: str, obj: ObjectBody, grasps: ArrayLike,
                  object_pose: ArrayLike = (0, 0, 0, 1, 0, 0, 0), *,
                  protocol: Protocol | None = None, executor: Executor | None = None
                  ) -> list[TrialResult]:
    """One trial per grasp, in input order.

    Parameters
    ----------
    robot : str
        A robot name or robot-file path (:func:`graspplan.robot.robot.load_robot`).
    obj : ObjectBody
    grasps : array_like of shape (n, 7)
        Grasp poses in the **object** frame ``[x y z qw qx qy qz]``.
    object_pose : array_like of shape (7,)
        The object in the world (gravity is world −z).
    executor : concurrent.futures.Executor, optional
        Where the chunks run (default: this process).
    """
    protocol = Protocol() if protocol is None else protocol
    g = np.asarray(grasps, dtype=float)
    if g.ndim != 2 or g.shape[1] != 7:
        raise InputError(f"grasps: expected an (n, 7) array of poses, got shape {g.shape}")
    if not np.all(np.isfinite(g)):
        raise InputError("grasps: NaN or inf in the poses")
    op = np.asarray(object_pose, dtype=float)
    gw = compose_poses(op, g) if len(g) else g  # (n, 7) in the world
    chunks: Sequence[np.ndarray] = [gw[i:i + CHUNK] for i in range(0, len(gw), CHUNK)]
    if executor is None:
        out = [_chunk(robot, obj, c, op, protocol) for c in chunks]
    else:
        futs = [executor.submit(_chunk, robot, obj, c, op, protocol) for c in chunks]
        out = [f.result() for f in futs]
    return [r for part in out for r in part]
