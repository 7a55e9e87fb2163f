"""graspplan: grasp affordances learned from demonstration, a grasp menu, reach and control.

Learn grasp affordances from human demonstration, serve them as a grasp menu, select a
reachable grasp and drive a robot hand there.

Quaternions are **w, x, y, z** everywhere in graspplan; units are SI.

The main names are importable from here (``from graspplan import GraspMenu, load_robot``).
They are loaded on first use (PEP 562), so ``import graspplan`` (and ``graspplan --help``)
imports neither numpy, Pinocchio nor the learning code.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

from graspplan.errors import (  # noqa: E402
    ConvergenceWarning,
    DegenerateComponentError,
    DemonstrationError,
    GraspPlanError,
    InputError,
    ModelFileError,
    NotFittedError,
    RobotConfigError,
    SceneError,
    SolverError,
    TrajectoryError,
    UnknownRobotError,
)

#: Public name → the module that defines it (imported on first access).
_LAZY = {
    "quaternion": "graspplan",  # the submodule graspplan.quaternion (numpy: not at import)
    # learning
    "PoseMixture": "graspplan.learn.mixture",
    "select_model": "graspplan.learn.selection",
    "SelectionResult": "graspplan.learn.selection",
    "to_mixture": "graspplan.learn.convert",
    "from_mixture": "graspplan.learn.convert",
    "Demonstrations": "graspplan.learn.demos",
    "read_demonstrations": "graspplan.learn.demos",
    "write_demonstrations": "graspplan.learn.demos",
    "split_demonstrations": "graspplan.learn.demos",
    # the model file and the menu
    "AffordanceModel": "graspplan.model",
    "load_model": "graspplan.model",
    "resolve_model_path": "graspplan.model",
    "shipped_models": "graspplan.model",
    "GraspMenu": "graspplan.menu",
    "Classification": "graspplan.menu",
    # the robot side
    "GraspSelector": "graspplan.selector",
    "Robot": "graspplan.robot.robot",
    "load_robot": "graspplan.robot.robot",
    "available_robots": "graspplan.robot.description",
    "solve_ik": "graspplan.robot.ik",
    "reach": "graspplan.robot.reach",
    "compute_reachability": "graspplan.reachability",
    "PlacementGrid": "graspplan.reachability",
}

__all__ = [
    "__version__",
    "quaternion",
    "GraspPlanError",
    "InputError",
    "DemonstrationError",
    "ModelFileError",
    "RobotConfigError",
    "SceneError",
    "UnknownRobotError",
    "DegenerateComponentError",
    "NotFittedError",
    "SolverError",
    "TrajectoryError",
    "ConvergenceWarning",
    "PoseMixture",
    "select_model",
    "SelectionResult",
    "to_mixture",
    "from_mixture",
    "Demonstrations",
    "read_demonstrations",
    "write_demonstrations",
    "split_demonstrations",
    "AffordanceModel",
    "load_model",
    "resolve_model_path",
    "shipped_models",
    "GraspMenu",
    "Classification",
    "GraspSelector",
    "Robot",
    "load_robot",
    "available_robots",
    "solve_ik",
    "reach",
    "compute_reachability",
    "PlacementGrid",
]


def __getattr__(name: str) -> Any:
    """Import a public name's module on first access (PEP 562)."""
    try:
        module = _LAZY[name]
    except KeyError:
        raise AttributeError(f"module 'graspplan' has no attribute {name!r}") from None
    if module == "graspplan":  # a submodule
        value = importlib.import_module(f"graspplan.{name}")
    else:
        value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later lookups skip __getattr__
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


if TYPE_CHECKING:  # static analysers see the lazy names as ordinary imports
    from graspplan import quaternion
    from graspplan.learn.convert import from_mixture, to_mixture
    from graspplan.learn.demos import (
        Demonstrations,
        read_demonstrations,
        split_demonstrations,
        write_demonstrations,
    )
    from graspplan.learn.mixture import PoseMixture
    from graspplan.learn.selection import SelectionResult, select_model
    from graspplan.menu import Classification, GraspMenu
    from graspplan.model import AffordanceModel, load_model, resolve_model_path, shipped_models
    from graspplan.reachability import PlacementGrid, compute_reachability
    from graspplan.robot.description import available_robots
    from graspplan.robot.ik import solve_ik
    from graspplan.robot.reach import reach
    from graspplan.robot.robot import Robot, load_robot
    from graspplan.selector import GraspSelector
