"""Inverse dynamics from a Drake plant, for torque-limited time parameterization."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import MultibodyForces

from planning.errors import InvalidInputError


def drake_inverse_dynamics(
    plant: MultibodyPlant,
) -> Callable[[NDArray, NDArray, NDArray], NDArray[np.float64]]:
    """tau(q, qd, qdd) [N m] of a finalized plant whose positions are exactly the arm's joints
    (e.g. the station's controller plant: the arm with the gripper's mass on ``tool0``),
    gravity included."""
    if not plant.is_finalized():
        raise InvalidInputError("the plant must be finalized")
    n = plant.num_positions()
    if plant.num_velocities() != n:
        raise InvalidInputError(
            "the plant must have as many velocities as positions (no free bodies)"
        )
    ctx = plant.CreateDefaultContext()
    forces = MultibodyForces(plant)

    def tau(q: NDArray, qd: NDArray, qdd: NDArray) -> NDArray[np.float64]:
        plant.SetPositions(ctx, np.asarray(q, dtype=float))
        plant.SetVelocities(ctx, np.asarray(qd, dtype=float))
        plant.CalcForceElementsContribution(ctx, forces)  # gravity and joint damping
        return plant.CalcInverseDynamics(ctx, np.asarray(qdd, dtype=float), forces)

    return tau
