"""Kinematics, collision checking, motion planning, time parameterization and execution."""

from planning.bench_kinematics import benchmark_ik
from planning.errors import InvalidInputError, PlanningError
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
    "UR5E",
    "BatchBranchSelection",
    "BranchSelection",
    "IKResult",
    "IKStatus",
    "InvalidInputError",
    "PlanningError",
    "SelectionReason",
    "Singularity",
    "UR5eDH",
    "X_BaseLink_DHBase",
    "X_DHBase_BaseLink",
    "benchmark_ik",
    "fk",
    "fk_base_link",
    "ik",
    "ik_base_link",
    "jacobian",
    "jacobian_base_link",
    "select_nearest",
    "select_nearest_batch",
]
