"""The planner's model of the cell: what the robot may know without perception.

A Drake ``RobotDiagram`` (plant + scene graph only) holding the fixtures of a scenario (table,
bin, camera post: the scenario's model directives), the arm and the gripper. Objects are not in
it: a planner learns about them from a point cloud (``planning.ArmCollisionChecker``'s
perceived obstacles), or, in tests and data generation, from ``known_objects``.
"""

from __future__ import annotations

import dataclasses

from pydrake.math import RigidTransform
from pydrake.multibody.parsing import ProcessModelDirectives
from pydrake.multibody.tree import ModelInstanceIndex
from pydrake.planning import RobotDiagram, RobotDiagramBuilder

from perception.gripper import GripperSpec
from station.arm_control import ARM_JOINTS, ARM_URL
from station.errors import ScenarioError
from station.gripper_model import LEFT_JOINT, RIGHT_JOINT, add_gripper
from station.object_geometry import ObjectGeometry, add_object_to_plant
from station.paths import make_parser
from station.scenario import Scenario
from station.station_builder import _directives, gripper_spec_of


@dataclasses.dataclass
class PlanningModel:
    """A RobotDiagram of the cell and the handles a planner needs.

    arm_position_indices: where the 6 arm joints sit in the plant's q; finger_position_indices:
    the 2 finger joints (each at half the opening).
    """

    diagram: RobotDiagram
    arm: ModelInstanceIndex
    gripper: ModelInstanceIndex
    gripper_spec: GripperSpec
    arm_position_indices: list[int]
    finger_position_indices: list[int]


def make_planning_model(
    scenario: Scenario, known_objects: list[tuple[ObjectGeometry, RigidTransform]] | None = None
) -> PlanningModel:
    """Build the planner's model of ``scenario``'s cell; ``known_objects`` are welded in at
    their poses (for tests and ground-truth baselines, not for a perception pipeline)."""
    builder = RobotDiagramBuilder(time_step=0.0)
    plant = builder.plant()
    parser = make_parser(plant, builder.scene_graph())
    if scenario.directives:
        try:
            ProcessModelDirectives(_directives(scenario), plant, parser)
        except RuntimeError as e:
            raise ScenarioError(f"model directives: {e}") from None
    (arm,) = parser.AddModels(url=ARM_URL)
    plant.WeldFrames(
        plant.world_frame(),
        plant.GetFrameByName("base_link", arm),
        scenario.arm.X_WB.GetDeterministicValue(),
    )
    spec = gripper_spec_of(scenario)
    gripper = add_gripper(plant, spec, scenario.gripper.force_limit)
    plant.WeldFrames(
        plant.GetFrameByName("tool0", arm), plant.GetFrameByName("gripper_base", gripper)
    )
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
    return PlanningModel(diagram, arm, gripper, spec, arm_idx, finger_idx)
