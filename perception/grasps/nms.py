"""Greedy non-maximum suppression of parallel-jaw grasps.

Two grasps are near-duplicates when their grasp points are closer than
``translation_threshold`` [m] *and* the rotation between their frames is smaller than
``rotation_threshold_rad``. A parallel-jaw grasp is symmetric under a half turn about its
approach axis x (the fingers swap), so R and R @ diag(1, -1, -1) are the same grasp and the
rotation distance is the smaller of the two geodesic angles.
"""

from __future__ import annotations

import math

import numpy as np

from perception.errors import InvalidParameterError
from perception.grasps.grasp_set import GraspSet


def _check_thresholds(translation_threshold: float, rotation_threshold_rad: float) -> None:
    if not (math.isfinite(translation_threshold) and translation_threshold >= 0):
        raise InvalidParameterError(
            f"translation_threshold must be a finite distance >= 0 [m], got {translation_threshold}"
        )
    if not (0 <= rotation_threshold_rad <= math.pi):
        raise InvalidParameterError(
            f"rotation_threshold_rad must lie in [0, pi], got {rotation_threshold_rad}"
        )


def symmetric_rotation_distance(R_a: np.ndarray, R_b: np.ndarray) -> np.ndarray:
    """Geodesic angle [rad] between grasp rotations, modulo the jaw swap.

    Args:
      R_a: (..., 3, 3) rotations; R_b: rotations broadcastable against R_a.
    Returns:
      (...) angles in [0, pi]: min(angle(R_a^T R_b), angle(R_a^T R_b diag(1, -1, -1))).
    """
    M = np.einsum("...ki,...kj->...ij", R_a, R_b)
    tr = M[..., 0, 0] + M[..., 1, 1] + M[..., 2, 2]
    tr_flip = M[..., 0, 0] - M[..., 1, 1] - M[..., 2, 2]
    best = np.maximum(tr, tr_flip)
    return np.arccos(np.clip(0.5 * (best - 1.0), -1.0, 1.0))


def nms_indices(
    grasps: GraspSet,
    translation_threshold: float = 0.03,
    rotation_threshold_rad: float = math.radians(30.0),
    points: np.ndarray | None = None,
) -> np.ndarray:
    """Indices (into ``grasps``) of the grasps NMS keeps, best score first.

    Greedy: visit grasps by descending score (ties: lower index first); keep one unless a
    kept grasp lies within both thresholds of it (distance < translation_threshold and
    symmetric rotation distance < rotation_threshold_rad). The distance is between the
    grasp points t, or between ``points`` (N, 3) when given (e.g. the fingertips of a box
    model whose depth moves them, ``GripperBoxModel.tip_points``, so grasps on one closing
    line at different depths are as far apart as their fingers).
    """
    _check_thresholds(translation_threshold, rotation_threshold_rad)
    n = len(grasps)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    pos = grasps.translations if points is None else np.asarray(points, dtype=np.float64)
    if pos.shape != (n, 3):
        raise InvalidParameterError(f"points must have shape ({n}, 3), got {pos.shape}")
    order = np.argsort(-grasps.scores, kind="stable")
    t = pos[order]
    R = grasps.rotations[order]
    # angle < thr  <=>  max(trace, flipped trace) > 1 + 2 cos(thr)  (arccos is decreasing).
    trace_min = 1.0 + 2.0 * math.cos(rotation_threshold_rad)
    d2 = translation_threshold**2
    alive = np.ones(n, dtype=bool)
    keep: list[int] = []
    i = 0
    while i < n:
        keep.append(i)
        rest = np.flatnonzero(alive[i + 1 :]) + i + 1
        if len(rest):
            close = np.sum((t[rest] - t[i]) ** 2, axis=1) < d2
            cand = rest[close]
            if len(cand):
                M = np.einsum("ki,nkj->nij", R[i], R[cand])
                tr = M[:, 0, 0] + M[:, 1, 1] + M[:, 2, 2]
                tr_flip = M[:, 0, 0] - M[:, 1, 1] - M[:, 2, 2]
                alive[cand[np.maximum(tr, tr_flip) > trace_min]] = False
        alive[i] = False
        nxt = np.flatnonzero(alive[i + 1 :])
        if len(nxt) == 0:
            break
        i = int(nxt[0]) + i + 1
    return order[np.asarray(keep, dtype=np.int64)]


def nms(
    grasps: GraspSet,
    translation_threshold: float = 0.03,
    rotation_threshold_rad: float = math.radians(30.0),
) -> GraspSet:
    """The grasps that survive greedy NMS, sorted by descending score (see ``nms_indices``)."""
    return grasps[nms_indices(grasps, translation_threshold, rotation_threshold_rad)]
