"""The work units of a reachability study: one row of placements, fast or plain.

The fast path schedules the lanes of one IK core (:func:`~graspplan.robot.ik.ik_step` on the
batched chain of :mod:`graspplan.robot.kinematics`) for every candidate of a row at once
(:class:`_RowSolver`); the plain path is :func:`plain_check` (random restarts for the
pre-grasp). Both apply the selector's approach rule
(:func:`~graspplan.robot.ik.solve_approach_batch`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspplan import quaternion as quat
from graspplan.learn.mixture import PoseMixture
from graspplan.menu import poses_to_world, sample_cluster
from graspplan.reachability.grid import PlacementGrid
from graspplan.robot.ik import (
    MAX_JOINT_STEP,
    PREGRASP_OFFSET,
    IKSettings,
    attempt_seeds,
    dls_step,
    ik_step,
    nearest_turn,
    poses_in_base,
    pregrasp_pose,
    same_branch,
    seed_library,
    solve_approach_batch,
    solve_ik,
    waypoint_fractions,
)
from graspplan.robot.kinematics import chain_of
from graspplan.robot.robot import Robot, load_robot

if TYPE_CHECKING:
    from graspplan.robot.collision import CollisionChecker
    from graspplan.scene import Scene

__all__ = ["plain_check"]

_TWO_PI = 2.0 * math.pi


# ============================================================================================
# The fast checker (one per robot file and base, cached per process)
# ============================================================================================
class _Checker:
    """The batched IK machinery of one robot: its chain, its seed library and the settings.

    The IK is the core of :mod:`graspplan.robot.ik` (:func:`~graspplan.robot.ik.ik_step`,
    :class:`~graspplan.robot.ik.IKSettings`), run for many *lanes* at once.
    """

    def __init__(self, robot: Robot, *, attempts: int = 6, lanes: int = 768,
                 settings: IKSettings | None = None):
        self.robot = robot
        self.chain = chain_of(robot)
        self.library = seed_library(robot)
        self.settings = IKSettings() if settings is None else settings
        self.attempts = int(attempts)
        self.lanes = int(lanes)


_CHECKERS: dict[tuple, _Checker] = {}
_ROBOTS: dict[tuple, Robot] = {}


def _robot_for(path: str, base: tuple) -> Robot:
    key = (path, base)
    r = _ROBOTS.get(key)
    if r is None:
        r = load_robot(path).at_base(np.array(base))
        _ROBOTS[key] = r
    return r


def _checker_for(path: str, base: tuple, opts: tuple) -> _Checker:
    key = (path, base, opts)
    c = _CHECKERS.get(key)
    if c is None:
        c = _Checker(_robot_for(path, base), **dict(opts))
        _CHECKERS[key] = c
    return c


# ============================================================================================
# Work units
# ============================================================================================
@dataclass(frozen=True)
class ReachabilityTask:
    """Everything a worker needs (picklable: paths, numbers and the fitted mixture)."""

    robot_path: str
    base: tuple
    mixture: PoseMixture
    clusters: tuple[int, ...]
    #: per cluster of ``clusters``: a girdle's free axis (3,) in the object frame, or None
    #: (the menu's per-cluster view, :attr:`graspplan.model.ClusterSpec.free_axis`)
    free_axes: tuple
    placements: PlacementGrid
    samples: int
    seed: int
    method: str
    pregrasp_offset: float
    sweep: int
    checker_opts: tuple
    plain_restarts: int
    plain_stream: int = 1
    scene: Scene | None = None  # graspplan.scene.Scene (table, obstacles) or None: IK only
    object_geometry: tuple | None = None  # the model's "geometry" (object frame), or None
    waypoints: int = 0  # approach waypoints solved and collision-checked (scene only)


def _checkers(task: ReachabilityTask, robot: Robot,
              object_poses: NDArray) -> list[CollisionChecker] | None:
    """One collision checker per placement of a row (the object at its placement), or None."""
    if task.scene is None:
        return None
    from graspplan.robot.collision import CollisionChecker

    out = []
    for pose in object_poses:
        scene = task.scene
        if task.object_geometry:
            scene = scene.with_object(list(task.object_geometry), pose)
        out.append(CollisionChecker(robot, scene))
    return out


def _placement_samples(task: ReachabilityTask, p: int) -> list[NDArray]:
    """The object-frame samples (samples, 7) of every cluster at placement ``p``."""
    rng = np.random.default_rng(np.random.SeedSequence(task.seed, spawn_key=(p,)))
    return [sample_cluster(task.mixture, k, task.samples, rng) for k in task.clusters]


def _candidates(task: ReachabilityTask, samples: list[NDArray], axes: list, object_pose: NDArray):
    """Every query's candidate poses: object-frame samples turned about a girdle's axis.

    Returns
    -------
    qid : ndarray of shape (n_cand,)
        The query (``cluster * samples + sample``) of each candidate, non-decreasing.
    ang : ndarray of shape (n_cand,)
        The girdle angle index (0 for Watson).
    poses : ndarray of shape (n_cand, 7)
        Grasp poses in the world.
    """
    S, m = task.samples, task.sweep
    qids: list[NDArray] = []
    angs: list[NDArray] = []
    xs: list[NDArray] = []
    angles = np.arange(m) * (_TWO_PI / m)
    for c, (X, axis) in enumerate(zip(samples, axes)):
        base_q = c * S + np.arange(S)
        if axis is None:
            qids.append(base_q)
            angs.append(np.zeros(S, int))
            xs.append(X)
        else:
            xs.append(quat.turn_about_axis(X, axis, angles).reshape(-1, 7))
            qids.append(np.repeat(base_q, m))
            angs.append(np.tile(np.arange(m), S))
    X = np.vstack(xs)
    return np.concatenate(qids), np.concatenate(angs), poses_to_world(X, object_pose)


def run_rows(task: ReachabilityTask, rows: tuple) -> tuple[list, dict]:
    """One work unit: every placement of the rows ``((yaw k, y iy), …)``, warm-started along x.

    The rows are solved in one batch (independent of each other but for the shared lanes).

    Returns
    -------
    results : list of (k, iy, reachable)
        ``reachable``: ndarray of bool, shape (n_clusters, nx, samples).
    stats : dict
    """
    grid = task.placements
    n_c, S = len(task.clusters), task.samples
    axes = list(task.free_axes)
    if task.method == "plain":
        out, stats = [], {"queries": 0}
        for k, iy in rows:
            r = _plain_row(task, k, iy, axes)
            out.append((k, iy, r))
            stats["queries"] += r.size
        return out, stats
    chk = _checker_for(task.robot_path, task.base, task.checker_opts)
    cands: list = []
    checkers: list[CollisionChecker] | None = [] if task.scene is not None else None
    for k, iy in rows:
        poses_obj = grid.object_poses(k, iy)
        for ix in range(grid.nx):
            samples = _placement_samples(task, grid.index(k, iy, ix))
            cands.append(_candidates(task, samples, axes, poses_obj[ix]))
        if checkers is not None:
            row_checkers = _checkers(task, chk.robot, poses_obj)
            assert row_checkers is not None  # task.scene is set
            checkers += row_checkers
    ok, stats = _RowSolver(chk, cands, n_c * S, task, checkers, row_nx=grid.nx).run()
    ok = ok.reshape(len(rows), grid.nx, n_c, S).transpose(0, 2, 1, 3)
    return [(k, iy, ok[i]) for i, (k, iy) in enumerate(rows)], stats


def _plain_row(task: ReachabilityTask, k: int, iy: int, axes: list) -> NDArray:
    """The plain check of every query of row ``(k, iy)``, bool (n_clusters, nx, samples)."""
    grid = task.placements
    n_c, S = len(task.clusters), task.samples
    poses_obj = grid.object_poses(k, iy)
    out = np.zeros((n_c, grid.nx, S), bool)
    robot = _robot_for(task.robot_path, task.base)
    checkers = _checkers(task, robot, poses_obj)
    for ix in range(grid.nx):
        p = grid.index(k, iy, ix)
        samples = _placement_samples(task, p)
        rng = np.random.default_rng(
            np.random.SeedSequence(task.seed, spawn_key=(p, task.plain_stream)))
        for c in range(n_c):
            for s in range(S):
                out[c, ix, s] = plain_check(
                    robot, samples[c][s], poses_obj[ix], axes[c], rng, sweep=task.sweep,
                    pregrasp_offset=task.pregrasp_offset, ik_restarts=task.plain_restarts,
                    checker=None if checkers is None else checkers[ix],
                    waypoints=task.waypoints)
    return out


class _RowSolver:
    """The fast check of one row of placements: lanes of batched IK, a queue of candidates.

    Query ``g = ix * n_q + j`` (placement ``ix`` of the row, query ``j`` of the placement)
    becomes ready when query ``g − n_q`` (the same sample index at the previous placement) is
    resolved; it then takes that query's pre-grasp solution and girdle angle as its warm
    start. A ready query queues its preferred candidate (the warm angle, else the candidate
    nearest a library configuration); if that fails, all its other candidates at once; it is
    resolved at its first reachable candidate (its other lanes are dropped) or when every
    candidate failed. A candidate is tried from ``attempts`` seeds in turn, in its lane: the
    warm seed, the home configuration, then the nearest library configurations (without a warm
    seed the nearest library configuration comes first; :func:`~graspplan.robot.ik.
    attempt_seeds`). A lane runs :func:`~graspplan.robot.ik.solve_approach_batch`'s rule one
    station at a time, one :func:`~graspplan.robot.ik.ik_step` per iteration: the pre-grasp
    pose, the grasp pose from its solution (on one branch, else the next seed), then, with a
    scene, the approach waypoints, each seeded between the two ends' solutions as
    :func:`~graspplan.robot.ik.solve_approach_path` does (a failure there ends the candidate).
    Every lane is independent of the others in the batch, so the outcome depends only on the
    row.
    """

    def __init__(self, chk: _Checker, cands: list, n_q: int, task: ReachabilityTask,
                 checkers: list | None = None, row_nx: int | None = None):
        self.chk, self.chain = chk, chk.chain
        self.row_nx = len(cands) if row_nx is None else int(row_nx)  # placements per row
        self.checkers = checkers
        W = self.W = int(task.waypoints) if checkers is not None else 0
        # stations: 0 pre-grasp, 1 grasp, 2 … W + 1 the approach waypoints 1 … W; each one's
        # fraction of the way from the pre-grasp to the grasp, and the station it starts from
        self.frac = np.concatenate([[0.0, 1.0], waypoint_fractions(W)])
        self.ref = np.concatenate([[0, 0], [0], np.arange(2, W + 1)]).astype(int)[:W + 2]
        self.last = W + 1 if W else 1
        nx = len(cands)
        self.n_q, self.nx, self.sweep = n_q, nx, task.sweep
        self.qid = np.concatenate([ix * n_q + c[0] for ix, c in enumerate(cands)])
        self.ang = np.concatenate([c[1] for c in cands])
        R, pg = poses_in_base(chk.robot, np.vstack([c[2] for c in cands]))
        pp = pg - task.pregrasp_offset * R[:, :, 2]
        self.R, self.pg, self.pp = R, pg, pp
        ch = self.chain
        self.inside = ch.within_reach(R, pg, pp)
        n = len(self.qid)
        # the library configurations nearest each pre-grasp pose, computed when first needed
        self.near = np.zeros((n, chk.attempts), int)
        self.d2 = np.full(n, np.inf)
        self.known = np.zeros(n, bool)
        vi = np.flatnonzero(self.inside)
        NQ = nx * n_q
        self.start = np.searchsorted(self.qid, np.arange(NQ), side="left")
        self.stop = np.searchsorted(self.qid, np.arange(NQ), side="right")
        self.res = np.zeros(NQ, np.int8)  # 0 open, 1 reachable, 2 unreachable
        self.q_res = np.full((NQ, ch.nq), np.nan)
        self.a_res = np.full(NQ, -1)
        self.warm = np.full((NQ, ch.nq), np.nan)
        self.has_warm = np.zeros(NQ, bool)
        self.pending: dict[int, list[int]] = {}
        self.live = np.zeros(NQ, int)
        self.queue: list[int] = []
        self.stats = {"queries": NQ, "candidates": n, "prefiltered": int(n - vi.size),
                      "ik_iterations": 0, "ik_attempts": 0}
        if checkers is not None:
            self.stats.update(collision_checks=0, collision_rejected=0, ik_iterations_approach=0)

    # ---------------------------------------------------------------- query bookkeeping
    def _ready(self, g: int) -> None:
        """Make query ``g`` ready, and the queries after it that resolve at once (loop)."""
        while g >= 0 and self._start(g):
            g = self._next(g)

    def _next(self, g: int) -> int:
        """The same sample index at the next placement of the row, or -1 at the row's end."""
        return g + self.n_q if (g // self.n_q) % self.row_nx < self.row_nx - 1 else -1

    def _start(self, g: int) -> bool:
        """Queue query ``g``'s first attempt; True when it has no candidate (unreachable)."""
        prev = g - self.n_q
        if (g // self.n_q) % self.row_nx > 0 and self.res[prev] == 1:
            self.warm[g] = self.q_res[prev]
            self.has_warm[g] = True
            wa = self.a_res[prev]
        else:
            wa = -1
        c = np.arange(self.start[g], self.stop[g])
        c = c[self.inside[c]]
        if c.size == 0:
            self.res[g] = 2
            return True
        if wa >= 0:
            h = self.sweep // 2
            prio = np.abs((self.ang[c] - wa + h) % self.sweep - h).astype(float)
        else:
            self._library(c)
            prio = self.d2[c]
        c = c[np.argsort(prio, kind="stable")].tolist()
        self.pending[g] = c[1:]
        self.live[g] = 1
        self.queue.append(c[0])
        return False

    def _resolve(self, g: int, ok: bool, q_pre=None, ang: int = -1) -> None:
        self.res[g] = 1 if ok else 2
        if ok:
            self.q_res[g] = q_pre
            self.a_res[g] = ang
        self.pending.pop(g, None)
        nxt = self._next(g)
        if nxt >= 0:
            self._ready(nxt)

    def _failed(self, c: int) -> None:
        g = self.qid[c]
        if self.res[g]:
            return
        self.live[g] -= 1
        rest = self.pending.pop(g, None)
        if rest:
            self.queue.extend(rest)
            self.live[g] += len(rest)
        elif self.live[g] == 0:
            self._resolve(g, False)

    def _library(self, c: NDArray) -> None:
        """Find the nearest library configurations of candidates ``c`` (m,) not done yet."""
        c = c[~self.known[c]]
        if c.size:
            self.near[c], d2 = self.chk.library.nearest(self.R[c], self.pp[c],
                                                         self.chk.attempts)
            self.d2[c] = d2[:, 0]
            self.known[c] = True

    def _seed(self, c: NDArray, a: NDArray) -> NDArray:
        """Seeds (m, nq) of attempt ``a`` (m,) of candidates ``c`` (m,).

        :func:`~graspplan.robot.ik.attempt_seeds`' order with the warm seed first, else the
        nearest library configuration first (the library then goes on from rank 1).
        """
        hw = self.has_warm[self.qid[c]]
        lib = ~(hw & (a == 0)) & (a != 1)
        if lib.any():
            self._library(c[lib])
        near = self.near[c]
        first = self.chk.library.q[near[:, 0]]
        first[hw] = self.warm[self.qid[c[hw]]]
        return attempt_seeds(a, first, True, self.chk.robot.q_home, self.chk.library.q, near,
                             np.where(hw, 0, 1))

    def _free(self, c: int, path: NDArray, station: int) -> bool:
        """Whether candidate ``c``'s solution of ``station`` is collision-free.

        At the grasp station (1) the grasp and then the pre-grasp solution are checked (most
        rejections are at the grasp), at a waypoint station that waypoint.
        """
        assert self.checkers is not None  # called only with a scene
        chk = self.checkers[self.qid[c] // self.n_q]
        for i in ((1, 0) if station == 1 else (station,)):
            self.stats["collision_checks"] += 1
            if not chk.is_free(path[i]):
                self.stats["collision_rejected"] += 1
                return False
        return True

    def _waypoint_seed(self, path: NDArray, station: NDArray) -> NDArray:
        """Seeds (m, nq) of waypoint stations (m,) >= 2: the joint-space interpolation of the
        pre-grasp (``path[:, 0]``) and grasp (``path[:, 1]``) solutions at their fraction.
        """
        f = self.frac[station][:, None]
        return path[:, 0] + f * (path[:, 1] - path[:, 0])

    # ---------------------------------------------------------------- the lane loop
    def run(self) -> tuple[NDArray, dict]:
        chk, ch = self.chk, self.chain
        nq = ch.nq
        for first in range(0, len(self.res), self.row_nx * self.n_q):  # each row's start
            for j in range(self.n_q):
                self._ready(first + j)
        lc: NDArray = np.zeros(0, int)  # lane: candidate
        la: NDArray = np.zeros(0, int)  # attempt
        W, last, ref = self.W, self.last, self.ref
        lph: NDArray = np.zeros(0, int)  # station (see __init__)
        lq: NDArray = np.zeros((0, nq))
        lpath: NDArray = np.zeros((0, W + 2, nq))  # the stations' solutions so far
        lprev: NDArray = np.zeros(0)
        lstall: NDArray = np.zeros(0, int)
        lit: NDArray = np.zeros(0, int)
        qmin, qmax, ft = ch.q_min, ch.q_max, ch.full_turn
        n_att = chk.attempts
        st = chk.settings
        while True:
            if self.queue and len(lc) < chk.lanes:
                room = chk.lanes - len(lc)
                take, self.queue = self.queue[:room], self.queue[room:]
                new = np.array([c for c in take if not self.res[self.qid[c]]], int)
                if new.size:
                    m = len(new)
                    lc = np.concatenate([lc, new])
                    la = np.concatenate([la, np.zeros(m, int)])
                    lph = np.concatenate([lph, np.zeros(m, int)])
                    lq = np.concatenate([lq, self._seed(new, np.zeros(m, int))])
                    lpath = np.concatenate([lpath, np.zeros((m, W + 2, nq))])
                    lprev = np.concatenate([lprev, np.full(m, np.inf)])
                    lstall = np.concatenate([lstall, np.zeros(m, int)])
                    lit = np.concatenate([lit, np.zeros(m, int)])
                    self.stats["ik_attempts"] += m
            if len(lc) == 0:
                if self.queue:
                    continue
                break
            # one iteration of the IK core for every lane
            R, p, J = ch.fk(lq, jacobian=True)
            self.stats["ik_iterations"] += len(lc)
            if W:
                self.stats["ik_iterations_approach"] += int(np.count_nonzero(lph >= 2))
            pp, pg = self.pp[lc], self.pg[lc]
            if W:
                Tp = pp + self.frac[lph][:, None] * (pg - pp)
                Tp[lph == 1] = pg[lph == 1]
            else:
                Tp = np.where((lph == 1)[:, None], pg, pp)
            step = ik_step(R, p, J, lq, self.R[lc], Tp, lprev, lstall, lit, qmin, qmax, ft, st,
                           defer=True)  # the step only for the lanes still open, below
            lprev, lstall, done = step.prev, step.stall, step.done
            solved = step.converged.copy()
            adv = np.flatnonzero(solved & (lph > 0))
            if adv.size:  # the approach rule (solve_approach_batch): one IK branch
                ph = lph[adv]
                q_ref = lpath[adv, ref[ph]]  # the previous station's solution
                q_near = q_ref.copy()  # whole turns towards the station's seed
                wp = ph >= 2
                if wp.any():  # a waypoint: seeded between the pre-grasp and grasp solutions
                    q_near[wp] = self._waypoint_seed(lpath[adv[wp]], ph[wp])
                qa = nearest_turn(lq[adv], q_near, qmin, qmax, ft)
                lq[adv] = qa
                good = same_branch(qa, q_ref, st)
                if W:  # the last waypoint must also join the grasp solution
                    good &= (ph != W + 1) | same_branch(qa, lpath[adv, 1], st)
                solved[adv[~good]] = False
            sv = np.flatnonzero(solved)
            lpath[sv, lph[sv]] = lq[sv]
            collided = np.zeros(len(lc), bool)
            if self.checkers is not None:  # each station as soon as it is solved
                for j in np.flatnonzero(solved & (lph > 0)).tolist():
                    if not self.res[self.qid[lc[j]]] and not self._free(lc[j], lpath[j],
                                                                         int(lph[j])):
                        solved[j] = False
                        collided[j] = True  # the candidate ends: its other angles remain
            to_next = solved & (lph < last)
            succ = solved & (lph == last)
            fail = done & ~to_next & ~succ
            # a new seed only for the ends (pre-grasp, grasp); an approach failure is final
            restart = fail & (la + 1 < n_att) & ~collided & (lph <= 1)
            final = fail & ~restart
            # query events, in lane order
            for j in np.flatnonzero(succ | final).tolist():
                c = int(lc[j])
                g = int(self.qid[c])
                if self.res[g]:
                    continue
                if succ[j]:
                    self._resolve(g, True, lpath[j, 0].copy(), int(self.ang[c]))
                else:
                    self._failed(c)
            open_ = self.res[self.qid[lc]] == 0
            cont = ~done & open_
            # the step of the continuing lanes
            if cont.all():  # (no copies of the batch)
                lq = dls_step(J, step.error, lq, qmin, qmax, ft, st)
                lit += 1
            elif cont.any():
                lq[cont] = dls_step(J[cont], step.error[cont], lq[cont], qmin, qmax, ft, st)
                lit[cont] += 1
            # phase changes and restarts keep their lane
            tg = to_next & open_
            rs = restart & open_
            if tg.any():
                lph[tg] += 1
                if W:  # a waypoint starts from its seed between the ends' solutions
                    wk = np.flatnonzero(tg & (lph >= 2))
                    lq[wk] = self._waypoint_seed(lpath[wk], lph[wk])
            if rs.any():
                la[rs] += 1
                lph[rs] = 0
                lq[rs] = self._seed(lc[rs], la[rs])
                self.stats["ik_attempts"] += int(rs.sum())
            reset = tg | rs
            lprev[reset] = np.inf
            lstall[reset] = 0
            lit[reset] = 0
            keep = cont | reset
            if not keep.all():
                lc, la, lph, lq, lpath = lc[keep], la[keep], lph[keep], lq[keep], lpath[keep]
                lprev, lstall, lit = lprev[keep], lstall[keep], lit[keep]
        assert np.all(self.res > 0)
        return self.res == 1, self.stats


# ============================================================================================
# The plain check: random restarts for the pre-grasp, then the approach rule
# ============================================================================================
def plain_check(robot: Robot, pose_object: ArrayLike, object_pose: ArrayLike,
                girdle_axis: ArrayLike | None, rng: np.random.Generator, *, sweep: int = 16,
                pregrasp_offset: float = PREGRASP_OFFSET, ik_restarts: int = 6,
                max_joint_step: float = MAX_JOINT_STEP, checker=None,
                waypoints: int = 0) -> bool:
    """Whether one sampled grasp is reachable: the approach rule with random restarts.

    The pre-grasp pose by :func:`~graspplan.robot.ik.solve_ik` with ``ik_restarts`` random
    restarts (seeded from the home configuration); from its solution, the rest of the approach
    rule the selector applies (:func:`~graspplan.robot.ik.solve_approach_batch`: the grasp pose
    on the pre-grasp's branch, then ``waypoints`` approach poses seeded between the two). With
    a ``checker`` the grasp, the pre-grasp and every waypoint solution must also be
    collision-free. A girdle sample is turned about ``girdle_axis`` (object frame) over
    ``sweep`` angles in order until one is reachable. Only the pre-grasp's seeds differ from
    the fast path: it is the reference that tells the fast path's seed search from luck.

    Parameters
    ----------
    robot : Robot
    pose_object : array_like of shape (7,)
        The sampled grasp in the object frame.
    object_pose : array_like of shape (7,)
        The object in the world.
    girdle_axis : array_like of shape (3,) or None
        The cluster's free axis (object frame); None for a Watson cluster.
    rng : numpy.random.Generator
        The restart seeds.
    checker : graspplan.robot.collision.CollisionChecker, optional
        The scene (with the object at ``object_pose``); None: IK only.
    waypoints : int
        Approach waypoints between the pre-grasp and the grasp pose.

    Returns
    -------
    bool
    """
    x_o = np.asarray(pose_object, float)
    if girdle_axis is None:
        xs = x_o[None]
    else:
        th = np.arange(sweep) * (_TWO_PI / sweep)
        xs = quat.turn_about_axis(x_o[None], girdle_axis, th)[0]
    poses_w = poses_to_world(xs, object_pose)
    settings = IKSettings(max_joint_step=max_joint_step, pregrasp_offset=pregrasp_offset)
    for pw in poses_w:
        pre = pregrasp_pose(pw, pregrasp_offset)
        r_pre = solve_ik(robot, pre, rng=rng, time_budget=1e9,
                         max_restarts=ik_restarts, settings=settings)
        if not r_pre.success:
            continue
        app = solve_approach_batch(robot, pw[None], q0=r_pre.q, waypoints=waypoints,
                                   settings=settings, attempts=1)
        if not app.success[0]:
            continue
        path = (app.q_goal[0], app.q_pregrasp[0],
                *(() if app.q_path is None else app.q_path[0]))
        if checker is None or all(checker.is_free(q) for q in path):
            return True
    return False
