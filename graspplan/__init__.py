"""graspplan: learn grasp affordances from human demonstration, serve them as a grasp menu,
select a reachable grasp and drive a robot hand there.

Quaternions are **w, x, y, z** everywhere in graspplan; units are SI.
"""

__version__ = "0.1.0"

from graspplan import quaternion  # noqa: E402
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
