"""The UR5e as the planner sees it: where its base is, which tool it carries, its limits."""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planning.errors import InvalidInputError
from planning.kinematics.dh import UR5E
from planning.kinematics.fk import fk_base_link
from planning.kinematics.ik import IKResult, ik_base_link
from planning.kinematics.inputs import pose_matrix, poses_as_given


@dataclasses.dataclass(frozen=True)
class UR5eArm:
    """A UR5e at ``X_WB`` (its ``base_link`` in the world) carrying a tool at ``X_6T`` (the
    tool frame T, e.g. the gripper TCP, in the flange ``tool0``), within joint limits
    ``q_lower``/``q_upper`` [rad]."""

    X_WB: NDArray[np.float64] = dataclasses.field(default_factory=lambda: np.eye(4))
    X_6T: NDArray[np.float64] = dataclasses.field(default_factory=lambda: np.eye(4))
    q_lower: NDArray[np.float64] = dataclasses.field(
        default_factory=lambda: UR5E.q_limits[:, 0].copy()
    )
    q_upper: NDArray[np.float64] = dataclasses.field(
        default_factory=lambda: UR5E.q_limits[:, 1].copy()
    )
    _X_BW: NDArray[np.float64] = dataclasses.field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "X_WB", pose_matrix(self.X_WB, "X_WB"))
        object.__setattr__(self, "X_6T", pose_matrix(self.X_6T, "X_6T"))
        lo, hi = np.asarray(self.q_lower, float), np.asarray(self.q_upper, float)
        if lo.shape != (6,) or hi.shape != (6,) or np.any(lo >= hi):
            raise InvalidInputError("q_lower and q_upper must be 6 numbers each with lower < upper")
        object.__setattr__(self, "q_lower", lo)
        object.__setattr__(self, "q_upper", hi)
        object.__setattr__(self, "_X_BW", np.linalg.inv(self.X_WB))

    @property
    def q_limits(self) -> NDArray[np.float64]:
        """(6, 2) [lower, upper] [rad]."""
        return np.c_[self.q_lower, self.q_upper]

    def fk(self, q: ArrayLike) -> NDArray[np.float64]:
        """X_WT of the tool for q (6,) or (N,6): (4,4) or (N,4,4) [m]."""
        return self.X_WB @ fk_base_link(q, self.X_6T)

    def ik(self, X_WT: ArrayLike, include_twins: bool = True) -> IKResult:
        """All closed-form solutions placing the tool at X_WT ((4,4) or (N,4,4)), in limits."""
        X_BT = self._X_BW @ poses_as_given(X_WT, "X_WT")
        return ik_base_link(
            X_BT, self.X_6T, q_limits=self.q_limits, include_twins=include_twins, on_invalid="flag"
        )
