"""Kinematics, collision checking, motion planning, time parameterization and execution.

Planning takes poses (4x4 arrays or RigidTransforms) and joint vectors, never grasp objects,
so any grasp source can drive it. It never imports ``station`` or ``perception``.
"""

from planning.arm_model import UR5eArm
from planning.cartesian import CartesianResult, CartesianStatus, interpolate_poses, straight_line
from planning.collision import ArmCollisionChecker, CollisionSetupError, voxelize
from planning.dynamics import drake_inverse_dynamics
from planning.errors import InvalidInputError, PlanningError
from planning.executor import (
    CommandKind,
    ExecutorCommand,
    ExecutorStatus,
    GripperCommand,
    TrajectoryExecutor,
)
from planning.goals import GoalSet, goal_set, nearest_twin
from planning.numeric_ik import NumericIKOptions, NumericIKResult, NumericIKStatus, solve_ik_numeric
from planning.pick_plan import PickConfig, PickPlan, PickStatus, plan_pick, pregrasp_poses
from planning.rrt import PlanResult, PlanStatus, RRTConfig, path_length, plan_rrt_connect, shortcut
from planning.time_parameterization import (
    DEFAULT_ACC_LIMIT,
    DEFAULT_VEL_LIMIT,
    JointTrajectory,
    TimingNote,
    TimingReason,
    TimingResult,
    dedupe_waypoints,
    limit_ratios,
    parameterize,
    torque_ratio,
)
from planning.timing_benchmark import benchmark_toppra, compare_with_drake
from planning.timing_errors import ExecutorError, TimingError, TimingInputError
from planning.ur5e_kinematics import (
    UR5E,
    BatchBranchSelection,
    BranchSelection,
    IKResult,
    IKStatus,
    SelectionReason,
    Singularity,
    UR5eDH,
    X_BaseLink_DHBase,
    X_DHBase_BaseLink,
    benchmark_ik,
    fk,
    fk_base_link,
    ik,
    ik_base_link,
    jacobian,
    jacobian_base_link,
    select_nearest,
    select_nearest_batch,
)

__all__ = [
    "DEFAULT_ACC_LIMIT",
    "DEFAULT_VEL_LIMIT",
    "UR5E",
    "ArmCollisionChecker",
    "BatchBranchSelection",
    "BranchSelection",
    "CartesianResult",
    "CartesianStatus",
    "CollisionSetupError",
    "CommandKind",
    "ExecutorCommand",
    "ExecutorError",
    "ExecutorStatus",
    "GoalSet",
    "GripperCommand",
    "IKResult",
    "IKStatus",
    "InvalidInputError",
    "JointTrajectory",
    "NumericIKOptions",
    "NumericIKResult",
    "NumericIKStatus",
    "PickConfig",
    "PickPlan",
    "PickStatus",
    "PlanResult",
    "PlanStatus",
    "PlanningError",
    "RRTConfig",
    "SelectionReason",
    "Singularity",
    "TimingError",
    "TimingInputError",
    "TimingNote",
    "TimingReason",
    "TimingResult",
    "TrajectoryExecutor",
    "UR5eArm",
    "UR5eDH",
    "X_BaseLink_DHBase",
    "X_DHBase_BaseLink",
    "benchmark_ik",
    "benchmark_toppra",
    "compare_with_drake",
    "dedupe_waypoints",
    "drake_inverse_dynamics",
    "fk",
    "fk_base_link",
    "goal_set",
    "ik",
    "ik_base_link",
    "interpolate_poses",
    "jacobian",
    "jacobian_base_link",
    "limit_ratios",
    "nearest_twin",
    "parameterize",
    "path_length",
    "plan_pick",
    "plan_rrt_connect",
    "pregrasp_poses",
    "select_nearest",
    "select_nearest_batch",
    "shortcut",
    "solve_ik_numeric",
    "straight_line",
    "torque_ratio",
    "voxelize",
]
