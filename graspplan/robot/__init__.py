"""The robot side: models from ``robots/*.toml``, IK, the QP controller, trajectories, reach.

Poses are ``[x, y, z, qw, qx, qy, qz]`` (metres, **wxyz**) in the world frame (the robot's
``base`` pose applies); Jacobians are ``LOCAL_WORLD_ALIGNED`` (see :meth:`Robot.jacobian`).
"""

from graspplan.robot.controller import (
    ControllerSettings,
    ControlStep,
    QPController,
    default_tasks,
)
from graspplan.robot.description import CartesianLimits, GripperSpec, available_robots
from graspplan.robot.ik import (
    ApproachIK,
    BatchIKResult,
    IKResult,
    IKSettings,
    solve_approach_batch,
    solve_ik,
    solve_ik_batch,
)
from graspplan.robot.kinematics import KinematicChain
from graspplan.robot.limits import Limit, default_limits
from graspplan.robot.planning import MotionPlan, PlanResult, plan_motion, plan_path
from graspplan.robot.reach import (
    ReachOptions,
    ReachPlan,
    ReachReport,
    plan_reach,
    reach,
    simulate,
)
from graspplan.robot.robot import Robot, load_robot, pose_to_se3, se3_to_pose
from graspplan.robot.tasks import FrameTask, PostureTask, Task
from graspplan.robot.trajectory import (
    CartesianSegment,
    CartesianTrajectory,
    JointSegment,
    JointTrajectory,
    plan_approach,
    plan_joint_segment,
    plan_segment,
    pregrasp_pose,
    time_parametrize,
)

__all__ = [
    "ApproachIK",
    "BatchIKResult",
    "CartesianLimits",
    "CartesianSegment",
    "CartesianTrajectory",
    "FrameTask",
    "Limit",
    "PostureTask",
    "ControlStep",
    "ControllerSettings",
    "GripperSpec",
    "IKResult",
    "IKSettings",
    "KinematicChain",
    "JointSegment",
    "JointTrajectory",
    "MotionPlan",
    "PlanResult",
    "QPController",
    "ReachOptions",
    "ReachPlan",
    "ReachReport",
    "Robot",
    "Task",
    "available_robots",
    "default_limits",
    "default_tasks",
    "load_robot",
    "plan_approach",
    "plan_motion",
    "plan_path",
    "plan_reach",
    "plan_joint_segment",
    "plan_segment",
    "pose_to_se3",
    "pregrasp_pose",
    "reach",
    "se3_to_pose",
    "simulate",
    "solve_approach_batch",
    "solve_ik",
    "solve_ik_batch",
    "time_parametrize",
]
