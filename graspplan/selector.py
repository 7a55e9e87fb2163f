"""GraspSelector: feasible — reachable *and* collision-free — ranked grasp candidates.

For each chosen cluster (all of them by default, candidates allotted by weight) object-frame
grasp poses are sampled from the cluster and expressed in the world for the object's pose. A
candidate is **feasible** when

1. its **pre-grasp** pose (backed off along the grasp frame's approach axis +z) and its
   **grasp** pose have IK solutions inside the joint limits on one IK branch (the grasp solved
   from the pre-grasp solution, no joint more than ``max_joint_step`` away), and so have the
   points of the straight approach between them (at most ``approach_step`` of hand travel
   apart, each seeded between the two end solutions): the one approach rule of
   :func:`~graspplan.robot.ik.solve_approach_batch`, which the reachability study applies too;
2. none of those configurations is in collision (:class:`~graspplan.robot.collision.
   CollisionChecker`): no self-collision, no link touches the table or an obstacle, no link
   but the fingers touches the object, and the open fingers sink at most 1 mm into it.

A **girdle** cluster leaves one rotation free (the hand may turn about the object-frame axis
``b = u₂ ⊗ u₁*``): each sample is turned about that axis through its grasp point (which leaves
its density unchanged) over ``sweep`` angles; every angle's IK is solved (in one batch with all
other candidates), the angles are scored, and the best-scoring **collision-free** angle is the
sample's candidate (so a hammer lying on a table gets its handle grasp from above). **Watson**
clusters are covered by their sampled orientations.

Candidates are scored by a weighted sum of

- ``limit_margin``: the smallest joint-limit margin as a fraction of the joint's range, ×2:
  1 with every joint mid-range, 0 with a joint at a limit (in [0, 1]);
- ``manipulability``: √det(J Jᵀ) of the grasp-frame Jacobian at ``q_goal`` over the robot's
  best over random configurations (≥ 0, about 1 at the best);
- ``distance``: −‖q_goal − q0‖ / (π √nq) (≤ 0; −1 when every joint turns by π);
- ``density``: exp(Δ/6) with Δ ≤ 0 the pose's log-density under its cluster minus the
  cluster's log-density at its centre (in (0, 1]: 1 at the centre);

and ranked, best first. Nothing that shapes an answer is kept between calls: the robot's base,
the object pose and the scene are read by every :meth:`GraspSelector.select`. For speed each
thread keeps its own collision checker of the scene, built on its first call and re-posed on
the next ones (:meth:`~graspplan.robot.collision.CollisionChecker.set_object`, which answers
exactly as a fresh checker), so threads may share a selector (but not a robot: see
:class:`~graspplan.robot.Robot`).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import re
import threading
import time
import warnings
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspplan import quaternion as quat
from graspplan.deprecation import renamed
from graspplan.errors import InputError
from graspplan.menu import GraspMenu, poses_to_world, sample_cluster
from graspplan.model import AffordanceModel, object_mesh_path
from graspplan.robot.ik import (
    APPROACH_STEP,
    MAX_JOINT_STEP,
    PREGRASP_OFFSET,
    IKSettings,
    approach_waypoints,
    check_target,
    pregrasp_pose,
    solve_approach_batch,
    solve_approach_path,
)
from graspplan.robot.kinematics import chain_of
from graspplan.robot.robot import Robot
from graspplan.robot.turns import wrap_difference
from graspplan.scene import Scene

__all__ = ["ScoreWeights", "Candidate", "Selection", "GraspSelector"]

@dataclass(frozen=True)
class ScoreWeights:
    """Weights of the score parts (see the module docstring)."""

    limit_margin: float = 1.0
    manipulability: float = 1.0
    distance: float = 0.5
    density: float = 0.5


@dataclass(frozen=True)
class Candidate:
    """A feasible grasp (world frame unless said otherwise)."""

    cluster: str
    score: float
    score_parts: dict
    grasp_pose: NDArray  #: (7,) grasp frame in the world [x y z qw qx qy qz]
    pregrasp_pose: NDArray  #: (7,)
    q_goal: NDArray  #: (nq,) IK solution of the grasp pose
    q_pregrasp: NDArray  #: (nq,) IK solution of the pre-grasp pose
    object_frame_pose: NDArray  #: (7,) the grasp pose in the object frame
    girdle_angle: float | None = None  #: [rad] the turn about the free axis chosen (girdle)
    q_approach: NDArray | None = None  #: (k, nq) the checked straight-approach configurations
    penetration: float = 0.0  #: [m] deepest finger penetration into the object (≤ 1 mm)
    clearance: float | None = None  #: [m] smallest link–environment distance (None: not computed)

    def to_dict(self) -> dict:
        """A JSON-safe dict (lists and floats; angles in degrees)."""
        def lst(a):
            return [float(x) for x in a]

        clear = self.clearance
        return {"cluster": self.cluster, "score": float(self.score),
                "score_parts": {k: float(v) for k, v in self.score_parts.items()},
                "grasp_pose": lst(self.grasp_pose), "pregrasp_pose": lst(self.pregrasp_pose),
                "q_goal": lst(self.q_goal), "q_pregrasp": lst(self.q_pregrasp),
                "object_frame_pose": lst(self.object_frame_pose),
                "girdle_angle_deg": None if self.girdle_angle is None
                else float(np.rad2deg(self.girdle_angle)),
                "clearance": None if clear is None or not math.isfinite(clear) else float(clear),
                "penetration": float(self.penetration)}


@dataclass
class Selection:
    """The ranked candidates and, for each cluster, what was sampled and why grasps failed."""

    candidates: list[Candidate]
    sampled: dict = field(default_factory=dict)  #: cluster → poses sampled
    reachable: dict = field(default_factory=dict)  #: cluster → feasible candidates
    unreachable: dict = field(default_factory=dict)  #: cluster → reason (no candidate)
    rejected: dict = field(default_factory=dict)  #: cluster → {reason: count} over every pose tried
    elapsed: float = 0.0  #: [s]
    timing: dict = field(default_factory=dict)  #: [s] per stage: "ik", "collision", "other"

    @property
    def best(self) -> Candidate | None:
        """The best-scoring candidate, or None."""
        return self.candidates[0] if self.candidates else None

    def to_dict(self, top: int | None = None) -> dict:
        """A JSON-safe dict of the ``top`` best candidates (all by default) and the summary."""
        cands = self.candidates if top is None else self.candidates[:top]
        return {"candidates": [dict(rank=i + 1, **c.to_dict()) for i, c in enumerate(cands)],
                "sampled": self.sampled, "reachable": self.reachable,
                "unreachable": self.unreachable, "rejected": self.rejected,
                "elapsed_s": float(self.elapsed),
                "timing_s": {k: float(v) for k, v in self.timing.items()}}


def _allot(n: int, weights: NDArray) -> NDArray:
    """n items split by weight, largest remainder, at least one each (when n allows)."""
    w = np.asarray(weights, float) / np.sum(weights)
    k = len(w)
    base = np.ones(k, int) if n >= k else np.zeros(k, int)
    rest = n - base.sum()
    share = rest * w
    c = base + np.floor(share).astype(int)
    left = n - c.sum()
    order = np.argsort(-(share - np.floor(share)), kind="stable")
    c[order[:left]] += 1
    return c


_NUMBER = re.compile(r"\s*\d+(\.\d+)?\s*mm")


def _reason_key(reason: str) -> str:
    """A collision reason without its depth, for counting ("… sinks into the object")."""
    return _NUMBER.sub("", reason)


class GraspSelector:
    """Feasible grasps of one object's menu for one robot in a scene.

    Parameters
    ----------
    menu : GraspMenu, AffordanceModel or path
    robot : Robot
        Its :attr:`~graspplan.robot.Robot.base` (the robot's pose in the world) is read by
        every :meth:`select`.
    obj : str, optional
        The object, when the menu holds several.
    scene : Scene, optional
        The environment (table, obstacles). The object itself is added at the object pose of
        each :meth:`select` from the model file's ``geometry`` (or ``object_mesh``).
    table : float, optional
        [m] a table top at this height (overrides the scene's ``table``).
    object_mesh : path, optional
        An OBJ / STL mesh of the object (object frame), used instead of the model's geometry.
    pregrasp_offset : float
        [m] back-off of the pre-grasp pose along the approach axis.
    weights : ScoreWeights
    sweep : int
        Angles of a girdle's sweep (over the full turn).
    refine : int
        Extra angles tried around a girdle sample's chosen angle (0: none).
    ik_attempts : int
        Seeds tried per pre-grasp pose by the batched IK (``q0``, home, then the
        robot's seed-library configurations nearest the pose; no random restarts, so a seeded
        selection is reproducible). The grasp pose and the approach are solved from the
        pre-grasp solution.
    max_joint_step : float
        [rad] largest joint change allowed between consecutive approach configurations and
        between the pre-grasp and grasp configurations (one IK branch).
    approach_step : float
        [m] largest hand travel between two checked configurations of the straight approach.
    ik_settings : IKSettings, optional
        Tolerances and constants of the IK core (its ``max_joint_step`` is replaced).
    floor : float, optional
        Deprecated alias of ``table``.
    fingers : {"open", "closed"} or float or sequence of float
        The gripper opening every check uses (a fraction 0 open … 1 closed, or the gripper
        joints' values, validated against the URDF's limits); the robot file's ``open`` by
        default.
    """

    def __init__(self, menu, robot: Robot, *, obj: str | None = None,
                 scene: Scene | None = None, table: float | None = None, object_mesh=None,
                 pregrasp_offset: float = PREGRASP_OFFSET, weights: ScoreWeights | None = None,
                 sweep: int = 16, refine: int = 2, ik_attempts: int = 6,
                 max_joint_step: float = MAX_JOINT_STEP, approach_step: float = APPROACH_STEP,
                 ik_settings: IKSettings | None = None, floor: float | None = None,
                 fingers: str | float | Sequence[float] = "open"):
        if isinstance(menu, AffordanceModel):
            menu = GraspMenu(menu)
        elif not isinstance(menu, GraspMenu):
            menu = GraspMenu.load(menu)
        if floor is not None:
            warnings.warn("GraspSelector(floor=...) is deprecated: use table=...",
                          DeprecationWarning, stacklevel=2)
            table = floor if table is None else table
        if not (math.isfinite(pregrasp_offset) and pregrasp_offset >= 0):
            raise InputError(f"pregrasp_offset must be >= 0 [m], got {pregrasp_offset}")
        if sweep < 2:
            raise InputError(f"sweep must be >= 2 angles, got {sweep}")
        if refine < 0:
            raise InputError(f"refine must be >= 0, got {refine}")
        if not (math.isfinite(approach_step) and approach_step > 0):
            raise InputError(f"approach_step must be > 0 [m], got {approach_step}")
        if table is not None and not math.isfinite(table):
            raise InputError(f"table must be a finite height [m], got {table}")
        from graspplan.robot.geometry import finger_values

        finger_values(robot, fingers)  # validated against the URDF's limits
        self.fingers = fingers
        self.menu = menu
        self.robot = robot
        self.obj = menu.model(obj).object
        env = Scene() if scene is None else scene
        self.scene = env if table is None else env.with_table(float(table))
        self.object_mesh = object_mesh
        self.pregrasp_offset = float(pregrasp_offset)
        self.weights = weights or ScoreWeights()
        self.sweep = int(sweep)
        self.refine = int(refine)
        if int(ik_attempts) != ik_attempts or ik_attempts < 1:
            raise InputError(f"ik_attempts must be an integer >= 1, got {ik_attempts}")
        self.ik_attempts = int(ik_attempts)
        self.max_joint_step = float(max_joint_step)
        self.approach_step = float(approach_step)
        base_settings = IKSettings() if ik_settings is None else ik_settings
        self.ik = dataclasses.replace(base_settings, max_joint_step=self.max_joint_step,
                                      pregrasp_offset=self.pregrasp_offset)
        model = menu.model(self.obj)
        self._geometry = model.extra.get("geometry") if hasattr(model, "extra") else None
        self._model_mesh = object_mesh_path(model)
        self._mix = menu.mixture(self.obj)  # its densities and samplers (public methods)
        self._names = menu.cluster_names(self.obj)
        specs = menu.cluster_specs(self.obj)  # the per-cluster view
        w = np.array([c.weight for c in specs], float)
        self._weights = w / w.sum()
        self._free_axes = [c.free_axis for c in specs]  # None: a Watson cluster
        # each cluster's log-density at its centre (mode), for the density score: the diagonal
        # of (centres × clusters), a block of rows at a time (one row per cluster was O(K²)
        # calls' worth of coefficients)
        centres = np.array([np.concatenate([c.mean, quat.normalize(c.orientation.axes[0])])
                            for c in specs])  # (K, 7): each cluster's mean and mode
        self._centre_logp = np.empty(len(centres))
        for a in range(0, len(centres), 256):
            b = min(a + 256, len(centres))
            block = self._mix.component_log_density(centres[a:b])  # (b - a, K)
            self._centre_logp[a:b] = block[np.arange(b - a), np.arange(a, b)]
        self._manip_ref = _best_manipulability(robot)
        self._local = threading.local()  # each thread's collision checker (see _checker)

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        del state["_local"]  # a thread's checker stays in its thread
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._local = threading.local()

    def at_base(self, pose: ArrayLike) -> GraspSelector:
        """The same selector for its robot standing at ``pose`` (7,) in the world
        (:meth:`Robot.at_base <graspplan.robot.robot.Robot.at_base>`): the menu, the scene and
        the densities are shared; the collision checkers are the new selector's own.
        """
        new = copy.copy(self)
        new.robot = self.robot.at_base(pose)
        new._local = threading.local()
        return new

    @property
    def table(self) -> float | None:
        """[m] the table-top height of the scene, or None."""
        return self.scene.table

    # ------------------------------------------------------------------ the scene of a call

    def scene_at(self, object_pose: ArrayLike) -> Scene:
        """The scene with the object placed at ``object_pose`` (7,): the ``object_mesh`` given,
        else the model file's ``geometry``, else its ``object_mesh``; no object without any.
        """
        if self.object_mesh is not None:
            return self.scene.with_object_mesh(self.object_mesh, object_pose)
        if self._geometry:
            return self.scene.with_object(self._geometry, object_pose)
        if self._model_mesh is not None:
            return self.scene.with_object_mesh(self._model_mesh[0], object_pose,
                                               scale=self._model_mesh[1])
        return self.scene

    def checker_at(self, object_pose: ArrayLike):
        """A new :class:`~graspplan.robot.collision.CollisionChecker` of the scene at the pose
        (the caller's own: :meth:`select` checks with one that answers the same).
        """
        from graspplan.robot.collision import CollisionChecker

        return CollisionChecker(self.robot, self.scene_at(object_pose), fingers=self.fingers)

    def _checker(self, object_pose: NDArray):
        """The calling thread's collision checker, with the object at ``object_pose`` (7,).

        Built on the thread's first call (and again when the robot, the scene or the object
        mesh was replaced since), else the thread's checker with the object moved by
        :meth:`~graspplan.robot.collision.CollisionChecker.set_object`: the same answers as
        :meth:`checker_at` (no rebuild: ~2 ms a call). Never shared between threads.
        """
        from graspplan.robot.collision import CollisionChecker

        scene = self.scene_at(object_pose)
        key = (self.robot, self.scene, self.object_mesh, self.fingers)
        hit = getattr(self._local, "checker", None)
        if hit is not None and all(a is b for a, b in zip(hit[0], key)):
            try:
                hit[1].set_object(scene)
                return hit[1]
            except InputError:  # the object's shapes changed: a new checker
                pass
        checker = CollisionChecker(self.robot, scene, fingers=self.fingers)
        self._local.checker = (key, checker)
        return checker

    # ------------------------------------------------------------------ scoring

    def _score_parts(self, q_goal: NDArray, q0: NDArray, density: NDArray) -> dict:
        """Score parts of configurations ``q_goal`` (n, nq); see the module docstring."""
        rob = self.robot
        lim = np.isfinite(rob.q_max - rob.q_min)  # a continuous joint has no limit to keep off
        lo, hi = rob.q_min[lim], rob.q_max[lim]
        margin = (np.min(np.minimum(q_goal[:, lim] - lo, hi - q_goal[:, lim]) / (hi - lo),
                         axis=1) * 2.0 if lim.any() else np.ones(len(q_goal)))
        manip = _manipulability(rob, q_goal) / self._manip_ref
        step = q_goal - q0
        if rob.continuous.any():  # the short way round
            c = rob.continuous
            step[:, c] = wrap_difference(step[:, c])
        dist = -np.linalg.norm(step, axis=1) / (math.pi * math.sqrt(rob.nq))
        return {"limit_margin": margin, "manipulability": manip, "distance": dist,
                "density": np.asarray(density, float)}

    def _total(self, parts: dict) -> NDArray:
        return sum(getattr(self.weights, name) * v for name, v in parts.items())

    # ------------------------------------------------------------------ the query

    def select(self, object_pose: ArrayLike, *, clusters=None, n_candidates: int = 32,
               q0: ArrayLike | None = None, rng: np.random.Generator | None = None,
               clearance: int | None = None, q_current: ArrayLike | None = None) -> Selection:
        """Ranked feasible grasps for the object at ``object_pose``.

        Parameters
        ----------
        object_pose : array_like of shape (7,)
            The object frame in the world ``[x y z qw qx qy qz]``.
        clusters : str or list of str, optional
            The clusters to consider (all by default); candidates are allotted by weight.
        n_candidates : int
            Poses sampled in all.
        q0 : array_like of shape (nq,), optional
            The robot's configuration now (home by default): the IK seed and the distance term.
            ``q_current`` is its deprecated 0.1 name.
        rng : numpy.random.Generator, optional
        clearance : int, optional
            Compute the clearance (smallest link–environment distance along the pre-grasp,
            approach and grasp configurations: coal on the links' meshes, exact) of the
            ``clearance`` best candidates (all by default; 0 for none; ~0.25 ms a candidate
            for the Panda).

        Returns
        -------
        Selection
        """
        t0 = time.perf_counter()
        obj_pose = check_target(object_pose, what="object pose")
        if int(n_candidates) != n_candidates or n_candidates < 1:
            raise InputError(f"n_candidates must be an integer >= 1, got {n_candidates}")
        rng = np.random.default_rng(0) if rng is None else rng
        rob = self.robot
        q0 = renamed("GraspSelector.select", "q_current", q_current, "q0", q0)
        qc = np.array(rob.q_home if q0 is None else rob.check_q(
            q0, what="q0", within_limits=True))
        idx = self._cluster_indices(clusters)
        counts = _allot(int(n_candidates), self._weights[idx])
        checker = self._checker(obj_pose)
        timing = {"ik": 0.0, "collision": 0.0}
        cands: list[Candidate] = []
        sampled, reachable, unreachable, rejected = {}, {}, {}, {}
        for k, n in zip(idx, counts):
            name = self._names[k]
            sampled[name], reachable[name] = int(n), 0
            if n == 0:
                continue
            xs = sample_cluster(self._mix, k, int(n), rng)  # (n, 7) object frame
            reasons: Counter = Counter()
            found = self._cluster_candidates(k, xs, obj_pose, qc, checker, reasons, timing)
            cands += found
            reachable[name] = len(found)
            rejected[name] = dict(reasons.most_common())
            if not found:
                why = reasons.most_common(1)[0][0] if reasons else "nothing sampled"
                unreachable[name] = (f"none of {n} sampled grasps is feasible "
                                     f"(most often: {why})")
        cands.sort(key=lambda c: -c.score)
        n_clear = len(cands) if clearance is None else max(0, int(clearance))
        if n_clear:
            t1 = time.perf_counter()
            top = self._certified(cands[:n_clear], checker, reachable, rejected, unreachable)
            cands = [self._with_clearance(c, checker) for c in top] + cands[n_clear:]
            timing["collision"] += time.perf_counter() - t1
        elapsed = time.perf_counter() - t0
        timing["other"] = max(0.0, elapsed - timing["ik"] - timing["collision"])
        return Selection(cands, sampled, reachable, unreachable, rejected, elapsed, timing)

    def _cluster_indices(self, clusters) -> list[int]:
        names = self._names
        if clusters is None:
            return list(range(len(names)))
        clusters = [clusters] if isinstance(clusters, str) else list(clusters)
        out = []
        for c in clusters:
            if c not in names:
                raise InputError(f"{self.obj}: no cluster {c!r}; available: {', '.join(names)}")
            out.append(names.index(c))
        return out

    def _angles(self, k: int) -> NDArray:
        """The sweep angles of cluster ``k`` [rad], shape (m,) (one angle 0 for Watson)."""
        if self._free_axes[k] is None:
            return np.zeros(1)
        return np.arange(self.sweep) * (2 * math.pi / self.sweep)

    def _turn(self, k: int, xs: NDArray, angles: NDArray) -> NDArray:
        """Object-frame poses ``xs`` (n, 7) turned by ``angles`` (m,), shape (n, m, 7).

        The turn is about cluster k's free axis through the grasp points; a Watson cluster's
        poses are unchanged.
        """
        axis = self._free_axes[k]
        if axis is None:
            return np.repeat(xs[:, None, :], len(angles), axis=1)
        return quat.turn_about_axis(xs, axis, angles)

    def _cluster_candidates(self, k, xs, obj_pose, qc, checker, reasons, timing):
        """The feasible candidate of each sample of cluster ``k`` (at most one per sample).

        Every angle of every sample is solved at once (pre-grasp and grasp IK, one batch) and
        scored; :meth:`_rounds` then resolves each sample at its best-scoring angle that is
        collision-free. A girdle sample's chosen angle is refined the same way among
        ``refine`` angles on each side of it (within half a sweep step).
        """
        n = len(xs)
        angles = self._angles(k)
        m = len(angles)
        lp = self._mix.component_log_density(xs)[:, k]
        density = np.exp(np.minimum(lp - self._centre_logp[k], 0.0) / 6.0)  # (n,)
        poses_o = self._turn(k, xs, angles).reshape(n * m, 7)
        poses_w = poses_to_world(poses_o, obj_pose)
        # a sweep has many angles: two seeds each (the current configuration, home) suffice
        attempts = self.ik_attempts if m == 1 else min(2, self.ik_attempts)
        sol = self._solve(poses_w, np.broadcast_to(qc, (n * m, len(qc))), attempts, checker,
                          timing)
        for r in sol.why[~sol.ok]:
            reasons[r] += 1
        score, parts = self._scores(sol, qc, np.repeat(density, m))
        groups = np.arange(n * m).reshape(n, m)
        found = self._rounds(poses_w, sol, score, groups, checker, reasons, timing)
        chosen = {i: _Choice(poses_w[r], poses_o[r], float(angles[r - i * m]), float(score[r]),
                             {nm: float(v[r]) for nm, v in parts.items()}, *rest)
                  for i, (r, *rest) in found.items()}
        if m > 1 and self.refine and chosen:
            self._refine(chosen, k, xs, obj_pose, qc, density, checker, timing)
        return [Candidate(self._names[k], c.score, c.parts, _ro(c.pose_w),
                          _ro(pregrasp_pose(c.pose_w, self.pregrasp_offset)), _ro(c.q_goal),
                          _ro(c.q_pre), _ro(c.pose_o),
                          None if m == 1 else c.theta % (2 * math.pi), _ro(c.path),
                          float(c.penetration))
                for _, c in sorted(chosen.items())]

    def _refine(self, chosen: dict, k, xs, obj_pose, qc, density, checker, timing) -> None:
        """Replace girdle choices by a better-scoring feasible angle nearby.

        Among ``refine`` angles on each side (within half a sweep step), all samples in one
        batch.
        """
        h = math.pi / self.sweep  # half the sweep step
        steps = h * np.arange(1, self.refine + 1) / self.refine
        offs = np.concatenate([steps, -steps])  # (2R,)
        smp = np.array(sorted(chosen))
        th = np.array([chosen[i].theta for i in smp])[:, None] + offs[None, :]  # (S, 2R)
        r_o = np.concatenate([self._turn(k, xs[i][None], th[j])[0] for j, i in enumerate(smp)])
        r_w = poses_to_world(r_o, obj_pose)
        seeds = np.repeat(np.array([chosen[i].q_pre for i in smp]), len(offs), axis=0)
        sol = self._solve(r_w, seeds, 1, checker, timing)
        score, parts = self._scores(sol, qc, np.repeat(density[smp], len(offs)))
        # only the angles that beat their sample's choice compete
        score[score <= np.repeat([chosen[i].score for i in smp], len(offs))] = -np.inf
        groups = np.arange(len(r_w)).reshape(len(smp), len(offs))
        for g, (r, *rest) in self._rounds(r_w, sol, score, groups, checker, Counter(),
                                          timing).items():
            chosen[int(smp[g])] = _Choice(r_w[r], r_o[r], float(th.reshape(-1)[r]),
                                          float(score[r]),
                                          {nm: float(v[r]) for nm, v in parts.items()}, *rest)

    def _scores(self, sol, qc: NDArray, density: NDArray) -> tuple[NDArray, dict]:
        """Scores (n,) of solved candidates (−inf where unsolved) and their parts."""
        n = len(sol.ok)
        score = np.full(n, -np.inf)
        parts = {}
        if sol.ok.any():
            sub = self._score_parts(sol.q_goal[sol.ok], qc, density[sol.ok])
            for name, v in sub.items():
                parts[name] = np.full(n, np.nan)
                parts[name][sol.ok] = v
            score[sol.ok] = self._total(sub)
        return score, parts

    def _rounds(self, poses_w, sol, score, groups, checker, reasons, timing) -> dict:
        """Resolve each group of candidates at its best-scoring feasible one.

        Parameters
        ----------
        poses_w : ndarray of shape (n, 7)
        sol : _Solved
            Pre-grasp and grasp IK of the ``n`` candidates.
        score : ndarray of shape (n,)
            −inf: never tried.
        groups : ndarray of int, shape (n_groups, m)
            The candidates of each group (a sample's angles).

        Returns
        -------
        dict
            group → ``(row, q_pregrasp (nq,), q_goal (nq,), q_approach (W, nq), penetration)``.

        In each round, every unresolved group's best remaining candidate is checked at its
        grasp and pre-grasp configurations; the survivors' straight approaches are solved in
        one batch (:func:`~graspplan.robot.ik.solve_approach_path`: each point seeded between
        the two end solutions, ≤ ``approach_step`` apart) and checked.
        """
        n_groups, m = groups.shape
        gs = score[groups]
        order = np.take_along_axis(groups, np.argsort(-gs, axis=1, kind="stable"), axis=1)
        n_valid = np.isfinite(gs).sum(axis=1)
        nxt = np.zeros(n_groups, int)
        done = np.zeros(n_groups, bool)
        chosen: dict[int, tuple] = {}
        n_way = approach_waypoints(self.pregrasp_offset, self.approach_step)
        while True:
            live = np.flatnonzero(~done & (nxt < n_valid))
            if live.size == 0:
                return chosen
            rows = order[live, nxt[live]]
            nxt[live] += 1
            t1 = time.perf_counter()
            ends = [checker.check_path(np.vstack([sol.q_goal[r], sol.q_pre[r]]),
                                       penetration=False) for r in rows]
            timing["collision"] += time.perf_counter() - t1
            for rep in ends:
                if not rep.ok:
                    reasons[_reason_key(rep.reason)] += 1
            clear = np.array([rep.ok for rep in ends], bool)
            if not clear.any():
                continue
            rc, gc = rows[clear], live[clear]
            t1 = time.perf_counter()
            path_ok, path = solve_approach_path(self.robot, poses_w[rc], sol.q_pre[rc],
                                                sol.q_goal[rc], waypoints=n_way,
                                                pregrasp_offset=self.pregrasp_offset,
                                                settings=self.ik)
            timing["ik"] += time.perf_counter() - t1
            won = []  # (j, row, group) of the candidates whose whole approach is clear
            t1 = time.perf_counter()
            for j, (r, g) in enumerate(zip(rc, gc)):
                if not path_ok[j]:
                    reasons["the straight approach leaves the IK branch"] += 1
                    continue
                if n_way:
                    rep = checker.check_path(path[j], penetration=False)
                    if not rep.ok:
                        reasons[_reason_key(rep.reason)] += 1
                        continue
                won.append((j, int(r), int(g)))
            # the fingers sink deepest at the end of the approach: the grasps' depths
            pens = checker.penetrations(sol.q_goal[[r for _, r, _ in won]]) if won else []
            timing["collision"] += time.perf_counter() - t1
            for (j, r, g), pen in zip(won, pens):
                chosen[g] = (r, sol.q_pre[r], sol.q_goal[r], path[j], float(pen))
                done[g] = True

    def _certified(self, cands: list[Candidate], checker, reachable: dict, rejected: dict,
                   unreachable: dict) -> list[Candidate]:
        """The candidates whose pre-grasp → approach → grasp motion is certified free on the
        exact geometry (:meth:`~graspplan.robot.certify.MotionCertifier.certify_dense`: no
        link point moves more than 2 mm between two checks); the others are counted as
        rejected with the contact.
        """
        from graspplan.robot.certify import certifier_of

        cert = certifier_of(checker)
        out = []
        for c in cands:
            assert c.q_approach is not None  # every feasible candidate has its approach
            r = cert.certify_dense(np.vstack([c.q_pregrasp, c.q_approach, c.q_goal]))
            if r.ok:
                out.append(c)
                continue
            reachable[c.cluster] -= 1
            why = f"the approach is not certified free ({r.reason})"
            rejected.setdefault(c.cluster, {})
            rejected[c.cluster][why] = rejected[c.cluster].get(why, 0) + 1
            if reachable[c.cluster] == 0:
                unreachable[c.cluster] = f"no sampled grasp is feasible ({why})"
        return out

    def _with_clearance(self, c: Candidate, checker) -> Candidate:
        """``c`` with its clearance and deepest penetration over its grasp, pre-grasp and
        approach configurations (which :meth:`_rounds` checked free with ``checker``).
        """
        assert c.q_approach is not None  # every feasible candidate has its approach
        clear, pen = checker.path_clearance(np.vstack([c.q_goal, c.q_pregrasp, c.q_approach]))
        return Candidate(c.cluster, c.score, c.score_parts, c.grasp_pose, c.pregrasp_pose,
                         c.q_goal, c.q_pregrasp, c.object_frame_pose, c.girdle_angle,
                         c.q_approach, max(c.penetration, float(pen)), float(clear))

    # ------------------------------------------------------------------ inverse kinematics

    def _solve(self, poses_w: NDArray, seeds: NDArray, attempts: int, checker,
               timing) -> _Solved:
        """Pre-grasp and grasp IK of world grasp poses (n, 7) on one branch (one batch).

        Seeded from ``seeds`` (n, nq); poses whose grasp or pre-grasp point is below the table
        top, or whose hand is in the table there (``checker.table_hits``), are not solved.
        """
        n = len(poses_w)
        t0 = time.perf_counter()
        t_col = 0.0
        why = np.full(n, "ok", dtype=object)
        q_pre = np.full((n, self.robot.nq), np.nan)
        q_goal = np.full((n, self.robot.nq), np.nan)
        ok = np.zeros(n, bool)
        try_ = np.ones(n, bool)
        z_table = self.scene.table
        if z_table is not None:
            pre_w = pregrasp_pose(poses_w, self.pregrasp_offset)
            below = np.minimum(poses_w[:, 2], pre_w[:, 2]) < z_table
            why[below] = "the grasp point is below the table top"
            try_ &= ~below
            # the hand moves with the grasp frame: where it is in the table, no arm helps
            t1 = time.perf_counter()
            rows = np.flatnonzero(try_)
            for poses in (poses_w, pre_w):
                for r, name in zip(rows, checker.table_hits(poses[rows])):
                    if name is not None:
                        why[r] = f"{name} hits table"
                        try_[r] = False
                rows = np.flatnonzero(try_)
            t_col = time.perf_counter() - t1
            timing["collision"] += t_col
        rows = np.flatnonzero(try_)
        if rows.size:
            app = solve_approach_batch(self.robot, poses_w[rows],
                                       pregrasp_offset=self.pregrasp_offset, q0=seeds[rows],
                                       settings=self.ik, attempts=attempts)
            ok[rows] = app.success
            q_pre[rows], q_goal[rows] = app.q_pregrasp, app.q_goal
            why[rows] = app.reason
        timing["ik"] += time.perf_counter() - t0 - t_col
        return _Solved(ok, q_pre, q_goal, why)


class _Choice(NamedTuple):
    """A sample's chosen candidate while a selection is built."""

    pose_w: NDArray  # (7,)
    pose_o: NDArray  # (7,)
    theta: float  # [rad] the angle about the free axis (0 for Watson)
    score: float
    parts: dict
    q_pre: NDArray  # (nq,)
    q_goal: NDArray  # (nq,)
    path: NDArray  # (W, nq)
    penetration: float


class _Solved(NamedTuple):
    """Pre-grasp and grasp IK of candidates (see :meth:`GraspSelector._solve`)."""

    ok: NDArray  # (n,) bool
    q_pre: NDArray  # (n, nq)
    q_goal: NDArray  # (n, nq)
    why: NDArray  # (n,) str: "ok" or the reason


def _best_manipulability(robot: Robot) -> float:
    """The best √det(J Jᵀ) over 100 random configurations (fixed seed)."""
    qs = robot.random_configuration(np.random.default_rng(7), 100)
    return float(np.max(_manipulability(robot, qs)))


def _manipulability(robot: Robot, qs: NDArray) -> NDArray:
    """√det(J Jᵀ) of the grasp-frame Jacobian at configurations ``qs`` (n, nq), shape (n,).

    The batched chain's Jacobian is in the base frame; the measure does not depend on it.
    """
    _, _, J = chain_of(robot).fk(np.atleast_2d(qs), jacobian=True)
    return np.sqrt(np.maximum(np.linalg.det(J @ J.transpose(0, 2, 1)), 0.0))


def _ro(a) -> NDArray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a
