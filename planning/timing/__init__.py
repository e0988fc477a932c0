"""Time parameterization of joint paths (TOPP-RA with fallbacks), limit checks, arm dynamics."""

from planning.timing.dynamics import drake_inverse_dynamics
from planning.timing.errors import ExecutorError, TimingError, TimingInputError
from planning.timing.grid import DEFAULT_GRID_INTERVALS
from planning.timing.limits import limit_ratios, torque_ratio
from planning.timing.result import TimingNote, TimingReason, TimingResult
from planning.timing.toppra import (
    DEFAULT_ACC_LIMIT,
    DEFAULT_VEL_LIMIT,
    dedupe_waypoints,
    parameterize,
)
from planning.timing.trajectory import JointTrajectory

__all__ = [
    "DEFAULT_ACC_LIMIT",
    "DEFAULT_GRID_INTERVALS",
    "DEFAULT_VEL_LIMIT",
    "ExecutorError",
    "JointTrajectory",
    "TimingError",
    "TimingInputError",
    "TimingNote",
    "TimingReason",
    "TimingResult",
    "dedupe_waypoints",
    "drake_inverse_dynamics",
    "limit_ratios",
    "parameterize",
    "torque_ratio",
]
