"""The service layer: select a grasp, then plan and reach it (no web framework, no argparse).

The command line (``graspplan select`` / ``reach``), the demo (:mod:`graspplan.demo`) and the
service (:mod:`graspplan.serve`) all run this one flow:

1. :func:`select_grasps`: a :class:`~graspplan.selector.GraspSelector` ranks the feasible grasps
   of the object at its pose (:class:`GraspChoice`);
2. :func:`reach_grasp`: :func:`~graspplan.robot.reach.reach` drives to exactly the chosen
   candidate's collision-checked configurations, in the selector's scene with the object at its
   pose (:class:`ReachResult`); or :func:`reach_target`: to a bare grasp-frame pose;
3. :func:`select_and_reach`: the two together (the best candidate).

Each result has a ``to_dict()``: the command line's ``--json`` object, which the service sends
as is. The request checks the command line and the service share live here too
(:func:`check_pregrasp_offset`, :func:`check_pose`), with the bounds (:data:`PREGRASP_OFFSET`,
:data:`MAX_PREGRASP_OFFSET`, :data:`MAX_SEED`).

Randomness: a request carries a ``seed``; the selection and the reach each draw from their own
``numpy.random.default_rng(seed)`` (so a reach of a given candidate does not depend on how many
draws the selection made). Importing this module imports neither numpy nor Pinocchio (the
command line's parser and :mod:`graspplan.client` read its constants).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from graspplan.defaults import MAX_PREGRASP_OFFSET, MAX_SEED, PREGRASP_OFFSET
from graspplan.errors import GraspPlanError, InputError

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from graspplan.robot import Robot
    from graspplan.robot.reach import ReachReport
    from graspplan.selector import Candidate, GraspSelector, Selection

__all__ = [
    "PREGRASP_OFFSET", "MAX_PREGRASP_OFFSET", "MAX_SEED",
    "check_pregrasp_offset", "check_pose", "make_selector",
    "GraspChoice", "ReachResult", "select_grasps", "reach_grasp", "reach_target",
    "select_and_reach", "model_experience", "experienced_clusters", "rank_by_experience",
]



# ------------------------------------------------------------------------------- validation
def check_pregrasp_offset(value: Any, *, what: str = "pregrasp_offset") -> float:
    """A pre-grasp offset [m] of a request, checked: finite and in [0, MAX_PREGRASP_OFFSET].

    Parameters
    ----------
    value : float
        The offset [m].
    what : str
        The request field or option named in the message (``"--pregrasp-offset"``).

    Returns
    -------
    float

    Raises
    ------
    InputError
        Naming ``what``, the range and the value given.
    """
    try:
        offset = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{what} must be a number of metres, got {value!r}") from None
    if not (math.isfinite(offset) and 0 <= offset <= MAX_PREGRASP_OFFSET):
        raise InputError(f"{what} must be in [0, {MAX_PREGRASP_OFFSET:g}] m, got {value}")
    return offset


def check_pose(value: Any, *, what: str = "pose") -> NDArray:
    """A pose of a request: the command line's ``"x y z qw qx qy qz"`` or a list of 7 numbers.

    Parameters
    ----------
    value : str or sequence of float
        ``[x, y, z, qw, qx, qy, qz]`` (m, a unit wxyz quaternion; spaces or commas between the
        numbers of a string).
    what : str
        The request field or option named in the message.

    Returns
    -------
    ndarray of shape (7,)
        The pose, its quaternion unit within 1e-3 and renormalised
        (:func:`~graspplan.quaternion.parse_pose` for a string,
        :func:`~graspplan.robot.ik.check_target` for a list).

    Raises
    ------
    InputError
        Naming ``what``: not 7 numbers, a non-finite number, a quaternion not unit.
    """
    if isinstance(value, str):
        from graspplan.quaternion import parse_pose

        return parse_pose(value, what=what)
    from graspplan.robot.ik import check_target

    if not isinstance(value, (list, tuple)) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        raise InputError(f"{what}: expected 7 numbers [x y z qw qx qy qz] (m, wxyz quaternion)")
    return check_target(value, what=what)


def make_selector(menu, robot: Robot, *, pregrasp_offset: float = PREGRASP_OFFSET,
                  what: str = "pregrasp_offset", **options) -> GraspSelector:
    """A :class:`~graspplan.selector.GraspSelector` of a request, its offset checked first.

    Parameters
    ----------
    menu : GraspMenu, AffordanceModel or path
        As :class:`~graspplan.selector.GraspSelector` takes it.
    robot : Robot
        Its base already set.
    pregrasp_offset : float
        [m] checked by :func:`check_pregrasp_offset` (named ``what`` in the message).
    what : str
        The request field or option of the offset.
    **options
        The selector's other keywords (``obj``, ``scene``, ``table``, ``object_mesh``,
        ``fingers``, …).

    Returns
    -------
    GraspSelector
    """
    from graspplan.selector import GraspSelector

    offset = check_pregrasp_offset(pregrasp_offset, what=what)
    return GraspSelector(menu, robot, pregrasp_offset=offset, **options)


def _floats(a) -> list[float]:
    import numpy as np

    return [float(x) for x in np.asarray(a, float).ravel()]


# ---------------------------------------------------------------------------------- results
@dataclass(frozen=True)
class GraspChoice:
    """The ranked feasible grasps of one request (:func:`select_grasps`).

    ``selection`` may be re-ranked or filtered afterwards (the command line's experience and
    physics options replace its ``candidates``); :meth:`to_dict` reads it when called.
    """

    selector: GraspSelector
    """The selector that vetted the candidates (its scene and checker settings)."""
    object_pose: NDArray
    """Shape (7,): the object frame in the world ``[x y z qw qx qy qz]``."""
    base: NDArray
    """Shape (7,): the robot base in the world when the selection ran."""
    selection: Selection
    """The candidates, best first, and per cluster what was sampled and rejected."""
    model: str
    """The model as the output names it (the command line: its argument; the service: the file
    name, never the server's path)."""

    @property
    def obj(self) -> str:
        """The object's name."""
        return self.selector.obj

    @property
    def best(self) -> Candidate | None:
        """The best candidate, or None when nothing is feasible."""
        return self.selection.best

    def require_best(self, *, name: str | None = None, at: str | None = None) -> Candidate:
        """The best candidate; raises when nothing is feasible.

        Parameters
        ----------
        name, at : str, optional
            How the message names the model and the object pose (default: the object's name
            and the pose's numbers).

        Raises
        ------
        GraspPlanError
            ``no feasible grasp of NAME for the object at AT: cluster: reason; …``.
        """
        best = self.selection.best
        if best is None:
            reasons = "; ".join(f"{k}: {v}" for k, v in self.selection.unreachable.items())
            name = self.obj if name is None else name
            at = str(_floats(self.object_pose)) if at is None else at
            raise GraspPlanError(f"no feasible grasp of {name} for the object at {at}: "
                                 f"{reasons}")
        return best

    def source(self, candidate: Candidate) -> dict:
        """Where a reach's target came from: the model, the object, its pose, the candidate."""
        return {"source": "model", "model": self.model, "object": self.obj,
                "object_pose": _floats(self.object_pose), "selected": candidate.to_dict(),
                "candidates": len(self.selection.candidates)}

    def to_dict(self, top: int | None = None) -> dict:
        """``graspplan select --json``'s object: the ``top`` best candidates (all by default),
        the summary per cluster, the scene (the selector's, without the object).
        """
        return {"model": self.model, "object": self.obj, "robot": self.selector.robot.name,
                "object_pose": _floats(self.object_pose), "base": _floats(self.base),
                "scene": self.selector.scene.to_dict(), **self.selection.to_dict(top=top)}


@dataclass(frozen=True)
class ReachResult:
    """A simulated reach (:func:`reach_grasp`, :func:`reach_target`)."""

    robot: str
    """The robot's name."""
    target: NDArray
    """Shape (7,): the grasp-frame target in the world."""
    source: dict
    """JSON-safe: ``{"source": "target"}``, or the selection (:meth:`GraspChoice.source`)."""
    report: ReachReport
    """What the reach did (:class:`~graspplan.robot.reach.ReachReport`)."""
    candidate: Candidate | None = None
    """The candidate reached (None for a bare target)."""

    @property
    def converged(self) -> bool:
        """Whether the reach converged at the target."""
        return bool(self.report.converged)

    def to_dict(self, *, include_trajectory: bool = False) -> dict:
        """``graspplan reach --json``'s object (with the joint path ``ts``, ``qs`` if asked)."""
        return {"robot": self.robot, "target": _floats(self.target), **self.source,
                **self.report.to_dict(include_trajectory=include_trajectory)}


# ------------------------------------------------------------------------------------- flow
def select_grasps(selector: GraspSelector, object_pose, *, model: str | None = None,
                  clusters=None, n_candidates: int = 32, q0=None, seed: int = 0,
                  clearance: int | None = None) -> GraspChoice:
    """The ranked feasible grasps of the selector's object at ``object_pose``.

    Parameters
    ----------
    selector : GraspSelector
        Its robot's base set (kept in the result).
    object_pose : array_like of shape (7,)
        The object frame in the world (already checked: :func:`check_pose`).
    model : str, optional
        How the output names the model (default: the object's name).
    clusters : str or list of str, optional
        The clusters to sample (default: all, by weight).
    n_candidates : int
        Grasp poses sampled.
    q0 : array_like of shape (nq,), optional
        The robot's configuration now (default: home).
    seed : int
        The selection draws from ``numpy.random.default_rng(seed)``.
    clearance : int, optional
        How many of the best candidates get their clearance computed (all by default).

    Returns
    -------
    GraspChoice
    """
    import numpy as np

    obj_pose = np.asarray(object_pose, float)
    base = np.array(selector.robot.base, float)
    res = selector.select(obj_pose, clusters=clusters, n_candidates=n_candidates,
                          q0=q0, rng=np.random.default_rng(seed),
                          clearance=clearance)
    return GraspChoice(selector, obj_pose, base, res, selector.obj if model is None else model)


# ------------------------------------------------------------------ the robot's experience
def model_experience(menu, obj: str | None, robot_name: str) -> dict | None:
    """The ``experience`` section of ``obj``'s model when ``refine`` gathered it with this
    robot (or named none), else None.
    """
    exp = menu.model(obj).extra.get("experience")
    if not exp or exp.get("robot") not in (None, robot_name):
        return None
    return exp


def experienced_clusters(experience: dict, names: list[str]) -> tuple[list[str], dict]:
    """The clusters ``select`` offers by default after ``refine``, and why the others are not.

    Returns
    -------
    clusters : list of str
        :func:`graspplan.sim.ranking.executable_clusters` of ``names`` (may be empty).
    skipped : dict
        Cluster → the experience's reason (``"wider than the stroke (…)"``), or
        ``"not recommended: firm in k of n trials"``.
    """
    from graspplan.sim.ranking import executable_clusters

    keep = executable_clusters(experience, names)
    cl = experience.get("clusters", {})
    skipped = {}
    for n in names:
        if n in keep:
            continue
        e = cl.get(n, {})
        skipped[n] = e.get("reason") or (f"not recommended: firm in {e.get('firm', 0)} of "
                                         f"{e.get('trials', 0)} trials")
    return keep, skipped


def rank_by_experience(choice: GraspChoice, experience: dict) -> list[dict]:
    """Re-rank ``choice``'s candidates in place by the probability of a firm hold times the
    density's quantile (:func:`graspplan.sim.ranking.rank_by_experience`: those far below the
    best p(firm) are dropped); returns the ranking, per kept candidate ``{"p_firm",
    "density", "density_quantile", "rank_score"}``.
    """
    import numpy as np

    from graspplan.sim.ranking import rank_by_experience as rank

    res = choice.selection
    if not res.candidates:
        return []
    sel = choice.selector
    ld = sel.menu.log_density(np.array([c.object_frame_pose for c in res.candidates]), sel.obj)
    res.candidates, ranking = rank(res.candidates, experience, ld)
    return ranking


def reach_grasp(choice: GraspChoice, candidate: Candidate | None = None, *, q0=None,
                rate: float = 500.0, seed: int = 0, name: str | None = None,
                at: str | None = None, **keywords) -> ReachResult:
    """Reach exactly a selected candidate's configurations, collision-checked in its scene.

    Parameters
    ----------
    choice : GraspChoice
        The selection (its selector's scene, with the object at its pose, is checked).
    candidate : Candidate, optional
        One of ``choice``'s candidates (default: the best; :meth:`GraspChoice.require_best`).
    q0 : array_like of shape (nq,), optional
        The start configuration (default: home).
    rate : float
        [Hz] the control rate.
    seed : int
        The reach draws from ``numpy.random.default_rng(seed)``.
    name, at : str, optional
        How a "no feasible grasp" message names the model and the pose.
    **keywords
        More of :func:`~graspplan.robot.reach.reach`'s keywords (``planner``,
        ``planning_time``, ``record_every``, …).

    Returns
    -------
    ReachResult
    """
    import numpy as np

    from graspplan.robot.reach import reach

    if candidate is None:
        candidate = choice.require_best(name=name, at=at)
    robot = choice.selector.robot
    checker = choice.selector.checker_at(choice.object_pose)
    rep = reach(robot, candidate=candidate, checker=checker, q0=q0, rate=rate,
                rng=np.random.default_rng(seed), **keywords)
    return ReachResult(robot.name, np.asarray(candidate.grasp_pose, float),
                       choice.source(candidate), rep, candidate)


def reach_target(robot: Robot, target, *, checker=None,
                 pregrasp_offset: float = PREGRASP_OFFSET, q0=None, rate: float = 500.0,
                 seed: int = 0, **keywords) -> ReachResult:
    """Reach a grasp-frame pose (its pre-grasp and approach solved by the reach).

    Parameters
    ----------
    robot : Robot
        Its base set.
    target : array_like of shape (7,)
        The grasp-frame target in the world (already checked: :func:`check_pose`).
    checker : CollisionChecker, optional
        The scene the motion is checked in (none: unchecked).
    pregrasp_offset : float
        [m] the pre-grasp back-off (already checked: :func:`check_pregrasp_offset`).
    q0, rate, seed
        As :func:`reach_grasp`'s.
    **keywords
        More of :func:`~graspplan.robot.reach.reach`'s keywords.

    Returns
    -------
    ReachResult
    """
    import numpy as np

    from graspplan.robot.reach import reach

    target = np.asarray(target, float)
    rep = reach(robot, target, pregrasp_offset=pregrasp_offset, checker=checker, q0=q0,
                rate=rate, rng=np.random.default_rng(seed), **keywords)
    return ReachResult(robot.name, target, {"source": "target"}, rep)


def select_and_reach(selector: GraspSelector, object_pose, *, model: str | None = None,
                     clusters=None, n_candidates: int = 32, q0=None, seed: int = 0,
                     rate: float = 500.0, name: str | None = None,
                     at: str | None = None, **keywords) -> ReachResult:
    """Select the best feasible grasp (:func:`select_grasps`), then reach it (:func:`reach_grasp`).

    Only the best candidate's clearance is computed. The parameters are those of the two
    functions; ``q0`` (the robot's configuration now) is the selection's seed and the reach's
    start, ``seed`` seeds each of them.

    Returns
    -------
    ReachResult

    Raises
    ------
    GraspPlanError
        When no grasp is feasible (the reasons per cluster).
    """
    choice = select_grasps(selector, object_pose, model=model, clusters=clusters,
                           n_candidates=n_candidates, q0=q0, seed=seed,
                           clearance=1)
    return reach_grasp(choice, q0=q0, rate=rate, seed=seed, name=name, at=at, **keywords)
