"""Fast conservative distances between a robot and its scene, for a control tick and a planner.

:class:`ConvexPairDistances` answers, for the pairs of a
:class:`~graspplan.robot.collision.CollisionChecker`, distances that are **lower bounds** of the
exact distances on the original meshes: the robot's meshes are replaced by their true convex
hulls (:func:`graspplan.robot.geometry.robot_hulls`, the one geometry factory), and the several
boxes or hulls of one link by one hull of them all. ``tests/test_collision_safety.py`` checks on
every shipped robot, with coal on the original meshes, that no distance it reports exceeds the
exact one.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from graspplan.robot.collision import PairDistance
from graspplan.robot.geometry import box_corners, hull_of_points, local_vertices, robot_hulls

__all__ = ["ConvexPairDistances", "PairArrays", "reach_weights", "body_reach", "is_prismatic"]


class PairArrays(NamedTuple):
    """The pairs within the detection distance as arrays in the robot's **base** frame
    (:meth:`ConvexPairDistances.distance_arrays`), ``m`` pairs.
    """

    distance: NDArray[np.float64]
    """Shape (m,) [m], signed (negative: penetrating)."""
    point_robot: NDArray[np.float64]
    """Shape (m, 3): the witness points on the robot link."""
    normal: NDArray[np.float64]
    """Shape (m, 3): unit normals from the robot link towards the other body."""
    joint_robot: NDArray[np.int64]
    """Shape (m,): the joint each robot link is fixed to."""
    joint_other: NDArray[np.int64]
    """Shape (m,): the other body's joint (0: the environment)."""
    pair: NDArray[np.int64]
    """Shape (m,): the pair indices in the provider's geometry model."""

    @property
    def point_other(self) -> NDArray[np.float64]:
        """Shape (m, 3): the witness points on the other body, ``point_robot + distance *
        normal`` (coal's witness points and normal obey this, penetrating or not).
        """
        return self.point_robot + self.distance[:, None] * self.normal

def _vertices(go) -> NDArray[np.float64] | None:
    """The vertices (k, 3) of a box or convex geometry object in its joint's frame (None for
    other shapes, whose hull would need a circumscribed approximation).
    """
    pts = local_vertices(go.geometry)
    if pts is None:
        return None
    M = go.placement
    return pts @ M.rotation.T + M.translation


def _merge_links(src: pin.GeometryModel, n_robot: int, names: list[str]):
    """A geometry model in which the robot geometries of one link on one joint (the Panda's
    four finger boxes) are replaced by the convex hull of them all: one pair per link and
    body instead of several nearly parallel ones (conservative: the hull contains them).

    Returns ``(model without pairs, names per new geometry, new index of every old one)``.
    """
    groups: dict[tuple[str, int], list[int]] = {}
    for i, go in enumerate(list(src.geometryObjects)[:n_robot]):
        groups.setdefault((names[i], int(go.parentJoint)), []).append(i)
    gm = pin.GeometryModel()
    new_names: list[str] = []
    new_of = np.empty(len(src.geometryObjects), dtype=int)
    gos = list(src.geometryObjects)
    for (link, _), members in groups.items():
        first = gos[members[0]]
        found = [_vertices(gos[i]) for i in members]
        verts = [v for v in found if v is not None]
        if len(members) > 1 and len(verts) == len(members):
            hull = hull_of_points(np.vstack(verts))
            go = pin.GeometryObject(f"{link}_hull", int(first.parentJoint),
                                    int(first.parentFrame), pin.SE3.Identity(), hull)
            idx = gm.addGeometryObject(go)
            new_of[members] = idx
        else:
            for i in members:
                new_of[i] = gm.addGeometryObject(pin.GeometryObject(gos[i]))
        new_names += [link] * (len(gm.geometryObjects) - len(new_names))
    for i in range(n_robot, len(gos)):
        new_of[i] = gm.addGeometryObject(pin.GeometryObject(gos[i]))
        new_names.append(names[i])
    return gm, new_names, new_of


#: Pinocchio's one-coordinate prismatic joints (``JointModel.shortname()``).
_PRISMATIC = frozenset({"JointModelPX", "JointModelPY", "JointModelPZ",
                        "JointModelPrismaticUnaligned"})


def is_prismatic(joint_model) -> bool:
    """Whether a Pinocchio joint model is a one-coordinate prismatic joint."""
    return joint_model.shortname() in _PRISMATIC


def body_reach(model: pin.Model, joint: int, extent: float) -> NDArray[np.float64]:
    """Per velocity coordinate (nv,), how far a point of a body on ``joint`` may move per
    unit of it, for a body whose points lie within ``extent`` [m] of the joint's origin.

    For a one-coordinate revolute joint ``j`` supporting the body: an upper bound of the
    distance from ``j``'s origin to the body's points, whatever the configuration (the link
    offsets down the chain plus ``extent``), so that a point moves at most
    ``Σ_j |Δq_j| r_j``. A prismatic coordinate moves a point by itself (1); any other joint
    (planar, spherical, free) gets the larger of the two. Joints that translate add their
    stroke to the reach of the joints before them (an unbounded stroke: infinite reaches).
    0 for the joints that do not move the body.
    """
    w = np.zeros(model.nv)
    extent = float(extent)
    for j in reversed([j for j in model.supports[joint] if j > 0]):  # from joint back
        jm = model.joints[j]
        prismatic = is_prismatic(jm)
        revolute = jm.nv == 1 and not prismatic
        w[jm.idx_v:jm.idx_v + jm.nv] = 1.0 if prismatic else extent if revolute else \
            max(extent, 1.0)
        # the reach from the joint before j: one more link offset (and j's stroke)
        extent += float(np.linalg.norm(model.jointPlacements[j].translation))
        if not revolute:
            q = slice(jm.idx_q, jm.idx_q + jm.nq)
            extent += float(np.max(np.maximum(np.abs(model.lowerPositionLimit[q]),
                                              np.abs(model.upperPositionLimit[q]))))
    return w


def reach_weights(model: pin.Model, geom_joints: list[int], centres: NDArray,
                  radii: NDArray) -> NDArray[np.float64]:
    """Per velocity coordinate (nv,), how far a point of the robot may move per unit of it:
    the largest :func:`body_reach` of the geometries, each bounded by its sphere.

    ``geom_joints`` (n,), ``centres`` (n, 3) in their joints' frames, ``radii`` (n,).
    """
    w = np.zeros(model.nv)
    for g, k in enumerate(geom_joints):
        if k != 0:
            w = np.maximum(w, body_reach(model, k, float(np.linalg.norm(centres[g]) + radii[g])))
    return w


def _bounding_sphere(geo) -> tuple[NDArray, float]:
    """A sphere (centre in the geometry's frame (3,), radius) containing ``geo``."""
    geo.computeLocalAABB()
    return np.asarray(geo.aabb_center, dtype=float), float(geo.aabb_radius)


#: ``CollisionChecker.pair_kinds`` of the finger–object pairs (a grasp must close them).
_FINGER_OBJECT = 4


class ConvexPairDistances:
    """The :class:`~graspplan.robot.collision.CollisionChecker`'s pairs, fast enough for a
    control tick.

    The same pairs as the checker (its SRDF-disabled and welded pairs left out, the
    finger–object pairs too) on a copy of its geometry model in which the robot's meshes are
    replaced by their convex hulls, and the several boxes or hulls of one link (the Panda's
    four finger boxes) by one hull of them all: conservative (a hull contains what it wraps,
    so a hull distance is never larger than the mesh distance), one GJK call of ~1 µs
    instead of a BVH traversal, and one pair per link and body instead of several nearly
    parallel ones (which cost the QP iterations). A pair is evaluated
    (``pin.computeDistance``) only when a lower bound — bounding spheres, or a sphere against
    an environment body's AABB, computed for every pair at once in numpy and carried between
    ticks by how far the robot may have moved (see ``_advance``) — is below the detection
    distance.

    Parameters
    ----------
    checker : CollisionChecker
        The planning scene (robot, table, obstacles, object); its robot's ``base`` is read on
        every call.
    """

    #: [m] how far the robot may move before the bounds are recomputed (see _advance).
    SLACK = 0.02

    def __init__(self, checker):
        self.checker = checker
        self.robot = checker.robot
        self.model = checker.model
        self.data = checker.model.createData()
        src = checker.geom_model.copy()
        n_src = checker.robot_geometries
        # the true hulls (a lower bound of the mesh's)
        hulls = robot_hulls(checker.robot_geometry_objects)
        for g, go in enumerate(list(src.geometryObjects)[:n_src]):
            if hulls[g] is not None:
                go.geometry = hulls[g]
        keep = np.flatnonzero(np.asarray(checker.pair_kinds) != _FINGER_OBJECT)
        gm, names, new_of = _merge_links(src, n_src, list(checker.link_names))
        n_r = int(max(new_of[:n_src])) + 1
        pairs = sorted({(int(new_of[src.collisionPairs[int(k)].first]),
                         int(new_of[src.collisionPairs[int(k)].second])) for k in keep})
        for i, j in pairs:
            gm.addCollisionPair(pin.CollisionPair(i, j))
        self.geom_model = gm
        self.geom_data = pin.GeometryData(gm)
        gos = list(gm.geometryObjects)
        self.names = names
        self.joints = [int(g.parentJoint) for g in gos]
        spheres = [_bounding_sphere(g.geometry) for g in gos[:n_r]]
        # bounding-sphere centres in their joint's frame, radii
        self._c_joint = np.array([g.placement.act(c) for g, (c, _) in zip(gos, spheres)])
        self._radii = np.array([r for _, r in spheres])
        pa = np.array(pairs, dtype=int).reshape(-1, 2)
        env = pa[:, 1] >= n_r  # robot–environment pairs (the robot geometry comes first)
        order = np.concatenate([np.flatnonzero(env), np.flatnonzero(~env)])
        self._order = order  # pair indices: environment pairs first, then self pairs
        self._pa, self._pb = pa[order, 0], pa[order, 1]
        self._n_env = int(env.sum())
        self._pa_of, self._pb_of = pa[:, 0].tolist(), pa[:, 1].tolist()  # by pair index
        jarr = np.array(self.joints, dtype=int)
        self._ja_list = jarr[pa[:, 0]].tolist()  # the two bodies' joints, by pair index
        self._jb_list = jarr[pa[:, 1]].tolist()
        self._joint_list = sorted({self.joints[i] for i in range(n_r)} - {0})
        slot = {j: s for s, j in enumerate(self._joint_list)}
        self._slot = np.array([slot.get(self.joints[i], -1) for i in range(n_r)])
        self._mov = np.flatnonzero(self._slot >= 0)  # robot geometries on moving joints
        self._slot_mov = self._slot[self._mov]
        self._c_mov = self._c_joint[self._mov][:, :, None]  # (n_moving, 3, 1)
        self._c_fixed = self._c_joint.copy()  # the base-fixed ones stay in the base frame
        self._n_robot = n_r
        self._n_src_robot = n_src
        self._base_ref: object = None
        self._margin_data: dict[float, pin.GeometryData] = {}
        # temporal coherence of the bounds (see _advance): each velocity coordinate's reach,
        # the pair weights (2: self pair)
        m = self.model
        self._reach = reach_weights(m, self.joints[:n_r], self._c_joint, self._radii)
        self._both = np.where(np.arange(len(self._pa)) < self._n_env, 1.0, 2.0)
        self._lb: NDArray | None = None
        self._ub = np.zeros(0)  # upper bounds like _lb (inf: no exact distance yet)
        self._q_last = np.zeros(m.nq)
        self._travel = 0.0
        # the candidate lists (see _candidate_lists), for detection distances <= _cdet
        self._cdet = -math.inf
        self._cpos: list[int] = []
        self._cpair: list[int] = []
        self._cw: list[float] = []
        self._clb: list[float] = []
        self._cub: list[float] = []

    def _update_base(self) -> None:
        """Place the environment in the base frame (the model's frame) when the base moved."""
        base = self.robot.base
        if base is self._base_ref:
            return
        self._lb = None
        self.checker.is_free(self.robot.q_home)  # the checker places its scene for this base
        src = self.checker.geom_model.geometryObjects
        gos = self.geom_model.geometryObjects
        lo, hi = [], []
        shift = self._n_src_robot - self._n_robot  # the checker's index of environment body e
        for e in range(self._n_robot, len(gos)):
            Mb = pin.SE3(src[e + shift].placement)
            gos[e].placement = Mb
            geo = gos[e].geometry
            geo.computeLocalAABB()
            corners = box_corners(geo.aabb_local.min_, geo.aabb_local.max_)
            pts = corners @ Mb.rotation.T + Mb.translation  # (8, 3)
            lo.append(pts.min(axis=0))
            hi.append(pts.max(axis=0))
        self._env_lo = np.array(lo).reshape(-1, 3)
        self._env_hi = np.array(hi).reshape(-1, 3)
        self._base_ref = base

    def _centres(self) -> NDArray[np.float64]:
        """Bounding-sphere centres of the robot geometries in the base frame, (n_robot, 3)."""
        oMi = self.data.oMi
        H = np.array([oMi[j].homogeneous for j in self._joint_list])  # (nj, 4, 4)
        Hs = H[self._slot_mov]  # (n_moving, 4, 4)
        c = self._c_fixed.copy()
        c[self._mov] = (Hs[:, :3, :3] @ self._c_mov)[:, :, 0] + Hs[:, :3, 3]
        return c

    # ---------------------------------------------------------------- temporal coherence
    # Every pair has a stored lower bound ``lb`` and upper bound ``ub`` of its distance: at
    # a joint travel T since the last full pass (T = Σ_j |Δq_j| r_j, how far any point of the
    # robot may have moved; see reach_weights) its distance lies in
    # [lb − T·w, ub + T·w], w = 1 for a robot–environment pair and 2 for a self pair. A full
    # pass (when T reaches SLACK, or the base moved) recomputes the bounding-sphere bounds
    # for every pair at once in numpy (keeping the larger of those and the carried ones) and
    # resets T. Between full passes only the pairs that may come within the detection
    # distance before T reaches SLACK can matter; they are kept in Python lists (a handful
    # of pairs: cheaper per tick than numpy calls on every pair), and a pair whose exact
    # distance d is computed stores lb = d + T·w, ub = d − T·w.

    def _advance(self, q: NDArray) -> None:
        """Forward kinematics at ``q`` (nq,) and the travel since the last full pass; a full
        pass when it reaches :attr:`SLACK` or the base moved.
        """
        self._update_base()  # (drops the bounds when the base moved)
        pin.forwardKinematics(self.model, self.data, q)
        if self._lb is not None:
            dq = pin.difference(self.model, self._q_last, q)  # (nv,)
            self._travel += float(np.dot(np.abs(dq, out=dq), self._reach))
            self._q_last = q.copy()
            if self._travel < self.SLACK:
                return
            self._sync()
        self._full_pass(q)

    def _full_pass(self, q: NDArray) -> None:
        """Bounding-sphere lower bounds of every pair (in :attr:`_order`), the carried ones
        kept where larger; resets the travel.
        """
        c = self._centres()
        a, b = self._pa, self._pb
        lb = np.empty(len(a))
        ne = self._n_env
        if ne:
            ca = c[a[:ne]]
            k = b[:ne] - self._n_robot
            v = ca - np.minimum(np.maximum(ca, self._env_lo[k]), self._env_hi[k])
            lb[:ne] = np.sqrt((v * v).sum(axis=1)) - self._radii[a[:ne]]
        if len(a) > ne:
            sa, sb = a[ne:], b[ne:]
            v = c[sa] - c[sb]
            lb[ne:] = np.sqrt((v * v).sum(axis=1)) - self._radii[sa] - self._radii[sb]
        if self._lb is not None:  # carry the exact distances over
            moved = self._travel * self._both
            np.maximum(lb, self._lb - moved, out=lb)
            self._ub = self._ub + moved
        else:
            self._ub = np.full(len(a), np.inf)
        self._lb, self._q_last, self._travel = lb, q.copy(), 0.0
        self._cdet = -math.inf  # the candidate lists are stale (and already synced)
        self._cpos = []

    def _sync(self) -> None:
        """Write the candidate lists' bounds back into the arrays."""
        if self._cpos and self._lb is not None:
            self._lb[self._cpos] = self._clb
            self._ub[self._cpos] = self._cub

    def _candidate_lists(self, detection: float) -> None:
        """The pairs that may come within ``detection`` before the travel reaches SLACK."""
        if detection <= self._cdet:
            return
        self._sync()
        assert self._lb is not None  # (after _advance)
        reach = self._lb - (self.SLACK + 1e-9) * self._both  # the lowest each bound may get
        pos = np.flatnonzero(reach < detection)
        self._cpos = pos.tolist()
        self._cpair = self._order[pos].tolist()
        self._cw = self._both[pos].tolist()
        self._clb = self._lb[pos].tolist()
        self._cub = self._ub[pos].tolist()
        self._cdet = detection

    def _near(self, q: NDArray, detection: float, max_pairs: int | None = None) -> list[int]:
        """Indices into the candidate lists of the pairs to evaluate at ``q``: lower bound
        below ``detection`` and, with ``max_pairs``, below the ``max_pairs``-th smallest upper
        bound (so that the ``max_pairs`` nearest are among them).
        """
        self._advance(q)
        self._candidate_lists(detection)
        T, clb, cw = self._travel, self._clb, self._cw
        sel = [i for i in range(len(clb)) if clb[i] - T * cw[i] < detection]
        if max_pairs is not None and len(sel) > max_pairs:
            cub = self._cub
            tau = sorted(cub[i] + T * cw[i] for i in sel)[max_pairs - 1]
            if tau < detection:
                sel = [i for i in sel if clb[i] - T * cw[i] <= tau]
        return sel

    def _store(self, i: int, d: float) -> None:
        """The exact distance ``d`` of candidate ``i`` as its bounds."""
        moved = self._travel * self._cw[i]
        self._clb[i] = d + moved
        self._cub[i] = d - moved

    def candidates(self, q: NDArray, detection: float) -> NDArray[np.int64]:
        """Pair indices (of :attr:`geom_model`) whose lower bound at ``q`` (nq,) is below
        ``detection`` (see the temporal coherence notes in the source).
        """
        sel = self._near(np.asarray(q, dtype=float), detection)
        return np.array([self._cpair[i] for i in sel], dtype=np.int64)

    def distances(self, q: ArrayLike, *, detection: float = 0.10) -> list[PairDistance]:
        """The pairs within ``detection`` [m] at ``q`` (nq,), world frame (as
        ``CollisionChecker.distances``, on the hulls; not sorted).
        """
        sel = self._near(np.asarray(q, dtype=float), detection)
        out: list[PairDistance] = []
        if not sel:
            return out
        gm, gd = self.geom_model, self.geom_data
        pin.updateGeometryPlacements(self.model, self.data, gm, gd)
        B = None if self.robot.base_is_identity else self.robot.base_se3
        for i in sel:
            k = self._cpair[i]
            res = pin.computeDistance(gm, gd, k)
            d = res.min_distance
            self._store(i, d)
            if d >= detection:
                continue
            p1, p2 = res.getNearestPoint1(), res.getNearestPoint2()  # fresh arrays
            n = res.normal.copy()  # a view into the result; from the robot link to the other
            if B is not None:
                p1, p2, n = B.act(p1), B.act(p2), B.rotation @ n
            a, b = self._pa_of[k], self._pb_of[k]
            out.append(PairDistance(d, p1, p2, n, self.names[a], self.names[b],
                                    self.joints[a], self.joints[b]))
        return out

    def distance_arrays(self, q: ArrayLike, *, detection: float = 0.10,
                        max_pairs: int | None = None) -> PairArrays:
        """The pairs within ``detection`` [m] at ``q`` (nq,) as arrays in the robot's **base**
        frame (the controller's), for :class:`CollisionAvoidanceLimit`'s fast path.

        With ``max_pairs``, a pair is evaluated only if it may be among the ``max_pairs``
        nearest: its lower bound is below the ``max_pairs``-th smallest upper bound (the
        exact distance of an earlier tick plus the travel since). The nearest ``max_pairs``
        are always among those returned.
        """
        sel = self._near(np.asarray(q, dtype=float), detection, max_pairs)
        ds: list[float] = []
        p1: list = []
        n: list = []
        idx: list[int] = []
        if sel:
            gm, gd = self.geom_model, self.geom_data
            pin.updateGeometryPlacements(self.model, self.data, gm, gd)
            for i in sel:
                k = self._cpair[i]
                res = pin.computeDistance(gm, gd, k)
                d = res.min_distance
                self._store(i, d)
                if d < detection:
                    ds.append(d)
                    p1.append(res.getNearestPoint1())
                    n.append(res.normal)  # a view into this pair's result; stacked below
                    idx.append(k)
        if not ds:
            z = np.zeros((0, 3))
            e = np.zeros(0, dtype=np.int64)
            return PairArrays(np.zeros(0), z, z, e, e, e)
        ja, jb = self._ja_list, self._jb_list
        return PairArrays(np.array(ds), np.array(p1), np.array(n), np.array([ja[k] for k in idx]),
                          np.array([jb[k] for k in idx]), np.array(idx))

    def is_clear(self, q: ArrayLike, margin: float = 0.01) -> bool:
        """No pair closer than ``margin`` [m] at ``q`` (nq,), on the hulls: a validity checker
        for a planner that leaves the collision limit room.

        coal's collision test with a security margin on every pair, in C++ (Pinocchio's
        ``computeCollisions``), stopping at the first pair within the margin; one
        ``GeometryData`` per margin asked (a planner alternates between a few).
        """
        self._update_base()
        gd = self._margin_data.get(margin)
        if gd is None:
            gd = pin.GeometryData(self.geom_model)
            for req in gd.collisionRequests:
                req.security_margin = float(margin)
            self._margin_data[margin] = gd
        pin.updateGeometryPlacements(self.model, self.data, self.geom_model, gd,
                                     np.asarray(q, dtype=float))
        return not pin.computeCollisions(self.geom_model, gd, True)
