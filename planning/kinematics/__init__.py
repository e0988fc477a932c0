"""UR5e kinematics: DH parameters, FK and Jacobian, closed-form and numeric IK, branch choice,
and the arm model (base pose, tool, limits)."""

from planning.kinematics.arm_model import UR5eArm
from planning.kinematics.branches import (
    BatchBranchSelection,
    BranchSelection,
    SelectionReason,
    select_nearest,
    select_nearest_batch,
)
from planning.kinematics.dh import UR5E, UR5eDH, X_BaseLink_DHBase, X_DHBase_BaseLink
from planning.kinematics.fk import fk, fk_base_link, jacobian, jacobian_base_link
from planning.kinematics.ik import IKResult, IKStatus, Singularity, ik, ik_base_link
from planning.kinematics.numeric_ik import (
    NumericIKOptions,
    NumericIKResult,
    NumericIKStatus,
    solve_ik_numeric,
)

__all__ = [
    "UR5E",
    "BatchBranchSelection",
    "BranchSelection",
    "IKResult",
    "IKStatus",
    "NumericIKOptions",
    "NumericIKResult",
    "NumericIKStatus",
    "SelectionReason",
    "Singularity",
    "UR5eArm",
    "UR5eDH",
    "X_BaseLink_DHBase",
    "X_DHBase_BaseLink",
    "fk",
    "fk_base_link",
    "ik",
    "ik_base_link",
    "jacobian",
    "jacobian_base_link",
    "select_nearest",
    "select_nearest_batch",
    "solve_ik_numeric",
]
