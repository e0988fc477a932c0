"""Numeric inverse kinematics through Drake's ``InverseKinematics`` (SNOPT or IPOPT), for what
the closed form cannot do: pose tolerances, an approach cone instead of a full orientation,
a minimum distance to the environment, robots other than the UR5e."""

from __future__ import annotations

import dataclasses
import enum
import time

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.plant import MultibodyPlant
from pydrake.solvers import Solve
from pydrake.systems.framework import Context

from planning.errors import InvalidInputError
from planning.kinematics.inputs import pose_matrix


class NumericIKStatus(enum.Enum):
    SUCCESS = "success"
    INVALID_INPUT = "invalid input"
    INFEASIBLE = "the solver found no configuration meeting every constraint"


@dataclasses.dataclass(frozen=True)
class NumericIKOptions:
    """Constraints of a numeric IK query.

    position_tolerance: box half-width around the target position [m].
    orientation_tolerance: angle between the frame's and the target's orientation [rad];
    ignored when ``approach_cone`` is set.
    approach_cone: if set, only the frame's x axis (the approach direction, grasp convention)
    must lie within this angle [rad] of the target's x axis; rotation about it is free.
    min_distance: if set, every robot-environment distance must be at least this [m] (needs
    a plant connected to a scene graph and a context from its diagram).
    """

    position_tolerance: float = 1e-4
    orientation_tolerance: float = 1e-3
    approach_cone: float | None = None
    min_distance: float | None = None

    def __post_init__(self) -> None:
        if not self.position_tolerance >= 0 or not self.orientation_tolerance >= 0:
            raise InvalidInputError("NumericIKOptions tolerances must be >= 0")
        if self.approach_cone is not None and not 0 <= self.approach_cone <= np.pi:
            raise InvalidInputError(
                f"approach_cone must be in [0, pi] rad, got {self.approach_cone}"
            )


@dataclasses.dataclass
class NumericIKResult:
    """q: the arm joints (6,) (NaN unless SUCCESS); q_full: all plant positions."""

    status: NumericIKStatus
    q: np.ndarray
    q_full: np.ndarray
    solver: str = ""
    time_s: float = 0.0
    message: str = ""

    @property
    def success(self) -> bool:
        return self.status is NumericIKStatus.SUCCESS


def solve_ik_numeric(
    plant: MultibodyPlant,
    X_WT: np.ndarray | RigidTransform,
    q_seed: np.ndarray,
    arm_position_indices: list[int],
    frame_name: str = "tcp",
    options: NumericIKOptions = NumericIKOptions(),
    plant_context: Context | None = None,
) -> NumericIKResult:
    """Arm joints placing frame ``frame_name`` at ``X_WT`` (in the plant's world), near
    ``q_seed``; positions other than the arm's stay as they are in ``plant_context`` (or the
    plant's defaults)."""
    t0 = time.perf_counter()
    idx = np.asarray(arm_position_indices, dtype=int)
    seed = np.asarray(q_seed, dtype=float).reshape(-1)
    nan = np.full(len(idx), np.nan)
    if seed.shape != idx.shape or not np.all(np.isfinite(seed)):
        return NumericIKResult(
            NumericIKStatus.INVALID_INPUT,
            nan,
            np.array([]),
            message=f"q_seed must be {len(idx)} finite numbers, got {seed}",
        )
    if not plant.HasFrameNamed(frame_name):
        return NumericIKResult(
            NumericIKStatus.INVALID_INPUT,
            nan,
            np.array([]),
            message=f"no frame named {frame_name!r} in the plant",
        )
    try:
        X = RigidTransform(pose_matrix(X_WT, "X_WT"))
    except InvalidInputError as exc:
        return NumericIKResult(NumericIKStatus.INVALID_INPUT, nan, np.array([]), message=str(exc))
    if plant_context is None:
        if options.min_distance is not None:
            return NumericIKResult(
                NumericIKStatus.INVALID_INPUT,
                nan,
                np.array([]),
                message="min_distance needs a plant_context from a diagram with a scene graph",
            )
        ik = InverseKinematics(plant)
        base = plant.GetPositions(plant.CreateDefaultContext())
    else:
        ik = InverseKinematics(plant, plant_context)
        base = plant.GetPositions(plant_context)
    frame = plant.GetFrameByName(frame_name)
    tol = options.position_tolerance
    p = X.translation()
    ik.AddPositionConstraint(frame, np.zeros(3), plant.world_frame(), p - tol, p + tol)
    if options.approach_cone is not None:
        ik.AddAngleBetweenVectorsConstraint(
            plant.world_frame(),
            X.rotation().col(0),
            frame,
            [1.0, 0.0, 0.0],
            0.0,
            options.approach_cone,
        )
    else:
        ik.AddOrientationConstraint(
            plant.world_frame(),
            X.rotation(),
            frame,
            RotationMatrix(),
            options.orientation_tolerance,
        )
    if options.min_distance is not None:
        ik.AddMinimumDistanceLowerBoundConstraint(options.min_distance)
    prog = ik.get_mutable_prog()
    q = ik.q()
    guess = base.copy()
    guess[idx] = seed
    others = np.setdiff1d(np.arange(len(base)), idx)
    for i in others:
        prog.AddBoundingBoxConstraint(base[i], base[i], q[i])
    prog.AddQuadraticErrorCost(np.eye(len(idx)), seed, q[idx])
    result = Solve(prog, guess)
    solver = result.get_solver_id().name()
    if not result.is_success():
        return NumericIKResult(
            NumericIKStatus.INFEASIBLE,
            nan,
            result.GetSolution(q),
            solver,
            time.perf_counter() - t0,
            str(result.get_solution_result()),
        )
    sol = result.GetSolution(q)
    return NumericIKResult(NumericIKStatus.SUCCESS, sol[idx], sol, solver, time.perf_counter() - t0)
