"""The affordance-model file (docs/model-format.md): load, validate and save; pure data.

A model is a list of clusters, each a weight, a Gaussian over the grasp position in the object
frame and a Watson or girdle density over the grasp orientation (wxyz). Loading validates every
required key and says which one is wrong (``clusters[2].orientation.axes``); extra keys are
kept in :attr:`AffordanceModel.extra` and written back unchanged.

This module depends on no learning code: :func:`graspplan.learn.to_mixture` and
:func:`graspplan.learn.from_mixture` convert between a model and a fitted
:class:`~graspplan.learn.PoseMixture`.
"""

from __future__ import annotations

import json
import math
import os
import re
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from graspplan import quaternion as quat
from graspplan._io import atomic_write_text
from graspplan.errors import ModelFileError
from graspplan.resources import data_dir
from graspplan.validate import finite_number, is_number, show

__all__ = [
    "FORMAT",
    "VERSION",
    "OrientationSpec",
    "ClusterSpec",
    "AffordanceModel",
    "load_model",
    "MODELS_DIR",
    "shipped_models",
    "resolve_model_path",
    "parse_model",
    "girdle_free_axis",
    "summarize_cluster",
    "format_table",
    "MAX_MODEL_BYTES",
    "MAX_CLUSTERS",
]

FORMAT = "graspplan/affordance-model"
VERSION = 1
_TOP_KEYS = ("format", "version", "object", "quaternion_order", "units", "clusters",
             "selection", "provenance")
_SELECTION_KEYS = ("max_clusters", "restarts", "weight_ratio", "criterion", "seed")
#: [bytes] The largest model file (checked before it is read; 1 000 clusters take ~0.5 MB).
MAX_MODEL_BYTES = 16 << 20
#: The most clusters a model holds (``learn`` fits at most 20; ``select`` and ``reachability``
#: set up in O(K) within this bound).
MAX_CLUSTERS = 1000

#: Bounds a loaded model must keep (a value outside is refused with the key named):
#: the learner's concentration cap (``graspplan.learn.distributions.KAPPA_MAX``; from about
#: 1e154 Watson sampling never returns), positions within 1 km of the object frame (the
#: demonstrations' bound), covariances whose condition number is at most 1e12, and a
#: document at most 64 levels deep.
MAX_CONCENTRATION = 1e6
MAX_POSITION = 1e3
MAX_CONDITION = 1e12
MAX_DEPTH = 64
GEOMETRY_SHAPES = {"box": ("size",), "cylinder": ("radius", "length"), "sphere": ("radius",)}
_GEOMETRY_KEYS = {"shape", "pose", "color", "name", "size", "radius", "length"}


def _frozen(a) -> NDArray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def girdle_free_axis(axes) -> tuple[NDArray, NDArray]:
    """The rotation axis left free by a girdle, in the object frame and in the hand frame.

    The great circle ``q(φ) = cos φ u₁ + sin φ u₂`` equals ``exp(φ b) ⊗ u₁ = u₁ ⊗ exp(φ a)``
    with the pure unit quaternions ``b = u₂ ⊗ u₁*`` and ``a = u₁* ⊗ u₂``: the hand turns freely
    about the object-frame axis b (equivalently the hand-frame axis a).

    Parameters
    ----------
    axes : array_like of shape (2, 4)

    Returns
    -------
    axis_object, axis_hand : ndarray of shape (3,)
    """
    u1, u2 = np.asarray(axes, float)
    b = quat.multiply(u2, quat.conjugate(u1))[1:]
    a = quat.multiply(quat.conjugate(u1), u2)[1:]
    return b / np.linalg.norm(b), a / np.linalg.norm(a)


@dataclass(frozen=True)
class OrientationSpec:
    """A Watson (``axes`` (1, 4): the mode) or girdle (``axes`` (2, 4)) orientation density."""

    type: str
    axes: NDArray
    concentration: float

    def __post_init__(self):
        if self.type not in ("watson", "girdle"):
            raise ModelFileError(f"orientation type {self.type!r}; choose 'watson' or 'girdle'")
        object.__setattr__(self, "axes", _frozen(np.atleast_2d(self.axes)))

    @property
    def mode(self) -> NDArray:
        """The Watson mode (for a girdle: its first axis), shape (4,)."""
        return self.axes[0]

    def to_dict(self) -> dict:
        """The ``orientation`` object of the model file."""
        k = float(self.concentration)
        if self.type == "watson":
            return {"type": "watson", "mode": self.axes[0].tolist(), "concentration": k}
        return {"type": "girdle", "axes": self.axes.tolist(), "concentration": k}


@dataclass(frozen=True)
class ClusterSpec:
    """One grasp of the menu."""

    name: str
    weight: float
    mean: NDArray  #: (3,) [m], object frame
    covariance: NDArray  #: (3, 3) [m²]
    orientation: OrientationSpec
    extra: dict = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "mean", _frozen(self.mean))
        object.__setattr__(self, "covariance", _frozen(self.covariance))

    @property
    def type(self) -> str:
        """The orientation density: ``"watson"`` or ``"girdle"``."""
        return self.orientation.type

    @property
    def free_axis(self) -> NDArray | None:
        """A girdle's free rotation axis in the object frame (3,) (:func:`girdle_free_axis`);
        None for a Watson cluster.
        """
        if self.orientation.type != "girdle":
            return None
        return girdle_free_axis(self.orientation.axes)[0]

    def to_dict(self) -> dict:
        """One entry of the model file's ``clusters`` (extra keys included)."""
        d = {"name": self.name, "weight": float(self.weight),
             "position": {"mean": self.mean.tolist(), "covariance": self.covariance.tolist()},
             "orientation": self.orientation.to_dict()}
        d.update(self.extra)
        return d


@dataclass(frozen=True)
class AffordanceModel:
    """An object's learned grasp affordances."""

    object: str
    clusters: tuple[ClusterSpec, ...]
    selection: dict
    provenance: dict
    extra: dict = field(default_factory=dict)
    source: str = "<memory>"

    def __post_init__(self):
        object.__setattr__(self, "clusters", tuple(self.clusters))

    @property
    def names(self) -> list[str]:
        """The cluster names, in file order."""
        return [c.name for c in self.clusters]

    def cluster(self, name: str) -> ClusterSpec:
        """The cluster called ``name``; the error lists the available names."""
        for c in self.clusters:
            if c.name == name:
                return c
        raise ModelFileError(f"{self.source}: no cluster {name!r}; available: "
                             f"{', '.join(self.names)}")

    def renamed(self, mapping: dict[str, str]) -> AffordanceModel:
        """The same model with clusters renamed (``{"c0": "handle", …}``); order unchanged.

        Raises
        ------
        ModelFileError
            An old name that is not a cluster, an empty new name, or names no longer distinct.
        """
        for old, new in mapping.items():
            self.cluster(old)  # names the available clusters when ``old`` is not one
            if not isinstance(new, str) or not new.strip():
                raise ModelFileError(f"{self.source}: the new name of {old!r} is empty")
        names = [mapping.get(c.name, c.name) for c in self.clusters]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ModelFileError(f"{self.source}: renaming would give two clusters the name "
                                 f"{dup[0]!r} (names after renaming: {', '.join(names)})")
        return replace(self, clusters=tuple(replace(c, name=n)
                                            for c, n in zip(self.clusters, names)))

    # ------------------------------------------------------------------ files

    def to_dict(self) -> dict:
        """The model file's JSON document (extra keys included)."""
        d = {"format": FORMAT, "version": VERSION, "object": self.object,
             "quaternion_order": "wxyz", "units": "m",
             "clusters": [c.to_dict() for c in self.clusters],
             "selection": self.selection, "provenance": self.provenance}
        for k, v in self.extra.items():
            d.setdefault(k, v)
        return d

    def to_json(self) -> str:
        """Deterministic JSON text (same model → same bytes)."""
        try:
            return json.dumps(self.to_dict(), indent=1, allow_nan=False) + "\n"
        except ValueError as e:
            raise ModelFileError(f"model {self.object!r} holds a non-finite number: {e}") from None

    def save(self, path) -> Path:
        """Write the model file atomically (never half-written)."""
        return atomic_write_text(path, self.to_json())


# ---------------------------------------------------------------------------- shipped models

#: The shipped models (the repository's ``models/``, or the copy a wheel installs).
MODELS_DIR = data_dir("models")


def shipped_models() -> dict[str, Path]:
    """The models shipped with graspplan, by name (the file stem), sorted.

    Returns
    -------
    dict of str to Path
    """
    return {p.stem: p for p in sorted(MODELS_DIR.glob("*.json"))}


def resolve_model_path(name_or_path=None) -> Path:
    """A model file or folder: an existing path, else a shipped model's name.

    Parameters
    ----------
    name_or_path : str, os.PathLike or None
        A file or folder that exists (used as is); otherwise the name of a shipped model
        (``"hammer"`` or ``"hammer.json"``); None: the folder of every shipped model.

    Returns
    -------
    Path

    Raises
    ------
    ModelFileError
        Neither a path nor a shipped name; the message lists the shipped names.
    """
    if name_or_path is None:
        return MODELS_DIR
    p = Path(name_or_path)
    if p.exists():
        return p
    shipped = shipped_models()
    name = p.name[:-5] if p.name.endswith(".json") else p.name
    if p.parent == Path(".") and name in shipped:
        return shipped[name]
    raise ModelFileError(f"{p}: no such file or folder, and not a shipped model (shipped: "
                         f"{', '.join(shipped) or 'none'})")


# ---------------------------------------------------------------------------- validation


def load_model(path) -> AffordanceModel:
    """Load and validate an affordance-model file.

    Raises
    ------
    ModelFileError
        Naming the file and the offending key.
    """
    from graspplan._io import read_input_text

    text, _ = read_input_text(path, ModelFileError, max_bytes=MAX_MODEL_BYTES,
                              missing="no such file", label=str(path))
    return parse_model(text, source=str(path))


def parse_model(text: str, *, source: str = "<text>") -> AffordanceModel:
    """Parse and validate model JSON text (see :func:`load_model`)."""
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as e:
        raise ModelFileError(f"{source}: not valid JSON: {e.msg} at line {e.lineno}, "
                             f"column {e.colno}") from None
    except RecursionError:
        raise ModelFileError(f"{source}: not a model: nested too deeply (at most {MAX_DEPTH} "
                             "levels)") from None
    except ValueError as e:  # e.g. an integer of more than 4300 digits
        raise ModelFileError(f"{source}: not valid JSON: {e}") from None
    return model_from_dict(doc, source=source)


def _err(source, key, msg):
    return ModelFileError(f"{source}: {key}: {msg}")


def _number(source, key, v, *, positive=False, nonneg=False, hi=None) -> float:
    return finite_number(v, f"{source}: {key}", ModelFileError, positive=positive,
                         nonneg=nonneg, hi=hi)


def _array(source, key, v, shape) -> NDArray:
    """A nested list of numbers (exactly: no booleans, no strings) of ``shape``, finite."""
    def flat(x, depth):
        if depth == len(shape):
            if not is_number(x):
                raise _err(source, key, f"must be a numeric array of shape {shape}; found "
                                        f"{show(x)}")
            return [x]
        if not isinstance(x, (list, tuple)) or len(x) != shape[depth]:
            got = f"{len(x)} entries" if isinstance(x, (list, tuple)) else show(x)
            raise _err(source, key, f"must have shape {shape}; got {got} at depth {depth}")
        return [y for e in x for y in flat(e, depth + 1)]

    if isinstance(v, np.ndarray) and v.dtype.kind in "fiu":
        v = v.tolist()
    vals = flat(v, 0)
    try:
        a = np.array([float(x) for x in vals], dtype=float).reshape(shape)
    except OverflowError:
        raise _err(source, key, "must be finite (an integer too large for a float)") from None
    if not np.all(np.isfinite(a)):
        raise _err(source, key, "must be finite")
    return a


def _unit(source, key, v) -> NDArray:
    a = _array(source, key, v, (4,))
    n = np.linalg.norm(a)
    if abs(n - 1.0) > quat.UNIT_TOLERANCE:
        raise _err(source, key, f"quaternion norm {n:.6g} is not within "
                                f"{quat.UNIT_TOLERANCE:g} of 1")
    return a / n


def _check_depth(source, doc) -> None:
    """Refuse a document nested more than :data:`MAX_DEPTH` levels, or holding a NaN / inf or
    a value JSON cannot hold, anywhere (extra keys too: the model must save again); the error
    names the key path.
    """
    stack = [(doc, "", 0)]
    while stack:
        v, key, depth = stack.pop()
        if depth > MAX_DEPTH:
            raise _err(source, key or "(top level)",
                       f"nested more than {MAX_DEPTH} levels deep")
        if isinstance(v, dict):
            for k in v:
                if not isinstance(k, str):
                    raise _err(source, key or "(top level)", f"key {show(k)} is not a string")
            stack.extend((x, f"{key}.{k}" if key else str(k), depth + 1) for k, x in v.items())
        elif isinstance(v, (list, tuple)):
            stack.extend((x, f"{key}[{i}]", depth + 1) for i, x in enumerate(v))
        elif isinstance(v, float) and not math.isfinite(v):
            raise _err(source, key, f"must be finite, got {v}")
        elif not (v is None or isinstance(v, (str, int, float))):
            raise _err(source, key, f"is not a JSON value: {type(v).__name__}")


def _covariance(source, key, v) -> NDArray:
    cov = _array(source, key, v, (3, 3))
    if not np.allclose(cov, cov.T, rtol=1e-6, atol=1e-12):
        raise _err(source, key, "must be symmetric")
    ev = np.linalg.eigvalsh(0.5 * (cov + cov.T))
    if ev.min() <= 0:
        raise _err(source, key, f"must be positive definite (smallest eigenvalue {ev.min():.3g})")
    if ev.max() > MAX_POSITION ** 2:
        raise _err(source, key, f"variance {ev.max():.3g} m² is larger than "
                                f"{MAX_POSITION ** 2:g} m²")
    if ev.max() / ev.min() > MAX_CONDITION:
        raise _err(source, key, f"is ill-conditioned (condition number "
                                f"{ev.max() / ev.min():.3g} > {MAX_CONDITION:g})")
    return cov


def _geometry(source, geo) -> None:
    """Validate a model's optional ``geometry``: a list of box / cylinder / sphere primitives."""
    from graspplan.scene import MAX_SHAPES

    if not isinstance(geo, list):
        raise _err(source, "geometry", f"must be a list of shapes, got {show(geo)}")
    if len(geo) > MAX_SHAPES:
        raise _err(source, "geometry", f"{len(geo)} shapes; at most {MAX_SHAPES}")
    for i, g in enumerate(geo):
        p = f"geometry[{i}]"
        if not isinstance(g, dict):
            raise _err(source, p, f"must be an object, got {show(g)}")
        shape = g.get("shape")
        if not isinstance(shape, str) or shape not in GEOMETRY_SHAPES:  # a list: unhashable
            raise _err(source, p + ".shape", f"must be one of {', '.join(GEOMETRY_SHAPES)}, "
                                             f"got {show(shape)}")
        unknown = sorted(set(g) - _GEOMETRY_KEYS)
        if unknown:
            raise _err(source, p, f"unknown key(s) {unknown}; known: {sorted(_GEOMETRY_KEYS)}")
        for k in GEOMETRY_SHAPES[shape]:
            if k not in g:
                raise _err(source, f"{p}.{k}", f"required for a {shape}")
            if k == "size":
                a = _array(source, f"{p}.size", g["size"], (3,))
                if not np.all(a > 0) or np.any(a > MAX_POSITION):
                    raise _err(source, f"{p}.size", f"must be 3 sizes in (0, {MAX_POSITION:g}] m, "
                                                    f"got {a.tolist()}")
            else:
                _number(source, f"{p}.{k}", g[k], positive=True, hi=MAX_POSITION)
        if "pose" in g:
            pose = _array(source, f"{p}.pose", g["pose"], (7,))
            if np.any(np.abs(pose[:3]) > MAX_POSITION):
                raise _err(source, f"{p}.pose", f"position beyond {MAX_POSITION:g} m")
            _unit(source, f"{p}.pose[3:7]", pose[3:].tolist())
        if "color" in g:
            c = g["color"]
            if not (isinstance(c, str) and re.fullmatch(r"#[0-9a-fA-F]{6}", c)):
                raise _err(source, f"{p}.color", f"must be a '#rrggbb' string, got {show(c)}")
        if "name" in g and not isinstance(g["name"], str):
            raise _err(source, f"{p}.name", f"must be a string, got {show(g['name'])}")


def _require(source, obj, key, prefix=""):
    if key not in obj:
        raise _err(source, f"{prefix}{key}", "required key is missing")
    return obj[key]


def model_from_dict(doc: Any, *, source: str = "<dict>") -> AffordanceModel:
    """Validate a decoded model document (see :func:`load_model`)."""
    if not isinstance(doc, dict):
        raise ModelFileError(f"{source}: the top level must be a JSON object")
    _check_depth(source, doc)
    for k in _TOP_KEYS:
        _require(source, doc, k)
    if doc["format"] != FORMAT:
        raise _err(source, "format", f"must be {FORMAT!r}, got {show(doc['format'])}")
    if type(doc["version"]) is not int or doc["version"] != VERSION:
        raise _err(source, "version", f"unsupported version {show(doc['version'])}; this "
                                      f"graspplan reads version {VERSION} (an integer)")
    if doc["quaternion_order"] != "wxyz":
        raise _err(source, "quaternion_order",
                   f"must be 'wxyz', got {show(doc['quaternion_order'])}")
    if doc["units"] != "m":
        raise _err(source, "units", f"must be 'm', got {show(doc['units'])}")
    if not isinstance(doc["object"], str) or not doc["object"]:
        raise _err(source, "object", "must be a non-empty string")
    sel = doc["selection"]
    if not isinstance(sel, dict):
        raise _err(source, "selection", "must be an object")
    for k in _SELECTION_KEYS:
        _require(source, sel, k, "selection.")
    for k in ("max_clusters", "restarts"):  # (a reference model, not fitted, has 0 restarts)
        if type(sel[k]) is not int or sel[k] < 0:
            raise _err(source, f"selection.{k}", f"must be an integer >= 0, got {show(sel[k])}")
    if sel["seed"] is not None and (type(sel["seed"]) is not int or sel["seed"] < 0):
        raise _err(source, "selection.seed", f"must be null or an integer >= 0, got "
                                             f"{show(sel['seed'])}")
    if sel["weight_ratio"] is not None:
        _number(source, "selection.weight_ratio", sel["weight_ratio"])
    if not isinstance(sel["criterion"], str):
        raise _err(source, "selection.criterion", f"must be a string, got "
                                                  f"{show(sel['criterion'])}")
    if not isinstance(doc["provenance"], dict):
        raise _err(source, "provenance", "must be an object")
    cl = doc["clusters"]
    if not isinstance(cl, list) or not cl:
        raise _err(source, "clusters", "must be a non-empty list")
    if len(cl) > MAX_CLUSTERS:  # before any cluster is built
        raise _err(source, "clusters", f"{len(cl)} clusters; a model holds at most "
                                       f"{MAX_CLUSTERS}")
    clusters = []
    names = set()
    for i, c in enumerate(cl):
        p = f"clusters[{i}]."
        if not isinstance(c, dict):
            raise _err(source, f"clusters[{i}]", "must be an object")
        name = _require(source, c, "name", p)
        if not isinstance(name, str) or not name:
            raise _err(source, p + "name", "must be a non-empty string")
        if name in names:
            raise _err(source, p + "name", f"duplicate cluster name {name!r}")
        names.add(name)
        w = _number(source, p + "weight", _require(source, c, "weight", p), positive=True)
        pos = _require(source, c, "position", p)
        if not isinstance(pos, dict):
            raise _err(source, p + "position", "must be an object")
        mean = _array(source, p + "position.mean", _require(source, pos, "mean", p + "position."),
                      (3,))
        if np.any(np.abs(mean) > MAX_POSITION):
            raise _err(source, p + "position.mean", f"beyond {MAX_POSITION:g} m of the object "
                                                    f"frame: {mean.tolist()}")
        cov = _covariance(source, p + "position.covariance",
                          _require(source, pos, "covariance", p + "position."))
        ori = _require(source, c, "orientation", p)
        if not isinstance(ori, dict):
            raise _err(source, p + "orientation", "must be an object")
        t = _require(source, ori, "type", p + "orientation.")
        kappa = _number(source, p + "orientation.concentration",
                        _require(source, ori, "concentration", p + "orientation."),
                        nonneg=True, hi=MAX_CONCENTRATION)
        if t == "watson":
            axes = _unit(source, p + "orientation.mode",
                         _require(source, ori, "mode", p + "orientation."))[None]
        elif t == "girdle":
            raw = _require(source, ori, "axes", p + "orientation.")
            a = _array(source, p + "orientation.axes", raw, (2, 4))
            axes = np.vstack([_unit(source, f"{p}orientation.axes[{j}]", a[j]) for j in (0, 1)])
            if abs(axes[0] @ axes[1]) > 1e-3:
                raise _err(source, p + "orientation.axes",
                           f"the two axes must be orthogonal (dot product {axes[0] @ axes[1]:.3g})")
            axes[1] = axes[1] - (axes[1] @ axes[0]) * axes[0]
            axes[1] /= np.linalg.norm(axes[1])
        else:
            raise _err(source, p + "orientation.type",
                       f"must be 'watson' or 'girdle', got {show(t)}")
        known = {"name", "weight", "position", "orientation"}
        extra = {kk: vv for kk, vv in c.items() if kk not in known}
        clusters.append(ClusterSpec(name, w, mean, cov, OrientationSpec(t, axes, kappa), extra))
    total = sum(c.weight for c in clusters)
    if abs(total - 1.0) > 1e-3:
        raise _err(source, "clusters", f"the weights sum to {total:.6g}, not 1")
    if "geometry" in doc:
        _geometry(source, doc["geometry"])
    if "object_mesh" in doc:
        _object_mesh(source, doc["object_mesh"])
    if "physical" in doc:
        _physical(source, doc["physical"])
    if "experience" in doc:
        _experience(source, doc["experience"], names)
    extra = {k: v for k, v in doc.items() if k not in _TOP_KEYS}
    return AffordanceModel(doc["object"], tuple(clusters), dict(sel), dict(doc["provenance"]),
                           extra, source)


def _object_mesh(source, v) -> None:
    """Validate a model's optional ``object_mesh``: ``{"file": path, "scale": s}`` (the path
    relative to the model file's folder, or absolute; s > 0, mesh units × s = metres).
    """
    if not isinstance(v, dict):
        raise _err(source, "object_mesh", f"must be an object {{file, scale}}, got {show(v)}")
    unknown = set(v) - {"file", "scale"}
    if unknown:
        raise _err(source, "object_mesh", f"unknown key(s) {sorted(unknown)}; known: file, scale")
    f = _require(source, v, "file", "object_mesh.")
    if not isinstance(f, str) or not f:
        raise _err(source, "object_mesh.file", f"must be a path, got {show(f)}")
    _number(source, "object_mesh.scale", v.get("scale", 1.0), positive=True)


_PHYSICAL_KEYS = ("mass", "com", "friction", "inertia")


def _physical(source, v) -> None:
    """Validate a model's optional ``physical`` section: ``mass`` [kg] > 0, ``com`` [m] (3,)
    in the object frame, ``friction`` in (0, 10], ``inertia`` [kg m²] (3, 3) about ``com``:
    symmetric, positive definite, its principal moments obeying the triangle inequality.
    """
    if not isinstance(v, dict):
        raise _err(source, "physical", f"must be an object {{mass, com, friction, inertia}}, "
                                       f"got {show(v)}")
    unknown = sorted(set(v) - set(_PHYSICAL_KEYS))
    if unknown:
        raise _err(source, "physical", f"unknown key(s) {unknown}; known: "
                                       f"{', '.join(_PHYSICAL_KEYS)}")
    if "mass" in v:
        _number(source, "physical.mass", v["mass"], positive=True, hi=1e4)
    if "com" in v:
        c = _array(source, "physical.com", v["com"], (3,))
        if np.any(np.abs(c) > MAX_POSITION):
            raise _err(source, "physical.com", f"beyond {MAX_POSITION:g} m of the object frame")
    if "friction" in v:
        f = _number(source, "physical.friction", v["friction"], positive=True, hi=10.0)
        del f
    if "inertia" in v:
        a = _array(source, "physical.inertia", v["inertia"], (3, 3))
        if not np.allclose(a, a.T, rtol=1e-6, atol=1e-12):
            raise _err(source, "physical.inertia", "must be symmetric")
        ev = np.linalg.eigvalsh(a)
        if ev.min() <= 0:
            raise _err(source, "physical.inertia", f"must be positive definite (eigenvalues "
                                                   f"{[float(x) for x in ev]})")
        if ev[0] + ev[1] < ev[2] * (1 - 1e-6):
            raise _err(source, "physical.inertia", "its principal moments break the triangle "
                                                   "inequality (no rigid body has them)")


def _experience(source, v, names) -> None:
    """Validate a model's optional ``experience`` section (docs/model-format.md): what the
    robot's own simulated trials found, per cluster (``graspplan refine`` writes it).
    """
    if not isinstance(v, dict):
        raise _err(source, "experience", f"must be an object, got {show(v)}")
    if "robot" in v and not isinstance(v["robot"], str):
        raise _err(source, "experience.robot", f"must be a string, got {show(v['robot'])}")
    cl = _require(source, v, "clusters", "experience.")
    if not isinstance(cl, dict):
        raise _err(source, "experience.clusters", f"must be an object (cluster name → entry), "
                                                  f"got {show(cl)}")
    for name, e in cl.items():
        p = f"experience.clusters.{name}"
        if name not in names:
            raise _err(source, p, f"is not a cluster of the model; clusters: "
                                  f"{', '.join(sorted(names))}")
        if not isinstance(e, dict):
            raise _err(source, p, f"must be an object, got {show(e)}")
        trials = _require(source, e, "trials", p + ".")
        if type(trials) is not int or trials < 0:
            raise _err(source, p + ".trials", f"must be an integer >= 0, got {show(trials)}")
        for k in ("holds", "firm"):
            if k in e and (type(e[k]) is not int or not 0 <= e[k] <= trials):
                raise _err(source, f"{p}.{k}", f"must be an integer in [0, trials = {trials}], "
                                               f"got {show(e[k])}")
        for k in ("hold_rate", "firm_rate"):
            if k in e:
                _number(source, f"{p}.{k}", e[k], nonneg=True, hi=1.0)
        for k in ("hold_ci", "firm_ci"):
            if k in e:
                ci = _array(source, f"{p}.{k}", e[k], (2,))
                if not 0 <= ci[0] <= ci[1] <= 1:
                    raise _err(source, f"{p}.{k}", f"must be [low, high] with 0 <= low <= high "
                                                   f"<= 1, got {ci.tolist()}")
        for k in ("executable", "recommended"):
            if k in e and not isinstance(e[k], bool):
                raise _err(source, f"{p}.{k}", f"must be true or false, got {show(e[k])}")
        if "reason" in e and e["reason"] is not None and not isinstance(e["reason"], str):
            raise _err(source, p + ".reason", f"must be a string or null, got "
                                              f"{show(e['reason'])}")
        if "reasons" in e:
            r = e["reasons"]
            if not isinstance(r, dict) or not all(type(c) is int and c >= 0 for c in r.values()):
                raise _err(source, p + ".reasons", f"must map reasons to counts >= 0, got "
                                                   f"{show(r)}")


def physical_properties(model: AffordanceModel) -> dict:
    """The model's ``physical`` section (validated at load; ``{}`` when absent)."""
    return dict(model.extra.get("physical") or {})


def object_mesh_path(model: AffordanceModel) -> tuple[Path, float] | None:
    """The model's ``object_mesh`` (resolved against the model file's folder) and its scale,
    or None when the model names no mesh.
    """
    entry = model.extra.get("object_mesh")
    if not entry:
        return None
    p = Path(entry["file"])
    if not p.is_absolute() and not model.source.startswith("<"):
        p = Path(os.path.abspath(model.source)).parent / p
    try:
        p = p.resolve()
    except (RuntimeError, OSError):  # a symlink loop: the scene's mesh check names it
        pass
    return p, float(entry.get("scale", 1.0))


def summarize_cluster(c: ClusterSpec) -> dict:
    """A JSON-safe row describing a cluster for a menu table.

    Keys: name, type, weight, mean [m], spread [m] (1-σ along the covariance's principal axes,
    largest first), concentration, free_axis (object frame, girdle only; else None), mode
    (Watson only; else None).
    """
    sd = np.sqrt(np.clip(np.linalg.eigvalsh(c.covariance), 0, None))[::-1]
    row = {"name": c.name, "type": c.orientation.type, "weight": float(c.weight),
           "mean": [float(v) for v in c.mean], "spread": [float(v) for v in sd],
           "concentration": float(c.orientation.concentration), "free_axis": None, "mode": None}
    if c.orientation.type == "girdle":
        row["free_axis"] = [float(v) for v in girdle_free_axis(c.orientation.axes)[0]]
    else:
        row["mode"] = [float(v) for v in c.orientation.mode]
    return row


def format_table(rows: list[dict], columns: list[tuple[str, str]]) -> str:
    """A plain-text table of ``rows`` with (key, heading) ``columns``, left-aligned."""
    cells = [[h for _, h in columns]] + [[str(r[k]) for k, _ in columns] for r in rows]
    widths = [max(len(row[i]) for row in cells) for i in range(len(columns))]
    lines = ["  ".join(v.ljust(w) for v, w in zip(row, widths)).rstrip() for row in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)
