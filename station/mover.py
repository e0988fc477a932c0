"""Movers for closed-loop grasping: a conveyor belt or a handing-over "hand" that carries the
scenario's first object through the cell (``Scenario.mover``, :class:`MoverConfig`).

Both are bodies on prismatic joints driven by the plant's implicit PD actuators toward the
desired state of a :class:`MoverDriver` (a function of time only, so trials repeat):

- conveyor: a belt 3.2 m long, top at z = 0, on one joint along ``direction``; the object
  rests on it and moves with it by friction (the belt behaves as a belt's surface does: it
  reaches 1 m behind the object and 2.2 m ahead). It starts ``start_time`` after the episode
  and ramps to ``speed`` at 0.5 m/s^2. The static bed under it (``models/scene/
  conveyor_bed.sdf``, in the scenario's directives) is what the planner sees.
- handover: a hand without geometry on three prismatic joints (x, y, z) holding the object's
  centre through a compliant grip (:class:`HandGrip`); it wanders in a seeded random walk
  (a new velocity of at most ``speed`` every ``walk_period``, velocities interpolated, so
  accelerations stay below 2 speed / walk_period) that turns back at ``walk_radius`` from
  ``start``. :func:`release` opens the grip.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import (
    AddCompliantHydroelasticProperties,
    AddContactMaterial,
    Box,
    ProximityProperties,
)
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.math import SpatialForce, SpatialVelocity
from pydrake.multibody.plant import CoulombFriction, ExternallyAppliedSpatialForce, MultibodyPlant
from pydrake.multibody.tree import (
    BodyIndex,
    FixedOffsetFrame,
    ModelInstanceIndex,
    PdControllerGains,
    PrismaticJoint,
    RigidBody,
    SpatialInertia,
    UnitInertia,
)
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from planning.system_lifetime import weak_callback
from station.errors import ScenarioError
from station.mover_config import MoverConfig

BELT_LENGTH = 3.2  # [m]
BELT_BEHIND = 1.0  # belt length behind the object's start [m]
BELT_THICKNESS = 0.03  # [m]
BELT_MASS = 20.0  # [kg]
BELT_RAMP = 0.5  # belt acceleration to its speed [m/s^2]
HAND_LINK_MASS = 0.3  # [kg] per prismatic link
WALK_KNOTS = 400  # random-walk knots precomputed (400 x walk_period of motion)


@dataclasses.dataclass
class Mover:
    """A mover in a station's plant: its config, model instance, joints (actuator order),
    its moving body, the carried object's body, and for a handover the grip point G in the
    object's frame O (the centre of its bounding box)."""

    config: MoverConfig
    instance: ModelInstanceIndex
    joints: list[PrismaticJoint]
    body: RigidBody
    carried: RigidBody
    X_OG: RigidTransform | None = None
    bottom_z: float = 0.0  # the carried object's lowest point in its frame O [m]

    @property
    def kind(self) -> str:
        return self.config.kind


def _belt_frame(cfg: MoverConfig) -> RigidTransform:
    d = np.asarray(cfg.direction, float)
    d = d / np.linalg.norm(d)
    yaw = math.atan2(d[1], d[0])
    start = np.asarray(cfg.start, float)
    centre = start + d * (0.5 * BELT_LENGTH - BELT_BEHIND)
    return RigidTransform(RotationMatrix.MakeZRotation(yaw), [*centre, -0.5 * BELT_THICKNESS])


def add_mover(
    plant: MultibodyPlant, cfg: MoverConfig, carried: RigidBody, lo: np.ndarray, hi: np.ndarray
) -> Mover:
    """Add ``cfg``'s mover to an unfinalized ``plant``; ``carried`` is the object's body and
    ``lo``, ``hi`` (3,) the corners of its bounding box in its frame O [m]."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    instance = plant.AddModelInstance(cfg.kind)
    if cfg.kind == "conveyor":
        inertia = SpatialInertia.SolidBoxWithMass(
            BELT_MASS, BELT_LENGTH, cfg.belt_width, BELT_THICKNESS
        )
        belt = plant.AddRigidBody("belt", instance, inertia)
        box = Box(BELT_LENGTH, cfg.belt_width, BELT_THICKNESS)
        props = ProximityProperties()
        AddCompliantHydroelasticProperties(0.02, 1e7, props)
        AddContactMaterial(
            friction=CoulombFriction(cfg.belt_friction, cfg.belt_friction), properties=props
        )
        props.AddProperty("material", "relaxation_time", 0.03)
        plant.RegisterCollisionGeometry(belt, RigidTransform(), box, "belt_collision", props)
        plant.RegisterVisualGeometry(
            belt, RigidTransform(), box, "belt_visual", np.array([0.15, 0.15, 0.17, 1.0])
        )
        F = plant.AddFrame(FixedOffsetFrame("belt_rail", plant.world_frame(), _belt_frame(cfg)))
        joint = plant.AddJoint(
            PrismaticJoint("belt_travel", F, belt.body_frame(), [1.0, 0.0, 0.0], damping=0.0)
        )
        _actuate(plant, joint, kp=5e4, kd=2e4, effort=5e3)
        return Mover(cfg, instance, [joint], belt, carried, bottom_z=float(lo[2]))
    if cfg.kind == "handover":
        parent = plant.AddFrame(
            FixedOffsetFrame("hand_origin", plant.world_frame(), RigidTransform(cfg.start))
        )
        link_inertia = SpatialInertia(HAND_LINK_MASS, np.zeros(3), UnitInertia.SolidSphere(0.02))
        joints = []
        body = None
        for k, axis in enumerate(("x", "y", "z")):
            body = plant.AddRigidBody(f"hand_{axis}", instance, link_inertia)
            unit = np.eye(3)[k]
            joint = plant.AddJoint(
                PrismaticJoint(f"hand_{axis}", parent, body.body_frame(), unit, damping=0.0)
            )
            # kp: 1 mm sag under gravity for the whole chain and a 0.5 kg object.
            _actuate(plant, joint, kp=2e4, kd=4e2, effort=500.0)
            joints.append(joint)
            parent = body.body_frame()
        X_OG = RigidTransform(0.5 * (lo + hi))
        return Mover(cfg, instance, joints, body, carried, X_OG, float(lo[2]))
    raise ScenarioError(f"mover.kind {cfg.kind!r} has no mover to add")


def _actuate(plant: MultibodyPlant, joint, *, kp: float, kd: float, effort: float) -> None:
    act = plant.AddJointActuator(f"{joint.name()}_drive", joint, effort)
    act.set_controller_gains(PdControllerGains(p=kp, d=kd))


def walk_velocities(cfg: MoverConfig, seed: int) -> np.ndarray:
    """(WALK_KNOTS, 3) knot velocities of the handover walk [m/s] (seeded; each at most
    ``speed``; a knot that would leave ``walk_radius`` heads back toward ``start``)."""
    rng = np.random.default_rng([seed, 7321])
    p = np.zeros(3)
    out = np.zeros((WALK_KNOTS, 3))
    v_prev = np.zeros(3)
    for k in range(1, WALK_KNOTS):
        u = rng.normal(size=3)
        u *= cfg.speed * rng.uniform() ** (1 / 3) / max(np.linalg.norm(u), 1e-12)
        nxt = p + 0.5 * (v_prev + u) * cfg.walk_period
        if np.linalg.norm(nxt) > cfg.walk_radius:
            u = -p / max(np.linalg.norm(p), 1e-12) * np.linalg.norm(u)
            nxt = p + 0.5 * (v_prev + u) * cfg.walk_period
        out[k] = u
        p, v_prev = nxt, u
    return out


class MoverDriver(LeafSystem):
    """The mover's desired joint state as a function of time only (see the module
    docstring). Output ``desired_state``: [q (k), v (k)] of the mover's joints [m, m/s];
    ``t_start``: the simulated time the motion starts (set per episode with
    :meth:`set_start`)."""

    __slots__ = ()  # see planning.system_lifetime

    def __init__(self, cfg: MoverConfig, seed: int) -> None:
        super().__init__()
        self._cfg = cfg
        self._k = 1 if cfg.kind == "conveyor" else 3
        self._knots = walk_velocities(cfg, seed) if cfg.kind == "handover" else None
        if self._knots is not None:
            # position at each knot: the trapezoid sums of the velocities before it (once,
            # not at every plant step)
            steps = 0.5 * cfg.walk_period * (self._knots[:-1] + self._knots[1:])
            self._knot_p = np.vstack([np.zeros(3), np.cumsum(steps, axis=0)])
        self._t0 = self.DeclareNumericParameter(BasicVector([cfg.start_time]))
        self.DeclareVectorOutputPort("desired_state", 2 * self._k, weak_callback(self._calc))

    def set_start(self, context: Context, t_start: float) -> None:
        """Start the motion at simulated time ``t_start`` [s] (plus ``start_time``)."""
        context.get_mutable_numeric_parameter(0).SetAtIndex(0, t_start + self._cfg.start_time)

    def state_at(self, t: float, t_start: float) -> tuple[np.ndarray, np.ndarray]:
        """(q, v) of the mover's joints at time ``t`` for a motion starting at ``t_start``."""
        s = max(0.0, t - t_start)
        if self._knots is None:
            v_max, a = self._cfg.speed, BELT_RAMP
            t_ramp = v_max / a if a > 0 else 0.0
            if s < t_ramp:
                return np.array([0.5 * a * s * s]), np.array([a * s])
            return np.array([0.5 * a * t_ramp**2 + v_max * (s - t_ramp)]), np.array([v_max])
        T = self._cfg.walk_period
        k = min(int(s / T), WALK_KNOTS - 2)
        u = min(s / T - k, 1.0)
        knots = self._knots
        p_k = self._knot_p[k]
        v = (1 - u) * knots[k] + u * knots[k + 1]
        p = p_k + T * (u * knots[k] + 0.5 * u * u * (knots[k + 1] - knots[k]))
        return p, v

    def _calc(self, context: Context, out: BasicVector) -> None:
        q, v = self.state_at(context.get_time(), float(context.get_numeric_parameter(0)[0]))
        out.SetFromVector(np.concatenate([q, v]))


class HandGrip(LeafSystem):
    """The handover hand's compliant grip: a spring-damper in W between the hand and the
    object's grip point G (translation) and toward the object's starting orientation carried
    by the hand (rotation, as a rotation vector: no gimbal singularity), applied to the
    object as an external spatial force. Stiffnesses from the object's mass m and smallest
    moment of inertia I: k = m w^2, c = 2 m w (and I w^2, 2 I w) with w = ``grip_frequency``;
    an explicit force in the discrete step, so w dt stays small (0.15 at 3 ms).

    Inputs ``body_poses``, ``body_spatial_velocities`` (the plant's); output
    ``spatial_forces`` (list of ExternallyAppliedSpatialForce). Discrete state [released,
    reference yaw]: :func:`release` sets the first, :func:`place_carried` the second.
    """

    __slots__ = ()  # see planning.system_lifetime

    def __init__(self, mover: Mover) -> None:
        super().__init__()
        cfg = mover.config
        self._hand = int(mover.body.index())
        self._obj = int(mover.carried.index())
        self._p_OG = np.asarray(mover.X_OG.translation(), float)
        w = cfg.grip_frequency
        m = mover.carried.default_mass()
        inertia = float(
            np.min(mover.carried.default_rotational_inertia().CalcPrincipalMomentsOfInertia())
        )
        self._k, self._c = m * w * w, 2.0 * m * w
        self._kr, self._cr = inertia * w * w, 2.0 * inertia * w
        self._state = self.DeclareDiscreteState(2)
        self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self.DeclareAbstractInputPort(
            "body_spatial_velocities", AbstractValue.Make([SpatialVelocity()])
        )
        self.DeclareAbstractOutputPort(
            "spatial_forces",
            lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            weak_callback(self._calc),
            {self.all_input_ports_ticket(), self.xd_ticket()},
        )

    def _calc(self, context: Context, out: AbstractValue) -> None:
        released, yaw = context.get_discrete_state(self._state).get_value()
        if released > 0.5:
            out.set_value([])
            return
        X = self.GetInputPort("body_poses").Eval(context)
        V = self.GetInputPort("body_spatial_velocities").Eval(context)
        X_WO, X_WH = X[self._obj], X[self._hand]
        V_WO, V_WH = V[self._obj], V[self._hand]
        R_WO = X_WO.rotation().matrix()
        r = R_WO @ self._p_OG
        p_WG = X_WO.translation() + r
        v_WG = V_WO.translational() + np.cross(V_WO.rotational(), r)
        f = -self._k * (p_WG - X_WH.translation()) - self._c * (v_WG - V_WH.translational())
        R_ref = RotationMatrix.MakeZRotation(yaw).matrix()
        e = RotationMatrix(R_WO @ R_ref.T).ToAngleAxis()
        tau = -self._kr * e.angle() * e.axis() - self._cr * V_WO.rotational()
        F = ExternallyAppliedSpatialForce()
        F.body_index = BodyIndex(self._obj)
        F.p_BoBq_B = self._p_OG
        F.F_Bq_W = SpatialForce(tau, f)
        out.set_value([F])


def place_carried(station, root: Context, yaw: float) -> None:
    """Put the station's carried object where its mover holds it at the start, turned by
    ``yaw`` about z [rad]: conveyor: upright on the belt at ``start`` (its bottom at z = 0);
    handover: its grip point at the hand (which then holds that orientation)."""
    mover, plant = station.mover, station.plant
    pc = plant.GetMyMutableContextFromRoot(root)
    R = RotationMatrix(RollPitchYaw(0.0, 0.0, yaw))
    if mover.kind == "conveyor":
        x, y = mover.config.start
        X = RigidTransform(R, [x, y, 0.0005 - mover.bottom_z])
    else:
        p_OG = mover.X_OG.translation()
        X = RigidTransform(R, np.asarray(mover.config.start, float) - R.multiply(p_OG))
        grip = station.hand_grip.GetMyMutableContextFromRoot(root)
        grip.get_mutable_discrete_state(0).SetFromVector([0.0, yaw])
    plant.SetFreeBodyPose(pc, mover.carried, X)
    for j in mover.joints:
        j.set_translation(pc, 0.0)


def release(station, root: Context) -> None:
    """Open the handover hand's grip (no-op for a conveyor)."""
    if station.hand_grip is None:
        return
    ctx = station.hand_grip.GetMyMutableContextFromRoot(root)
    x = ctx.get_discrete_state(0).get_value().copy()
    x[0] = 1.0
    ctx.get_mutable_discrete_state(0).SetFromVector(x)


def grip_released(station, root: Context) -> bool:
    """Whether the handover grip is open (a conveyor never grips)."""
    if station.hand_grip is None:
        return True
    return bool(station.hand_grip.GetMyContextFromRoot(root).get_discrete_state(0)[0] > 0.5)
