"""GraspSelector: feasible — reachable *and* collision-free — ranked grasp candidates.

For each chosen cluster (all of them by default, candidates allotted by weight) object-frame
grasp poses are sampled from the cluster and expressed in the world for the object's pose. A
candidate is **feasible** (DESIGN.md, "Scene and feasibility") when

1. its **pre-grasp** pose (backed off along the grasp frame's approach axis +z) and its
   **grasp** pose have IK solutions inside the joint limits on one IK branch (the grasp solved
   from the pre-grasp solution, no joint more than ``max_joint_step`` away), and so have the
   points of the straight approach between them (at most ``approach_step`` of hand travel
   apart, each solved from the previous one);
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
- ``distance``: −‖q_goal − q_current‖ / (π √nq) (≤ 0; −1 when every joint turns by π);
- ``density``: exp(Δ/6) with Δ ≤ 0 the pose's log-density under its cluster minus the
  cluster's log-density at its centre (in (0, 1]: 1 at the centre);

and ranked, best first. Nothing is kept between calls: the robot's base, the object pose and
the scene are read by every :meth:`GraspSelector.select`.
"""

from __future__ import annotations

import math
import re
import time
import warnings
from collections import Counter
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspplan import quaternion as quat
from graspplan.errors import InputError
from graspplan.menu import GraspMenu, _sample_cluster, poses_to_world
from graspplan.model import AffordanceModel, girdle_free_axis
from graspplan.robot.ik import check_target, solve_ik
from graspplan.robot.model import Robot
from graspplan.scene import Scene

__all__ = ["ScoreWeights", "Candidate", "Selection", "GraspSelector", "pregrasp_of"]

#: [m] default back-off of the pre-grasp pose along the approach axis.
PREGRASP_OFFSET = 0.10
#: [rad] largest joint change between the pre-grasp and the grasp configurations.
MAX_JOINT_STEP = 1.0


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


def pregrasp_of(pose: ArrayLike, offset: float) -> NDArray:
    """The pose(s) backed off by ``offset`` [m] along their own −z, shape (..., 7)."""
    p = np.asarray(pose, float)
    z = quat.rotate(p[..., 3:], np.array([0.0, 0.0, 1.0]))
    return np.concatenate([p[..., :3] - offset * z, p[..., 3:]], axis=-1)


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
    ik_restarts : int
        Random IK restarts per pre-grasp pose (the grasp pose is solved from the pre-grasp
        solution, without restarts). The restarts bound the search, so a seeded selection is
        reproducible.
    ik_budget : float
        [s] safety limit on the IK time per pose.
    max_joint_step : float
        [rad] largest joint change allowed between pre-grasp and grasp configurations.
    approach_step : float
        [m] largest hand travel between two checked configurations of the straight approach.
    floor : float, optional
        Deprecated alias of ``table``.
    """

    def __init__(self, menu, robot: Robot, *, obj: str | None = None,
                 scene: Scene | None = None, table: float | None = None, object_mesh=None,
                 pregrasp_offset: float = PREGRASP_OFFSET, weights: ScoreWeights | None = None,
                 sweep: int = 16, refine: int = 2, ik_restarts: int = 6,
                 ik_budget: float = 0.25, max_joint_step: float = MAX_JOINT_STEP,
                 approach_step: float = 0.005, floor: float | None = None):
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
        self.ik_budget = float(ik_budget)
        self.ik_restarts = int(ik_restarts)
        self.max_joint_step = float(max_joint_step)
        self.approach_step = float(approach_step)
        model = menu.model(self.obj)
        self._geometry = model.extra.get("geometry") if hasattr(model, "extra") else None
        self._mix = menu.mixture(self.obj)
        self._names = menu.cluster_names(self.obj)
        # each cluster's log-density at its centre (mode), for the density score
        centre = []
        for k in range(len(self._names)):
            x = np.concatenate([self._mix.means_[k], self._mix.axes_[k, 0]])[None]
            centre.append(self._mix.component_log_density(x)[0, k])
        self._centre_logp = np.array(centre)
        self._reach_radius, self._manip_ref = _workspace(robot)

    @property
    def table(self) -> float | None:
        """[m] the table-top height of the scene, or None."""
        return self.scene.table

    # ------------------------------------------------------------------ the scene of a call

    def scene_at(self, object_pose: ArrayLike) -> Scene:
        """The scene with the object placed at ``object_pose`` (7,)."""
        if self.object_mesh is not None:
            return self.scene.with_object_mesh(self.object_mesh, object_pose)
        if self._geometry:
            return self.scene.with_object(self._geometry, object_pose)
        return self.scene

    def checker_at(self, object_pose: ArrayLike):
        """A :class:`~graspplan.robot.collision.CollisionChecker` of the scene at the pose."""
        from graspplan.robot.collision import CollisionChecker

        return CollisionChecker(self.robot, self.scene_at(object_pose))

    # ------------------------------------------------------------------ scoring

    def _score_parts(self, q_goal: NDArray, q_current: NDArray, density: NDArray) -> dict:
        """Score parts of configurations ``q_goal`` (n, nq); see the module docstring."""
        rob = self.robot
        span = rob.q_max - rob.q_min
        margin = np.min(np.minimum(q_goal - rob.q_min, rob.q_max - q_goal) / span, axis=1) * 2.0
        manip = np.array([_manipulability(rob, q) for q in q_goal]) / self._manip_ref
        dist = -np.linalg.norm(q_goal - q_current, axis=1) / (math.pi * math.sqrt(rob.nq))
        return {"limit_margin": margin, "manipulability": manip, "distance": dist,
                "density": np.asarray(density, float)}

    def _total(self, parts: dict) -> NDArray:
        return sum(getattr(self.weights, name) * v for name, v in parts.items())

    # ------------------------------------------------------------------ the query

    def select(self, object_pose: ArrayLike, *, clusters=None, n_candidates: int = 32,
               q_current: ArrayLike | None = None, rng: np.random.Generator | None = None,
               clearance: int | None = None) -> Selection:
        """Ranked feasible grasps for the object at ``object_pose``.

        Parameters
        ----------
        object_pose : array_like of shape (7,)
            The object frame in the world ``[x y z qw qx qy qz]``.
        clusters : str or list of str, optional
            The clusters to consider (all by default); candidates are allotted by weight.
        n_candidates : int
            Poses sampled in all.
        q_current : array_like of shape (nq,), optional
            The robot's configuration now (home by default): the IK seed and the distance term.
        rng : numpy.random.Generator, optional
        clearance : int, optional
            Compute the clearance (smallest link–environment distance along the pre-grasp,
            approach and grasp configurations) of the ``clearance`` best candidates (all by
            default; 0 for none: distances cost far more than collision checks).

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
        qc = np.array(rob.q_home if q_current is None else rob.check_q(
            q_current, what="q_current", within_limits=True))
        idx = self._cluster_indices(clusters)
        counts = _allot(int(n_candidates), self._mix.weights_[idx])
        checker = self.checker_at(obj_pose)
        timing = {"ik": 0.0, "collision": 0.0}
        cands: list[Candidate] = []
        sampled, reachable, unreachable, rejected = {}, {}, {}, {}
        for k, n in zip(idx, counts):
            name = self._names[k]
            sampled[name], reachable[name] = int(n), 0
            if n == 0:
                continue
            xs = _sample_cluster(self._mix, k, int(n), rng)  # (n, 7) object frame
            reasons: Counter = Counter()
            found = self._cluster_candidates(k, xs, obj_pose, qc, rng, checker, reasons, timing)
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
            cands[:n_clear] = [self._with_clearance(c, checker) for c in cands[:n_clear]]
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
        if self._mix.orientation_types_[k] != "girdle":
            return np.zeros(1)
        return np.arange(self.sweep) * (2 * math.pi / self.sweep)

    def _turn(self, k: int, xs: NDArray, angles: NDArray) -> NDArray:
        """Object-frame poses ``xs`` (n, 7) turned by ``angles`` (m,) about cluster k's free
        axis through their grasp points, shape (n, m, 7); unchanged for a Watson cluster."""
        if self._mix.orientation_types_[k] != "girdle":
            return np.repeat(xs[:, None, :], len(angles), axis=1)
        axis = girdle_free_axis(self._mix.axes_[k])[0]
        r = quat.from_axis_angle(np.broadcast_to(axis, (len(angles), 3)), angles)  # (m, 4)
        qo = quat.multiply(r[None, :, :], xs[:, None, 3:])  # (n, m, 4)
        pos = np.broadcast_to(xs[:, None, :3], (len(xs), len(angles), 3))
        return np.concatenate([pos, qo], axis=2)

    def _cluster_candidates(self, k, xs, obj_pose, qc, rng, checker, reasons, timing):
        """The feasible candidate of each sample of cluster ``k`` (at most one per sample)."""
        n = len(xs)
        angles = self._angles(k)
        m = len(angles)
        lp = self._mix.component_log_density(xs)[:, k]
        density = np.exp(np.minimum(lp - self._centre_logp[k], 0.0) / 6.0)  # (n,)
        poses_o = self._turn(k, xs, angles).reshape(n * m, 7)
        poses_w = poses_to_world(poses_o, obj_pose)
        sample_of = np.repeat(np.arange(n), m)
        t1 = time.perf_counter()
        ok, q_pre, q_goal, q_path, why = self._solve(poses_w, qc, rng)
        timing["ik"] += time.perf_counter() - t1
        for r in why[~ok]:
            reasons[r] += 1
        score = np.full(n * m, -np.inf)
        parts_all = None
        if ok.any():
            parts_all = self._score_parts(q_goal[ok], qc, density[sample_of[ok]])
            score[ok] = self._total(parts_all)
        out = []
        for s in range(n):
            rows = s * m + np.arange(m)
            rows = rows[ok[rows]]
            rows = rows[np.argsort(-score[rows], kind="stable")]
            for r in rows:
                t1 = time.perf_counter()
                rep = checker.check_path(np.vstack([q_goal[r], q_pre[r], q_path[r]]))
                timing["collision"] += time.perf_counter() - t1
                if not rep.ok:
                    reasons[_reason_key(rep.reason)] += 1
                    continue
                pos = int(np.searchsorted(np.flatnonzero(ok), r))
                parts = {name: float(v[pos]) for name, v in parts_all.items()}
                th = None if m == 1 else float(angles[r - s * m])
                cand = Candidate(self._names[k], float(score[r]), parts, _ro(poses_w[r]),
                                 _ro(pregrasp_of(poses_w[r], self.pregrasp_offset)),
                                 _ro(q_goal[r]), _ro(q_pre[r]), _ro(poses_o[r]), th,
                                 _ro(q_path[r]), float(rep.penetration))
                if th is not None and self.refine:
                    cand = self._refine(cand, k, xs[s], obj_pose, qc, rng, checker,
                                        float(density[s]), timing)
                out.append(cand)
                break
        return out

    def _refine(self, cand, k, x_o, obj_pose, qc, rng, checker, density, timing):
        """Try ``refine`` angles on each side of a girdle candidate's angle (half steps)."""
        h = math.pi / self.sweep  # half the sweep step
        offs = np.concatenate([h * np.arange(1, self.refine + 1) / self.refine,
                               -h * np.arange(1, self.refine + 1) / self.refine])
        angles = cand.girdle_angle + offs
        poses_o = self._turn(k, x_o[None], angles)[0]
        poses_w = poses_to_world(poses_o, obj_pose)
        t1 = time.perf_counter()
        ok, q_pre, q_goal, q_path, _ = self._solve(poses_w, cand.q_pregrasp, rng, restarts=0)
        timing["ik"] += time.perf_counter() - t1
        if not ok.any():
            return cand
        parts = self._score_parts(q_goal[ok], qc, np.full(ok.sum(), density))
        score = self._total(parts)
        best = cand
        for j in np.argsort(-score, kind="stable"):
            if score[j] <= best.score:
                break
            r = np.flatnonzero(ok)[j]
            t1 = time.perf_counter()
            rep = checker.check_path(np.vstack([q_goal[r], q_pre[r], q_path[r]]))
            timing["collision"] += time.perf_counter() - t1
            if rep.ok:
                best = Candidate(cand.cluster, float(score[j]),
                                 {name: float(v[j]) for name, v in parts.items()},
                                 _ro(poses_w[r]),
                                 _ro(pregrasp_of(poses_w[r], self.pregrasp_offset)),
                                 _ro(q_goal[r]), _ro(q_pre[r]), _ro(poses_o[r]),
                                 float(angles[r] % (2 * math.pi)), _ro(q_path[r]),
                                 float(rep.penetration))
                break
        return best

    def _with_clearance(self, c: Candidate, checker) -> Candidate:
        rep = checker.check_path(np.vstack([c.q_goal, c.q_pregrasp, c.q_approach]),
                                 distances=True)
        return Candidate(c.cluster, c.score, c.score_parts, c.grasp_pose, c.pregrasp_pose,
                         c.q_goal, c.q_pregrasp, c.object_frame_pose, c.girdle_angle,
                         c.q_approach, max(c.penetration, float(rep.penetration)),
                         float(rep.clearance))

    # ------------------------------------------------------------------ inverse kinematics

    def _solve(self, poses_w: NDArray, q_seed: NDArray, rng, restarts: int | None = None):
        """Pre-grasp, grasp and straight-approach IK of world grasp poses (n, 7).

        Returns
        -------
        ok : ndarray of bool, shape (n,)
        q_pre, q_goal : ndarray of shape (n, nq)
        q_path : ndarray of shape (n, k, nq)
            The approach configurations strictly between pre-grasp and grasp.
        why : ndarray of str, shape (n,)
            The reason of each failure ("" for a success).
        """
        rob = self.robot
        n = len(poses_w)
        n_way = max(0, int(math.ceil(self.pregrasp_offset / self.approach_step)) - 1)
        ok = np.zeros(n, bool)
        why = np.full(n, "", dtype=object)
        q_pre = np.zeros((n, rob.nq))
        q_goal = np.zeros((n, rob.nq))
        q_path = np.zeros((n, n_way, rob.nq))
        restarts = self.ik_restarts if restarts is None else restarts
        centre = rob.base[:3]
        z_table = self.scene.table
        pre_w = pregrasp_of(poses_w, self.pregrasp_offset)
        seed = q_seed
        for i in range(n):
            pw = poses_w[i]
            if np.linalg.norm(pw[:3] - centre) > self._reach_radius:
                why[i] = "outside the robot's reach sphere"
                continue
            if z_table is not None and min(pw[2], pre_w[i, 2]) < z_table:
                why[i] = "the grasp point is below the table top"
                continue
            r_pre = solve_ik(rob, pre_w[i], q0=seed, rng=rng, time_budget=self.ik_budget,
                             max_restarts=restarts)
            if not r_pre.success:
                why[i] = "no IK solution for the pre-grasp pose"
                continue
            path, q = [], r_pre.q
            for t in np.arange(1, n_way + 1) / (n_way + 1):
                r = solve_ik(rob, pregrasp_of(pw, (1 - t) * self.pregrasp_offset), q0=q,
                             rng=rng, time_budget=self.ik_budget, max_restarts=0)
                if not r.success:
                    break
                path.append(r.q)
                q = r.q
            else:
                r_g = solve_ik(rob, pw, q0=q, rng=rng, time_budget=self.ik_budget,
                               max_restarts=0)
                if r_g.success and np.max(np.abs(r_g.q - r_pre.q)) <= self.max_joint_step:
                    ok[i] = True
                    q_pre[i], q_goal[i] = r_pre.q, r_g.q
                    q_path[i] = np.array(path).reshape(n_way, rob.nq)
                    seed = r_pre.q  # warm start the next pose (the next angle) from here
                    continue
            why[i] = "the straight approach leaves the pre-grasp's IK branch"
        return ok, q_pre, q_goal, q_path, why


def _workspace(robot: Robot) -> tuple[float, float]:
    """A reach radius about the base origin and the best manipulability (random configs)."""
    rng = np.random.default_rng(7)
    qs = robot.random_configuration(rng, 300)
    base_inv = quat.invert_pose(robot.base)
    pos = quat.compose_poses(base_inv, np.array([robot.fk(q) for q in qs]))[:, :3]
    radius = 1.05 * float(np.max(np.linalg.norm(pos, axis=1)))
    manip = max(_manipulability(robot, q) for q in qs[:100])
    return radius, manip


def _manipulability(robot: Robot, q) -> float:
    J = robot.jacobian(q)
    return float(math.sqrt(max(np.linalg.det(J @ J.T), 0.0)))


def _ro(a) -> NDArray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a
