"""Deprecated alias of :mod:`graspplan.robot.robot` and :mod:`graspplan.robot.description`.

``robot/model.py`` mixed the robot file (TOML schema, lookup, the Pinocchio models it
describes: now :mod:`graspplan.robot.description`) with :class:`~graspplan.robot.robot.Robot`
(now :mod:`graspplan.robot.robot`). Import from those; this module re-exports their public
names for code written against 0.1 and will go in 0.3.
"""

from graspplan.robot.description import (  # noqa: F401
    MAX_JOINTS,
    MAX_URDF_JOINTS,
    MAX_URDF_LINKS,
    ROBOT_PATH_ENV,
    ROBOTS_DIR,
    CartesianLimits,
    GripperSpec,
    angle_model,
    available_robots,
    continuous_joints,
    example_robot_data_dir,
    resolve_frame,
    robot_file,
)
from graspplan.robot.robot import Robot, load_robot, pose_to_se3, se3_to_pose  # noqa: F401

__all__ = [
    "ROBOTS_DIR", "ROBOT_PATH_ENV", "MAX_JOINTS", "MAX_URDF_JOINTS", "MAX_URDF_LINKS",
    "GripperSpec", "CartesianLimits", "Robot", "available_robots", "robot_file", "load_robot",
    "example_robot_data_dir", "pose_to_se3", "se3_to_pose", "angle_model", "continuous_joints",
    "resolve_frame",
]
