"""Joint-level tracking control of the arm: inverse dynamics with PD (and optional I) terms."""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import SpatialInertia, UnitInertia
from pydrake.systems.controllers import InverseDynamicsController
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from perception.grasps.gripper import GripperSpec
from planning.system_lifetime import weak_callback
from station.errors import SimulationError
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


class ReferenceAcceleration(LeafSystem):
    """The controller's feed-forward acceleration: its input ``desired_acceleration``
    (n, rad/s^2) when connected or fixed, else zeros (output ``acceleration``, n).

    Lets the station take an executor's acceleration without requiring it: with the input
    left unconnected the controller behaves exactly as one without a reference acceleration.
    """

    __slots__ = ()

    def __init__(self, n: int) -> None:
        super().__init__()
        self._n = n
        self.DeclareVectorInputPort("desired_acceleration", n)
        self.DeclareVectorOutputPort("acceleration", n, weak_callback(self._calc))

    def _calc(self, context: Context, out: BasicVector) -> None:
        port = self.get_input_port(0)
        if port.HasValue(context):
            a = port.Eval(context)
            if not np.all(np.isfinite(a)):
                raise SimulationError(f"arm.desired_acceleration must be finite, got {a}")
            out.SetFromVector(a)
        else:
            out.SetFromVector(np.zeros(self._n))


def make_arm_controller(
    gripper: GripperSpec | None, kp: list[float], ki: list[float], kd: list[float]
) -> InverseDynamicsController:
    """An InverseDynamicsController with a reference acceleration (ports: estimated_state,
    desired_state, desired_acceleration, generalized_force)."""
    plant = make_controller_plant(gripper)
    controller = InverseDynamicsController(
        plant, np.asarray(kp), np.asarray(ki), np.asarray(kd), has_reference_acceleration=True
    )
    controller.set_name("arm_controller")
    return controller


def model_fk_errors(n: int = 1000, seed: int = 0) -> tuple[float, float]:
    """The arm model's tool0 pose against the UR5e DH forward kinematics (planning's
    ``fk_base_link``) over ``n`` random configurations inside the joint limits (q3 in
    [-pi, pi], the others in [-2 pi, 2 pi]).

    Returns (largest position error [m], largest rotation error [rad], the angle of
    R_model^T R_dh).
    """
    from planning.kinematics import fk_base_link

    plant = make_controller_plant(None)
    ctx = plant.CreateDefaultContext()
    base, tool = plant.GetFrameByName("base_link"), plant.GetFrameByName("tool0")
    rng = np.random.default_rng(seed)
    lim = np.array([2 * np.pi, 2 * np.pi, np.pi, 2 * np.pi, 2 * np.pi, 2 * np.pi])
    pos, rot = 0.0, 0.0
    for _ in range(n):
        q = rng.uniform(-lim, lim)
        plant.SetPositions(ctx, q)
        X = plant.CalcRelativeTransform(ctx, base, tool).GetAsMatrix4()
        D = fk_base_link(q)
        pos = max(pos, float(np.abs(X[:3, 3] - D[:3, 3]).max()))
        cos = (np.trace(X[:3, :3].T @ D[:3, :3]) - 1.0) / 2.0
        rot = max(rot, float(np.arccos(np.clip(cos, -1.0, 1.0))))
    return pos, rot
