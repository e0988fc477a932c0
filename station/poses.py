"""Pose inputs of the station's functions: 4x4 arrays or pydrake RigidTransforms, checked once."""

from __future__ import annotations

from typing import Any

import numpy as np
from pydrake.math import RigidTransform

from station.errors import ScenarioError


def pose_matrix_of(X: Any, name: str = "pose") -> np.ndarray:
    """``X`` (a RigidTransform or a 4x4 array-like) as a new (4, 4) float64 array [m].

    Raises ScenarioError naming ``name`` when it is not a finite rigid transform (shape,
    last row [0, 0, 0, 1], orthonormal rotation with det +1, within 1e-6).
    """
    M = X.GetAsMatrix4() if isinstance(X, RigidTransform) else X
    try:
        M = np.array(M, dtype=np.float64)
    except (TypeError, ValueError):
        raise ScenarioError(
            f"{name} must be a 4x4 pose or a RigidTransform, got {type(X).__name__}"
        ) from None
    if M.shape != (4, 4) or not np.all(np.isfinite(M)):
        raise ScenarioError(
            f"{name} must be a finite 4x4 pose or a RigidTransform, got shape {M.shape}"
        )
    R = M[:3, :3]
    if (
        np.abs(M[3] - [0.0, 0.0, 0.0, 1.0]).max() > 1e-9
        or np.abs(R.T @ R - np.eye(3)).max() > 1e-6
        or np.linalg.det(R) < 0
    ):
        raise ScenarioError(
            f"{name} must be a rigid transform: orthonormal rotation (det +1), last row [0 0 0 1]"
        )
    return M


def rigid_transform_of(X: Any, name: str = "pose") -> RigidTransform:
    """``X`` checked by :func:`pose_matrix_of`, as a RigidTransform."""
    return X if isinstance(X, RigidTransform) else RigidTransform(pose_matrix_of(X, name))
