"""The trial rig: one plant per object (object, free-floating gripper, table), its contact
settings and the start-pose collision check."""

from __future__ import annotations

import contextlib
import dataclasses
import logging
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np
from pydrake.geometry import (
    AddCompliantHydroelasticProperties,
    AddContactMaterial,
    AddRigidHydroelasticProperties,
    Box,
    HalfSpace,
    ProximityProperties,
    RoleAssign,
    SceneGraph,
)
from pydrake.math import RigidTransform
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    CoulombFriction,
    MultibodyPlant,
    MultibodyPlantConfig,
)
from pydrake.multibody.tree import (
    BodyIndex,
    FixedOffsetFrame,
    JointActuatorIndex,
    ModelInstanceIndex,
    PdControllerGains,
    PrismaticJoint,
    RevoluteJoint,
    RigidBody,
    SpatialInertia,
    UnitInertia,
)
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource

from perception.grasps.gripper import GripperSpec
from station.gripper_model import LEFT_JOINT, RIGHT_JOINT, PadContact, add_gripper
from station.objects.geometry import (
    HUNT_CROSSLEY_DISSIPATION,
    OBJECT_HYDRO_MODULUS,
    ObjectGeometry,
    add_object_to_plant,
)
from station.trials.config import (
    ObjectCompliance,
    SupportShape,
    TrialConfig,
)
from station.trials.timeline import TrialPlan

MOUNT_JOINTS = ("mount_x", "mount_y", "mount_z", "mount_rx", "mount_ry", "mount_rz")
"""The free-floating gripper's six joints: TCP displacement along W x, y, z from the
pre-grasp pose [m], then rotations about the TCP's own x, y, z axes [rad]."""

STIFF_POINT_CONTACT = 1.0e7
"""Point-contact stiffness of objects and of the gripper's rigid parts with point-contact
pads [N/m]: far stiffer than a pad point, so the pad's rubber sets the squeeze."""


@dataclasses.dataclass
class RigSlot:
    """Handles of one trial's copy in the batch plant."""

    gripper: ModelInstanceIndex
    object_body: RigidBody
    left: RigidBody
    right: RigidBody
    left_joint: Any
    right_joint: Any
    order: list[int]  # desired-state index per actuator of the gripper instance
    bodies: list[RigidBody]
    mount_origin: FixedOffsetFrame
    mount_axes: FixedOffsetFrame
    source: TrajectorySource | None = None


def _add_table(
    plant: MultibodyPlant,
    name: str,
    size: tuple[float, float, float],
    X_WB: RigidTransform,
    friction: float,
    compliant: bool = False,
) -> None:
    """A static box on the world body: rigid, or compliant like the objects (10 MPa)."""
    props = ProximityProperties()
    AddContactMaterial(
        dissipation=HUNT_CROSSLEY_DISSIPATION,
        friction=CoulombFriction(friction, friction),
        properties=props,
    )
    if compliant:
        AddCompliantHydroelasticProperties(
            resolution_hint=1.0, hydroelastic_modulus=OBJECT_HYDRO_MODULUS, properties=props
        )
    else:
        AddRigidHydroelasticProperties(resolution_hint=1.0, properties=props)
    plant.RegisterCollisionGeometry(plant.world_body(), X_WB, Box(*size), name, props)


def _add_half_space(plant: MultibodyPlant, friction: float) -> None:
    """The rigid hydroelastic half space z <= 0 of W on the world body."""
    props = ProximityProperties()
    AddContactMaterial(
        dissipation=HUNT_CROSSLEY_DISSIPATION,
        friction=CoulombFriction(friction, friction),
        properties=props,
    )
    AddRigidHydroelasticProperties(resolution_hint=1.0, properties=props)
    plant.RegisterCollisionGeometry(
        plant.world_body(), RigidTransform(), HalfSpace(), "table", props
    )


@contextlib.contextmanager
def no_half_space_warning() -> Iterator[None]:
    """Drake warns (once, when a diagram with a rigid half space is built) that rigid half
    spaces take no part in deformable contact; the trial has no deformable bodies, so the
    line would only mislead. Drops just that message from the ``drake`` logger."""
    drake_log = logging.getLogger("drake")
    quiet = _DropMessage("not currently supported for deformable contact")
    drake_log.addFilter(quiet)
    try:
        yield
    finally:
        drake_log.removeFilter(quiet)


class _DropMessage(logging.Filter):
    """Drops log records whose message contains ``text``."""

    def __init__(self, text: str):
        super().__init__()
        self._text = text

    def filter(self, record: logging.LogRecord) -> bool:
        return self._text not in record.getMessage()


def _adapt_contact(
    plant: MultibodyPlant, scene_graph: SceneGraph, body: RigidBody, config: TrialConfig
) -> None:
    """Fit an object's collision geometry to the trial's contact model.

    ``object_compliance="rigid"``: compliant hydroelastic geometry becomes rigid
    hydroelastic (spheres, which have none, stay point contact). Point-contact pads: every
    geometry gets ``STIFF_POINT_CONTACT`` (Drake's default derives one from the penetration
    allowance and the plant's masses: about 1e3 N/m here, which let the pads sink 7 mm into
    a wooden block)."""
    rigid = config.physics.object_compliance == ObjectCompliance.RIGID
    points = config.physics.pad_contact == PadContact.POINTS
    inspector = scene_graph.model_inspector()
    for gid in plant.GetCollisionGeometriesForBody(body):
        props = ProximityProperties(inspector.GetProximityProperties(gid))
        changed = False
        if rigid and props.HasProperty("hydroelastic", "compliance_type"):
            for name in ("compliance_type", "hydroelastic_modulus", "resolution_hint"):
                if props.HasProperty("hydroelastic", name):
                    props.RemoveProperty("hydroelastic", name)
            AddRigidHydroelasticProperties(resolution_hint=0.01, properties=props)
            changed = True
        if points:
            if props.HasProperty("material", "point_contact_stiffness"):
                props.UpdateProperty("material", "point_contact_stiffness", STIFF_POINT_CONTACT)
            else:
                props.AddProperty("material", "point_contact_stiffness", STIFF_POINT_CONTACT)
            changed = True
        if changed:
            scene_graph.AssignRole(plant.get_source_id(), gid, props, RoleAssign.kReplace)


def _small_inertia(mass: float = 0.01) -> SpatialInertia:
    return SpatialInertia(mass, np.zeros(3), UnitInertia(1e-4, 1e-4, 1e-4))


def _add_mount(
    plant: MultibodyPlant,
    instance: ModelInstanceIndex,
    config: TrialConfig,
) -> tuple[FixedOffsetFrame, FixedOffsetFrame]:
    """Hang ``gripper_base`` of ``instance`` from the world by the six mount joints.

    Returns the frames that place the mount: ``mount_origin`` (its pose in W is the
    pre-grasp TCP position) and ``mount_tcp_axes`` (its rotation is the TCP's at the
    pre-grasp; the revolute joints act about its axes). Both are context parameters, set
    per trial (``_Rig.reset``)."""
    world = plant.world_frame()
    origin = plant.AddFrame(FixedOffsetFrame("mount_origin", world, RigidTransform(), instance))
    parent = origin
    axes_frame = origin
    links = [plant.AddRigidBody(f"mount_link{i}", instance, _small_inertia()) for i in range(5)]
    children = [lk.body_frame() for lk in links]
    tcp = plant.GetFrameByName("tcp", instance)
    children.append(tcp)
    axes = np.eye(3)
    for i, name in enumerate(MOUNT_JOINTS):
        child = children[i]
        if i < 3:
            joint = plant.AddJoint(PrismaticJoint(name, parent, child, axes[i], -10.0, 10.0, 0.0))
            gains = PdControllerGains(p=config.physics.mount_kp, d=config.physics.mount_kd)
        else:
            if i == 3:
                # Rotational joints act about the TCP axes at the pre-grasp orientation.
                parent = axes_frame = plant.AddFrame(
                    FixedOffsetFrame("mount_tcp_axes", parent, RigidTransform(), instance)
                )
            joint = plant.AddJoint(RevoluteJoint(name, parent, child, axes[i - 3], 0.0))
            gains = PdControllerGains(p=config.physics.mount_kp_rot, d=config.physics.mount_kd_rot)
        actuator = plant.AddJointActuator(f"{name}_actuator", joint)
        actuator.set_controller_gains(gains)
        parent = child if i != 5 else parent
    return origin, axes_frame


def _friction_override(geometry: ObjectGeometry, friction: float | None) -> ObjectGeometry:
    return geometry if friction is None else dataclasses.replace(geometry, friction=friction)


def _plant_config(config: TrialConfig) -> MultibodyPlantConfig:
    return MultibodyPlantConfig(
        time_step=config.physics.time_step,
        contact_model=config.physics.contact_model,
        discrete_contact_approximation="sap",
        sap_near_rigid_threshold=config.physics.near_rigid_threshold,
        # Outputs are read twice a trial: compute them then, not at every step.
        use_sampled_output_ports=False,
    )


@dataclasses.dataclass
class RigScene:
    """A built batch: plant, diagram handles and per-slot bodies."""

    builder_plant: MultibodyPlant
    scene_graph: SceneGraph
    slots: list[RigSlot]
    offsets: list[np.ndarray]
    body_of_geometry: dict[Any, int]


def build_scene(
    builder: DiagramBuilder,
    geometry: ObjectGeometry,
    X_WO: np.ndarray,
    obstacles: Sequence[tuple[ObjectGeometry, np.ndarray]],
    spec: GripperSpec,
    num_slots: int,
    config: TrialConfig,
) -> RigScene:
    plant, scene_graph = AddMultibodyPlant(_plant_config(config), builder)
    if spec_pad := config.physics.pad_friction:
        spec = dataclasses.replace(spec, pad_friction=spec_pad)
    geometry = _friction_override(geometry, config.physics.object_friction)
    slots, offsets = [], []
    for k in range(num_slots):
        offset = np.array([k * config.physics.slot_spacing, 0.0, 0.0])
        offsets.append(offset)
        shift = np.eye(4)
        shift[:3, 3] = offset
        obj_inst = plant.AddModelInstance(f"object_{k}")
        body = add_object_to_plant(plant, geometry, obj_inst)
        _adapt_contact(plant, scene_graph, body, config)
        X = shift @ X_WO
        plant.SetDefaultFloatingBaseBodyPose(body, RigidTransform(X))
        if config.physics.support_plane and config.physics.support_shape == SupportShape.BOX:
            s = config.physics.table_size
            _add_table(
                plant,
                f"table_{k}",
                (s, s, 0.05),
                RigidTransform([X[0, 3], X[1, 3], -0.025]),
                config.physics.table_friction,
                compliant=config.physics.object_compliance == ObjectCompliance.RIGID,
            )
        for j, (og, X_WB) in enumerate(obstacles):
            inst = plant.AddModelInstance(f"obstacle_{k}_{j}")
            ob = add_object_to_plant(plant, og, inst)
            _adapt_contact(plant, scene_graph, ob, config)
            plant.WeldFrames(plant.world_frame(), ob.body_frame(), RigidTransform(shift @ X_WB))
        gi = add_gripper(
            plant,
            spec,
            config.protocol.force_limit,
            config.physics.finger_kp,
            config.physics.finger_kd,
            f"gripper_{k}",
            config.physics.pad_contact,
            tuple(config.physics.pad_grid),
            config.pad_stiffness_for(spec),
        )
        origin, axes_frame = _add_mount(plant, gi, config)
        plant.set_gravity_enabled(gi, False)
        slots.append(
            RigSlot(
                gi,
                body,
                plant.GetBodyByName("left_finger", gi),
                plant.GetBodyByName("right_finger", gi),
                plant.GetJointByName(LEFT_JOINT, gi),
                plant.GetJointByName(RIGHT_JOINT, gi),
                [],
                [],
                origin,
                axes_frame,
            )
        )
    if config.physics.support_plane and config.physics.support_shape == SupportShape.HALF_SPACE:
        _add_half_space(plant, config.physics.table_friction)  # one plane z = 0 under every slot
    if not config.physics.gravity:
        plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, 0.0])
    plant.Finalize()
    names = [*MOUNT_JOINTS, LEFT_JOINT, RIGHT_JOINT]
    for slot in slots:
        order = []
        for a in plant.GetJointActuatorIndices(slot.gripper):
            order.append(
                names.index(plant.get_joint_actuator(JointActuatorIndex(a)).joint().name())
            )
        slot.order = order
        slot.bodies = [plant.get_body(b) for b in plant.GetBodyIndices(slot.gripper)] + [
            slot.object_body
        ]
    body_of_geometry = {
        gid: int(b)
        for b in range(plant.num_bodies())
        for gid in plant.GetCollisionGeometriesForBody(plant.get_body(BodyIndex(b)))
    }
    return RigScene(plant, scene_graph, slots, offsets, body_of_geometry)


# --------------------------------------------------------------------------- start check


def start_collisions(
    geometry: ObjectGeometry,
    X_WO: np.ndarray,
    obstacles: Sequence[tuple[ObjectGeometry, np.ndarray]],
    spec: GripperSpec,
    plans: Sequence[TrialPlan],
    config: TrialConfig,
) -> np.ndarray:
    """(N,) True where the open gripper at the pre-grasp pose penetrates anything by more
    than ``config.criteria.start_tolerance`` (signed distance, one geometry-only plant)."""
    if not plans:
        return np.zeros(0, dtype=bool)
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(time_step=0.0), builder)
    body = add_object_to_plant(plant, geometry, plant.AddModelInstance("object"))
    plant.WeldFrames(plant.world_frame(), body.body_frame(), RigidTransform(X_WO))
    if config.physics.support_plane:
        s = config.physics.table_size
        _add_table(
            plant, "table", (s, s, 0.05), RigidTransform([X_WO[0, 3], X_WO[1, 3], -0.025]), 0.5
        )
    for j, (og, X_WB) in enumerate(obstacles):
        ob = add_object_to_plant(plant, og, plant.AddModelInstance(f"obstacle_{j}"))
        plant.WeldFrames(plant.world_frame(), ob.body_frame(), RigidTransform(X_WB))
    gi = add_gripper(plant, spec, None, name="gripper")
    plant.Finalize()
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    pctx = plant.GetMyMutableContextFromRoot(ctx)
    sgctx = scene_graph.GetMyContextFromRoot(ctx)
    base = plant.GetBodyByName("gripper_base", gi)
    gripper_geoms = set()
    for b in plant.GetBodyIndices(gi):
        gripper_geoms.update(plant.GetCollisionGeometriesForBody(plant.get_body(b)))
    X_TB = np.linalg.inv(spec.X_BT())
    left, right = plant.GetJointByName(LEFT_JOINT, gi), plant.GetJointByName(RIGHT_JOINT, gi)
    out = np.zeros(len(plans), dtype=bool)
    for i, plan in enumerate(plans):
        X_WT = plan.X_WT_grasp.copy()
        X_WT[:3, 3] = plan.p_WT_start
        plant.SetFreeBodyPose(pctx, base, RigidTransform(X_WT @ X_TB))
        left.set_translation(pctx, 0.5 * plan.open_width)
        right.set_translation(pctx, 0.5 * plan.open_width)
        query = scene_graph.get_query_output_port().Eval(sgctx)
        for pair in query.ComputeSignedDistancePairwiseClosestPoints(0.0):
            if (pair.id_A in gripper_geoms) != (pair.id_B in gripper_geoms):
                if pair.distance < -config.criteria.start_tolerance:
                    out[i] = True
                    break
    return out
