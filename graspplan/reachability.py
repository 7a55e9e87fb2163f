"""Offline reachability checks: where can an object be placed so that its grasps are reachable?

For each object **placement** (a grid over a table region × K yaws about the world vertical) and
each cluster of the object's grasp menu, the fraction of S sampled grasps that the robot can
reach, with the selector's criterion (:mod:`graspplan.selector`): the **pre-grasp** pose (backed
off ``pregrasp_offset`` along the grasp frame's −z) and the **grasp** pose both have an IK
solution inside the joint limits, the grasp IK seeded from the pre-grasp solution and no joint
more than ``max_joint_step`` away from it. A sample of a **girdle** cluster is reachable when
some angle of a ``sweep``-angle turn about the cluster's free axis (object frame, through the
grasp point) is; a Watson sample is checked as sampled. One such check is a **query**.

Determinism
-----------
Samples are seeded **per placement**: placement ``p`` (index ``(yaw * ny + iy) * nx + ix``)
draws its S grasps of every cluster, in menu order, from
``default_rng(SeedSequence(seed, spawn_key=(p,)))``. The work unit is one **row** of placements
(one yaw, one y, every x): the unit's IK warm-starts each placement from the previous one along
the row, and every search is bounded by iteration and restart counts (never by wall-clock time),
so the results depend only on the problem — not on the executor (serial, processes, Ray) nor on
the number of workers.

The fast path (``method="fast"``, the default)
---------------------------------------------
1. A vectorised, conservative workspace prefilter over every sample × angle × placement of the
   unit at once: the origin of the grasp frame's parent joint is fixed by the target pose, and
   it is never farther from the shoulder circle than the sum of the link offsets in between
   (triangle inequality), for the grasp and the pre-grasp pose. Nothing reachable is removed.
2. A batched damped-least-squares IK in numpy over all of a placement's candidates at once (one
   forward-kinematics / Jacobian evaluation per iteration for the whole batch, exactly Pinocchio's
   kinematics, checked against it when the chain is built), with the same tolerances, damping,
   joint-limit handling and stall rule as :func:`graspplan.robot.ik.solve_ik`.
3. Warm starts: a query first tries the girdle angle that worked for the same sample index at
   the previous placement of the row, seeded from that pre-grasp solution; otherwise the angle
   whose pose is nearest one of a fixed library of configurations, seeded from it. Restarts use
   the home configuration (the selector's first seed), then the next nearest library
   configurations (instead of uniform random ones). A query stops at
   its first reachable angle; the remaining angles of the unresolved queries are then tried all
   at once.

``method="plain"`` runs the selector-style check instead (:func:`plain_check`: ``solve_ik`` with
random restarts, every angle of the sweep in turn) — the slow reference.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from concurrent.futures import Executor, as_completed
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspplan import quaternion as quat
from graspplan.errors import InputError
from graspplan.menu import GraspMenu, poses_to_world, sample_cluster
from graspplan.model import AffordanceModel, girdle_free_axis
from graspplan.robot.ik import solve_ik
from graspplan.robot.model import Robot, load_robot
from graspplan.selector import pregrasp_of

__all__ = [
    "DEFAULT_REGION",
    "DEFAULT_GRID",
    "DEFAULT_YAWS",
    "DEFAULT_SAMPLES",
    "METHODS",
    "PlacementGrid",
    "ReachabilityReport",
    "compute_reachability",
    "plain_check",
    "plot_heatmaps",
    "heatmap_paths",
    "write_heatmaps",
]

#: ``(xmin, xmax, ymin, ymax, z)`` [m]: a table in front of a robot at the world origin.
DEFAULT_REGION = (0.2, 0.8, -0.5, 0.5, 0.05)
DEFAULT_GRID = (8, 8)
DEFAULT_YAWS = 4
DEFAULT_SAMPLES = 16
METHODS = ("fast", "plain")

_PATIENCE = 3  # steps without a 10 % cost decrease before an attempt is abandoned (as solve_ik)
_ERR_DAMPING = 0.005  # λ = λ₀ + c‖e‖² (as solve_ik)
_TWO_PI = 2.0 * math.pi
_LIBRARY_SIZE = 2048  # configurations of the seed library
_LIBRARY_SEED = 20240607
_ROT_WEIGHT = 0.25  # [m/rad]-ish weight of the orientation in the seed-library distance


# ============================================================================================
# Placements
# ============================================================================================
@dataclass(frozen=True)
class PlacementGrid:
    """Object placements: an ``nx × ny`` grid over a table region times ``yaws`` headings.

    Parameters
    ----------
    region : tuple of 5 floats
        ``(xmin, xmax, ymin, ymax, z)`` [m] in the world: the grid's extent and the height of
        the object frame's origin (the table surface plus the object's half thickness).
    nx, ny : int
        Grid points along x and y (ends included; a single point sits at ``xmin`` / ``ymin``).
    yaws : int
        Headings evenly spaced over a full turn about the world z axis, starting at 0.
    """

    region: tuple[float, float, float, float, float] = DEFAULT_REGION
    nx: int = DEFAULT_GRID[0]
    ny: int = DEFAULT_GRID[1]
    yaws: int = DEFAULT_YAWS

    def __post_init__(self):
        r = tuple(float(v) for v in self.region)
        if len(r) != 5 or not all(math.isfinite(v) for v in r):
            raise InputError(f"region: expected 5 finite numbers 'xmin xmax ymin ymax z' [m], "
                             f"got {self.region!r}")
        object.__setattr__(self, "region", r)
        for name in ("nx", "ny", "yaws"):
            v = getattr(self, name)
            if int(v) != v or v < 1:
                raise InputError(f"{name} must be an integer >= 1, got {v!r}")
            object.__setattr__(self, name, int(v))
        xmin, xmax, ymin, ymax, _ = r
        for lo, hi, n, ax in ((xmin, xmax, self.nx, "x"), (ymin, ymax, self.ny, "y")):
            if lo > hi or (lo == hi and n > 1):
                raise InputError(f"region: {ax}min must be < {ax}max (or equal with a single "
                                 f"grid point), got {lo} and {hi}")

    @property
    def xs(self) -> NDArray:
        """Grid x coordinates [m], shape (nx,)."""
        return np.linspace(self.region[0], self.region[1], self.nx) if self.nx > 1 \
            else np.array([self.region[0]])

    @property
    def ys(self) -> NDArray:
        """Grid y coordinates [m], shape (ny,)."""
        return np.linspace(self.region[2], self.region[3], self.ny) if self.ny > 1 \
            else np.array([self.region[2]])

    @property
    def yaw_angles(self) -> NDArray:
        """Headings [rad], shape (yaws,)."""
        return np.arange(self.yaws) * (_TWO_PI / self.yaws)

    @property
    def n_placements(self) -> int:
        return self.nx * self.ny * self.yaws

    def index(self, k: int, iy: int, ix: int) -> int:
        """The placement index of yaw ``k``, row ``iy``, column ``ix`` (the seed's spawn key)."""
        return (k * self.ny + iy) * self.nx + ix

    def object_poses(self, k: int, iy: int) -> NDArray:
        """The object poses ``[x y z qw qx qy qz]`` of row ``(k, iy)``, shape (nx, 7)."""
        q = quat.from_axis_angle([0.0, 0.0, 1.0], self.yaw_angles[k])
        out = np.empty((self.nx, 7))
        out[:, 0] = self.xs
        out[:, 1] = self.ys[iy]
        out[:, 2] = self.region[4]
        out[:, 3:] = q
        return out

    def to_dict(self) -> dict:
        return {"region": {"xmin": self.region[0], "xmax": self.region[1],
                           "ymin": self.region[2], "ymax": self.region[3], "z": self.region[4]},
                "grid": [self.nx, self.ny], "x": self.xs.tolist(), "y": self.ys.tolist(),
                "yaw_deg": np.rad2deg(self.yaw_angles).tolist()}


# ============================================================================================
# The report
# ============================================================================================
@dataclass(frozen=True)
class ReachabilityReport:
    """Reachable fractions of an object's clusters over placements.

    Attributes
    ----------
    object, robot : str
    base : ndarray of shape (7,)
        The robot base in the world ``[x y z qw qx qy qz]``.
    clusters : tuple of str
    cluster_types : tuple of str
        ``"girdle"`` or ``"watson"``.
    weights : ndarray of shape (n_clusters,)
        The clusters' menu weights (normalised).
    placements : PlacementGrid
    samples : int
        Sampled grasps per cluster and placement.
    reachable : ndarray of bool, shape (n_clusters, yaws, ny, nx, samples)
        The verdict of every query.
    seed : int
    method : str
    pregrasp_offset : float
        [m]
    sweep : int
        Girdle angles tried per sample.
    elapsed : float
        [s] wall-clock time of the computation (executor start-up included).
    executor : str
    workers : int
    stats : dict
        Counters summed over the work units (``prefiltered``, ``ik_iterations``, …).
    """

    object: str
    robot: str
    base: NDArray
    clusters: tuple[str, ...]
    cluster_types: tuple[str, ...]
    weights: NDArray
    placements: PlacementGrid
    samples: int
    reachable: NDArray
    seed: int = 0
    method: str = "fast"
    pregrasp_offset: float = 0.10
    sweep: int = 16
    elapsed: float = 0.0
    executor: str = "serial"
    workers: int = 1
    stats: dict = field(default_factory=dict)

    @property
    def fraction(self) -> NDArray:
        """Reachable fraction per cluster and placement, shape (n_clusters, yaws, ny, nx)."""
        return self.reachable.mean(axis=-1)

    @property
    def overall(self) -> NDArray:
        """Menu-weighted reachable fraction per placement, shape (yaws, ny, nx).

        The probability that a grasp drawn from the menu (clusters by weight) is reachable.
        """
        return np.tensordot(self.weights, self.fraction, axes=1)

    @property
    def n_queries(self) -> int:
        return int(self.reachable.size)

    def cluster_summary(self) -> list[dict]:
        """One row per cluster: mean fraction, placements with any / every grasp reachable."""
        f = self.fraction
        rows = []
        for c, name in enumerate(self.clusters):
            rows.append({"name": name, "type": self.cluster_types[c],
                         "weight": float(self.weights[c]), "mean": float(f[c].mean()),
                         "placements_any": float(np.mean(f[c] > 0)),
                         "placements_all": float(np.mean(f[c] >= 1))})
        return rows

    def to_dict(self) -> dict:
        """A JSON-safe dict (``format: graspplan/reachability-report``, version 1)."""
        def nested(a):
            return np.round(np.asarray(a, float), 6).tolist()

        clusters = []
        for row, frac in zip(self.cluster_summary(), self.fraction):
            clusters.append({**row, "fraction": nested(frac)})
        return {
            "format": "graspplan/reachability-report", "version": 1,
            "quaternion_order": "wxyz", "units": "m",
            "object": self.object, "robot": self.robot,
            "base": [float(v) for v in self.base],
            "placements": self.placements.to_dict(),
            "fraction_axes": ["yaw", "y", "x"],
            "samples": int(self.samples), "sweep": int(self.sweep), "seed": int(self.seed),
            "method": self.method, "pregrasp_offset": float(self.pregrasp_offset),
            "clusters": clusters,
            "overall": {"mean": float(self.overall.mean()), "fraction": nested(self.overall),
                        "weighting": "menu weights"},
            "queries": self.n_queries, "elapsed_s": float(self.elapsed),
            "queries_per_s": float(self.n_queries / self.elapsed) if self.elapsed > 0 else None,
            "executor": self.executor, "workers": int(self.workers),
            "stats": {k: int(v) for k, v in self.stats.items()},
        }


# ============================================================================================
# Batched kinematics (numpy), checked against Pinocchio
# ============================================================================================
class _Chain:
    """Forward kinematics and Jacobian of the grasp frame for a batch of configurations.

    The serial chain of 1-DoF joints (revolute or prismatic, any axis) from the base to the
    grasp frame's parent joint is read off the Pinocchio model, in the model's base frame. Each
    joint's transform is ``cos(q) A + sin(q) B + C (+ q D)`` with constant 4 × 4 matrices, so a
    batch costs a handful of numpy calls per joint.
    """

    def __init__(self, robot: Robot):
        import pinocchio as pin

        m, d = robot.model, robot.model.createData()
        frame = m.frames[robot.grasp_frame_id]
        chain, j = [], frame.parentJoint
        while j > 0:
            chain.append(j)
            j = m.parents[j]
        chain.reverse()
        if not chain or any(m.joints[j].nq != 1 for j in chain):
            raise InputError(f"{robot.name}: the fast reachability path needs a chain of "
                             "1-DoF joints; use method='plain'")
        self.nq = robot.nq
        self.idx = np.array([m.joints[j].idx_q for j in chain])
        self.full = bool(np.array_equal(self.idx, np.arange(self.nq)))
        self.R0 = [np.array(m.jointPlacements[j].rotation) for j in chain]
        self.p0 = [np.array(m.jointPlacements[j].translation) for j in chain]
        # each joint's motion axis, measured: the joint frame moved by a small q
        axes, rev = [], []
        q = pin.neutral(m)
        for j in chain:
            i = m.joints[j].idx_q
            pin.forwardKinematics(m, d, q)
            M0 = pin.SE3(d.oMi[j])
            q1 = q.copy()
            q1[i] += 0.1
            pin.forwardKinematics(m, d, q1)
            rel = M0.actInv(d.oMi[j])
            w = pin.log3(rel.rotation) / 0.1
            if np.linalg.norm(w) > 0.5:
                axes.append(w / np.linalg.norm(w))
                rev.append(True)
            else:
                axes.append(rel.translation / np.linalg.norm(rel.translation))
                rev.append(False)
        self.axes = np.array(axes)  # (nj, 3)
        self.revolute = rev
        self.rev_mask = np.array(rev)
        nj = len(chain)
        A, B, C, D = (np.zeros((nj, 4, 4)) for _ in range(4))
        for i, (R0, p0, a) in enumerate(zip(self.R0, self.p0, self.axes)):
            K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
            aa = np.outer(a, a)
            if rev[i]:  # Rodrigues: Rot(a, t) = cos t (I − aaᵀ) + sin t [a]ₓ + aaᵀ
                A[i, :3, :3] = R0 @ (np.eye(3) - aa)
                B[i, :3, :3] = R0 @ K
                C[i, :3, :3] = R0 @ aa
            else:
                C[i, :3, :3] = R0
                D[i, :3, 3] = R0 @ a
            C[i, :3, 3] = p0
            C[i, 3, 3] = 1.0
        self._A, self._B, self._C = A, B, C
        self._D = D if not all(rev) else None
        cols = [A.reshape(nj, 16), B.reshape(nj, 16), C.reshape(nj, 16)]
        if self._D is not None:
            cols.append(D.reshape(nj, 16))
        self._ABC = np.stack(cols, axis=1)  # (nj, 3 or 4, 16): [cos, sin, 1, (q)] → 4 × 4
        al = [int(np.argmax(np.abs(a))) for a in self.axes]
        aligned = all(abs(abs(a[k]) - 1) < 1e-12 for a, k in zip(self.axes, al))
        self._al = al if aligned else None
        self._sg = np.array([np.sign(a[k]) for a, k in zip(self.axes, al)])[:, None, None]
        self.Rf = np.array(frame.placement.rotation)
        self.pf = np.array(frame.placement.translation)
        self._TF = np.eye(4)
        self._TF[:3, :3], self._TF[:3, 3] = self.Rf, self.pf
        self.q_min = np.array(robot.q_min)
        self.q_max = np.array(robot.q_max)
        wrap = (self.q_max - self.q_min) >= _TWO_PI - 1e-6
        self.wrap = wrap if wrap.any() else None
        self._check(robot)
        self._reach_bound()

    def _check(self, robot: Robot) -> None:
        """The batched kinematics must match Pinocchio's (1e-9) at random configurations."""
        import pinocchio as pin

        rng = np.random.default_rng(0)
        qs = np.vstack([robot.q_home, robot.random_configuration(rng, 8)])
        R, p, J = self.fk(qs, jacobian=True)
        m, d = robot.model, robot.model.createData()
        for n, q in enumerate(qs):
            Jp = pin.computeFrameJacobian(m, d, q, robot.grasp_frame_id, pin.LOCAL_WORLD_ALIGNED)
            M = d.oMf[robot.grasp_frame_id]
            if not (np.allclose(R[n], M.rotation, atol=1e-9)
                    and np.allclose(p[n], M.translation, atol=1e-9)
                    and np.allclose(J[n], Jp, atol=1e-9)):
                raise InputError(f"{robot.name}: the batched kinematics do not match Pinocchio; "
                                 "use method='plain'")

    def _reach_bound(self) -> None:
        """A guaranteed bound on where the grasp frame's parent-joint origin can be.

        The first joint's origin ``o₁`` is fixed; the second joint's origin turns with joint 1
        on a circle (centre ``c``, radius ``ρ``) about joint 1's axis; each later origin is a
        rigid offset ``p0[i]`` away from the previous one. So
        ``|o_last − c| ≤ ρ + Σ_{i≥2} |p0[i]|`` (+ prismatic strokes).
        """
        o1 = self.p0[0]
        n = len(self.p0)
        self.centre, self.radius = o1, np.inf
        if n < 2 or not self.revolute[0] or not self.revolute[-1]:
            return  # (the last joint's origin is fixed by the target only if it is revolute)
        v = self.R0[0] @ self.p0[1]
        a = self.R0[0] @ self.axes[0]
        h = float(a @ v)
        self.centre = o1 + h * a
        rho = float(np.linalg.norm(v - h * a))
        lengths = sum(float(np.linalg.norm(p)) for p in self.p0[2:])
        stroke = sum(max(abs(self.q_min[self.idx[i]]), abs(self.q_max[self.idx[i]]))
                     for i in range(1, n) if not self.revolute[i])
        self.radius = rho + lengths + stroke + 1e-6

    def parent_origin(self, R: NDArray, p: NDArray) -> NDArray:
        """The grasp frame's parent-joint origin of targets R (n, 3, 3), p (n, 3), (n, 3)."""
        return p - (R @ self.Rf.T) @ self.pf

    def fk(self, q: NDArray, *, jacobian: bool = False):
        """Grasp-frame rotation (n, 3, 3), position (n, 3) and Jacobian (n, 6, nq).

        The Jacobian is Pinocchio's ``LOCAL_WORLD_ALIGNED`` (rows ``[v; ω]``, base axes).
        """
        t = q[:, self.idx].T  # (nj, n)
        nj, n = t.shape
        parts = [np.cos(t), np.sin(t), np.ones_like(t)]
        if self._D is not None:
            parts.append(t)
        T = (np.stack(parts, axis=2) @ self._ABC).reshape(nj, n, 4, 4)  # joint transforms
        M = T[0]
        Ws = [M]
        for i in range(1, nj):
            M = M @ T[i]
            Ws.append(M)
        F = M @ self._TF
        RF, pF = F[:, :3, :3], F[:, :3, 3]
        if not jacobian:
            return RF, pF
        W = np.stack(Ws)  # (nj, n, 4, 4): each joint's frame
        if self._al is not None:  # axes along ±x, ±y or ±z of their joint frames
            Z = np.stack([W[j, :, :3, k] for j, k in enumerate(self._al)]) * self._sg
        else:
            Z = (W[:, :, :3, :3] @ self.axes[:, None, :, None])[..., 0]  # (nj, n, 3)
        r = pF[None] - W[:, :, :3, 3]
        lin = Z[..., _I1] * r[..., _I2] - Z[..., _I2] * r[..., _I1]  # Z × r
        if self._D is not None:
            rm = self.rev_mask[:, None, None]
            lin = np.where(rm, lin, Z)
            Z = Z * rm
        Jc = np.concatenate([lin, Z], axis=2).transpose(1, 2, 0)  # (n, 6, nj)
        if self.full:
            return RF, pF, np.ascontiguousarray(Jc)
        J = np.zeros((n, 6, self.nq))
        J[:, :, self.idx] = Jc
        return RF, pF, J


_I1 = np.array([1, 2, 0])
_I2 = np.array([2, 0, 1])


def _log3(R: NDArray):
    """Rotation vectors (n, 3) and angles (n,) of rotation matrices (n, 3, 3)."""
    v = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]],
                 axis=1)  # 2 sin θ · axis
    s2 = np.sqrt(np.einsum("ij,ij->i", v, v))  # 2 sin θ
    c = 0.5 * (R[:, 0, 0] + R[:, 1, 1] + R[:, 2, 2] - 1.0)
    ang = np.arctan2(0.5 * s2, c)
    fac = np.where(s2 > 1e-9, ang / np.maximum(s2, 1e-300), 0.5)
    w = v * fac[:, None]
    far = c < -0.99  # near π the skew part is unreliable: the axis from (R + I) / 2
    if far.any():
        B = 0.5 * (R[far] + np.eye(3))
        diag = np.einsum("nii->ni", B)
        j = np.argmax(diag, axis=1)
        rows = np.arange(len(j))
        axis = B[rows, :, j] / np.sqrt(np.maximum(diag[rows, j], 1e-300))[:, None]
        sgn = np.where(np.einsum("ij,ij->i", axis, v[far]) < 0, -1.0, 1.0)
        w[far] = axis * (sgn * ang[far])[:, None]
    return w, ang


def _dls_step(J: NDArray, e: NDArray, lam: NDArray) -> NDArray:
    """``Jᵀ (J Jᵀ + λ I)⁻¹ e`` for a batch: J (m, 6, nq), e (m, 6), λ (m,) → (m, nq)."""
    Jt = J.transpose(0, 2, 1)
    A = J @ Jt  # (m, 6, 6)
    A[:, _DIAG, _DIAG] += lam[:, None]
    x = np.linalg.solve(A, e[:, :, None])  # (m, 6, 1)
    return (Jt @ x)[:, :, 0]


_DIAG = np.arange(6)


# ============================================================================================
# The fast checker (one per robot file and base, cached per process)
# ============================================================================================
class _FastChecker:
    """The batched IK machinery of one robot: its chain, the seed library and the settings.

    The IK is :func:`graspplan.robot.ik.solve_ik`'s damped least squares (error-dependent
    damping, limit-aware re-solve, step scaled to ``max_step``, clamped into the limits,
    full-turn joints wrapped, abandoned after 3 steps without a 10 % cost decrease), on the
    world-aligned error ``[p_T − p; log₃(R_T Rᵀ)]``, run for many *lanes* at once.
    """

    def __init__(self, robot: Robot, *, attempts: int = 6, max_iter: int = 25,
                 pos_tol: float = 1e-3, rot_tol: float = math.radians(1.0),
                 max_joint_step: float = 1.0, damping: float = 1e-6, max_step: float = 1.5,
                 lanes: int = 768):
        self.robot = robot
        self.chain = _Chain(robot)
        self.attempts = int(attempts)
        self.max_iter = int(max_iter)
        self.pos_tol, self.rot_tol = float(pos_tol), float(rot_tol)
        self.max_joint_step = float(max_joint_step)
        self.damping, self.max_step = float(damping), float(max_step)
        self.lanes = int(lanes)
        rng = np.random.default_rng(_LIBRARY_SEED)
        lib = np.vstack([robot.q_home, robot.random_configuration(rng, _LIBRARY_SIZE - 1)])
        R, p = self.chain.fk(lib)
        self.lib_q = lib
        # features for the distance |Δp|² + w² (3 − tr(R_aᵀ R_b)) as one matrix product
        self.lib_feat = np.hstack([p, _ROT_WEIGHT * R.reshape(-1, 9)])  # (L, 12)
        self.lib_norm = np.einsum("ij,ij->i", p, p) + 3 * _ROT_WEIGHT ** 2

    def nearest(self, R: NDArray, p: NDArray, k: int) -> tuple[NDArray, NDArray]:
        """The ``k`` library configurations nearest each pose, nearest first.

        Parameters
        ----------
        R : ndarray of shape (n, 3, 3)
        p : ndarray of shape (n, 3)

        Returns
        -------
        index : ndarray of int, shape (n, k)
        d2 : ndarray of shape (n, k)
            Squared distances ``|Δp|² + w² (3 − tr(Rᵀ R_lib))`` [m²].
        """
        feat = np.hstack([p, _ROT_WEIGHT * R.reshape(-1, 9)])
        norm = np.einsum("ij,ij->i", p, p) + 3 * _ROT_WEIGHT ** 2
        d2 = norm[:, None] + self.lib_norm[None, :] - 2.0 * feat @ self.lib_feat.T  # (n, L)
        k = min(k, d2.shape[1])
        part = np.argpartition(d2, k - 1, axis=1)[:, :k]
        dk = np.take_along_axis(d2, part, axis=1)
        order = np.argsort(dk, axis=1, kind="stable")
        return np.take_along_axis(part, order, axis=1), np.take_along_axis(dk, order, axis=1)


_CHECKERS: dict[tuple, _FastChecker] = {}
_ROBOTS: dict[tuple, Robot] = {}


def _robot_for(path: str, base: tuple) -> Robot:
    key = (path, base)
    r = _ROBOTS.get(key)
    if r is None:
        r = load_robot(path)
        r.base = np.array(base)
        _ROBOTS[key] = r
    return r


def _checker_for(path: str, base: tuple, opts: tuple) -> _FastChecker:
    key = (path, base, opts)
    c = _CHECKERS.get(key)
    if c is None:
        c = _FastChecker(_robot_for(path, base), **dict(opts))
        _CHECKERS[key] = c
    return c


# ============================================================================================
# Work units
# ============================================================================================
@dataclass(frozen=True)
class _Task:
    """Everything a worker needs (picklable: paths, numbers and the fitted mixture)."""

    robot_path: str
    base: tuple
    mixture: object  # PoseMixture
    clusters: tuple[int, ...]
    placements: PlacementGrid
    samples: int
    seed: int
    method: str
    pregrasp_offset: float
    sweep: int
    checker_opts: tuple
    plain_restarts: int
    plain_stream: int = 1


def _placement_samples(task: _Task, p: int) -> list[NDArray]:
    """The object-frame samples (samples, 7) of every cluster at placement ``p``."""
    rng = np.random.default_rng(np.random.SeedSequence(task.seed, spawn_key=(p,)))
    return [sample_cluster(task.mixture, k, task.samples, rng) for k in task.clusters]


def _girdle_axes(task: _Task) -> list[NDArray | None]:
    mix = task.mixture
    return [girdle_free_axis(mix.axes_[k])[0] if mix.orientation_types_[k] == "girdle" else None
            for k in task.clusters]


def _candidates(task: _Task, samples: list[NDArray], axes: list, object_pose: NDArray):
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
    qids, angs, xs = [], [], []
    angles = np.arange(m) * (_TWO_PI / m)
    for c, (X, axis) in enumerate(zip(samples, axes)):
        base_q = c * S + np.arange(S)
        if axis is None:
            qids.append(base_q)
            angs.append(np.zeros(S, int))
            xs.append(X)
        else:
            r = quat.from_axis_angle(np.broadcast_to(axis, (m, 3)), angles)  # (m, 4)
            qo = quat.multiply(r[None, :, :], X[:, None, 3:])  # (S, m, 4)
            pos = np.broadcast_to(X[:, None, :3], (S, m, 3))
            xs.append(np.concatenate([pos, qo], axis=2).reshape(-1, 7))
            qids.append(np.repeat(base_q, m))
            angs.append(np.tile(np.arange(m), S))
    X = np.vstack(xs)
    return np.concatenate(qids), np.concatenate(angs), poses_to_world(X, object_pose)


def _to_base(robot: Robot, poses_w: NDArray, offset: float):
    """Grasp-frame rotations (n, 3, 3), grasp and pre-grasp positions (n, 3), base frame."""
    poses_b = quat.compose_poses(quat.invert_pose(robot.base), poses_w)
    R = quat.to_matrix(poses_b[:, 3:])
    pg = poses_b[:, :3]
    pp = pg - offset * R[:, :, 2]
    return R, pg, pp


def _run_row(task: _Task, k: int, iy: int) -> tuple[NDArray, dict]:
    """One work unit: every placement of row ``(yaw k, y iy)``, warm-started along x.

    Returns
    -------
    reachable : ndarray of bool, shape (n_clusters, nx, samples)
    stats : dict
    """
    grid = task.placements
    n_c, S = len(task.clusters), task.samples
    axes = _girdle_axes(task)
    poses_obj = grid.object_poses(k, iy)
    if task.method == "plain":
        out = np.zeros((n_c, grid.nx, S), bool)
        robot = _robot_for(task.robot_path, task.base)
        for ix in range(grid.nx):
            p = grid.index(k, iy, ix)
            samples = _placement_samples(task, p)
            rng = np.random.default_rng(
                np.random.SeedSequence(task.seed, spawn_key=(p, task.plain_stream)))
            for c in range(n_c):
                for s in range(S):
                    out[c, ix, s] = plain_check(
                        robot, samples[c][s], poses_obj[ix], axes[c], rng, sweep=task.sweep,
                        pregrasp_offset=task.pregrasp_offset,
                        ik_restarts=task.plain_restarts)
        return out, {"queries": out.size}
    chk = _checker_for(task.robot_path, task.base, task.checker_opts)
    cands = []
    for ix in range(grid.nx):
        samples = _placement_samples(task, grid.index(k, iy, ix))
        cands.append(_candidates(task, samples, axes, poses_obj[ix]))
    ok, stats = _RowSolver(chk, cands, n_c * S, task).run()
    return ok.reshape(grid.nx, n_c, S).transpose(1, 0, 2), stats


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
    seed the nearest library configuration comes first); an attempt solves the pre-grasp pose,
    then the grasp pose from it. Every lane is independent of the others in the batch, so the
    outcome depends only on the row.
    """

    def __init__(self, chk: _FastChecker, cands: list, n_q: int, task: _Task):
        self.chk, self.chain = chk, chk.chain
        nx = len(cands)
        self.n_q, self.nx, self.sweep = n_q, nx, task.sweep
        self.qid = np.concatenate([ix * n_q + c[0] for ix, c in enumerate(cands)])
        self.ang = np.concatenate([c[1] for c in cands])
        R, pg, pp = _to_base(chk.robot, np.vstack([c[2] for c in cands]), task.pregrasp_offset)
        self.R, self.pg, self.pp = R, pg, pp
        ch = self.chain
        r2 = ch.radius ** 2
        og = ch.parent_origin(R, pg) - ch.centre
        op = ch.parent_origin(R, pp) - ch.centre
        self.inside = (np.einsum("ij,ij->i", og, og) <= r2) & (np.einsum("ij,ij->i", op, op) <= r2)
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

    # ---------------------------------------------------------------- query bookkeeping
    def _ready(self, g: int) -> None:
        """Make query ``g`` ready, and the queries after it that resolve at once (loop)."""
        while g < len(self.res) and self._start(g):
            g += self.n_q

    def _start(self, g: int) -> bool:
        """Queue query ``g``'s first attempt; True when it has no candidate (unreachable)."""
        prev = g - self.n_q
        if prev >= 0 and self.res[prev] == 1:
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
        nxt = g + self.n_q
        if nxt < len(self.res):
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
            self.near[c], d2 = self.chk.nearest(self.R[c], self.pp[c], self.chk.attempts)
            self.d2[c] = d2[:, 0]
            self.known[c] = True

    def _seed(self, c: NDArray, a: NDArray) -> NDArray:
        """Seeds (m, nq) of attempt ``a`` (m,) of candidates ``c`` (m,)."""
        hw = self.has_warm[self.qid[c]]
        home = a == 1
        warm = hw & (a == 0)
        lib = ~home & ~warm
        if lib.any():
            self._library(c[lib])
        li = np.clip(np.where(hw, a - 2, np.where(a == 0, 0, a - 1)), 0, self.near.shape[1] - 1)
        q = self.chk.lib_q[self.near[c, li]]
        if warm.any():
            q[warm] = self.warm[self.qid[c[warm]]]
        q[home] = self.chk.robot.q_home
        return q

    # ---------------------------------------------------------------- the lane loop
    def run(self) -> tuple[NDArray, dict]:
        chk, ch = self.chk, self.chain
        nq = ch.nq
        for j in range(self.n_q):
            self._ready(j)
        lc = np.zeros(0, int)  # lane: candidate
        la = np.zeros(0, int)  # attempt
        lph = np.zeros(0, np.int8)  # phase: 0 pre-grasp, 1 grasp
        lq = np.zeros((0, nq))
        lqp = np.zeros((0, nq))  # the pre-grasp solution (phase 1)
        lprev = np.zeros(0)
        lstall = np.zeros(0, int)
        lit = np.zeros(0, int)
        qmin, qmax = ch.q_min, ch.q_max
        n_att = chk.attempts
        pos_tol, rot_tol = chk.pos_tol, chk.rot_tol
        while True:
            if self.queue and len(lc) < chk.lanes:
                room = chk.lanes - len(lc)
                take, self.queue = self.queue[:room], self.queue[room:]
                new = np.array([c for c in take if not self.res[self.qid[c]]], int)
                if new.size:
                    m = len(new)
                    lc = np.concatenate([lc, new])
                    la = np.concatenate([la, np.zeros(m, int)])
                    lph = np.concatenate([lph, np.zeros(m, np.int8)])
                    lq = np.concatenate([lq, self._seed(new, np.zeros(m, int))])
                    lqp = np.concatenate([lqp, np.zeros((m, nq))])
                    lprev = np.concatenate([lprev, np.full(m, np.inf)])
                    lstall = np.concatenate([lstall, np.zeros(m, int)])
                    lit = np.concatenate([lit, np.zeros(m, int)])
                    self.stats["ik_attempts"] += m
            if len(lc) == 0:
                if self.queue:
                    continue
                break
            # one damped-least-squares iteration of every lane
            R, p, J = ch.fk(lq, jacobian=True)
            self.stats["ik_iterations"] += len(lc)
            Tp = np.where(lph[:, None] == 1, self.pg[lc], self.pp[lc])
            d = Tp - p
            w, ang = _log3(self.R[lc] @ R.transpose(0, 2, 1))
            dp = np.sqrt(np.einsum("ij,ij->i", d, d))
            conv = (dp <= pos_tol) & (ang <= rot_tol)
            cost = dp / pos_tol + ang / rot_tol
            worse = cost > 0.9 * lprev
            lstall = np.where(worse, lstall + 1, 0)
            lprev = np.where(worse, lprev, cost)
            done = conv | (lstall >= _PATIENCE) | (lit >= chk.max_iter - 1)
            to_grasp = done & conv & (lph == 0)
            succ = done & conv & (lph == 1)
            if succ.any():
                step = np.abs(lq - lqp).max(axis=1) <= chk.max_joint_step
                succ &= step
            fail = done & ~to_grasp & ~succ
            restart = fail & (la + 1 < n_att)
            final = fail & ~restart
            # query events, in lane order
            for j in np.flatnonzero(succ | final):
                c = lc[j]
                g = self.qid[c]
                if self.res[g]:
                    continue
                if succ[j]:
                    self._resolve(g, True, lqp[j].copy(), int(self.ang[c]))
                else:
                    self._failed(c)
            open_ = self.res[self.qid[lc]] == 0
            cont = ~done & open_
            # the step of the continuing lanes
            if cont.any():
                Jc, dc, wc, qc = J[cont], d[cont], w[cont], lq[cont]
                e = np.concatenate([dc, wc], axis=1)  # (m, 6)
                lam = chk.damping + _ERR_DAMPING * np.einsum("ij,ij->i", e, e)
                dq = _dls_step(Jc, e, lam)
                qn = qc + dq
                frozen = ((qn < qmin) & (qc <= qmin)) | ((qn > qmax) & (qc >= qmax))
                rows = np.flatnonzero(frozen.any(axis=1))
                if rows.size:
                    Jr = Jc[rows] * (~frozen[rows])[:, None, :]
                    dq[rows] = _dls_step(Jr, e[rows], lam[rows])
                big = np.abs(dq).max(axis=1)
                dq *= np.where(big > chk.max_step, chk.max_step / np.maximum(big, 1e-300),
                               1.0)[:, None]
                qc = qc + dq
                if ch.wrap is not None:
                    wr = ch.wrap
                    qc[:, wr] = qmin[wr] + np.mod(qc[:, wr] - qmin[wr], _TWO_PI)
                lq[cont] = np.minimum(np.maximum(qc, qmin), qmax)
                lit[cont] += 1
            # phase changes and restarts keep their lane
            tg = to_grasp & open_
            rs = restart & open_
            if tg.any():
                lqp[tg] = lq[tg]
                lph[tg] = 1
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
                lc, la, lph, lq, lqp = lc[keep], la[keep], lph[keep], lq[keep], lqp[keep]
                lprev, lstall, lit = lprev[keep], lstall[keep], lit[keep]
        assert np.all(self.res > 0)
        return self.res == 1, self.stats


# ============================================================================================
# The plain, selector-style check
# ============================================================================================
def plain_check(robot: Robot, pose_object: ArrayLike, object_pose: ArrayLike,
                girdle_axis: ArrayLike | None, rng: np.random.Generator, *, sweep: int = 16,
                pregrasp_offset: float = 0.10, ik_restarts: int = 6,
                max_joint_step: float = 1.0) -> bool:
    """Whether one sampled grasp is reachable, the way :class:`GraspSelector` checks it.

    The pre-grasp pose by :func:`~graspplan.robot.ik.solve_ik` with ``ik_restarts`` random
    restarts (seeded from the last reachable angle's solution, the home configuration at
    first), then the grasp pose from the pre-grasp solution without restarts; the joints must
    stay within ``max_joint_step`` of it. A girdle sample is turned about ``girdle_axis``
    (object frame) over ``sweep`` angles in order until one is reachable.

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

    Returns
    -------
    bool
    """
    x_o = np.asarray(pose_object, float)
    if girdle_axis is None:
        xs = x_o[None]
    else:
        th = np.arange(sweep) * (_TWO_PI / sweep)
        r = quat.from_axis_angle(np.broadcast_to(np.asarray(girdle_axis, float), (sweep, 3)), th)
        xs = np.concatenate([np.broadcast_to(x_o[:3], (sweep, 3)),
                             quat.multiply(r, x_o[3:])], axis=1)
    poses_w = poses_to_world(xs, object_pose)
    seed = robot.q_home
    for pw in poses_w:
        pre = pregrasp_of(pw, pregrasp_offset)
        r_pre = solve_ik(robot, pre, q0=seed, rng=rng, time_budget=1e9,
                         max_restarts=ik_restarts)
        if not r_pre.success:
            continue
        r_g = solve_ik(robot, pw, q0=r_pre.q, rng=rng, time_budget=1e9, max_restarts=0)
        if r_g.success and np.max(np.abs(r_g.q - r_pre.q)) <= max_joint_step:
            return True
    return False


# ============================================================================================
# The driver
# ============================================================================================
def _robot_path(robot: Robot | str) -> tuple[Robot, str]:
    if isinstance(robot, Robot):
        path = getattr(getattr(robot, "_built", None), "path", None)
        if path is None:
            raise InputError("robot: cannot tell which robot file it was loaded from")
        return robot, str(path)
    r = load_robot(robot)
    return r, str(r._built.path)


def compute_reachability(
    menu,
    robot: Robot | str,
    *,
    obj: str | None = None,
    placements: PlacementGrid | None = None,
    samples: int = DEFAULT_SAMPLES,
    seed: int = 0,
    executor: str | Executor = "process",
    workers: int | None = None,
    method: str = "fast",
    pregrasp_offset: float = 0.10,
    sweep: int = 16,
    attempts: int = 6,
    plain_restarts: int = 6,
    plain_stream: int = 1,
    progress: Callable[[int, int], None] | None = None,
) -> ReachabilityReport:
    """Reachable fraction of every cluster's sampled grasps at every placement.

    Parameters
    ----------
    menu : GraspMenu, AffordanceModel or path of a model file
    robot : Robot or str
        A robot (its :attr:`~graspplan.robot.Robot.base` applies) or a name / ``.toml`` path.
    obj : str, optional
        The object, when the menu holds several.
    placements : PlacementGrid, optional
        Defaults to ``PlacementGrid()`` (an 8 × 8 grid over x 0.2–0.8 m, y −0.5–0.5 m,
        z 0.05 m, 4 yaws).
    samples : int
        Sampled grasps per cluster and placement.
    seed : int
        Root of the per-placement seeds (module docstring).
    executor : {"process", "serial", "ray"} or concurrent.futures.Executor
        Where the rows go (:func:`graspplan.parallel.make_executor`), or an executor to use as
        is (it is not shut down).
    workers : int, optional
        Workers of a new executor (default: the CPUs available).
    method : {"fast", "plain"}
    pregrasp_offset : float
        [m] pre-grasp back-off along the approach axis.
    sweep : int
        Girdle angles per sample (over the full turn).
    attempts : int
        Fast path: seeds per candidate (the warm seed, then library configurations).
    plain_restarts : int
        Plain path: random IK restarts per pre-grasp pose (the selector's default 6).
    plain_stream : int
        Plain path: the restarts of placement ``p`` come from
        ``SeedSequence(seed, spawn_key=(p, plain_stream))`` (another stream, same samples).
    progress : callable, optional
        Called as ``progress(done_rows, total_rows)`` as rows complete.

    Returns
    -------
    ReachabilityReport
    """
    from graspplan.parallel import EXECUTORS, make_executor

    t0 = time.perf_counter()
    if isinstance(menu, AffordanceModel):
        menu = GraspMenu(menu)
    elif not isinstance(menu, GraspMenu):
        menu = GraspMenu.load(menu)
    placements = PlacementGrid() if placements is None else placements
    if int(samples) != samples or samples < 1:
        raise InputError(f"samples must be an integer >= 1, got {samples!r}")
    if method not in METHODS:
        raise InputError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
    if not (math.isfinite(pregrasp_offset) and pregrasp_offset >= 0):
        raise InputError(f"pregrasp_offset must be >= 0 m, got {pregrasp_offset}")
    if int(sweep) != sweep or sweep < 1:
        raise InputError(f"sweep must be an integer >= 1, got {sweep!r}")
    if int(attempts) != attempts or attempts < 1:
        raise InputError(f"attempts must be an integer >= 1, got {attempts!r}")
    if isinstance(executor, str) and executor not in EXECUTORS:
        raise InputError(f"unknown executor {executor!r}; choose one of {', '.join(EXECUTORS)}")
    robot, path = _robot_path(robot)
    name = menu.model(obj).object
    mix = menu.mixture(name)
    names = tuple(menu.cluster_names(name))
    task = _Task(robot_path=path, base=tuple(float(v) for v in robot.base), mixture=mix,
                 clusters=tuple(range(len(names))), placements=placements,
                 samples=int(samples), seed=int(seed), method=method,
                 pregrasp_offset=float(pregrasp_offset), sweep=int(sweep),
                 checker_opts=(("attempts", int(attempts)),), plain_restarts=int(plain_restarts),
                 plain_stream=int(plain_stream))
    rows = [(k, iy) for k in range(placements.yaws) for iy in range(placements.ny)]
    reach = np.zeros((len(names), placements.yaws, placements.ny, placements.nx, samples), bool)
    stats: dict[str, int] = {}

    def run(ex):
        futs = {ex.submit(_run_row, task, k, iy): (k, iy) for k, iy in rows}
        done = 0
        for f in as_completed(futs):
            k, iy = futs[f]
            res, st = f.result()
            reach[:, k, iy] = res
            for key, v in st.items():
                stats[key] = stats.get(key, 0) + v
            done += 1
            if progress is not None:
                progress(done, len(rows))

    if isinstance(executor, Executor):
        kinds = {"ProcessPoolExecutor": "process", "SerialExecutor": "serial",
                 "_RayExecutor": "ray"}
        kind = kinds.get(type(executor).__name__, type(executor).__name__)
        n_workers = int(getattr(executor, "_max_workers", 0) or workers or 0)
        if kind == "serial":
            n_workers = 1
        run(executor)
    else:
        kind = executor
        from graspplan.parallel import default_workers

        n_workers = 1 if executor == "serial" else (workers or default_workers())
        with make_executor(executor, workers) as ex:
            run(ex)
    w = np.asarray(mix.weights_, float)
    return ReachabilityReport(
        object=name, robot=robot.name, base=np.array(robot.base), clusters=names,
        cluster_types=tuple(mix.orientation_types_), weights=w / w.sum(),
        placements=placements, samples=int(samples), reachable=reach, seed=int(seed),
        method=method, pregrasp_offset=float(pregrasp_offset), sweep=int(sweep),
        elapsed=time.perf_counter() - t0, executor=kind, workers=n_workers, stats=stats)


# ============================================================================================
# Heatmaps
# ============================================================================================
def _safe(name: str) -> str:
    import re

    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name) or "cluster"


def heatmap_paths(report: ReachabilityReport, path: str | Path) -> dict[str, Path]:
    """The PNG of each cluster (and ``overall``) for a ``--plot`` path ``DIR/STEM.png``.

    Returns
    -------
    dict
        ``{cluster name or "overall": DIR/STEM-NAME.png}``.
    """
    path = Path(path)
    suffix = path.suffix or ".png"
    names = [*report.clusters, "overall"]
    return {n: path.with_name(f"{path.stem}-{_safe(n)}{suffix}") for n in names}


def plot_heatmaps(report: ReachabilityReport) -> dict[str, bytes]:
    """PNG heatmaps of the reachable fraction over the table, one per cluster and overall.

    Each figure has one panel per yaw and one for the mean over the yaws; x and y are the world
    coordinates of the object frame's origin, the robot base is marked.

    Returns
    -------
    dict
        ``{cluster name or "overall": PNG bytes}`` (nothing written: see :func:`write_heatmaps`).

    Raises
    ------
    ImportError
        Without matplotlib (``pip install graspplan[plot]``).
    """
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as e:
        raise ImportError("heatmaps need matplotlib: try 'pip install graspplan[plot]'") from e
    import io

    g = report.placements
    xs, ys = g.xs, g.ys
    dx = (xs[1] - xs[0]) if len(xs) > 1 else 0.05
    dy = (ys[1] - ys[0]) if len(ys) > 1 else 0.05
    extent = (xs[0] - dx / 2, xs[-1] + dx / 2, ys[0] - dy / 2, ys[-1] + dy / 2)
    maps = {n: report.fraction[c] for c, n in enumerate(report.clusters)}
    maps["overall"] = report.overall
    out = {}
    for name, m in maps.items():
        panels = [(f"yaw {math.degrees(a):.0f}°", m[k]) for k, a in enumerate(g.yaw_angles)]
        if g.yaws > 1:
            panels.append(("mean over yaws", m.mean(axis=0)))
        fig, axs = plt.subplots(1, len(panels), figsize=(3.2 * len(panels) + 1.0, 3.6),
                                squeeze=False, constrained_layout=True)
        im = None
        for ax, (title, a) in zip(axs[0], panels):
            im = ax.imshow(a, origin="lower", extent=extent, vmin=0.0, vmax=1.0,
                           cmap="viridis", interpolation="nearest", aspect="equal")
            ax.plot(report.base[0], report.base[1], marker="^", color="red", ms=8,
                    linestyle="none")
            ax.set_title(title, fontsize=9)
            ax.set_xlabel("x [m]")
            ax.set_xlim(min(extent[0], report.base[0] - 0.05), extent[1])
            ax.set_ylim(min(extent[2], report.base[1] - 0.05),
                        max(extent[3], report.base[1] + 0.05))
        axs[0][0].set_ylabel("y [m]")
        fig.colorbar(im, ax=axs[0].tolist(), shrink=0.8, label="reachable fraction")
        what = "menu-weighted, all clusters" if name == "overall" else name
        fig.suptitle(f"{report.object} on {report.robot}: {what} "
                     f"({report.samples} grasps per placement, z {g.region[4]:.3g} m)",
                     fontsize=10)
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=100)
        plt.close(fig)
        out[name] = buf.getvalue()
    return out


def write_heatmaps(report: ReachabilityReport, path: str | Path) -> dict[str, Path]:
    """Render every heatmap, then write each atomically next to ``path`` (:func:`heatmap_paths`).

    Returns
    -------
    dict
        ``{cluster name or "overall": path written}``.
    """
    from graspplan._io import atomic_write_bytes

    paths = heatmap_paths(report, path)
    folder = Path(path).parent if str(Path(path).parent) else Path(".")
    if not folder.is_dir():
        raise InputError(f"--plot: folder {folder} does not exist")
    pngs = plot_heatmaps(report)
    for name, data in pngs.items():
        atomic_write_bytes(paths[name], data)
    return paths
