"""Goal sets for the planner: every IK branch of every candidate tool pose, as joint vectors."""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planning.kinematics.arm_model import UR5eArm


def nearest_twin(
    q: ArrayLike, q_ref: ArrayLike, lower: ArrayLike, upper: ArrayLike
) -> NDArray[np.float64]:
    """Shift each joint of q (...,6) by multiples of 2 pi to lie nearest to q_ref, inside
    [lower, upper] where possible (else the nearest in-limit twin is kept as given)."""
    q = np.asarray(q, dtype=float)
    ref = np.asarray(q_ref, dtype=float)
    k = np.round((ref - q) / (2 * np.pi))
    out = q + 2 * np.pi * k
    lo, hi = np.asarray(lower), np.asarray(upper)
    # Step back toward q where the shifted twin left the limits.
    out = np.where(out > hi, out - 2 * np.pi, out)
    out = np.where(out < lo, out + 2 * np.pi, out)
    inside = (out >= lo - 1e-12) & (out <= hi + 1e-12)
    return np.where(inside, out, q)


@dataclasses.dataclass
class GoalSet:
    """Joint goals Q (M,6) and, for each, the index of the tool pose it reaches (M,)."""

    q: NDArray[np.float64]
    pose_index: NDArray[np.int64]
    n_poses: int
    n_ik_solutions: int

    def __len__(self) -> int:
        return len(self.q)


def goal_set(
    arm: UR5eArm,
    X_WT: ArrayLike,
    q_ref: ArrayLike,
    checker=None,
    dedupe_tol: float = 1e-6,
) -> GoalSet:
    """All closed-form IK branches of the poses X_WT ((4,4) or (K,4,4)), each joint moved to
    its 2 pi twin nearest ``q_ref`` (twins farther away only make paths longer), duplicates
    removed, collision-free ones kept when ``checker`` is given."""
    X = np.asarray(X_WT, dtype=float).reshape(-1, 4, 4)
    res = arm.ik(X, include_twins=False)
    qs, idx = [], []
    for i in range(len(X)):
        sol = res.solutions(i)
        if len(sol):
            qs.append(nearest_twin(sol, q_ref, arm.q_lower, arm.q_upper))
            idx.append(np.full(len(sol), i))
    if not qs:
        return GoalSet(np.zeros((0, 6)), np.zeros(0, dtype=np.int64), len(X), 0)
    Q, I = np.vstack(qs), np.concatenate(idx)
    n_sol = len(Q)
    # Drop near-duplicates (singular poses give coinciding branches).
    keep = np.ones(len(Q), dtype=bool)
    for a in range(len(Q)):
        if keep[a]:
            same = np.abs(Q[a + 1 :] - Q[a]).max(axis=1) < dedupe_tol
            keep[a + 1 :] &= ~same
    Q, I = Q[keep], I[keep]
    if checker is not None and len(Q):
        free = checker.configs_free(Q)
        Q, I = Q[free], I[free]
    return GoalSet(Q, I.astype(np.int64), len(X), n_sol)
