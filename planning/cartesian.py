"""Straight-line tool motions (approach, retreat, lift), solved by closed-form IK at small
steps, kept on one continuous IK branch and checked densely for collisions."""

from __future__ import annotations

import dataclasses
import enum

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation, Slerp

from planning.collision import describe_contacts
from planning.errors import InvalidInputError
from planning.kinematics.arm_model import UR5eArm
from planning.kinematics.inputs import pose_matrix


class CartesianStatus(enum.Enum):
    SUCCESS = "success"
    START_IN_COLLISION = "start in collision"
    UNREACHABLE = "a pose on the line has no IK solution in the joint limits"
    DISCONTINUOUS = "the line crosses a singularity or a joint limit (joint jump too large)"
    IN_COLLISION = "the line collides"


@dataclasses.dataclass
class CartesianResult:
    """path: (M,6) joint waypoints along the line (empty unless SUCCESS); poses: (M,4,4)
    tool poses they reach; failed_at: fraction of the line where it failed (1.0 if not);
    detail: for a collision, the pairs in contact there (when the checker names them)."""

    status: CartesianStatus
    path: NDArray[np.float64]
    poses: NDArray[np.float64]
    failed_at: float = 1.0
    detail: str = ""

    @property
    def message(self) -> str:
        """The status, where on the line, and the colliding pairs if known."""
        if self.success:
            return self.status.value
        text = f"{self.status.value} at {100 * self.failed_at:.0f}% of the line"
        return f"{text}: {self.detail}" if self.detail else text

    @property
    def success(self) -> bool:
        return self.status is CartesianStatus.SUCCESS


def interpolate_poses(X_a: NDArray, X_b: NDArray, n: int) -> NDArray[np.float64]:
    """n poses from X_a to X_b: positions linear, orientations by slerp. (n,4,4)."""
    s = np.linspace(0.0, 1.0, n)
    rots = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([X_a[:3, :3], X_b[:3, :3]])))(s)
    out = np.repeat(np.eye(4)[None], n, axis=0)
    out[:, :3, :3] = rots.as_matrix()
    out[:, :3, 3] = (1 - s)[:, None] * X_a[:3, 3] + s[:, None] * X_b[:3, 3]
    return out


def straight_line(
    arm: UR5eArm,
    checker,
    q_start: ArrayLike,
    X_WT_end: ArrayLike,
    step: float = 0.005,
    max_joint_step: float = 0.15,
) -> CartesianResult:
    """Joint path moving the tool on a straight line from fk(q_start) to ``X_WT_end``.

    Args:
      step: largest tool translation between IK waypoints [m] (rotation is spread evenly).
      max_joint_step: largest joint change between waypoints [rad]; more means a branch
        switch or a singularity, reported as DISCONTINUOUS.
    """
    q0 = np.asarray(q_start, dtype=float).reshape(-1)
    if q0.shape != (6,) or not np.all(np.isfinite(q0)):
        raise InvalidInputError(f"q_start must be 6 finite joint angles, got {q0}")
    if step <= 0 or max_joint_step <= 0:
        raise InvalidInputError("step and max_joint_step must be > 0")
    X_a = arm.fk(q0)
    X_b = pose_matrix(X_WT_end, "X_WT_end")
    dist = float(np.linalg.norm(X_b[:3, 3] - X_a[:3, 3]))
    angle = float(Rotation.from_matrix(X_a[:3, :3].T @ X_b[:3, :3]).magnitude())
    n = max(2, int(np.ceil(max(dist / step, angle / 0.05))) + 1)
    poses = interpolate_poses(X_a, X_b, n)
    empty = np.zeros((0, 6))
    if not checker.config_free(q0):
        detail = describe_contacts(checker.contacts(q0)) if hasattr(checker, "contacts") else ""
        return CartesianResult(CartesianStatus.START_IN_COLLISION, empty, poses, 0.0, detail)
    sol = arm.ik(poses[1:], include_twins=True)
    path = [q0]
    for k in range(n - 1):
        cands = sol.solutions(k)
        if len(cands) == 0:
            return CartesianResult(CartesianStatus.UNREACHABLE, empty, poses, (k + 1) / (n - 1))
        d = np.abs(cands - path[-1]).max(axis=1)
        j = int(np.argmin(d))
        if d[j] > max_joint_step:
            return CartesianResult(CartesianStatus.DISCONTINUOUS, empty, poses, (k + 1) / (n - 1))
        path.append(cands[j])
    P = np.asarray(path)
    free = checker.edges_free(list(zip(P[:-1], P[1:], strict=True)))
    if not np.all(free):
        k = int(np.argmin(free))
        at, detail = (k + 1) / (n - 1), ""
        if hasattr(checker, "first_collision_on_edge"):
            s, contacts = checker.first_collision_on_edge(P[k], P[k + 1])
            at, detail = (k + s) / (n - 1), describe_contacts(contacts)
        return CartesianResult(CartesianStatus.IN_COLLISION, empty, poses, at, detail)
    return CartesianResult(CartesianStatus.SUCCESS, P, poses)
