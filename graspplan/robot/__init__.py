"""The robot side: models from ``robots/*.toml``, IK, the QP controller, trajectories, reach."""

from graspplan.robot.model import (
    CartesianLimits,
    GripperSpec,
    Robot,
    available_robots,
    load_robot,
    pose_to_se3,
    se3_to_pose,
)

__all__ = [
    "CartesianLimits",
    "GripperSpec",
    "Robot",
    "available_robots",
    "load_robot",
    "pose_to_se3",
    "se3_to_pose",
]
