"""The object of a verification: convex parts, mass, centre of mass, inertia and friction.

An object comes from a model file's ``geometry`` (box / cylinder / sphere primitives, see
docs/model-format.md) or from a mesh file (its convex decomposition, :mod:`graspplan.sim.mesh`).
Its physical properties (:class:`Physical`) come from the model file's ``physical`` section,
overridden by the command line; what is left unset defaults to:

- ``mass``: :data:`DEFAULT_DENSITY` × the geometry's volume;
- ``com``: the centroid of the geometry at uniform density (overlaps counted twice);
- ``inertia``: the uniform-density inertia of the geometry about ``com``, scaled to ``mass``;
- ``friction``: :data:`DEFAULT_FRICTION` (Coulomb, hand–object).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from graspplan.errors import InputError
from graspplan.quaternion import to_matrix
from graspplan.sim.hand import Part

__all__ = ["Physical", "ObjectBody", "object_from_geometry", "object_from_mesh",
           "DEFAULT_DENSITY", "DEFAULT_FRICTION"]

#: [kg/m³] density giving the default mass (a plastic or wooden household object, solid).
DEFAULT_DENSITY = 500.0
#: Default Coulomb friction between the fingers and the object.
DEFAULT_FRICTION = 0.5


@dataclass(frozen=True)
class Physical:
    """Physical properties, each None when unknown: ``mass`` [kg], ``com`` (3,) [m] in the
    object frame, ``friction`` (Coulomb), ``inertia`` (3, 3) [kg m²] about ``com``.
    """

    mass: float | None = None
    com: tuple[float, float, float] | None = None
    friction: float | None = None
    inertia: tuple[tuple[float, ...], ...] | None = None

    def __post_init__(self):
        if self.mass is not None and not (np.isfinite(self.mass) and self.mass > 0):
            raise InputError(f"mass: must be a positive number [kg], got {self.mass!r}")
        if self.friction is not None and not (np.isfinite(self.friction)
                                              and 0 < self.friction <= 10):
            raise InputError(f"friction: must be in (0, 10], got {self.friction!r}")
        if self.com is not None:
            c = np.asarray(self.com, dtype=float)
            if c.shape != (3,) or not np.all(np.isfinite(c)):
                raise InputError(f"com: must be 3 finite numbers [m], got {self.com!r}")
        if self.inertia is not None:
            inertia_matrix(self.inertia, "inertia")

    def merged(self, other: Physical) -> Physical:
        """These properties with ``other``'s set values on top (``other`` wins)."""
        return Physical(self.mass if other.mass is None else other.mass,
                        self.com if other.com is None else other.com,
                        self.friction if other.friction is None else other.friction,
                        self.inertia if other.inertia is None else other.inertia)


def inertia_matrix(v, what: str) -> NDArray[np.float64]:
    """A validated inertia matrix (3, 3): symmetric, positive definite, triangle inequality."""
    a = np.asarray(v, dtype=float)
    if a.shape != (3, 3) or not np.all(np.isfinite(a)):
        raise InputError(f"{what}: must be a 3×3 matrix of finite numbers [kg m²], got {v!r}")
    if not np.allclose(a, a.T, rtol=1e-6, atol=1e-12):
        raise InputError(f"{what}: must be symmetric")
    ev = np.linalg.eigvalsh(a)
    if ev.min() <= 0:
        raise InputError(f"{what}: must be positive definite (eigenvalues {ev.tolist()})")
    if ev[0] + ev[1] < ev[2] * (1 - 1e-6):
        raise InputError(f"{what}: principal moments {ev.tolist()} break the triangle "
                         "inequality (no rigid body has them)")
    return a


@dataclass(frozen=True)
class ObjectBody:
    """A rigid object ready for :func:`graspplan.sim.world.build_world`: ``parts`` in the object
    frame, ``mass`` [kg], ``com`` (3,) [m], ``inertia`` (3, 3) [kg m²] about ``com``,
    ``friction``, and ``source`` (what it was built from, echoed in reports).
    """

    parts: tuple[Part, ...]
    mass: float
    com: NDArray[np.float64]
    inertia: NDArray[np.float64]
    friction: float
    source: str


def _second_moment_part(p: Part) -> tuple[float, NDArray, NDArray]:
    """Volume [m³], first moment (3,) [m⁴] and second moment Σ ρ r rᵀ (3, 3) at unit density
    of a part, about the object-frame origin.
    """
    if p.kind == "mesh":
        from scipy.spatial import ConvexHull

        assert p.vertices is not None
        pts = p.vertices
        hull = ConvexHull(pts)
        c0 = pts[hull.vertices].mean(axis=0)
        tri = pts[hull.simplices]  # (f, 3, 3)
        vol = np.abs(np.einsum("ij,ij->i", tri[:, 0] - c0,
                               np.cross(tri[:, 1] - c0, tri[:, 2] - c0))) / 6.0  # (f,)
        tet = np.concatenate([np.broadcast_to(c0, (len(tri), 1, 3)), tri], axis=1)  # (f, 4, 3)
        s = tet.sum(axis=1)  # (f, 3)
        C = np.einsum("f,fki,fkj->ij", vol, tet, tet) + np.einsum("f,fi,fj->ij", vol, s, s)
        return float(vol.sum()), (vol @ s) / 4.0, C / 20.0
    R, t = to_matrix(p.pose[3:]), p.pose[:3]
    if p.kind == "box":
        h = p.size
        v = 8 * float(np.prod(h))
        Cl = v / 3 * np.diag(h ** 2)
    elif p.kind == "sphere":
        r = float(p.size[0])
        v = 4 / 3 * np.pi * r ** 3
        Cl = v * r ** 2 / 5 * np.eye(3)
    else:  # cylinder: radius, half length along local z
        r, hl = float(p.size[0]), float(p.size[1])
        v = np.pi * r ** 2 * 2 * hl
        Cl = v * np.diag([r ** 2 / 4, r ** 2 / 4, hl ** 2 / 3])
    return v, v * t, R @ Cl @ R.T + v * np.outer(t, t)


def _assemble(parts: tuple[Part, ...], phys: Physical, source: str) -> ObjectBody:
    vol, first, second = 0.0, np.zeros(3), np.zeros((3, 3))
    for p in parts:
        v, f, c = _second_moment_part(p)
        vol, first, second = vol + v, first + f, second + c
    if not vol > 0:
        raise InputError(f"{source}: the object's geometry has no volume")
    centroid = first / vol
    mass = float(phys.mass) if phys.mass is not None else DEFAULT_DENSITY * vol
    C = (second - vol * np.outer(centroid, centroid)) * (mass / vol)  # about the centroid
    inertia = np.trace(C) * np.eye(3) - C
    if phys.inertia is not None:
        inertia = inertia_matrix(phys.inertia, "inertia")
    com = centroid if phys.com is None else np.asarray(phys.com, dtype=float)
    mu = DEFAULT_FRICTION if phys.friction is None else float(phys.friction)
    return ObjectBody(parts, mass, com, inertia, mu, source)


_SHAPES = {"box": "box", "cylinder": "cylinder", "sphere": "sphere"}


def object_from_geometry(geometry: Sequence[dict], phys: Physical = Physical(), *,
                         source: str = "geometry") -> ObjectBody:
    """An object of a model file's ``geometry`` list (validated by the model loader)."""
    parts = []
    for i, g in enumerate(geometry):
        pose = np.asarray(g.get("pose", [0, 0, 0, 1, 0, 0, 0]), dtype=float)
        shape = g["shape"]
        if shape == "box":
            size = np.asarray(g["size"], dtype=float) / 2
        elif shape == "cylinder":
            size = np.array([float(g["radius"]), float(g["length"]) / 2])
        elif shape == "sphere":
            size = np.array([float(g["radius"])])
        else:
            raise InputError(f"{source}: geometry[{i}].shape {shape!r} is not one of "
                             f"{', '.join(_SHAPES)}")
        parts.append(Part(g.get("name", f"geometry[{i}]"), shape, size, pose))
    if not parts:
        raise InputError(f"{source}: the object has no geometry")
    return _assemble(tuple(parts), phys, source)


def object_from_mesh(path, scale: float = 1.0, phys: Physical = Physical()) -> ObjectBody:
    """An object of a mesh file (mesh units × ``scale`` = metres), through its convex
    decomposition (cached, :func:`graspplan.sim.mesh.convex_parts`).
    """
    from graspplan.sim.mesh import convex_parts, read_mesh

    if not (np.isfinite(scale) and scale > 0):
        raise InputError(f"scale: must be a positive number, got {scale!r}")
    v, t = read_mesh(path)
    pieces = convex_parts(v, t)
    ident = np.array([0, 0, 0, 1.0, 0, 0, 0])
    parts = tuple(Part(f"hull{i}", "mesh", np.zeros(3), ident, pc * scale)
                  for i, pc in enumerate(pieces))
    return _assemble(parts, phys, str(path))
