"""The planner's model of the cell: what the robot may know without perception.

A Drake ``RobotDiagram`` (plant + scene graph only) holding the fixtures of a scenario (table,
bin, camera post: the scenario's model directives), the arm and the gripper. Objects are not in
it: a planner learns about them from a point cloud (``planning.ArmCollisionChecker``'s
perceived obstacles), or, in tests and data generation, from ``known_objects``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.tree import ModelInstanceIndex, SpatialInertia
from pydrake.planning import RobotDiagram, RobotDiagramBuilder

from perception.grasps.gripper import GripperSpec
from planning.collision import ArmCollisionChecker
from planning.kinematics.arm_model import UR5eArm
from station.arm_control import ARM_JOINTS
from station.gripper_model import LEFT_JOINT, RIGHT_JOINT
from station.objects.geometry import ObjectGeometry, add_object_to_plant
from station.paths import make_parser
from station.scenario import Scenario
from station.station_builder import add_cell

CARRIED_BODY = "carried_object"
FINGER_BODIES = ("left_finger", "right_finger")


@dataclasses.dataclass
class PlanningModel:
    """A RobotDiagram of the cell and the handles a planner needs.

    arm_position_indices: where the 6 arm joints sit in the plant's q; finger_position_indices:
    the 2 finger joints (each at half the opening). The gripper instance has a massless body
    ``CARRIED_BODY`` welded at the TCP frame (no geometry): the checker attaches a grasped
    object there, in TCP coordinates, with paddings of its own.
    """

    diagram: RobotDiagram
    arm: ModelInstanceIndex
    gripper: ModelInstanceIndex
    gripper_spec: GripperSpec
    arm_position_indices: list[int]
    finger_position_indices: list[int]
    X_WB: np.ndarray

    def collision_checker(
        self, padding: float = 0.01, edge_step: float = 0.01, self_padding: float = 0.005
    ) -> ArmCollisionChecker:
        """A checker of the arm and gripper against the cell, fingers fully open; paddings
        [m] to the environment and between robot bodies (see ``ArmCollisionChecker``)."""
        return ArmCollisionChecker(
            self.diagram,
            [self.arm, self.gripper],
            self.arm_position_indices,
            self.finger_position_indices,
            finger_opening=self.gripper_spec.max_opening,
            padding=padding,
            self_padding=self_padding,
            edge_step=edge_step,
            carry_body=CARRIED_BODY,
            touch_bodies=FINGER_BODIES,
        )

    def ur5e_arm(self) -> UR5eArm:
        """The closed-form kinematics of this arm, with the gripper TCP as its tool."""
        return UR5eArm(X_WB=self.X_WB, X_6T=self.gripper_spec.X_BT())


def make_planning_model(
    scenario: Scenario, known_objects: list[tuple[ObjectGeometry, RigidTransform]] | None = None
) -> PlanningModel:
    """Build the planner's model of ``scenario``'s cell; ``known_objects`` are welded in at
    their poses (for tests and ground-truth baselines, not for a perception pipeline)."""
    builder = RobotDiagramBuilder(time_step=0.0)
    plant = builder.plant()
    parser = make_parser(plant, builder.scene_graph())
    arm, gripper, spec = add_cell(plant, parser, scenario)
    carried = plant.AddRigidBody(CARRIED_BODY, gripper, SpatialInertia.Zero())
    plant.WeldFrames(plant.GetFrameByName("tcp", gripper), carried.body_frame())
    for geometry, X_WO in known_objects or []:
        instance = plant.AddModelInstance(geometry.name)
        body = add_object_to_plant(plant, geometry, instance)
        plant.WeldFrames(plant.world_frame(), body.body_frame(), X_WO)
    plant.Finalize()
    arm_idx = [plant.GetJointByName(n, arm).position_start() for n in ARM_JOINTS]
    finger_idx = [
        plant.GetJointByName(n, gripper).position_start() for n in (LEFT_JOINT, RIGHT_JOINT)
    ]
    diagram = builder.Build()
    X_WB = scenario.arm.X_WB.GetDeterministicValue().GetAsMatrix4()
    return PlanningModel(diagram, arm, gripper, spec, arm_idx, finger_idx, X_WB)
