"""GraspSelector: reachable, ranked grasp candidates for a robot and an object pose.

For each chosen cluster (all of them by default, candidates allotted by weight) object-frame
grasp poses are sampled from the cluster, expressed in the world for the object's pose, and
tested for reachability: inverse kinematics inside the joint limits for the **pre-grasp** pose
(backed off along the grasp frame's approach axis +z) and, seeded from it, for the **grasp**
pose, whose joint configuration must stay close to the pre-grasp one (a straight approach on
one IK branch).

A **girdle** cluster leaves one rotation free (the hand may turn about the object-frame axis
``b = u₂ ⊗ u₁*``). For it, each sampled pose is turned about that axis (through its grasp point,
which leaves its density unchanged) over a coarse sweep of angles, warm-starting the IK from the
neighbouring angle; the best reachable angle is then refined by a golden-section search.
**Watson** clusters are covered by their sampled orientations.

Candidates are scored by a weighted sum of

- ``limit_margin``: the smallest joint-limit margin, as a fraction of the joint's range (×2, in
  [0, 1]);
- ``manipulability``: √det(J Jᵀ) of the grasp-frame Jacobian at ``q_goal``, relative to the
  robot's best over random configurations;
- ``distance``: −‖q_goal − q_current‖ / (π √nq);
- ``density``: exp(Δ/6), Δ = the pose's log-density under its cluster minus the cluster's
  log-density at its centre;

and ranked, best first.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspplan import quaternion as quat
from graspplan.errors import InputError
from graspplan.menu import GraspMenu, poses_to_world, sample_cluster
from graspplan.model import AffordanceModel, girdle_free_axis
from graspplan.robot.ik import check_target, solve_ik
from graspplan.robot.model import Robot

__all__ = ["ScoreWeights", "Candidate", "Selection", "GraspSelector", "pregrasp_of"]


@dataclass(frozen=True)
class ScoreWeights:
    """Weights of the score parts (see the module docstring)."""

    limit_margin: float = 1.0
    manipulability: float = 1.0
    distance: float = 0.5
    density: float = 0.5


@dataclass(frozen=True)
class Candidate:
    """A reachable grasp (world frame unless said otherwise)."""

    cluster: str
    score: float
    score_parts: dict
    grasp_pose: NDArray  #: (7,) grasp frame in the world [x y z qw qx qy qz]
    pregrasp_pose: NDArray  #: (7,)
    q_goal: NDArray  #: (nq,) IK solution of the grasp pose
    q_pregrasp: NDArray  #: (nq,) IK solution of the pre-grasp pose
    object_frame_pose: NDArray  #: (7,) the grasp pose in the object frame
    girdle_angle: float | None = None  #: [rad] the turn about the free axis chosen (girdle)

    def to_dict(self) -> dict:
        def lst(a):
            return [float(x) for x in a]

        return {"cluster": self.cluster, "score": float(self.score),
                "score_parts": {k: float(v) for k, v in self.score_parts.items()},
                "grasp_pose": lst(self.grasp_pose), "pregrasp_pose": lst(self.pregrasp_pose),
                "q_goal": lst(self.q_goal), "q_pregrasp": lst(self.q_pregrasp),
                "object_frame_pose": lst(self.object_frame_pose),
                "girdle_angle_deg": None if self.girdle_angle is None
                else float(np.rad2deg(self.girdle_angle))}


@dataclass
class Selection:
    """The ranked candidates and, for clusters without any, the reason."""

    candidates: list[Candidate]
    sampled: dict = field(default_factory=dict)  #: cluster → poses sampled
    reachable: dict = field(default_factory=dict)  #: cluster → reachable candidates
    unreachable: dict = field(default_factory=dict)  #: cluster → reason (no candidate)
    elapsed: float = 0.0  #: [s]

    @property
    def best(self) -> Candidate | None:
        return self.candidates[0] if self.candidates else None

    def to_dict(self, top: int | None = None) -> dict:
        cands = self.candidates if top is None else self.candidates[:top]
        return {"candidates": [dict(rank=i + 1, **c.to_dict()) for i, c in enumerate(cands)],
                "sampled": self.sampled, "reachable": self.reachable,
                "unreachable": self.unreachable, "elapsed_s": float(self.elapsed)}


def pregrasp_of(pose: ArrayLike, offset: float) -> NDArray:
    """The pose backed off by ``offset`` [m] along its own −z (against the approach), (7,)."""
    p = np.asarray(pose, float)
    z = quat.rotate(p[3:], [0.0, 0.0, 1.0])
    return np.concatenate([p[:3] - offset * z, p[3:]])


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


class GraspSelector:
    """Reachable grasps of one object's menu for one robot.

    Parameters
    ----------
    menu : GraspMenu, AffordanceModel or path
    robot : Robot
        Its :attr:`~graspplan.robot.Robot.base` is the robot's pose in the world.
    obj : str, optional
        The object, when the menu holds several.
    pregrasp_offset : float
        [m] back-off of the pre-grasp pose along the approach axis.
    weights : ScoreWeights
    sweep : int
        Angles of a girdle's coarse sweep (over the full turn).
    refine : int
        Golden-section steps around the best swept angle.
    ik_restarts : int
        Random IK restarts per pre-grasp pose (the grasp pose is solved from the pre-grasp
        solution, without restarts). The restarts, not ``ik_budget``, bound the search, so a
        seeded selection is reproducible.
    ik_budget : float
        [s] safety limit on the IK time per pose.
    max_joint_step : float
        [rad] largest joint change allowed between pre-grasp and grasp configurations.
    floor : float, optional
        [m] height of a support surface (a table top) in the world: a candidate is rejected
        when its pre-grasp point, its grasp point or a fingertip (the grasp point ±
        ``finger_reach`` along the closing axis +y) lies below ``floor + clearance``.
    finger_reach, clearance : float
        [m] half the gripper's opening, and the margin kept above the floor.
    """

    def __init__(self, menu, robot: Robot, *, obj: str | None = None,
                 pregrasp_offset: float = 0.10, weights: ScoreWeights | None = None,
                 sweep: int = 16, refine: int = 4, ik_restarts: int = 6,
                 ik_budget: float = 0.25,
                 max_joint_step: float = 1.0, floor: float | None = None,
                 finger_reach: float = 0.04, clearance: float = 0.005):
        if isinstance(menu, AffordanceModel):
            menu = GraspMenu(menu)
        elif not isinstance(menu, GraspMenu):
            menu = GraspMenu.load(menu)
        if not pregrasp_offset >= 0:
            raise InputError(f"pregrasp_offset must be >= 0 [m], got {pregrasp_offset}")
        if sweep < 2:
            raise InputError(f"sweep must be >= 2 angles, got {sweep}")
        self.menu = menu
        self.robot = robot
        self.obj = menu.model(obj).object
        self.pregrasp_offset = float(pregrasp_offset)
        self.weights = weights or ScoreWeights()
        self.sweep = int(sweep)
        self.refine = int(refine)
        self.ik_budget = float(ik_budget)
        self.ik_restarts = int(ik_restarts)
        self.max_joint_step = float(max_joint_step)
        self.floor = None if floor is None else float(floor)
        self.finger_reach = float(finger_reach)
        self.clearance = float(clearance)
        self._mix = menu.mixture(self.obj)
        self._names = menu.cluster_names(self.obj)
        # each cluster's log-density at its centre (mode), for the density score
        centre = []
        for k in range(len(self._names)):
            q0 = self._mix.axes_[k, 0]
            x = np.concatenate([self._mix.means_[k], q0])[None]
            centre.append(self._mix.component_log_density(x)[0, k])
        self._centre_logp = np.array(centre)
        self._reach, self._manip_ref = self._workspace(robot)

    # ------------------------------------------------------------------ robot facts

    @staticmethod
    def _workspace(robot: Robot):
        """A reach sphere (centre, radius) and the best manipulability, from random configs."""
        rng = np.random.default_rng(7)
        qs = robot.random_configuration(rng, 300)
        pos = np.array([robot.fk(q)[:3] for q in qs])
        base = robot.base[:3]
        # the shoulder is near the base; be generous: radius over the base origin + 5 %
        radius = 1.05 * np.max(np.linalg.norm(pos - base, axis=1))
        manip = max(_manipulability(robot, q) for q in qs[:100])
        return (base, radius), manip

    # ------------------------------------------------------------------ one pose

    def _density(self, x_o, k) -> float:
        """The density score of object-frame pose x_o (7,) under cluster k."""
        lp = self._mix.component_log_density(x_o[None])[0, k]
        return math.exp(min(lp - self._centre_logp[k], 0.0) / 6.0)

    def _evaluate(self, pose_w, k, q_seed, q_current, rng, density):
        """Score of one world grasp pose of cluster k, or (None, reason)."""
        centre, radius = self._reach
        if np.linalg.norm(pose_w[:3] - centre) > radius:
            return None, "outside the robot's reach sphere"
        pre = pregrasp_of(pose_w, self.pregrasp_offset)
        if self.floor is not None:
            y = quat.rotate(pose_w[3:], [0.0, 1.0, 0.0])
            low = min(pre[2], pose_w[2] - self.finger_reach * abs(y[2]))
            if low < self.floor + self.clearance:
                return None, "the gripper would go below the support surface"
        r_pre = solve_ik(self.robot, pre, q0=q_seed, rng=rng, time_budget=self.ik_budget,
                         max_restarts=self.ik_restarts)
        if not r_pre.success:
            return None, "no IK solution for the pre-grasp pose"
        r_g = solve_ik(self.robot, pose_w, q0=r_pre.q, rng=rng, time_budget=self.ik_budget,
                       max_restarts=0)
        if not r_g.success:
            return None, "no IK solution for the grasp pose on the pre-grasp's branch"
        if np.max(np.abs(r_g.q - r_pre.q)) > self.max_joint_step:
            return None, "the straight approach would change IK branch"
        parts = self._score_parts(r_g.q, q_current, density)
        score = sum(getattr(self.weights, name) * v for name, v in parts.items())
        return (score, parts, pre, r_pre.q, r_g.q), None

    def _score_parts(self, q, q_current, density) -> dict:
        rob = self.robot
        span = rob.q_max - rob.q_min
        margin = float(np.min(np.minimum(q - rob.q_min, rob.q_max - q) / span)) * 2.0
        manip = _manipulability(rob, q) / self._manip_ref
        dist = -float(np.linalg.norm(q - q_current)) / (math.pi * math.sqrt(rob.nq))
        return {"limit_margin": margin, "manipulability": manip, "distance": dist,
                "density": float(density)}

    # ------------------------------------------------------------------ girdle sweep

    def _girdle(self, x_o, k, q_current, rng):
        """Best reachable turn of object-frame pose x_o (7,) about cluster k's free axis."""
        axis_o = girdle_free_axis(self._mix.axes_[k])[0]
        density = self._density(x_o, k)  # turning about the free axis leaves it unchanged

        def pose_at(theta):
            theta = np.atleast_1d(theta)
            r = quat.from_axis_angle(np.broadcast_to(axis_o, (len(theta), 3)), theta)
            xo = np.concatenate([np.broadcast_to(x_o[:3], (len(theta), 3)),
                                 quat.multiply(r, x_o[3:])], axis=1)
            return xo, poses_to_world(xo, self._object_pose)

        angles = np.arange(self.sweep) * (2 * math.pi / self.sweep)
        _, sweep_w = pose_at(angles)
        results = {}
        seed = q_current
        for th, pw in zip(angles, sweep_w):
            res, _ = self._evaluate(pw, k, seed, q_current, rng, density)
            results[th] = res
            if res is not None:
                seed = res[3]  # warm start the next angle from this pre-grasp solution
        ok = {th: r for th, r in results.items() if r is not None}
        if not ok:
            return None
        th_best = max(ok, key=lambda t: ok[t][0])
        # golden-section refinement on [θ* − h, θ* + h]
        h = math.pi / self.sweep
        a, b = th_best - h, th_best + h
        g = (math.sqrt(5) - 1) / 2
        cache = {th_best: ok[th_best]}

        def f(t):
            if t not in cache:
                cache[t] = self._evaluate(pose_at(t)[1][0], k, ok[th_best][3], q_current, rng,
                                          density)[0]
            return -np.inf if cache[t] is None else cache[t][0]

        c, d = b - g * (b - a), a + g * (b - a)
        for _ in range(self.refine):
            if f(c) > f(d):
                b, d = d, c
                c = b - g * (b - a)
            else:
                a, c = c, d
                d = a + g * (b - a)
        th = max(cache, key=lambda t: -np.inf if cache[t] is None else cache[t][0])
        xo, pw = pose_at(th)
        return th % (2 * math.pi), xo[0], pw[0], cache[th]

    # ------------------------------------------------------------------ the query

    def select(self, object_pose: ArrayLike, *, clusters=None, n_candidates: int = 32,
               q_current: ArrayLike | None = None, rng: np.random.Generator | None = None,
               ) -> Selection:
        """Ranked reachable grasps for the object at ``object_pose``.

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

        Returns
        -------
        Selection
        """
        t0 = time.perf_counter()
        obj_pose = check_target(object_pose, what="object pose")
        if n_candidates < 1:
            raise InputError(f"n_candidates must be >= 1, got {n_candidates}")
        self._object_pose = obj_pose
        rng = np.random.default_rng(0) if rng is None else rng
        rob = self.robot
        qc = rob.q_home if q_current is None else rob.check_q(q_current, what="q_current",
                                                               within_limits=True)
        names = self._names
        if clusters is None:
            idx = list(range(len(names)))
        else:
            clusters = [clusters] if isinstance(clusters, str) else list(clusters)
            idx = []
            for c in clusters:
                if c not in names:
                    raise InputError(f"{self.obj}: no cluster {c!r}; available: "
                                     f"{', '.join(names)}")
                idx.append(names.index(c))
        counts = _allot(n_candidates, self._mix.weights_[idx])
        cands, sampled, reachable, unreachable = [], {}, {}, {}
        for k, n in zip(idx, counts):
            name = names[k]
            sampled[name] = int(n)
            reachable[name] = 0
            if n == 0:
                continue
            xs = sample_cluster(self._mix, k, int(n), rng)
            reasons: dict[str, int] = {}
            for x_o in xs:
                if self._mix.orientation_types_[k] == "girdle":
                    out = self._girdle(x_o, k, qc, rng)
                    if out is None:
                        reasons["no reachable angle about the free axis"] = reasons.get(
                            "no reachable angle about the free axis", 0) + 1
                        continue
                    th, xo, pw, (score, parts, pre, q_pre, q_goal) = out
                else:
                    pw = poses_to_world(x_o, obj_pose)
                    res, why = self._evaluate(pw, k, qc, qc, rng, self._density(x_o, k))
                    if res is None:
                        reasons[why] = reasons.get(why, 0) + 1
                        continue
                    th, xo = None, x_o
                    score, parts, pre, q_pre, q_goal = res
                reachable[name] += 1
                cands.append(Candidate(name, float(score), parts, _ro(pw), _ro(pre),
                                       _ro(q_goal), _ro(q_pre), _ro(xo), th))
            if reachable[name] == 0:
                why = max(reasons, key=reasons.get) if reasons else "nothing sampled"
                unreachable[name] = (f"none of {n} sampled grasps is reachable "
                                     f"(most often: {why})")
        cands.sort(key=lambda c: -c.score)
        return Selection(cands, sampled, reachable, unreachable, time.perf_counter() - t0)


def _manipulability(robot: Robot, q) -> float:
    J = robot.jacobian(q)
    return float(math.sqrt(max(np.linalg.det(J @ J.T), 0.0)))


def _ro(a) -> NDArray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a
