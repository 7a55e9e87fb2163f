"""The reachability report: reachable fractions of an object's clusters over placements."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from graspplan.reachability.grid import PlacementGrid
from graspplan.robot.ik import PREGRASP_OFFSET

__all__ = ["ReachabilityReport"]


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
        Counters summed over the work units (``prefiltered``, ``ik_iterations``, …;
        ``collision_checks``, ``collision_rejected`` with a scene).
    scene : dict or None
        The scene the candidates were collision-checked in (:meth:`Scene.to_dict`, without
        the object), or None: IK only.
    object_in_scene : bool
        Whether the object (the model's ``geometry``) was in the scene at each placement.
    approach_waypoints : int
        Approach waypoints solved and checked between pre-grasp and grasp.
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
    pregrasp_offset: float = PREGRASP_OFFSET
    sweep: int = 16
    elapsed: float = 0.0
    executor: str = "serial"
    workers: int = 1
    stats: dict = field(default_factory=dict)
    scene: dict | None = None
    object_in_scene: bool = False
    approach_waypoints: int = 0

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
        """The number of queries (clusters × placements × samples)."""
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
            "collisions": None if self.scene is None else {
                "scene": self.scene, "object_in_scene": bool(self.object_in_scene),
                "approach_waypoints": int(self.approach_waypoints)},
        }

