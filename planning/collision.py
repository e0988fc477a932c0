"""Collision checking of the arm (and gripper) against known and perceived geometry.

A thin, typed layer over Drake's ``SceneGraphCollisionChecker``. Planning works in the 6 arm
joints; the checker's model may have more positions (the two finger joints), which are held at
a set opening. Environment geometry comes from the model itself (table, bin: what the cell
knows) plus two runtime groups: ``perceived`` boxes made from a point cloud, and an
``attached`` object carried by the gripper during a transport move.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import numpy as np
from pydrake.geometry import Box, Shape
from pydrake.math import RigidTransform
from pydrake.multibody.tree import ModelInstanceIndex
from pydrake.planning import RobotDiagram, SceneGraphCollisionChecker

PERCEIVED = "perceived"
ATTACHED = "attached"


class CollisionSetupError(ValueError):
    """The checker was given inconsistent model data; the message says what is valid."""


def voxelize(
    points: np.ndarray, voxel: float, min_points: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """Occupied voxels of a point cloud, merged into boxes along x.

    Args:
      points: (N,3) points in W [m]; NaN rows are ignored.
      voxel: edge length [m].
      min_points: a voxel needs this many points to count (rejects stray noise).
    Returns (centres (M,3), sizes (M,3)) of axis-aligned boxes covering the occupied voxels.
    """
    if voxel <= 0:
        raise CollisionSetupError(f"voxel size must be > 0 m, got {voxel}")
    P = np.asarray(points, dtype=float).reshape(-1, 3)
    P = P[np.all(np.isfinite(P), axis=1)]
    if len(P) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3))
    keys = np.floor(P / voxel).astype(np.int64)
    uniq, counts = np.unique(keys, axis=0, return_counts=True)
    uniq = uniq[counts >= min_points]
    if len(uniq) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3))
    # Merge runs of consecutive x cells that share (y, z): fewer, longer boxes.
    order = np.lexsort((uniq[:, 0], uniq[:, 2], uniq[:, 1]))
    u = uniq[order]
    new_run = np.ones(len(u), dtype=bool)
    new_run[1:] = (u[1:, 1] != u[:-1, 1]) | (u[1:, 2] != u[:-1, 2]) | (u[1:, 0] != u[:-1, 0] + 1)
    starts = np.flatnonzero(new_run)
    ends = np.r_[starts[1:], len(u)] - 1
    x0, x1 = u[starts, 0], u[ends, 0] + 1
    centres = np.c_[0.5 * (x0 + x1), u[starts, 1] + 0.5, u[starts, 2] + 0.5] * voxel
    sizes = np.c_[(x1 - x0), np.ones(len(starts)), np.ones(len(starts))] * voxel
    return centres, sizes


class ArmCollisionChecker:
    """Collision queries for 6-joint arm configurations.

    Args:
      model: a RobotDiagram (plant + scene graph) of the cell.
      robot_instances: model instances that move with the arm (arm and gripper).
      arm_position_indices: the 6 arm joints' indices in the plant's positions.
      finger_position_indices: finger joints held at ``finger_opening`` / 2 each (may be empty).
      finger_opening: gripper opening used for checks [m].
      padding: distance robot-environment pairs must keep [m].
      edge_step: largest joint-space step between checked states on an edge [rad].
    """

    def __init__(
        self,
        model: RobotDiagram,
        robot_instances: list[ModelInstanceIndex],
        arm_position_indices: list[int],
        finger_position_indices: list[int] = (),
        finger_opening: float = 0.085,
        padding: float = 0.01,
        edge_step: float = 0.01,
    ):
        if len(arm_position_indices) != 6:
            raise CollisionSetupError(
                f"arm_position_indices needs the 6 arm joints, got {len(arm_position_indices)}"
            )
        if padding < 0 or edge_step <= 0:
            raise CollisionSetupError(
                f"padding must be >= 0 m and edge_step > 0 rad, got {padding}, {edge_step}"
            )
        self._checker = SceneGraphCollisionChecker(
            model=model,
            robot_model_instances=list(robot_instances),
            edge_step_size=edge_step,
            env_collision_padding=padding,
            self_collision_padding=0.0,
        )
        self._padding = float(padding)
        self._plant = model.plant()
        self._arm = np.asarray(arm_position_indices, dtype=int)
        self._fingers = np.asarray(finger_position_indices, dtype=int)
        self._q_template = self._checker.GetZeroConfiguration().copy()
        self.set_finger_opening(finger_opening)
        lower = self._plant.GetPositionLowerLimits()[self._arm]
        upper = self._plant.GetPositionUpperLimits()[self._arm]
        self.lower, self.upper = lower, upper
        self.edge_step = float(edge_step)

    @property
    def padding(self) -> float:
        """Current robot-environment padding [m]."""
        return self._padding

    def set_padding(self, padding: float) -> None:
        """Change the robot-environment padding [m] (e.g. less for the final approach)."""
        if padding < 0:
            raise CollisionSetupError(f"padding must be >= 0 m, got {padding}")
        self._checker.SetPaddingAllRobotEnvironmentPairs(float(padding))
        self._padding = float(padding)

    @contextlib.contextmanager
    def padded(self, padding: float) -> Iterator[None]:
        """Check with ``padding`` [m] inside the ``with`` block, then restore the previous."""
        previous = self._padding
        self.set_padding(padding)
        try:
            yield
        finally:
            self.set_padding(previous)

    @property
    def drake_checker(self) -> SceneGraphCollisionChecker:
        """The underlying Drake checker (full plant configurations)."""
        return self._checker

    def set_finger_opening(self, width: float) -> None:
        """Hold the fingers at ``width`` [m] (each finger at half) for later checks."""
        if len(self._fingers):
            self._q_template[self._fingers] = 0.5 * float(width)

    def full_q(self, q: np.ndarray) -> np.ndarray:
        """The plant configuration for arm joints ``q`` (6,)."""
        out = self._q_template.copy()
        out[self._arm] = q
        return out

    def in_limits(self, q: np.ndarray) -> bool:
        q = np.asarray(q)
        return bool(np.all(q >= self.lower - 1e-12) and np.all(q <= self.upper + 1e-12))

    def config_free(self, q: np.ndarray) -> bool:
        """True if ``q`` (6,) is inside the joint limits and collision-free."""
        return self.in_limits(q) and bool(self._checker.CheckConfigCollisionFree(self.full_q(q)))

    def configs_free(self, Q: np.ndarray) -> np.ndarray:
        """(N,) bools for configurations Q (N,6), checked in parallel where Drake can."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        full = [self.full_q(q) for q in Q]
        free = np.asarray(self._checker.CheckConfigsCollisionFree(full), dtype=bool)
        inside = np.all((Q >= self.lower - 1e-12) & (Q <= self.upper + 1e-12), axis=1)
        return free & inside

    def edge_free(self, qa: np.ndarray, qb: np.ndarray) -> bool:
        """True if the straight joint-space segment qa -> qb is free at ``edge_step``."""
        return bool(self._checker.CheckEdgeCollisionFree(self.full_q(qa), self.full_q(qb)))

    def edges_free(self, pairs: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
        """(N,) bools for several edges, in parallel where Drake can."""
        edges = [(self.full_q(a), self.full_q(b)) for a, b in pairs]
        return np.asarray(self._checker.CheckEdgesCollisionFree(edges), dtype=bool)

    def clearance(self, q: np.ndarray) -> float:
        """Smallest signed distance [m] from the robot to anything (padding not subtracted)."""
        c = self._checker.CalcRobotClearance(self.full_q(q), 1.0)
        d = c.distances()
        return float(d.min()) if len(d) else float("inf")

    # Environment from perception.
    def set_perceived_boxes(self, centres: np.ndarray, sizes: np.ndarray) -> int:
        """Replace the perceived obstacles by axis-aligned boxes in W; returns the count."""
        self._checker.RemoveAllAddedCollisionShapes(PERCEIVED)
        centres = np.asarray(centres, dtype=float).reshape(-1, 3)
        sizes = np.asarray(sizes, dtype=float).reshape(-1, 3)
        if len(centres) != len(sizes):
            raise CollisionSetupError(f"{len(centres)} box centres but {len(sizes)} sizes")
        world = self._plant.world_body()
        for c, s in zip(centres, sizes, strict=True):
            self._checker.AddCollisionShapeToBody(PERCEIVED, world, Box(*s), RigidTransform(c))
        return len(centres)

    def set_perceived_points(
        self,
        points_W: np.ndarray,
        voxel: float = 0.02,
        exclude: np.ndarray | None = None,
        min_points: int = 2,
    ) -> int:
        """Perceived obstacles from a point cloud (N,3) in W: voxels of ``voxel`` m with at least
        ``min_points`` points. ``exclude`` (N,) bool drops points (the object to be grasped).
        Returns the number of boxes."""
        P = np.asarray(points_W, dtype=float).reshape(-1, 3)
        if exclude is not None:
            ex = np.asarray(exclude, dtype=bool)
            if ex.shape != (len(P),):
                raise CollisionSetupError(f"exclude must have shape ({len(P)},), got {ex.shape}")
            P = P[~ex]
        return self.set_perceived_boxes(*voxelize(P, voxel, min_points))

    def clear_perceived(self) -> None:
        self._checker.RemoveAllAddedCollisionShapes(PERCEIVED)

    # A grasped object.
    def attach(self, shape: Shape, X_BO: RigidTransform, body_name: str = "gripper_base") -> None:
        """Carry ``shape`` rigidly on the gripper body (pose X_BO in that body's frame)."""
        self._checker.RemoveAllAddedCollisionShapes(ATTACHED)
        body = self._plant.GetBodyByName(body_name)
        if not self._checker.AddCollisionShapeToBody(ATTACHED, body, shape, X_BO):
            raise CollisionSetupError(f"could not attach a shape to {body_name!r}")

    def detach(self) -> None:
        self._checker.RemoveAllAddedCollisionShapes(ATTACHED)
