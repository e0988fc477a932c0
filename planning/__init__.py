"""Kinematics, collision checking, motion planning, time parameterization and execution."""

# Time parameterization and execution (branch `timing`).
from planning.executor import (
    CommandKind,
    ExecutorCommand,
    ExecutorStatus,
    GripperCommand,
    TrajectoryExecutor,
)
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
)
from planning.timing_benchmark import benchmark_toppra, compare_with_drake
from planning.timing_errors import ExecutorError, TimingError, TimingInputError

__all__ = [
    # Time parameterization and execution (branch `timing`).
    "CommandKind",
    "DEFAULT_ACC_LIMIT",
    "DEFAULT_VEL_LIMIT",
    "ExecutorCommand",
    "ExecutorError",
    "ExecutorStatus",
    "GripperCommand",
    "JointTrajectory",
    "TimingError",
    "TimingInputError",
    "TimingNote",
    "TimingReason",
    "TimingResult",
    "TrajectoryExecutor",
    "benchmark_toppra",
    "compare_with_drake",
    "dedupe_waypoints",
    "limit_ratios",
    "parameterize",
]
