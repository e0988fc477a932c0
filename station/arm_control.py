"""Joint-level tracking control of the arm: inverse dynamics with PD (and optional I) terms."""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import SpatialInertia, UnitInertia
from pydrake.systems.controllers import InverseDynamicsController

from perception.gripper import GripperSpec
from station.paths import make_parser

ARM_URL = "package://pickstation/ur5e/ur5e.urdf"
ARM_JOINTS = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)


def make_controller_plant(gripper: GripperSpec | None) -> MultibodyPlant:
    """A continuous plant of the arm alone, welded at its base, with the gripper's mass
    lumped into one rigid body on ``tool0``: the model the inverse-dynamics controller uses."""
    plant = MultibodyPlant(0.0)
    parser = make_parser(plant)
    (arm,) = parser.AddModels(url=ARM_URL)
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base_link", arm))
    if gripper is not None:
        com = np.array([0.0, 0.0, 0.5 * gripper.fingertip_offset])
        L, W, D = gripper.fingertip_offset, gripper.body_width, gripper.body_depth
        G = UnitInertia.SolidBox(D, W, L)
        M = SpatialInertia(gripper.mass, np.zeros(3), G).Shift(-com)
        body = plant.AddRigidBody("gripper_lumped", arm, M)
        plant.WeldFrames(plant.GetFrameByName("tool0", arm), body.body_frame(), RigidTransform())
    plant.Finalize()
    return plant


def make_arm_controller(
    gripper: GripperSpec | None, kp: list[float], ki: list[float], kd: list[float]
) -> InverseDynamicsController:
    """An InverseDynamicsController (ports: estimated_state, desired_state, generalized_force)."""
    plant = make_controller_plant(gripper)
    controller = InverseDynamicsController(
        plant, np.asarray(kp), np.asarray(ki), np.asarray(kd), has_reference_acceleration=False
    )
    controller.set_name("arm_controller")
    return controller
