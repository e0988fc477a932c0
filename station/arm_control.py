"""Joint-level tracking control of the arm: inverse dynamics with PD (and optional I) terms."""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import SpatialInertia, UnitInertia
from pydrake.systems.controllers import InverseDynamics, InverseDynamicsController
from pydrake.systems.framework import BasicVector, Context, Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import MatrixGain, Multiplexer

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
) -> Diagram:
    """The arm's inverse-dynamics controller: tau = ID(q, v, a_ref + kp (q_d - q) +
    kd (v_d - v) [+ ki int (q_d - q) dt]) on the controller plant (arm plus lumped gripper).

    Ports (both forms): inputs ``estimated_state`` (2n), ``desired_state`` (2n),
    ``desired_acceleration`` (n, rad/s^2); output ``generalized_force`` (n, N m).

    With every ``ki`` zero it is stateless (a gain into Drake's InverseDynamics): the same
    torques as Drake's InverseDynamicsController, without the PID's integrator, whose
    continuous state would make the simulator integrate between the plant's discrete steps
    and evaluate every system upstream of the controller at each integrator stage. With an
    integral gain it is Drake's InverseDynamicsController.
    """
    plant = make_controller_plant(gripper)
    kp_, ki_, kd_ = (np.asarray(k, dtype=float) for k in (kp, ki, kd))
    if np.any(ki_ != 0.0):
        controller = InverseDynamicsController(
            plant, kp_, ki_, kd_, has_reference_acceleration=True
        )
        controller.set_name("arm_controller")
        return controller
    return StatelessArmController(plant, kp_, kd_)


class StatelessArmController(Diagram):
    """tau = ID(q, v, a_ref + Kp (q_d - q) + Kd (v_d - v)) with no state: a matrix gain into
    Drake's InverseDynamics on ``plant`` (which it keeps alive). Ports as
    :func:`make_arm_controller`'s."""

    __slots__ = ()  # see planning.system_lifetime: lets a deleted diagram be freed

    def __init__(self, plant: MultibodyPlant, kp: np.ndarray, kd: np.ndarray) -> None:
        super().__init__()
        self._plant = plant  # InverseDynamics holds a bare pointer to it
        n = plant.num_velocities()
        builder = DiagramBuilder()
        mux = builder.AddSystem(Multiplexer([2 * n, 2 * n, n]))
        mux.set_name("pd_inputs")
        Kp, Kd, eye = np.diag(kp), np.diag(kd), np.eye(n)
        # [x; x_d; a_ref] -> a_ref + Kp (q_d - q) + Kd (v_d - v)
        gain = builder.AddSystem(MatrixGain(np.hstack([-Kp, -Kd, Kp, Kd, eye])))
        gain.set_name("pd_acceleration")
        inverse = builder.AddSystem(InverseDynamics(plant, InverseDynamics.kInverseDynamics))
        inverse.set_name("inverse_dynamics")
        builder.Connect(mux.get_output_port(0), gain.get_input_port(0))
        builder.Connect(gain.get_output_port(0), inverse.get_input_port_desired_acceleration())
        builder.ConnectInput(
            builder.ExportInput(mux.get_input_port(0), "estimated_state"),
            inverse.get_input_port_estimated_state(),
        )
        builder.ExportInput(mux.get_input_port(1), "desired_state")
        builder.ExportInput(mux.get_input_port(2), "desired_acceleration")
        builder.ExportOutput(inverse.get_output_port_generalized_force(), "generalized_force")
        builder.BuildInto(self)
        self.set_name("arm_controller")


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
