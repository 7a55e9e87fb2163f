"""The exceptions and warnings of graspplan: one hierarchy under :class:`GraspPlanError`.

Input-validation errors also subclass :class:`ValueError`, so code written against the standard
library's conventions keeps working. The command line turns every :class:`InputError` into a
message on stderr and exit code 2.
"""

from __future__ import annotations

from typing import Any

__all__ = [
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
]


class GraspPlanError(Exception):
    """Base class of every error graspplan raises on purpose."""


class InputError(GraspPlanError, ValueError):
    """Bad input: a file, a key, a row, an argument or a value that graspplan cannot use."""


class DemonstrationError(InputError):
    """A demonstrations file (CSV, raw stream, ACRONYM h5) is unreadable or malformed."""


class ModelFileError(InputError):
    """An affordance-model file breaks the format of DESIGN.md; the message names the key."""


class RobotConfigError(InputError):
    """A robot description (``robots/NAME.toml``) is missing, unreadable or inconsistent."""


class SceneError(InputError):
    """A scene (TOML file, shape list, object geometry) is malformed; the message names the
    file and the key."""


class UnknownRobotError(RobotConfigError):
    """A robot name that is not among the available ones (the message lists them)."""

    def __init__(self, name: str, available: list[str]):
        self.name = name
        self.available = list(available)
        super().__init__(
            f"unknown robot {name!r}; available robots: {', '.join(self.available) or '(none)'}"
        )


class DegenerateComponentError(GraspPlanError):
    """A mixture component collapsed beyond repair (see the message for the fix)."""


class NotFittedError(GraspPlanError, AttributeError):
    """An estimator was used before :meth:`fit`."""


class SolverError(GraspPlanError):
    """A numerical solver (QP, IK) failed; ``details`` carries what is needed to debug it."""

    def __init__(self, message: str, details: Any = None):
        super().__init__(message)
        self.details = details


class TrajectoryError(SolverError):
    """Ruckig could not compute a trajectory; ``details`` holds its result code and inputs."""


class ConvergenceWarning(UserWarning):
    """An iterative fit (EM, IK) stopped at its iteration limit before converging."""
