"""One factory builds the station diagram from a :class:`Scenario`.

Exported ports (names are stable API):
  inputs:  ``arm.desired_state`` (12: q [rad], v [rad/s]), ``gripper.command`` (1: opening [m]),
           ``arm.desired_acceleration`` (6 [rad/s^2], optional: the inverse-dynamics
           feed-forward, zero when left unconnected; wire an executor's
           ``arm_desired_acceleration`` to it)
  outputs: ``arm.measured_state`` (12), ``gripper.measured_width`` (1) [m],
           ``gripper.measured_force`` (1) [N per finger], ``gripper.state`` (4),
           ``<camera>.rgb_image``, ``<camera>.depth_image`` (depth32F [m], noisy if the
           camera's noise model is on), ``<camera>.depth_image_ideal``, ``<camera>.X_WC``
           (camera pose, RigidTransform), and for data generation and evaluation only
           ``<camera>.label_image``, ``body_poses`` (all bodies' X_WB), ``contact_results``,
           ``query_object`` and ``plant_state``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams, Role, SceneGraph
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import ProcessModelDirectives
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex, RigidBody
from pydrake.systems.framework import Context, Diagram, DiagramBuilder

from perception.grasps.gripper import GRIPPER_PRESETS, GripperSpec
from station.arm_control import ARM_JOINTS, ARM_URL, ReferenceAcceleration, make_arm_controller
from station.cameras import add_camera, add_camera_housing
from station.depth_noise import DepthNoiseSystem
from station.errors import ScenarioError
from station.gripper_model import (
    LEFT_JOINT,
    RIGHT_JOINT,
    GripperCommandInterpolator,
    GripperSensor,
    add_gripper,
)
from station.mover import HandGrip, Mover, MoverDriver, add_mover
from station.objects.geometry import ObjectGeometry, add_object_to_plant
from station.objects.library import CATEGORIES, make_object
from station.objects.mesh_import import mesh_object
from station.paths import make_parser
from station.scenario import (
    CameraSpec,
    MeshObject,
    ModelFileObject,
    ProceduralObject,
    Scenario,
)
from station.workspace_fit import check_workspace_fit


@dataclasses.dataclass
class StationObject:
    """An object in the station: its body, its geometry (None for user model files) and, if
    the scenario placed it, its pose; unplaced objects are dropped by the clutter generator."""

    name: str
    body: RigidBody
    geometry: ObjectGeometry | None
    X_WO: RigidTransform | None


@dataclasses.dataclass
class Station:
    """The built station: the diagram and handles into it."""

    diagram: Diagram
    plant: MultibodyPlant
    scene_graph: SceneGraph
    scenario: Scenario
    arm: ModelInstanceIndex
    gripper: ModelInstanceIndex
    gripper_spec: GripperSpec
    objects: list[StationObject]
    cameras: list[CameraSpec]
    meshcat: Meshcat | None = None
    visualizer: MeshcatVisualizer | None = None
    mover: Mover | None = None
    mover_driver: MoverDriver | None = None
    hand_grip: HandGrip | None = None

    def plant_context(self, root: Context) -> Context:
        """The plant's context inside a context of the whole diagram."""
        return self.plant.GetMyContextFromRoot(root)

    def object_names(self) -> list[str]:
        return [o.name for o in self.objects]

    def hold_inputs(
        self, root: Context, q: np.ndarray | None = None, width: float | None = None
    ) -> None:
        """Fix the station's inputs to hold the arm at ``q`` (default: initial q) and the
        gripper at ``width`` [m] (default: initial width): an idle cell. ``root``: a root
        context of the station diagram or of a diagram that contains it."""
        q = np.asarray(self.scenario.arm.initial_q if q is None else q, dtype=float)
        w = initial_width(self) if width is None else float(width)
        ctx = self.diagram.GetMyMutableContextFromRoot(root)
        self.diagram.GetInputPort("arm.desired_state").FixValue(ctx, np.r_[q, np.zeros(6)])
        self.diagram.GetInputPort("gripper.command").FixValue(ctx, [w])


def initial_width(station: Station) -> float:
    """The gripper opening at t = 0 [m]."""
    return _initial_width(station.scenario, station.gripper_spec)


def _initial_width(scenario: Scenario, spec: GripperSpec) -> float:
    w = scenario.gripper.initial_width
    return spec.max_opening if w is None else spec.clamp_width(w)


def gripper_spec_of(scenario: Scenario) -> GripperSpec:
    try:
        return GRIPPER_PRESETS[scenario.gripper.preset]()
    except KeyError:
        raise ScenarioError(
            f"gripper.preset {scenario.gripper.preset!r} is not known; valid: "
            f"{', '.join(sorted(GRIPPER_PRESETS))}"
        ) from None


def gripper_speed_of(scenario: Scenario, spec: GripperSpec) -> float:
    """The gripper's closing speed [m/s]: the scenario's, else its preset's default."""
    speed = scenario.gripper.speed
    return float(spec.default_speed if speed is None else speed)


def gripper_force_limit_of(scenario: Scenario, spec: GripperSpec) -> float:
    """The gripper's force limit per finger [N]: the scenario's, else its preset's."""
    f_lim = scenario.gripper.force_limit
    return float(spec.force_limit if f_lim is None else f_lim)


def make_object_geometries(
    scenario: Scenario, base_dir: Path | None = None
) -> list[tuple[ObjectGeometry | ModelFileObject, RigidTransform | None]]:
    """Expand the scenario's object list: procedural objects drawn from the scenario's seed
    (one generator, in list order), meshes imported. Returns (geometry or model spec, X_WO)."""
    rng = np.random.default_rng(scenario.random_seed)
    counts: dict[str, int] = {}
    out: list = []

    def unique(base: str) -> str:
        k = counts.get(base, 0)
        counts[base] = k + 1
        return f"{base}_{k}"

    for spec in scenario.objects:
        X = None if spec.X_WO is None else spec.X_WO.GetDeterministicValue()
        if isinstance(spec, ProceduralObject):
            for _ in range(spec.count):
                out.append((make_object(spec.category, unique(spec.category), rng), X))
        elif isinstance(spec, MeshObject):
            path = Path(spec.file)
            if not path.is_absolute() and base_dir is not None:
                path = base_dir / path
            name = spec.name or unique(path.stem)
            seed = int(rng.integers(2**31))
            out.append(
                (mesh_object(name, path, spec.scale, spec.density, spec.collision, seed=seed), X)
            )
        elif isinstance(spec, ModelFileObject):
            out.append((spec, X))
    pool = sorted(scenario.clutter.categories or CATEGORIES)
    for _ in range(scenario.clutter.random_objects):
        category = pool[int(rng.integers(len(pool)))]
        out.append((make_object(category, unique(category), rng), None))
    return out


def add_cell(
    plant: MultibodyPlant,
    parser,
    scenario: Scenario,
) -> tuple[ModelInstanceIndex, ModelInstanceIndex, GripperSpec]:
    """Add the scenario's fixtures (model directives), the arm welded at ``arm.X_WB`` and the
    gripper welded to ``tool0`` to an unfinalized plant. Returns (arm, gripper, spec)."""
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
    gripper = add_gripper(
        plant,
        spec,
        gripper_force_limit_of(scenario, spec),
        scenario.gripper.kp,
        scenario.gripper.kd,
    )
    plant.WeldFrames(
        plant.GetFrameByName("tool0", arm), plant.GetFrameByName("gripper_base", gripper)
    )
    return arm, gripper, spec


def make_station(
    scenario: Scenario,
    meshcat: Meshcat | None = None,
    cameras: bool = True,
    base_dir: Path | None = None,
) -> Station:
    """Build the station diagram for ``scenario``.

    Args:
      meshcat: if given, a MeshcatVisualizer publishes the illustration geometry to it.
      cameras: False leaves the RGBD sensors out (fast physics-only runs).
      base_dir: where relative mesh paths in the scenario are looked up.
    """
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(scenario.plant_config, builder)
    plant.set_name("plant")
    parser = make_parser(plant)
    arm, gripper, spec = add_cell(plant, parser, scenario)

    objects: list[StationObject] = []
    items = make_object_geometries(scenario, base_dir)
    check_workspace_fit(
        scenario.clutter.region,
        [
            (item.name, item.aabb()[1] - item.aabb()[0])
            for item, X in items
            if X is None and isinstance(item, ObjectGeometry)
        ],
    )
    for item, X in items:
        if isinstance(item, ModelFileObject):
            objects.append(_add_model_file_object(plant, scene_graph, parser, item, X))
        else:
            instance = plant.AddModelInstance(item.name)
            body = add_object_to_plant(plant, item, instance)
            objects.append(StationObject(item.name, body, item, X))
    mover = _add_scenario_mover(plant, scenario, objects)
    camera_specs = list(scenario.cameras) if cameras else []
    for c in camera_specs:
        add_camera_housing(plant, c)
    plant.Finalize()

    for joint_name, q0 in zip(ARM_JOINTS, scenario.arm.initial_q, strict=True):
        plant.GetJointByName(joint_name, arm).set_default_angle(q0)
    w0 = _initial_width(scenario, spec)
    for joint_name in (LEFT_JOINT, RIGHT_JOINT):
        plant.GetJointByName(joint_name, gripper).set_default_translation(0.5 * w0)
    for o in objects:
        if o.X_WO is not None:
            plant.SetDefaultFloatingBaseBodyPose(o.body, o.X_WO)

    # Arm: inverse dynamics + PD on the desired state.
    controller = builder.AddSystem(
        make_arm_controller(spec, scenario.arm.kp, scenario.arm.ki, scenario.arm.kd)
    )
    builder.Connect(plant.get_state_output_port(arm), controller.GetInputPort("estimated_state"))
    builder.Connect(
        controller.GetOutputPort("generalized_force"), plant.get_actuation_input_port(arm)
    )
    builder.ExportInput(controller.GetInputPort("desired_state"), "arm.desired_state")
    reference = builder.AddSystem(ReferenceAcceleration(len(ARM_JOINTS)))
    reference.set_name("arm_reference_acceleration")
    builder.Connect(
        reference.GetOutputPort("acceleration"), controller.GetInputPort("desired_acceleration")
    )
    builder.ExportInput(reference.GetInputPort("desired_acceleration"), "arm.desired_acceleration")
    builder.ExportOutput(plant.get_state_output_port(arm), "arm.measured_state")

    # Gripper: rate-limited set point into the plant's implicit PD actuators.
    speed = gripper_speed_of(scenario, spec)
    interp = builder.AddSystem(
        GripperCommandInterpolator(
            spec, speed, plant.time_step(), w0, scenario.gripper.open_from_fingers
        )
    )
    interp.set_name("gripper_command_interpolator")
    builder.Connect(
        interp.GetOutputPort("desired_state"), plant.get_desired_state_input_port(gripper)
    )
    builder.ExportInput(interp.GetInputPort("command"), "gripper.command")
    sensor = builder.AddSystem(GripperSensor())
    sensor.set_name("gripper_sensor")
    builder.Connect(plant.get_state_output_port(gripper), sensor.GetInputPort("state"))
    builder.Connect(sensor.GetOutputPort("measured_width"), interp.GetInputPort("measured_width"))
    builder.Connect(
        plant.get_net_actuation_output_port(gripper), sensor.GetInputPort("net_actuation")
    )
    builder.ExportOutput(sensor.GetOutputPort("measured_width"), "gripper.measured_width")
    builder.ExportOutput(sensor.GetOutputPort("measured_force"), "gripper.measured_force")
    builder.ExportOutput(plant.get_state_output_port(gripper), "gripper.state")

    driver = None
    if mover is not None:
        driver = builder.AddSystem(MoverDriver(mover.config, scenario.random_seed))
        driver.set_name("mover_driver")
        builder.Connect(
            driver.GetOutputPort("desired_state"),
            plant.get_desired_state_input_port(mover.instance),
        )
    grip = None
    if mover is not None and mover.kind == "handover":
        grip = builder.AddSystem(HandGrip(mover))
        grip.set_name("hand_grip")
        builder.Connect(plant.get_body_poses_output_port(), grip.GetInputPort("body_poses"))
        builder.Connect(
            plant.get_body_spatial_velocities_output_port(),
            grip.GetInputPort("body_spatial_velocities"),
        )
        builder.Connect(
            grip.GetOutputPort("spatial_forces"), plant.get_applied_spatial_force_input_port()
        )
    for c in camera_specs:
        rgbd = add_camera(builder, plant, scene_graph, c)
        builder.ExportOutput(rgbd.color_image_output_port(), f"{c.name}.rgb_image")
        builder.ExportOutput(rgbd.depth_image_32F_output_port(), f"{c.name}.depth_image_ideal")
        if c.depth_noise.enabled:
            noise = builder.AddSystem(
                DepthNoiseSystem(c.width, c.height, c.depth_noise, scenario.random_seed)
            )
            noise.set_name(f"{c.name}_depth_noise")
            builder.Connect(rgbd.depth_image_32F_output_port(), noise.get_input_port(0))
            builder.ExportOutput(noise.get_output_port(0), f"{c.name}.depth_image")
        else:
            builder.ExportOutput(rgbd.depth_image_32F_output_port(), f"{c.name}.depth_image")
        if c.label_image:
            builder.ExportOutput(rgbd.label_image_output_port(), f"{c.name}.label_image")
        builder.ExportOutput(rgbd.body_pose_in_world_output_port(), f"{c.name}.X_WC")

    builder.ExportOutput(plant.get_body_poses_output_port(), "body_poses")
    builder.ExportOutput(plant.get_contact_results_output_port(), "contact_results")
    builder.ExportOutput(plant.get_state_output_port(), "plant_state")
    builder.ExportOutput(scene_graph.get_query_output_port(), "query_object")

    visualizer = None
    if meshcat is not None:
        params = MeshcatVisualizerParams()
        params.role = Role.kIllustration
        params.publish_period = 1.0 / scenario.visualization_fps
        visualizer = MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat, params)

    diagram = builder.Build()
    diagram.set_name("pickstation")
    return Station(
        diagram,
        plant,
        scene_graph,
        scenario,
        arm,
        gripper,
        spec,
        objects,
        camera_specs,
        meshcat,
        visualizer,
        mover,
        driver,
        grip,
    )


def _add_scenario_mover(plant, scenario: Scenario, objects: list[StationObject]) -> Mover | None:
    if not scenario.mover.kind:
        return None
    first = objects[0]
    if first.geometry is None:
        raise ScenarioError(
            f"a {scenario.mover.kind} mover carries the scenario's first object, which must be "
            "a procedural or mesh object (not a model file)"
        )
    lo, hi = first.geometry.aabb()
    return add_mover(plant, scenario.mover, first.body, lo, hi)


def _directives(scenario: Scenario):
    from pydrake.multibody.parsing import ModelDirectives

    return ModelDirectives(directives=scenario.directives)


def _add_model_file_object(
    plant: MultibodyPlant,
    scene_graph: SceneGraph,
    parser,
    spec: ModelFileObject,
    X: RigidTransform | None,
) -> StationObject:
    try:
        if "://" in spec.file:
            instances = parser.AddModels(url=spec.file)
        else:
            if not Path(spec.file).is_file():
                raise ScenarioError(f"model file {spec.file!r} does not exist")
            instances = parser.AddModels(file_name=spec.file)
    except RuntimeError as e:
        raise ScenarioError(f"could not parse model file {spec.file!r}: {e}") from None
    bodies = [plant.get_body(b) for inst in instances for b in plant.GetBodyIndices(inst)]
    if len(bodies) != 1:
        raise ScenarioError(
            f"model file {spec.file!r} must hold exactly one body, has {len(bodies)}"
        )
    _make_compliant(plant, scene_graph, bodies[0])
    name = spec.name or bodies[0].name()
    return StationObject(name, bodies[0], None, X)


def _make_compliant(plant: MultibodyPlant, scene_graph: SceneGraph, body: RigidBody) -> None:
    """Give a user body's collision geometry compliant hydroelastic contact where its file
    declares none: with point contact a box resting on the table gets one contact point and
    rocks (see the README's physics notes)."""
    from pydrake.geometry import AddCompliantHydroelasticProperties, ProximityProperties, RoleAssign

    from station.objects.geometry import OBJECT_HYDRO_MODULUS

    inspector = scene_graph.model_inspector()
    for gid in plant.GetCollisionGeometriesForBody(body):
        props = ProximityProperties(inspector.GetProximityProperties(gid))
        if props.HasProperty("hydroelastic", "compliance_type"):
            continue
        AddCompliantHydroelasticProperties(
            resolution_hint=0.01, hydroelastic_modulus=OBJECT_HYDRO_MODULUS, properties=props
        )
        scene_graph.AssignRole(plant.get_source_id(), gid, props, RoleAssign.kReplace)
