"""The grasped object as the planner sees it: points of its geometry, nothing else.

A planner-neutral form (no mesh type, no perception class): ``points_W`` (N,3) [m] in W at
the moment of the grasp, e.g. a box's 8 corners, a mesh's vertices or a segmented point
cloud. In a candidate's grasp frame G (the TCP frame: x = approach, y = closing) they give
the shape carried on the TCP (their convex hull) and the opening the fingers close to
(their extent along y).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planning.errors import InvalidInputError
from planning.kinematics.inputs import pose_matrix


@dataclasses.dataclass(frozen=True)
class GraspedObject:
    """Points of the object to be grasped, in W at the grasp [m] (>= 4, not coplanar)."""

    points_W: NDArray[np.float64]

    def __post_init__(self) -> None:
        P = np.asarray(self.points_W, dtype=float)
        if P.ndim != 2 or P.shape[1] != 3 or len(P) < 4 or not np.all(np.isfinite(P)):
            raise InvalidInputError(
                f"GraspedObject.points_W must be (N, 3) finite points with N >= 4, got "
                f"shape {P.shape}"
            )
        if np.linalg.matrix_rank(P - P.mean(axis=0), tol=1e-9) < 3:
            raise InvalidInputError("GraspedObject.points_W must not be coplanar (a solid)")
        object.__setattr__(self, "points_W", P)

    @classmethod
    def box(cls, X_WO: ArrayLike, size: ArrayLike, centre_O: ArrayLike = (0.0, 0.0, 0.0)):
        """A box of full extents ``size`` (3,) [m] centred at ``centre_O`` in the object frame
        O, posed at X_WO (4x4 or RigidTransform)."""
        s = np.asarray(size, dtype=float).reshape(-1)
        if s.shape != (3,) or not np.all(s > 0):
            raise InvalidInputError(f"box size must be 3 positive lengths [m], got {size}")
        signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
        P_O = np.asarray(centre_O, dtype=float) + 0.5 * signs * s
        X = pose_matrix(X_WO, "X_WO")
        return cls(P_O @ X[:3, :3].T + X[:3, 3])

    def in_grasp_frame(self, X_WG: ArrayLike) -> NDArray[np.float64]:
        """(N,3) the points in the grasp (TCP) frame G of the pose X_WG."""
        X = pose_matrix(X_WG, "X_WG")
        return (self.points_W - X[:3, 3]) @ X[:3, :3]

    def width(self, X_WG: ArrayLike) -> float:
        """The object's extent along G's closing axis y [m]: where the fingers stop."""
        y = self.in_grasp_frame(X_WG)[:, 1]
        return float(y.max() - y.min())
