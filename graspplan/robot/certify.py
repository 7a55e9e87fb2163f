"""Certified collision-free motions: conservative advancement on the exact geometry.

What every ``collision_free`` of the package promises (``docs``: "Collision-free means
certified"): before a path or a trajectory is returned or executed, :class:`MotionCertifier`
proves it free against the checker's **original** collision geometry (coal on the meshes as
meshes), not against a stand-in.

The certificate (conservative advancement, as in Schwarzer et al. and FCL's CCD): along a
motion, a point of a link moves at most ``Σ_j travel_j · r_j`` where ``travel_j`` is the joint
travel of joint ``j`` and ``r_j`` the largest distance from joint ``j``'s origin to any point of
the geometry it moves (:func:`pair_weights`; for a self pair the joints common to both links
move them rigidly together and do not count). Over a piece ``[s, t]`` of the motion a pair
with lower bounds ``d_s``, ``d_t`` of its distance at the ends is free when
``d_s + d_t > L_st`` (its displacement bound over the piece): no configuration between can
bring it into contact. Where that fails, the piece is halved and the bounds tightened, from
the cheapest to the exact:

1. bounding spheres (all pairs at once in numpy; the table as a plane);
2. the true convex hull of the link's mesh (a GJK call; a hull contains its mesh);
3. the mesh itself (coal's BVH distance: exact).

A piece along which no link point moves more than ``resolution`` (2 mm by default) with both
ends free is accepted as the dense check of that resolution; an end in contact (exact distance
<= 0, beyond a finger's allowance in the object) fails the certificate with the pair's name.

The schedule is breadth first and batched (where the robot's batched kinematics hold it and
the motion has vectorised forms, as :func:`polyline` and :func:`sampled_curve` do): all the
pieces of one halving level at once, the sphere bounds of their new ends in one batch
(:meth:`~graspplan.robot.collision.CollisionChecker.path_bounds`), their displacement bounds
in one numpy pass; a failing piece is tightened (hull, then mesh: Python calls per pair) only
once no link point moves more than :data:`TIGHTEN_BELOW` along it, and halved before that.
The acceptance test is the same; when a contact is met the depth-first pass (seeded with what
was measured) names the first one. On planned clutter paths this certifies 2.5–3.3x faster
than the depth-first pass alone (Panda shelf: median 37.8 → 10 ms; blended corners 1.6–2.3x).

Motions are :class:`Motion` objects: a position at a parameter ``u`` in ``[0, n]`` and an
upper bound of each joint's travel between two parameters. :func:`polyline` is a joint path
(planned paths, shortcut splices, the executed controller ticks), :func:`sampled_curve` a
time-parametrised trajectory (its corners leave the path's straight edges).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import NamedTuple

import coal
import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from graspplan.errors import InputError
from graspplan.robot.collision import FINGER_PAIR
from graspplan.robot.distances import body_reach, is_prismatic
from graspplan.robot.geometry import convex_meshes
from graspplan.robot.paths import densify, pieces

__all__ = ["Certificate", "Motion", "MotionCertifier", "certifier_of", "polyline",
           "sampled_curve", "pair_weights", "geometry_reach", "DENSE_RESOLUTION",
           "TIGHTEN_BELOW"]

#: [m] the finest piece the certificate halves to: along it no link point moves more than this
#: (the dense-check resolution the design allows).
DENSE_RESOLUTION = 0.002
#: [m] the batched certificate tightens a piece's bounds once no link point moves more than
#: this along it (:attr:`MotionCertifier.tighten_below`).
TIGHTEN_BELOW = 0.1



class Certificate(NamedTuple):
    """The verdict of :meth:`MotionCertifier.certify`."""

    ok: bool
    """The motion is free against the exact geometry."""
    reason: str | None
    """Why not: "forearm_link hits box at 41 % of the motion"."""
    at: float
    """The motion parameter of the contact found (nan when ok)."""
    evaluations: int
    """Configurations at which distances were bounded."""
    seconds: float
    """[s] wall time."""


class Motion(NamedTuple):
    """A motion to certify: ``at(u) -> q`` (nq,) for ``u`` in ``[0, length]``,
    ``travel(u0, u1) -> (nq,)`` an upper bound of each joint's travel between them, and the
    parameters the certificate starts its pieces at (``breaks``: a path's vertices).
    """

    at: Callable[[float], NDArray[np.float64]]
    travel: Callable[[float, float], NDArray[np.float64]]
    length: float
    breaks: tuple[float, ...] = ()
    at_many: Callable[[NDArray[np.float64]], NDArray[np.float64]] | None = None
    """``at`` for parameters (n,), shape (n, nq) (the batched certificate's)."""
    travel_many: Callable[[NDArray[np.float64], NDArray[np.float64]],
                          NDArray[np.float64]] | None = None
    """``travel`` for pieces ``(u0, u1)`` of shape (m,) each, shape (m, nq)."""
    pieces: tuple[tuple[float, float], ...] = ()
    """The parts to certify, ``(u0, u1)`` each, in order (default: every piece between
    consecutive ``breaks``, i.e. all of it)."""


def _initial_pieces(motion: Motion) -> list[tuple[float, float]]:
    """The pieces a certificate starts from: ``motion.pieces``, or those of its breaks."""
    if motion.pieces:
        return [(float(a), float(b)) for a, b in motion.pieces]
    b = motion.breaks or (0.0, motion.length)
    return list(zip(b[:-1], b[1:]))


def polyline(path: ArrayLike) -> Motion:
    """The straight joint segments through the rows of ``path`` (k, nq), k >= 1: ``u = i``
    is row ``i``; a joint's travel is exact (the cumulative absolute joint steps).
    """
    P = np.atleast_2d(np.asarray(path, dtype=float))
    if P.ndim != 2 or len(P) == 0 or not np.isfinite(P).all():
        raise InputError(f"path must be a finite array of shape (k >= 1, nq), got {P.shape}")
    if len(P) == 1:
        P = np.vstack([P, P])
    D = np.abs(np.diff(P, axis=0))  # (k-1, nq)
    C = np.vstack([np.zeros(P.shape[1]), np.cumsum(D, axis=0)])  # cumulative travel
    n = len(P) - 1

    def at(u: float) -> NDArray[np.float64]:
        i = min(max(int(math.floor(u)), 0), n - 1)
        f = u - i
        return P[i] + f * (P[i + 1] - P[i])

    def cum(u: float) -> NDArray[np.float64]:
        i = min(max(int(math.floor(u)), 0), n - 1)
        return C[i] + (u - i) * D[i]

    def travel(u0: float, u1: float) -> NDArray[np.float64]:
        return np.abs(cum(u1) - cum(u0))

    def at_many(u: NDArray[np.float64]) -> NDArray[np.float64]:
        i = np.clip(np.floor(u).astype(np.int64), 0, n - 1)
        return P[i] + (u - i)[:, None] * (P[i + 1] - P[i])

    def cum_many(u: NDArray[np.float64]) -> NDArray[np.float64]:
        i = np.clip(np.floor(u).astype(np.int64), 0, n - 1)
        return C[i] + (u - i)[:, None] * D[i]

    def travel_many(u0: NDArray[np.float64], u1: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.abs(cum_many(u1) - cum_many(u0))

    return Motion(at, travel, float(n), tuple(float(i) for i in range(n + 1)), at_many,
                  travel_many)


def sampled_curve(sample: Callable[[float], tuple], t0: float, t1: float,
                  v_max: ArrayLike, a_max: ArrayLike,
                  pieces: tuple[tuple[float, float], ...] = ()) -> Motion:
    """A trajectory ``sample(t) -> (q, qd, ...)`` on ``[t0, t1]`` [s] whose joint speeds stay
    within ``v_max`` and accelerations within ``a_max`` (nq,) each: ``u`` is the time from
    ``t0``; ``pieces`` (``(u0, u1)`` each): the parts to certify, all of it by default.

    Between two times ``Δt`` apart, a joint travels at most ``Δt · min(v_max, (|q̇_a| +
    |q̇_b|)/2 + a_max Δt / 2)``; and exactly ``|q_b − q_a|`` when it cannot have stopped in
    between: its velocities at both ends have one sign and ``(|q̇_a| + |q̇_b| − a_max Δt) / 2
    > 0`` (the speed, ``a_max``-Lipschitz, stays above the lower of the two lines from the ends,
    whose crossing is that value), so it moved one way only.
    """
    vm = np.asarray(v_max, dtype=float)
    am = np.asarray(a_max, dtype=float)
    cache: dict[float, tuple] = {}

    def state(u: float) -> tuple:
        hit = cache.get(u)
        if hit is None:
            s = sample(t0 + u)
            hit = cache[u] = (np.asarray(s[0], dtype=float), np.asarray(s[1], dtype=float))
        return hit

    def bound(dt, qa, va, qb, vb):
        sa, sb = np.abs(va), np.abs(vb)
        loose = dt * np.minimum(vm, 0.5 * (sa + sb) + 0.5 * am * dt)
        one_way = (va * vb > 0.0) & (sa + sb - am * dt > 0.0)
        return np.where(one_way, np.minimum(np.abs(qb - qa), loose), loose)

    def at(u: float) -> NDArray[np.float64]:
        return state(u)[0]

    def travel(u0: float, u1: float) -> NDArray[np.float64]:
        (qa, va), (qb, vb) = state(u0), state(u1)
        return bound(abs(u1 - u0), qa, va, qb, vb)

    def at_many(u: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.array([state(float(x))[0] for x in u]).reshape(len(u), len(vm))

    def travel_many(u0: NDArray[np.float64], u1: NDArray[np.float64]) -> NDArray[np.float64]:
        n = len(vm)
        a = [state(float(x)) for x in u0]
        b = [state(float(x)) for x in u1]
        qa = np.array([x[0] for x in a]).reshape(len(u0), n)
        va = np.array([x[1] for x in a]).reshape(len(u0), n)
        qb = np.array([x[0] for x in b]).reshape(len(u1), n)
        vb = np.array([x[1] for x in b]).reshape(len(u1), n)
        return bound(np.abs(u1 - u0)[:, None], qa, va, qb, vb)

    return Motion(at, travel, float(t1 - t0), (), at_many, travel_many, tuple(pieces))


def _local_extent(go) -> float:
    """The largest distance from the geometry object's joint origin to a point of it [m]."""
    geo = go.geometry
    M = go.placement
    if isinstance(geo, coal.BVHModelBase):
        pts = np.asarray(geo.vertices(), dtype=float).reshape(-1, 3)
        return float(np.max(np.linalg.norm(pts @ M.rotation.T + M.translation, axis=1)))
    if isinstance(geo, coal.Box):
        h = np.asarray(geo.halfSide, dtype=float)
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        return float(np.max(np.linalg.norm((corners * h) @ M.rotation.T + M.translation,
                                           axis=1)))
    geo.computeLocalAABB()
    return float(np.linalg.norm(M.act(np.asarray(geo.aabb_center, dtype=float)))
                 + geo.aabb_radius)


_ROBOT_STORE: dict[tuple[int, int], tuple[object, object, dict]] = {}


def _robot_store(checker) -> dict:
    """What the certificate derives from the robot's collision model alone (not the scene),
    per model and robot geometry (the checker's, themselves cached per robot file and
    finger opening): a dict to fill.
    """
    model, rgeom = checker.model, checker.robot_geometry_objects
    key = (id(model), id(rgeom))
    hit = _ROBOT_STORE.get(key)
    if hit is None or hit[0] is not model or hit[1] is not rgeom:
        hit = _ROBOT_STORE[key] = (model, rgeom, {})
    return hit[2]


def geometry_reach(checker) -> NDArray[np.float64]:
    """``R`` (n_robot_geometries, nv): for each robot geometry of ``checker``, each joint's
    reach (:func:`~graspplan.robot.distances.body_reach`: an upper bound of the distance from
    the joint's origin to the geometry's points, whatever the configuration; 1 for a
    prismatic joint, 0 for a joint that does not move it).

    A property of the robot's collision model alone (not of the scene): cached per model and
    robot geometry (the checker's, themselves cached per robot file and finger opening).
    """
    store = _robot_store(checker)
    R = store.get("reach")
    if R is None:
        model, gos = checker.model, checker.geom_model.geometryObjects
        R = store["reach"] = np.array([
            body_reach(model, int(gos[g].parentJoint), _local_extent(gos[g]))
            for g in range(checker.robot_geometries)]).reshape(-1, model.nv)
    return R.copy()


def _pair_sides(checker) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """Per checker pair: its robot geometry ``a``, the other robot geometry ``b`` (-1 for the
    environment) and the joints (nv,) that count on each side: all of ``a``'s for an
    environment pair; for a self pair, the joints that move one link but not the other (the
    joints common to both move them rigidly together).
    """
    model = checker.model
    gos = checker.geom_model.geometryObjects
    n_r = checker.robot_geometries
    n = len(checker.pairs)
    ga = np.zeros(n, dtype=int)
    gb = np.full(n, -1, dtype=int)
    ma = np.ones((n, model.nv))
    mb = np.zeros((n, model.nv))
    # (i, j) -> the self pair's rows of ma and mb (the robot's, not the scene's)
    masks = _robot_store(checker).setdefault("sides", {})
    for k, (i, j) in enumerate(checker.pairs):
        ga[k] = i
        if j < n_r:
            gb[k] = j
            m = masks.get((i, j))
            if m is None:
                a, b = np.zeros(model.nv), np.zeros(model.nv)
                si = set(model.supports[int(gos[i].parentJoint)])
                sj = set(model.supports[int(gos[j].parentJoint)])
                for J in si - sj:
                    if J > 0:
                        a[model.joints[J].idx_v] = 1.0
                for J in sj - si:
                    if J > 0:
                        b[model.joints[J].idx_v] = 1.0
                m = masks[(i, j)] = (a, b)
            ma[k], mb[k] = m
    return ga, gb, ma, mb



def _pair_rows(rows: NDArray[np.float64], sides: tuple) -> NDArray[np.float64]:
    """Per-geometry rows (..., n_robot_geometries, nv) as per-pair rows (..., n_pairs, nv):
    the joints that count on each side of a pair (:func:`_pair_sides`), the environment's
    side zero.
    """
    ga, gb, ma, mb = sides
    padded = _with_environment_row(rows)
    return padded[..., ga, :] * ma + padded[..., gb, :] * mb


def _pair_sums(rows: NDArray[np.float64], sides: tuple) -> NDArray[np.float64]:
    """:func:`_pair_rows` summed over the joints, shape (..., n_pairs) (one einsum a side:
    the certificate's hot path).
    """
    ga, gb, ma, mb = sides
    padded = _with_environment_row(rows)
    return (np.einsum("...pv,pv->...p", padded[..., ga, :], ma)
            + np.einsum("...pv,pv->...p", padded[..., gb, :], mb))


def _with_environment_row(rows: NDArray[np.float64]) -> NDArray[np.float64]:
    """``rows`` (..., n_robot_geometries, nv) with a zero row after them (index -1: the
    environment's side of a pair).
    """
    pad = np.zeros((*rows.shape[:-2], 1, rows.shape[-1]))
    return np.concatenate([rows, pad], axis=-2)


def pair_weights(checker) -> NDArray[np.float64]:
    """``W`` (n_pairs, nv): a pair's two bodies come closer by at most ``W @ travel`` [m] over
    a motion with joint travel ``travel`` (nv,), whatever the configuration — per checker
    pair (the configuration-free bound; :class:`MotionCertifier` tightens it per piece).
    """
    return _pair_rows(geometry_reach(checker), _pair_sides(checker))


class _Eval:
    """Distance bounds of every pair at one configuration, tightened on demand."""

    __slots__ = ("q", "d", "level", "dist")

    def __init__(self, q: NDArray[np.float64], d: NDArray[np.float64],
                 dist: NDArray[np.float64]):
        self.q = q
        self.d = d  # (n_pairs,) lower bounds of the allowed-distance margin
        self.level = np.zeros(len(d), dtype=np.int8)  # 0 spheres, 1 hull, 2 exact
        self.dist = dist  # (n_robot_geometries, nv) joint origin to geometry, bounded


class MotionCertifier:
    """Certifies motions against the exact geometry of a
    :class:`~graspplan.robot.collision.CollisionChecker` (module docstring).

    Parameters
    ----------
    checker : CollisionChecker
        The scene; its pairs (SRDF-disabled and adjacent links left out), the fingers'
        allowance in the object, and its original meshes are the truth.
    resolution : float
        [m] the finest piece: along it no link point moves more than this (> 0).
    """

    def __init__(self, checker, *, resolution: float = DENSE_RESOLUTION):
        if not (math.isfinite(resolution) and resolution > 0):
            raise InputError(f"resolution must be > 0 metres, got {resolution!r}")
        self.checker = checker
        self.resolution = float(resolution)
        c = checker
        self._R = geometry_reach(c)
        self._sides = _pair_sides(c)
        model = c.model
        self._vjoint = np.zeros(model.nv, dtype=int)  # the joint of each velocity index
        self._prismatic = np.zeros(model.nv, dtype=bool)
        for J in range(1, model.njoints):
            jm = model.joints[J]
            self._vjoint[jm.idx_v:jm.idx_v + jm.nv] = J
            self._prismatic[jm.idx_v:jm.idx_v + jm.nv] = is_prismatic(jm)
        self._rad = np.asarray(c.sphere_radii[: c.robot_geometries], dtype=float)
        # the fingers may sink up to the allowance into the object (not the mesh fingers)
        self._allow = np.zeros(len(c.pairs))
        self._allow[np.array(c.soft_finger_pairs, dtype=int)] = c.max_finger_penetration
        # per pair, for the loops of _tighten (lists): the allowance, whether the robot side
        # is a mesh (its hull bounds it), and whether the hull distance is the mesh distance
        # (a convex robot mesh against a convex body: the exact distance only tells contact)
        convex = convex_meshes(c.robot_geometry_objects)
        gos = c.geom_model.geometryObjects
        self._allow_l = self._allow.tolist()
        self._robot_mesh_l = [bool(b) for b in c.hull_bounded]
        self._hull_exact_l = [convex[i] and not isinstance(gos[j].geometry, coal.BVHModelBase)
                              for i, j in c.pairs]
        self._at_q: NDArray | None = None  # the configuration the checker's data is at
        self._hull_at = False
        self._batch = self._batch_layout()
        #: [m] a failing piece's bounds are tightened (hull, mesh) only once no link point
        #: moves more than this along it; longer pieces are halved first (a batch of sphere
        #: bounds costs less than the GJK calls the tightening takes)
        self.tighten_below = TIGHTEN_BELOW

    def _batch_layout(self) -> tuple | None:
        """``(chain, slot, vslot)`` for the batched evaluations: the checker's batched
        kinematics and geometry slots (:meth:`CollisionChecker.path_bounds`), and the chain
        slot of each velocity index's joint; None when the chain does not hold them all.
        """
        lay = self.checker.batched_kinematics()
        if lay is None:
            return None
        chain, slot = lay
        pos = {int(j): i for i, j in enumerate(chain.joints)}
        if not all(int(j) in pos for j in self._vjoint):
            return None  # pragma: no cover - every velocity joint is on the chain
        return chain, slot, np.array([pos[int(j)] for j in self._vjoint], dtype=int)

    def _origin_distances(self, qs: NDArray[np.float64]) -> NDArray[np.float64]:
        """:meth:`_distances_placed` at each configuration of ``qs`` (n, nq), shape
        (n, n_robot_geometries, nv), from the batched kinematics.
        """
        assert self._batch is not None
        chain, slot, vslot = self._batch
        c = self.checker
        W = chain.joint_frames(qs)  # (n_joints, n, 4, 4)
        cj = c.local_sphere_centres  # (n_r, 3): bounding spheres in their joints' frames
        mov = slot >= 0
        cen = np.empty((len(qs), len(slot), 3))
        cen[:, ~mov] = cj[~mov][None]
        H = W[slot[mov]]  # (m, n, 4, 4)
        cen[:, mov] = np.swapaxes((H[..., :3, :3] @ cj[mov][:, None, :, None])[..., 0]
                                  + H[..., :3, 3], 0, 1)
        org = np.swapaxes(W[vslot][..., :3, 3], 0, 1)  # (n, nv, 3)
        diff = cen[:, :, None, :] - org[:, None, :, :]
        return np.sqrt(np.einsum("ngvi,ngvi->ngv", diff, diff)) + self._rad[None, :, None]

    def _needs(self, ds: NDArray[np.float64], dt: NDArray[np.float64],
               tr: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """For ``m`` pieces at once (origin distances ``ds``, ``dt`` (m, n_r, nv) at their
        ends, joint travel ``tr`` (m, nv)): each pair's displacement bound (m, n_pairs) [m]
        and the largest link-point displacement of each piece (m,).

        A joint's reach over a piece is the configuration-free one (:attr:`_R`), or — smaller
        where the link is near the joint — the distance from the joint's origin to the
        geometry at an end plus how far the joints after it can move the geometry relative to
        it; times the joint's travel, summed over the joints that count for the pair.
        """
        R = self._R[None]
        Rt = R * tr[:, None, :]
        after = np.cumsum(Rt[:, :, ::-1], axis=2)[:, :, ::-1] - Rt  # Σ over the later joints
        r = np.where(self._prismatic, R, np.minimum(R, np.minimum(ds, dt) + after))
        A = np.where(R > 0.0, r, 0.0) * tr[:, None, :]  # (m, n_r, nv): each joint's share
        return _pair_sums(A, self._sides), A.sum(axis=2).max(axis=1)

    # ------------------------------------------------------------------ distance bounds
    def _place(self, q: NDArray[np.float64]) -> None:
        if self._at_q is None or not np.array_equal(self._at_q, q):
            self.checker.update_placements(q)
            self._at_q = q.copy()
            self._hull_at = False

    def _distances_placed(self) -> NDArray[np.float64]:
        """(n_robot_geometries, nv): from each joint's origin to each robot geometry's
        bounding sphere, plus its radius (the checker's data placed, its centres set).
        """
        c = self.checker
        centres = c.world_centres[: c.robot_geometries]  # (set by _gaps; base frame)
        oMi = c.data.oMi
        origins = np.array([oMi[int(j)].translation for j in self._vjoint])  # (nv, 3)
        diff = centres[:, None, :] - origins[None, :, :]
        return np.sqrt(np.einsum("gvi,gvi->gv", diff, diff)) + self._rad[:, None]

    def _evaluate(self, q: NDArray[np.float64]) -> _Eval:
        self._place(q)
        d = self.checker.sphere_gaps() + self._allow
        return _Eval(q, d, self._distances_placed())

    def _tighten(self, e: _Eval, pairs: NDArray[np.int64], need: NDArray[np.float64],
                 other: NDArray[np.float64], *, exact: bool = False) -> None:
        """Raise the bounds of ``pairs`` at ``e`` towards ``need - other``: the hull (a robot
        mesh), then — where the hull touches, or when ``exact`` — the exact distance (never for
        a convex robot mesh unless ``exact``: its hull gives the same distance).
        """
        c = self.checker
        self._place(e.q)
        d, level = e.d, e.level
        robot_mesh, hull_exact, allow = self._robot_mesh_l, self._hull_exact_l, self._allow_l
        hull = None
        compute = pin.computeDistance
        exact_of = c.pair_distance
        for k, nd, od in zip(pairs.tolist(), need.tolist(), other.tolist()):
            lvl = level[k]
            if lvl >= 2:
                continue
            dk = float(d[k])
            if lvl == 0 and robot_mesh[k]:
                if hull is None:
                    hull = c.hull_geometry()
                    if not self._hull_at:
                        pin.updateGeometryPlacements(c.model, c.data, *hull)
                        self._hull_at = True
                dk = max(dk, float(compute(*hull, k).min_distance) + allow[k])
                d[k] = dk
                level[k] = lvl = 1
                if not exact and (dk + od > nd or hull_exact[k] or dk > 0.0):
                    continue  # enough; or the mesh (a BVH traversal, up to ~1 ms) cannot
                    # help or is not worth it where the hull does not touch: halve instead
            elif lvl == 1 and not exact and (hull_exact[k] or dk > 0.0):
                continue
            d[k] = float(exact_of(k).min_distance) + allow[k]  # exact
            level[k] = 2

    # ------------------------------------------------------------------ the certificate
    def certify(self, motion: Motion, *, time_limit: float = math.inf) -> Certificate:
        """Prove ``motion`` free, or find the first contact (module docstring).

        Parameters
        ----------
        motion : Motion
            :func:`polyline` or :func:`sampled_curve`.
        time_limit : float
            [s] give up (``ok=False``, "not certified within …") after this long.
        """
        t0 = time.perf_counter()
        self._at_q = None  # the checker may have been used (or its object moved) since
        evals: dict[float, _Eval] = {}
        done = self._certify_batched(motion, t0, time_limit, evals)
        if done is not None:
            return done
        count = len(evals)

        def ev(u: float) -> _Eval:
            nonlocal count
            hit = evals.get(u)
            if hit is None:
                q = np.asarray(motion.at(u), dtype=float)
                self.checker.checked_q(q)  # validates (names a NaN or a wrong size)
                hit = evals[u] = self._evaluate(q)
                count += 1
            return hit

        def failed(u: float, e: _Eval, k: int) -> Certificate:
            c = self.checker
            i, j = c.pairs[k]
            a, b = c.link_names[i], c.link_names[j]
            where = f" at {100 * u / motion.length:.0f} % of the motion" if motion.length else ""
            depth = -(e.d[k] - self._allow[k])
            verb = "sinks" if c.pair_kinds[k] == FINGER_PAIR else "hits"
            what = f"{a} {verb} {b}" + (f" ({depth * 1e3:.1f} mm deep)" if depth > 5e-5 else "")
            return Certificate(False, what + where, u, count, time.perf_counter() - t0)

        stack = _initial_pieces(motion)[::-1]
        while stack:
            if time.perf_counter() - t0 > time_limit:
                return Certificate(False, f"not certified within {time_limit:g} s", math.nan,
                                   count, time.perf_counter() - t0)
            s, t = stack.pop()
            es, et = ev(s), ev(t)
            tr = motion.travel(s, t)
            needs, disp = self._needs(es.dist[None], et.dist[None], np.asarray(tr)[None])
            need = needs[0]
            bad = np.flatnonzero(es.d + et.d <= need)
            if bad.size:
                self._tighten(es, bad, need[bad], et.d[bad])
                self._tighten(et, bad, need[bad], es.d[bad])
                bad = bad[es.d[bad] + et.d[bad] <= need[bad]]
            if bad.size:
                fine = t - s <= 1e-12 or float(disp[0]) <= self.resolution
                for e, u in ((es, s), (et, t)):
                    near = bad[e.d[bad] <= 0.0] if not fine else bad
                    if near.size:  # is it a contact? (exact distances)
                        self._tighten(e, near, np.full(near.size, np.inf), e.d[near],
                                      exact=True)
                        hit = near[e.d[near] <= 0.0]
                        if hit.size:
                            return failed(u, e, int(hit[0]))
                if fine:
                    continue  # dense enough: both ends free
                m = 0.5 * (s + t)
                stack.append((m, t))
                stack.append((s, m))
        return Certificate(True, None, math.nan, count, time.perf_counter() - t0)

    def _certify_batched(self, motion: Motion, t0: float, time_limit: float,
                         evals: dict[float, _Eval]) -> Certificate | None:
        """:meth:`certify` breadth first: the pieces of one halving level at once (their
        ends' bounds in one batch, their displacement bounds in one numpy pass); a failing
        piece is tightened (hull, mesh) only once it is shorter than :attr:`tighten_below`.
        The same test accepts a piece as in the depth-first pass. None when a contact is met
        (the depth-first pass, seeded with ``evals``, then names the first one) or the
        motion or the robot has no batched form.
        """
        at_many, travel_many = motion.at_many, motion.travel_many
        if self._batch is None or at_many is None or travel_many is None:
            return None
        c = self.checker

        def add(us: list[float]) -> None:
            new = [u for u in dict.fromkeys(us) if u not in evals]
            if not new:
                return
            Q = np.asarray(at_many(np.array(new)), dtype=float)
            if not np.isfinite(Q).all():
                c.checked_q(Q[int(np.flatnonzero(~np.isfinite(Q).all(axis=1))[0])])  # raises
            B = c.path_bounds(Q)
            if B is None:  # pragma: no cover - _batch holds the same layout
                raise RuntimeError("the checker lost its batched kinematics")
            B += self._allow
            O = self._origin_distances(Q)
            for j, u in enumerate(new):
                evals[u] = _Eval(Q[j], B[j], O[j])

        pieces = _initial_pieces(motion)
        add([u for p in pieces for u in p])
        while pieces:
            if time.perf_counter() - t0 > time_limit:
                return Certificate(False, f"not certified within {time_limit:g} s", math.nan,
                                   len(evals), time.perf_counter() - t0)
            S = np.array([p[0] for p in pieces])
            T = np.array([p[1] for p in pieces])
            tr = np.asarray(travel_many(S, T), dtype=float)
            es_l = [evals[p[0]] for p in pieces]
            et_l = [evals[p[1]] for p in pieces]
            need, disp = self._needs(np.array([e.dist for e in es_l]),
                                     np.array([e.dist for e in et_l]), tr)
            bad_m = np.array([e.d for e in es_l]) + np.array([e.d for e in et_l]) <= need
            nxt: list[tuple[float, float]] = []
            for i in np.flatnonzero(bad_m.any(axis=1)).tolist():
                s, t = pieces[i]
                es, et = es_l[i], et_l[i]
                bad = np.flatnonzero(bad_m[i])
                if disp[i] <= self.tighten_below:
                    self._tighten(es, bad, need[i, bad], et.d[bad])
                    self._tighten(et, bad, need[i, bad], es.d[bad])
                    bad = bad[es.d[bad] + et.d[bad] <= need[i, bad]]
                    if not bad.size:
                        continue
                if t - s <= 1e-12 or disp[i] <= self.resolution:  # dense enough: free ends?
                    for e in (es, et):
                        self._tighten(e, bad, np.full(bad.size, np.inf), e.d[bad], exact=True)
                        if np.any(e.d[bad] <= 0.0):
                            return None  # a contact: the depth-first pass names the first
                    continue
                m = 0.5 * (s + t)
                nxt += [(s, m), (m, t)]
            add([p[1] for p in nxt[::2]])
            pieces = nxt
        return Certificate(True, None, math.nan, len(evals), time.perf_counter() - t0)

    def certify_dense(self, path: ArrayLike) -> Certificate:
        """The dense check of the straight joint segments through ``path`` (k, nq): each
        segment at evenly spaced configurations no more than ``resolution`` of any link
        point's motion apart (each joint's configuration-free reach times its step), each
        checked by the scene's exact collision check (C++, ~15 µs). Cheaper than
        :meth:`certify` for short motions near contact (a grasp's straight approach, the
        fingers beside the object), dearer for long ones through free space.
        """
        t0 = time.perf_counter()
        P = np.atleast_2d(np.asarray(path, dtype=float))
        if P.ndim != 2 or len(P) == 0 or not np.isfinite(P).all():
            raise InputError(f"path must be a finite array of shape (k >= 1, nq), got {P.shape}")
        c = self.checker
        # a segment's link-point travel bound (cheaper than the per-piece reach)
        travel = np.max(np.abs(np.diff(P, axis=0)) @ self._R.T, axis=1) if len(P) > 1 else []
        qs, _ = densify(P, pieces(travel, self.resolution))
        bad = c.first_colliding(qs)
        self._at_q = None
        if bad is None:
            return Certificate(True, None, math.nan, len(qs), time.perf_counter() - t0)
        reason = c.check(qs[bad], penetration=False).reason
        return Certificate(False, reason, float(bad), bad + 1, time.perf_counter() - t0)

    def certify_path(self, path: ArrayLike, *, time_limit: float = math.inf) -> Certificate:
        """:meth:`certify` on the straight joint segments through ``path`` (k, nq)."""
        return self.certify(polyline(path), time_limit=time_limit)


def certifier_of(checker) -> MotionCertifier:
    """The :class:`MotionCertifier` of ``checker`` at the default resolution, built once per
    checker (what it precomputes depends on the robot and the pairs, not on where the object
    or the obstacles are).
    """
    cert = getattr(checker, "_certifier", None)
    if cert is None:
        cert = MotionCertifier(checker)
        checker._certifier = cert
    return cert
