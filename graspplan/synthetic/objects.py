"""The synthetic teacher's objects: the seed's four objects, their reference grasps, geometry.

Every object has a registry entry (:data:`OBJECTS`) with

- its *reference grasps* (:class:`ReferenceGrasp`): name, orientation type, the grasp frame
  (origin between the fingertips, +z approach palm → object, +y thumb → index finger) and how
  the hand varies in it; :func:`reference_model` turns them into the "ground-truth" clusters
  that :mod:`graspplan.learn.evaluation` scores learned models against;
- a simple geometry (boxes, cylinders, spheres in the object frame) for viewing, in the format
  of ``docs/model-format.md``.

A girdle grasp's grasp point lies on the object's symmetry axis (the hand wraps around the
handle, the cap, the barrel) and the hand turns freely about that axis; a Watson grasp fixes
all six degrees of freedom up to the hand's placement scatter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from graspplan import __version__
from graspplan import quaternion as quat
from graspplan.errors import InputError
from graspplan.model import AffordanceModel, ClusterSpec, OrientationSpec

__all__ = [
    "ReferenceGrasp",
    "TeacherObject",
    "OBJECTS",
    "get_object",
    "reference_model",
    "grasp_orientation",
    "SENSOR_NOISE",
]

#: Per-frame white noise of each tracker: position std [m], orientation std [rad].
SENSOR_NOISE = (0.0015, math.radians(0.8))


def grasp_orientation(approach, closing) -> NDArray:
    """The grasp frame's quaternion (wxyz) from its axes in the object frame.

    Parameters
    ----------
    approach : array_like of shape (3,)
        The grasp frame's +z (palm → object).
    closing : array_like of shape (3,)
        Its +y (thumb → index finger); made orthogonal to ``approach``.

    Returns
    -------
    ndarray of shape (4,)
    """
    z = np.asarray(approach, float)
    z = z / np.linalg.norm(z)
    y = np.asarray(closing, float)
    y = y - (y @ z) * z
    y = y / np.linalg.norm(y)
    x = np.cross(y, z)
    return quat.from_matrix(np.column_stack([x, y, z]))


@dataclass(frozen=True)
class ReferenceGrasp:
    """One grasp of an object, as the teacher performs it.

    The hand's pose in the object frame while dwelling in the grasp is

    ``position = center + s · slide_axis + δp``,
    ``orientation = R(free_axis, φ) ⊗ base ⊗ exp(δr)`` (girdle) or ``base ⊗ exp(δr)`` (Watson)

    with the slide ``s ∈ [−slide, slide]`` [m], the free angle φ in ``arc`` [rad] (girdle
    only; the grasp point lies on the free axis), the placement offset δp (isotropic,
    ``spread`` [m] std) and the hand-frame tilt δr (``tilt`` [rad] std per axis).
    """

    name: str
    type: str  #: "watson" or "girdle"
    center: tuple  #: (3,) [m] object frame
    base: tuple  #: (4,) wxyz: the grasp frame at s = 0, φ = 0
    free_axis: tuple = (0.0, 0.0, 1.0)  #: (3,) object frame (girdle)
    arc: tuple = (-math.pi, math.pi)  #: range of φ [rad] (girdle)
    slide_axis: tuple = (1.0, 0.0, 0.0)  #: (3,) object frame
    slide: float = 0.0  #: half-length of the slide [m]
    spread: float = 0.006  #: placement std [m]
    tilt: float = math.radians(4.0)  #: placement std per axis [rad]
    description: str = ""

    def __post_init__(self):
        if self.type not in ("watson", "girdle"):
            raise InputError(f"grasp {self.name}: type {self.type!r}; choose watson or girdle")

    @property
    def full_circle(self) -> bool:
        """Whether a girdle grasp's free angle covers the whole turn."""
        return self.arc[1] - self.arc[0] >= 2 * math.pi - 1e-9

    def axes(self) -> NDArray:
        """The orientation density's axes: (1, 4) Watson mode or (2, 4) girdle axes.

        The girdle's great circle ``cos θ u₁ + sin θ u₂`` with ``u₁ = base`` and
        ``u₂ = (0, a) ⊗ base`` is ``R(a, 2θ) ⊗ base``: every turn about the free axis a.
        """
        b = np.asarray(self.base, float)
        if self.type == "watson":
            return b[None]
        a = np.asarray(self.free_axis, float)
        a = a / np.linalg.norm(a)
        return np.vstack([b, quat.multiply(np.concatenate([[0.0], a]), b)])

    def covariance(self) -> NDArray:
        """Position covariance of the grasp region [m²], shape (3, 3).

        Placement scatter and tracker noise (isotropic) plus the uniform slide (variance
        slide²/3 along ``slide_axis``).
        """
        d = np.asarray(self.slide_axis, float)
        d = d / np.linalg.norm(d)
        noise = 2.0 * SENSOR_NOISE[0] ** 2 + (0.1 * SENSOR_NOISE[1]) ** 2
        return (self.spread ** 2 + noise) * np.eye(3) + (self.slide ** 2 / 3.0) * np.outer(d, d)

    def concentration(self) -> float:
        """Nominal concentration from the tilt and the tracker noise, k ≈ 2/σ²."""
        s2 = self.tilt ** 2 + 2.0 * SENSOR_NOISE[1] ** 2
        return float(2.0 / s2)


@dataclass(frozen=True)
class TeacherObject:
    """An object of the synthetic teacher: its grasps and geometry."""

    name: str
    grasps: tuple[ReferenceGrasp, ...]
    geometry: tuple[dict, ...]
    description: str = ""
    visits: tuple[int, int] = (2, 4)  #: visits per grasp, inclusive range
    extras: dict = field(default_factory=dict)

    @property
    def names(self) -> list[str]:
        """The reference grasps' names, in order."""
        return [g.name for g in self.grasps]

    def grasp(self, name: str) -> ReferenceGrasp:
        """The reference grasp ``name``; the error lists the grasps."""
        for g in self.grasps:
            if g.name == name:
                return g
        raise InputError(f"{self.name}: no grasp {name!r}; grasps: {', '.join(self.names)}")


# --------------------------------------------------------------------------- the objects

_X, _Y, _Z = np.eye(3)
_ROT_Y90 = tuple(float(v) for v in quat.from_axis_angle(_Y, math.pi / 2))  # local z → +x
_ID = (1.0, 0.0, 0.0, 0.0)


def _q(approach, closing) -> tuple:
    return tuple(float(v) for v in grasp_orientation(approach, closing))


def _pose(xyz, q=_ID) -> list:
    return [float(v) for v in xyz] + [float(v) for v in q]


def _cylinder() -> TeacherObject:
    r, h = 0.04, 0.20
    g = (
        ReferenceGrasp("cap-top", "girdle", (0, 0, 0.09), _q(-_Z, _X), free_axis=(0, 0, 1),
                       description="hand over the top cap, fingers around its rim; any turn "
                                   "about the axis"),
        ReferenceGrasp("cap-bottom", "girdle", (0, 0, -0.09), _q(_Z, _X), free_axis=(0, 0, 1),
                       description="hand under the bottom cap; any turn about the axis"),
        ReferenceGrasp("overhand", "girdle", (0, 0, 0), _q(-_X, _Y), free_axis=(0, 0, 1),
                       slide_axis=(0, 0, 1), slide=0.05,
                       description="wrapped around the side, the hand's +x up the axis; slides "
                                   "along and rolls about the axis"),
        ReferenceGrasp("underhand", "girdle", (0, 0, 0), _q(-_X, -_Y), free_axis=(0, 0, 1),
                       slide_axis=(0, 0, 1), slide=0.05,
                       description="wrapped around the side, the hand's +x down the axis"),
    )
    geo = ({"shape": "cylinder", "radius": r, "length": h, "pose": _pose((0, 0, 0)),
            "color": "#4f81bd"},)
    return TeacherObject("cylinder", g, geo, "a 20 cm × Ø8 cm cylinder, axis along z")


def _spray_bottle() -> TeacherObject:
    def side(sign):
        return _q(-sign * _Y, -sign * _X)

    g = (
        ReferenceGrasp("trigger", "watson", (0.0, 0, 0.20), _q(_X, -_Y), spread=0.005,
                       description="pistol grip around the neck, index finger on the trigger"),
        ReferenceGrasp("side-a", "watson", (0, 0, 0.09), side(+1), spread=0.008,
                       description="wrapped around the body from the +y side"),
        ReferenceGrasp("side-b", "watson", (0, 0, 0.09), side(-1), spread=0.008,
                       description="side-a turned 180° about the bottle's axis"),
        ReferenceGrasp("top-a", "watson", (0.015, 0, 0.24), _q(-_Z, _Y), spread=0.005,
                       description="fingertips around the head from above"),
        ReferenceGrasp("top-b", "watson", (0.015, 0, 0.24), _q(-_Z, -_Y), spread=0.005,
                       description="top-a turned 180° about the bottle's axis"),
        ReferenceGrasp("bottom-a", "watson", (0, 0, 0.01), _q(_Z, _Y), spread=0.006,
                       description="hand under the base, fingers up its sides"),
        ReferenceGrasp("bottom-b", "watson", (0, 0, 0.01), _q(_Z, -_Y), spread=0.006,
                       description="bottom-a turned 180° about the bottle's axis"),
    )
    geo = (
        {"shape": "cylinder", "radius": 0.045, "length": 0.18, "pose": _pose((0, 0, 0.09)),
         "color": "#9bbb59"},
        {"shape": "cylinder", "radius": 0.016, "length": 0.035, "pose": _pose((0, 0, 0.1975)),
         "color": "#eeeeee"},
        {"shape": "box", "size": [0.09, 0.04, 0.05], "pose": _pose((0.015, 0, 0.24)),
         "color": "#eeeeee"},
        {"shape": "box", "size": [0.012, 0.02, 0.04], "pose": _pose((0.045, 0, 0.195)),
         "color": "#c0504d"},
    )
    return TeacherObject("spray_bottle", g, geo,
                         "a spray bottle 27 cm tall, axis along z, nozzle toward +x")


def _hammer() -> TeacherObject:
    g = (
        ReferenceGrasp("handle", "girdle", (-0.07, 0, 0), _ID, free_axis=(1, 0, 0),
                       slide_axis=(1, 0, 0), slide=0.05,
                       description="wrapped around the handle (the hand's +x toward the "
                                   "head); slides along and rolls about the handle"),
        ReferenceGrasp("head-a", "watson", (0.14, 0, 0), _q(-_Z, _X), spread=0.005,
                       description="fingers around the head from the +z side"),
        ReferenceGrasp("head-b", "watson", (0.14, 0, 0), _q(_Z, _X), spread=0.005,
                       description="head-a turned 180° about the handle"),
    )
    geo = (
        {"shape": "cylinder", "radius": 0.015, "length": 0.285,
         "pose": _pose((-0.0175, 0, 0), _ROT_Y90), "color": "#8b5a2b"},
        {"shape": "box", "size": [0.03, 0.11, 0.03], "pose": _pose((0.14, 0, 0)),
         "color": "#7f7f7f"},
    )
    return TeacherObject("hammer", g, geo,
                         "a hammer 31 cm long: handle along x, head along y at x = 0.14 m")


def _heat_gun() -> TeacherObject:
    g = (
        ReferenceGrasp("handle", "watson", (-0.03, 0, -0.08), _q(_X, -_Y), spread=0.006,
                       description="pistol grip, palm behind the handle, the hand's +x up "
                                   "toward the trigger and body"),
        ReferenceGrasp("nozzle", "girdle", (0.125, 0, 0), _q(-_Z, -_Y), free_axis=(1, 0, 0),
                       slide_axis=(1, 0, 0), slide=0.025,
                       description="wrapped around the nozzle barrel; any roll about it"),
        ReferenceGrasp("top", "girdle", (-0.02, 0, 0), _q(-_Z, -_Y), free_axis=(1, 0, 0),
                       arc=(-math.radians(120), math.radians(120)), slide_axis=(1, 0, 0),
                       slide=0.03,
                       description="wrapped over the body from above; rolls about the body's "
                                   "axis as far as the handle allows (±120°)"),
    )
    geo = (
        {"shape": "cylinder", "radius": 0.035, "length": 0.18,
         "pose": _pose((-0.01, 0, 0), _ROT_Y90), "color": "#c0504d"},
        {"shape": "cylinder", "radius": 0.018, "length": 0.09,
         "pose": _pose((0.125, 0, 0), _ROT_Y90), "color": "#404040"},
        {"shape": "box", "size": [0.035, 0.03, 0.11], "pose": _pose((-0.03, 0, -0.09)),
         "color": "#404040"},
        {"shape": "box", "size": [0.01, 0.015, 0.02], "pose": _pose((0.0, 0, -0.045)),
         "color": "#f0a000"},
    )
    return TeacherObject("heat_gun", g, geo,
                         "a heat gun: barrel along x (nozzle at +x), handle down (−z)")


#: The seed's four objects, by name (sorted).
OBJECTS: dict[str, TeacherObject] = {o.name: o for o in sorted(
    (_cylinder(), _hammer(), _heat_gun(), _spray_bottle()), key=lambda o: o.name)}


def get_object(name: str) -> TeacherObject:
    """The registry entry ``name``; the error lists the available objects."""
    try:
        return OBJECTS[name]
    except KeyError:
        raise InputError(f"unknown object {name!r}; available: {', '.join(OBJECTS)}") from None


def reference_model(obj: TeacherObject | str):
    """The object's reference clusters as an :class:`~graspplan.model.AffordanceModel`.

    Weights are equal; each cluster carries its grasp's description. The geometry is the extra
    top-level key ``"geometry"``.
    """
    obj = get_object(obj) if isinstance(obj, str) else obj
    m = len(obj.grasps)
    clusters = tuple(
        ClusterSpec(g.name, 1.0 / m, np.asarray(g.center, float), g.covariance(),
                    OrientationSpec(g.type, quat.canonical(g.axes()), g.concentration()),
                    {"description": g.description})
        for g in obj.grasps)
    return AffordanceModel(obj.name, clusters, selection={"max_clusters": m, "restarts": 0,
                                                    "weight_ratio": None,
                                                    "criterion": "reference", "seed": None},
                           provenance={"teacher": "graspplan.synthetic",
                                       "graspplan": __version__},
                           extra={"geometry": [dict(p) for p in obj.geometry]})
