"""graspplan: learn grasp affordances from human demonstration, serve them as a grasp menu,
select a reachable grasp and drive a robot hand there.

Quaternions are **w, x, y, z** everywhere in graspplan; units are SI.
"""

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
    SolverError,
    TrajectoryError,
    UnknownRobotError,
)


def __getattr__(name: str):
    """``graspplan.quaternion`` is imported on first use: ``import graspplan`` stays light (no
    numpy), so the command line catches a Ctrl-C from its first milliseconds."""
    if name == "quaternion":
        import importlib

        return importlib.import_module("graspplan.quaternion")
    raise AttributeError(f"module 'graspplan' has no attribute {name!r}")


__all__ = [
    "__version__",
    "quaternion",
    "GraspPlanError",
    "InputError",
    "DemonstrationError",
    "ModelFileError",
    "RobotConfigError",
    "UnknownRobotError",
    "DegenerateComponentError",
    "NotFittedError",
    "SolverError",
    "TrajectoryError",
    "ConvergenceWarning",
]
