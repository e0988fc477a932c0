"""Simulated grasp trials in Drake, the GPNet protocol.

A free-floating gripper (the station's gripper model, generated from a ``GripperSpec``) starts
at the pre-grasp pose ``approach_distance`` back along the grasp's approach axis, moves in
along it, closes with its force limit, lifts, then shakes. A trial succeeds when the object is
still held between both fingers and lifted at the end.

Frames and conventions: grasps follow graspnetAPI (rotation columns x = approach, y =
closing; the jaws close on the line through t + depth * x, and the fingertips reach ``depth``
past it), so the gripper's ``tcp`` frame (the pad centre) is placed at
``t + (2 depth - pad_length / 2) x`` with the grasp's rotation
(``perception.grasps.gripper_geometry.tcp_poses``, where the label box model puts the
fingers). World W is z up; the support plane has
its top at z = 0. SI units throughout.

The gripper is "free floating": its ``gripper_base`` hangs from the world through six joints
(prismatic x, y, z along W, then revolute about the TCP's x, y, z axes, all zero at the
pre-grasp pose) driven by SAP's implicit PD actuators, which track a smooth TCP trajectory.
Gravity is off for the gripper model instance (a perfectly gravity-compensated arm); the
object feels gravity.

Contact (the defaults): each finger pad is a 3 x 3 grid of point contacts whose springs add
up to the pad's rubber (5 MPa, 22 x 37.5 mm, 7 mm thick: 5.9e5 N/m), with the pad's
friction; the object is compliant hydroelastic (10 MPa, as in the station) on a rigid
half-space table; fingers, housing and objects are stiff (1e7 N/m) against the pad points.
``TrialConfig.reference()`` is the slower high-fidelity trial: the station's compliant
hydroelastic pads at the station's 2 ms step.

Speed: one plant (object, gripper, table) is built per object and reused for every grasp
(the mount's frames are context parameters and the set points a ``TrajectorySource``
trajectory, both reset per trial; a test checks a reused plant gives bit-identical results).
``TrialConfig.batch_size`` trials can share one plant, each copy ``slot_spacing`` metres from
the others, so nothing in one slot touches another (outcomes as one by one; states agree to
solver tolerance, not bit for bit). Start-pose collisions are found before simulating, with a
signed-distance query in a geometry-only plant, and those trials are not simulated.

Evidence behind the settings (2-core development machine; trials per second of process CPU
time, pinned with ``taskset -c 1``; "the seed-0 set" is the benchmark's 90 force-closure
labels, 30 each on a cuboid, a cylinder and a soda can, sampled with graspnetAPI's box model;
agreement = share of the simulated labels whose outcome equals the reference trial's):

- Reference (hydroelastic pads, 2 ms, close 0.25 s, lift 0.3 s): 2.5 trials/s on the seed-0
  set, 71 successes of 73 simulated (17 started in collision). Hydroelastic pads were chosen
  in the station because one point per pad let a held block slide 3-8 mm.
- Point-contact pads as a grid: 4 x 3 points at 5 ms gave 12.5 trials/s, agreement 0.945;
  3 x 3 the same agreement; 3 x 2 0.890 and 2 x 2 0.644 (edge points miss curved objects and
  26 labels dropped). Reusing the plant per object: 14.0 -> 15.8 trials/s, same outcomes.
- Shorter close (0.25 -> 0.15 s) and lift (0.3 -> 0.2 s; peak acceleration about 1.5 g,
  below the shake's): outcomes unchanged, 17.9 simulated trials/s. 7.5 and 10 ms steps were
  rejected (agreement 0.66 and 0.63: the fingers miss).
- Rigid half-space table instead of a rigid box under the compliant object: 17.9 -> 22.7
  simulated trials/s (the box's contact surface was 16% of a step), agreement 0.959. A
  compliant half space under a rigid object aborts in Drake 1.51
  (mesh_half_space_intersection.cc: "sgn(s_a) != sgn(s_b)"), so it is not offered.
- ``near_rigid_threshold`` 0 instead of Drake's 1: under the near-rigid approximation the
  100 N squeeze let the pad points creep 6.7 mm into a 50 mm wooden block in 0.8 s (final
  opening 36.6 mm; 46.5 mm at 2 ms); with 0 the opening holds at 49.6 mm and the trial
  rate rose to 28.0 simulated trials/s, agreement 0.973 (71 of 73; success agreement 0.986).
- Held out (objects and labels of seed 7, not used for any choice above): agreement 0.955
  (64 of 67; success agreement 0.985), 26.1 simulated trials/s against 3.0 for the reference.
- Batch size: per-trial cost grows with the plant (each contact's Jacobian spans all its
  velocities): 13.96 trials/s at K = 1, 12.55 at 4 and 12.16 at 8 (4 x 3 points, 5 ms), so
  the default is 1.
- Pad friction 0.2, object friction 0.2, 15 N per finger on a 1.04 kg bar: friction
  2 * 0.2 * 15 = 6 N < 10.2 N weight: dropped (a test), as Coulomb's law says.
"""

from __future__ import annotations

import contextlib
import dataclasses
import enum
import logging
import math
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
from pydrake.math import RigidTransform, RotationMatrix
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
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from perception.grasps.grasp_set import GraspSet
from perception.grasps.gripper import GripperSpec
from perception.grasps.gripper_geometry import tcp_poses
from station.errors import ScenarioError
from station.grasp_clearance import grasp_clearance
from station.gripper_model import (
    LEFT_JOINT,
    PAD_CONTACTS,
    RIGHT_JOINT,
    add_gripper,
    pad_spring_stiffness,
)
from station.objects.geometry import (
    HUNT_CROSSLEY_DISSIPATION,
    OBJECT_HYDRO_MODULUS,
    ObjectGeometry,
    add_object_to_plant,
)

MOUNT_JOINTS = ("mount_x", "mount_y", "mount_z", "mount_rx", "mount_ry", "mount_rz")
"""The free-floating gripper's six joints: TCP displacement along W x, y, z from the
pre-grasp pose [m], then rotations about the TCP's own x, y, z axes [rad]."""

CONTACT_MODELS = ("hydroelastic_with_fallback", "point")
OBJECT_COMPLIANCE = ("compliant", "rigid")
SUPPORT_SHAPES = ("half_space", "box")
STIFF_POINT_CONTACT = 1.0e7
"""Point-contact stiffness of objects and of the gripper's rigid parts with point-contact
pads [N/m]: far stiffer than a pad point, so the pad's rubber sets the squeeze."""


class TrialOutcome(enum.IntEnum):
    """How one simulated grasp trial ended."""

    SUCCESS = 0
    """The object is held between both fingers and lifted at the end of the shake."""
    DROPPED = 1
    """Both fingers held the object after closing, but it fell out during lift or shake."""
    MISSED = 2
    """When the lift began, the fingers were not both on the object (closed on nothing, on
    the table, or on one side only)."""
    START_IN_COLLISION = 3
    """At the pre-grasp pose the open gripper penetrates the object, table or an obstacle
    (signed-distance query, before simulating)."""
    UNSTABLE = 4
    """The state became non-finite, a body moved implausibly fast, or the solver failed."""


@dataclasses.dataclass(frozen=True)
class TrialConfig:
    """Parameters of a grasp trial (SI units).

    Timeline: approach (``approach_distance`` along the grasp's approach axis at an average
    ``approach_speed``, smooth start and stop), close (fingers' width set point ramps to 0
    at ``close_speed``; the lift starts ``close_time`` after closing began; the PD force
    saturates at the force limit, which is the squeeze), lift (``lift_height`` straight up
    in W over ``lift_time``, smooth), shake (``shake_duration`` at ``shake_frequency``: a
    displacement ``shake_amplitude * sin^3(2 pi f t)`` along W x and a rotation
    ``shake_angle * sin^3(2 pi f t)`` about the grasp's z axis, zero velocity at both ends
    when the duration is whole periods).

    Attributes:
      approach_distance: pre-grasp offset back along -x of the grasp [m].
      approach_speed: average approach speed [m/s].
      close_speed: closing speed of the width set point [m/s]; None = the spec's max_speed.
      close_time: time from the start of closing to the start of the lift [s].
      lift_height, lift_time: [m], [s].
      shake_amplitude: [m]; shake_angle: [rad]; shake_frequency: [Hz]; shake_duration: [s].
      open_width_margin: the fingers start open at the grasp width plus this [m], clipped to
        the gripper's max_opening; ``open_to_max`` opens them fully instead.
      force_limit: grip force per finger [N]; None = the spec's force_limit.
      time_step: plant step [s] (5 ms; the reference trial uses the station's 2 ms; 7.5 and
        10 ms changed a third of the outcomes, see the module's evidence notes).
      contact_model: ``hydroelastic_with_fallback`` (like the station) or ``point``.
      object_compliance: ``compliant``: the object is compliant hydroelastic (10 MPa, like
        the station) on a rigid table; ``rigid``: the object is rigid hydroelastic and the
        table is compliant (10 MPa), so the soft pads and the table give the contact
        patches (fewer contact polygons, faster).
      gravity: gravity on for the object (the gripper is gravity compensated).
      support_plane: a table (top at z = 0 of W) under the object.
      support_shape: ``half_space``: the table is the rigid half space z <= 0 (the cheapest
        contact with a compliant object; needs ``object_compliance="compliant"``); ``box``:
        a ``table_size`` square patch 5 cm thick, rigid, or compliant for a rigid object.
      table_size: extent in x and y of the box table [m], centred under the object; the
        start-pose check always uses such a box (signed distance to a half space is not
        supported for every shape).
      table_friction: Coulomb friction of the table.
      object_friction, pad_friction: overrides of the object's and the pads' friction; None
        keeps ``ObjectGeometry.friction`` and ``GripperSpec.pad_friction``.
      pad_contact: ``points`` (each pad a ``pad_grid`` of point contacts, rows along the
        approach, columns across the pad) or ``hydroelastic`` (a compliant 5 MPa box, as in
        the station); see ``station.gripper_model.gripper_sdf``.
      pad_stiffness: total normal stiffness of one point-contact pad [N/m]; None: the pad's
        rubber as a spring (``station.gripper_model.pad_spring_stiffness``: 5.9e5 N/m for
        the 2F-85 class).
      near_rigid_threshold: SAP's ``sap_near_rigid_threshold``. 0 (the default) gives every
        contact its own stiffness; Drake's 1.0 treats the stiff pad points as near rigid,
        and under a 100 N squeeze the pads then crept 7 mm into a wooden block in 0.8 s.
      finger_kp, finger_kd: finger PD gains [N/m], [N s/m] (implicit PD, stable at any gain;
        stiff so the force limit is reached within a few mm of squeeze).
      mount_kp, mount_kd: translational gains of the floating mount [N/m], [N s/m].
      mount_kp_rot, mount_kd_rot: rotational gains [N m/rad], [N m s/rad].
      lift_fraction: the object must have risen by this share of ``lift_height``.
      min_width: a final opening below this means the fingers closed on nothing [m].
      start_tolerance: penetration allowed at the start pose before it counts as a
        collision [m].
      max_speed: any body faster than this is UNSTABLE [m/s].
      batch_size: trials simulated together in one plant (1: per-trial cost grows with the
        plant's size; the reference uses 4).
      slot_spacing: distance between the trials' copies in one plant [m].
    """

    approach_distance: float = 0.05
    approach_speed: float = 0.5
    close_speed: float | None = None
    close_time: float = 0.15
    lift_height: float = 0.10
    lift_time: float = 0.2
    shake_amplitude: float = 0.03
    shake_angle: float = math.radians(5.0)
    shake_frequency: float = 2.0
    shake_duration: float = 0.5
    open_width_margin: float = 0.0
    open_to_max: bool = False
    force_limit: float | None = None
    time_step: float = 0.005
    contact_model: str = "hydroelastic_with_fallback"
    object_compliance: str = "compliant"
    gravity: bool = True
    support_plane: bool = True
    support_shape: str = "half_space"
    table_size: float = 1.0
    table_friction: float = 0.5
    object_friction: float | None = None
    pad_friction: float | None = None
    pad_contact: str = "points"
    pad_grid: tuple[int, int] = (3, 3)
    pad_stiffness: float | None = None
    near_rigid_threshold: float = 0.0
    finger_kp: float = 2.0e4
    finger_kd: float = 100.0
    mount_kp: float = 2.0e4
    mount_kd: float = 300.0
    mount_kp_rot: float = 200.0
    mount_kd_rot: float = 4.0
    lift_fraction: float = 0.5
    min_width: float = 0.001
    start_tolerance: float = 5.0e-4
    max_speed: float = 10.0
    batch_size: int = 1
    slot_spacing: float = 3.0

    def __post_init__(self) -> None:
        positive = (
            "approach_speed close_time lift_height lift_time shake_frequency time_step "
            "table_size table_friction finger_kp mount_kp mount_kp_rot lift_fraction "
            "max_speed slot_spacing"
        ).split()
        for name in positive:
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ScenarioError(f"TrialConfig.{name} must be a finite number > 0, got {v!r}")
        non_negative = (
            "approach_distance shake_amplitude shake_angle shake_duration open_width_margin "
            "near_rigid_threshold "
            "finger_kd mount_kd mount_kd_rot min_width start_tolerance"
        ).split()
        for name in non_negative:
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ScenarioError(f"TrialConfig.{name} must be a finite number >= 0, got {v!r}")
        for name in (
            "close_speed",
            "force_limit",
            "object_friction",
            "pad_friction",
            "pad_stiffness",
        ):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ScenarioError(f"TrialConfig.{name} must be > 0 or None, got {v!r}")
        if self.object_compliance not in OBJECT_COMPLIANCE:
            raise ScenarioError(
                f"TrialConfig.object_compliance must be one of {', '.join(OBJECT_COMPLIANCE)}, "
                f"got {self.object_compliance!r}"
            )
        if self.support_shape not in SUPPORT_SHAPES:
            raise ScenarioError(
                f"TrialConfig.support_shape must be one of {', '.join(SUPPORT_SHAPES)}, got "
                f"{self.support_shape!r}"
            )
        if self.support_shape == "half_space" and self.object_compliance != "compliant":
            raise ScenarioError(
                "TrialConfig.support_shape 'half_space' is rigid and needs "
                "object_compliance='compliant'; use support_shape='box' for a rigid object "
                "(Drake 1.51 fails on a compliant half space against a rigid mesh)"
            )
        if self.pad_contact not in PAD_CONTACTS:
            raise ScenarioError(
                f"TrialConfig.pad_contact must be one of {', '.join(PAD_CONTACTS)}, got "
                f"{self.pad_contact!r}"
            )
        grid = self.pad_grid
        if not (
            isinstance(grid, tuple)
            and len(grid) == 2
            and all(isinstance(n, (int, np.integer)) and n >= 1 for n in grid)
        ):
            raise ScenarioError(
                f"TrialConfig.pad_grid must be a tuple (rows, cols) of integers >= 1, got {grid!r}"
            )
        if self.contact_model not in CONTACT_MODELS:
            raise ScenarioError(
                f"TrialConfig.contact_model must be one of {', '.join(CONTACT_MODELS)}, got "
                f"{self.contact_model!r}"
            )
        if not (isinstance(self.batch_size, (int, np.integer)) and self.batch_size >= 1):
            raise ScenarioError(
                f"TrialConfig.batch_size must be an integer >= 1, got {self.batch_size!r}"
            )
        if self.lift_fraction > 1:
            raise ScenarioError(
                f"TrialConfig.lift_fraction must be in (0, 1], got {self.lift_fraction}"
            )
        if self.slot_spacing < self.table_size + 0.5:
            raise ScenarioError(
                "TrialConfig.slot_spacing must exceed table_size + 0.5 m so the trials' copies "
                f"cannot touch, got {self.slot_spacing} with table_size {self.table_size}"
            )

    @classmethod
    def reference(cls, **overrides: Any) -> TrialConfig:
        """The high-fidelity trial the defaults are checked against (see the module's
        evidence notes): the station's contact (compliant hydroelastic pads and objects on a
        rigid box table) at the station's 2 ms step, the longer close (0.25 s) and lift
        (0.3 s), four trials a plant; about 8x slower. Then ``overrides``."""
        return cls(
            **{
                "time_step": 0.002,
                "close_time": 0.25,
                "lift_time": 0.3,
                "pad_contact": "hydroelastic",
                "support_shape": "box",
                "batch_size": 4,
                "near_rigid_threshold": 1.0,
                **overrides,
            }
        )

    def pad_stiffness_for(self, spec: GripperSpec) -> float:
        """The point-contact pad stiffness in effect for ``spec`` [N/m]."""
        if self.pad_stiffness is not None:
            return float(self.pad_stiffness)
        return pad_spring_stiffness(spec)

    @property
    def approach_time(self) -> float:
        """Duration of the approach [s]."""
        return self.approach_distance / self.approach_speed

    @property
    def lift_start(self) -> float:
        """Time the lift begins [s]."""
        return self.approach_time + self.close_time

    @property
    def duration(self) -> float:
        """Total simulated time of a trial [s]."""
        return self.lift_start + self.lift_time + self.shake_duration


@dataclasses.dataclass(frozen=True)
class TrialResult:
    """Per-grasp results of ``run_grasp_trials`` (arrays of length N, grasp order).

    Attributes:
      outcomes: (N,) int8 ``TrialOutcome`` values.
      success: (N,) bool, outcome == SUCCESS.
      final_widths: (N,) opening between the pads at the end [m] (NaN when not simulated).
      grasp_widths: (N,) opening between the pads when the lift began [m] (NaN likewise).
      object_lift: (N,) rise of the object's origin from start to end [m] (NaN likewise).
      config: the configuration used.
      seed: the seed passed in (the trials are deterministic; it is recorded).
    """

    outcomes: np.ndarray
    success: np.ndarray
    final_widths: np.ndarray
    grasp_widths: np.ndarray
    object_lift: np.ndarray
    config: TrialConfig
    seed: int = 0

    def __len__(self) -> int:
        return len(self.outcomes)

    def counts(self) -> dict[str, int]:
        """Number of trials per outcome name."""
        return {o.name: int(np.sum(self.outcomes == o)) for o in TrialOutcome}

    def success_rate(self) -> float:
        """Share of successful trials (0 for an empty result)."""
        return float(self.success.mean()) if len(self.success) else 0.0

    def summary(self) -> str:
        """One line: trial count, success rate and the count of every outcome."""
        parts = ", ".join(f"{k.lower()} {v}" for k, v in self.counts().items() if v)
        return f"{len(self)} trials, success rate {self.success_rate():.2f} ({parts or 'none'})"


# --------------------------------------------------------------------------- helpers


def _as_matrix(X: Any, name: str) -> np.ndarray:
    if isinstance(X, RigidTransform):
        return X.GetAsMatrix4()
    M = np.asarray(X, dtype=float)
    if M.shape != (4, 4) or not np.all(np.isfinite(M)):
        raise ScenarioError(f"{name} must be a 4x4 pose or a RigidTransform, got shape {M.shape}")
    return M


def _smoothstep(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """3 s^2 - 2 s^3 and its derivative, s clipped to [0, 1]."""
    s = np.clip(s, 0.0, 1.0)
    return 3 * s**2 - 2 * s**3, 6 * s - 6 * s**2


@dataclasses.dataclass(frozen=True)
class _TrialPlan:
    """One trial's poses: TCP at the grasp, start opening (derived from a grasp)."""

    X_WT_grasp: np.ndarray  # 4x4 TCP pose at the grasp (closing line centre)
    p_WT_start: np.ndarray  # TCP position at the pre-grasp
    open_width: float  # [m]


def _plans(grasps: GraspSet, spec: GripperSpec, config: TrialConfig) -> list[_TrialPlan]:
    # The TCP (pad centre) where the label and evaluation box model puts the fingers: the
    # tips ``depth`` past the closing line; the opening from the shared clearance numbers.
    X_WT = tcp_poses(grasps, spec)
    widths = grasp_clearance(spec, config).opening(grasps.widths)
    out = []
    for i in range(len(grasps)):
        X, p = X_WT[i], X_WT[i, :3, 3]
        w = float(widths[i])
        out.append(_TrialPlan(X, p - config.approach_distance * X[:3, 0], w))
    return out


def _mount_trajectory(
    plan: _TrialPlan, config: TrialConfig, close_speed: float, order: Sequence[int]
) -> PiecewisePolynomial:
    """Set points of [q_mount (6), q_left, q_right] over the trial as a cubic Hermite spline,
    rows permuted by ``order`` (row a of the result is coordinate ``order[a]``).

    Mount coordinates are relative to the pre-grasp TCP pose: displacement in W [m] and
    rotation about the TCP axes [rad]."""
    c = config
    dt = min(0.01, c.time_step * 5)
    t = np.arange(0.0, c.duration + 0.5 * dt, dt)
    t[-1] = c.duration
    approach = plan.X_WT_grasp[:3, 0]
    q = np.zeros((8, len(t)))
    v = np.zeros((8, len(t)))
    # Approach.
    if c.approach_time > 0:
        s, ds = _smoothstep(t / c.approach_time)
        q[:3] += np.outer(approach, s * c.approach_distance)
        v[:3] += np.outer(approach, ds * c.approach_distance / c.approach_time)
    else:
        q[:3] += approach[:, None] * c.approach_distance
    # Lift straight up in W.
    s, ds = _smoothstep((t - c.lift_start) / c.lift_time)
    q[2] += c.lift_height * s
    v[2] += c.lift_height * ds / c.lift_time
    # Shake: sin^3 along W x and about the grasp's z axis (= the TCP's z).
    t0 = c.lift_start + c.lift_time
    ts = np.clip(t - t0, 0.0, c.shake_duration)
    active = (t > t0) & (t < t0 + c.shake_duration)
    w = 2 * np.pi * c.shake_frequency
    sn, cs = np.sin(w * ts), np.cos(w * ts)
    shape, dshape = sn**3, np.where(active, 3 * sn**2 * cs * w, 0.0)
    q[0] += c.shake_amplitude * shape
    v[0] += c.shake_amplitude * dshape
    q[5] += c.shake_angle * shape
    v[5] += c.shake_angle * dshape
    # Fingers: each half the width set point, ramping to 0 at the closing speed.
    closing = t >= c.approach_time
    half = 0.5 * np.maximum(plan.open_width - close_speed * (t - c.approach_time), 0.0)
    q[6] = q[7] = np.where(closing, half, 0.5 * plan.open_width)
    v[6] = v[7] = np.where(closing & (half > 0), -0.5 * close_speed, 0.0)
    rows = list(order)
    return PiecewisePolynomial.CubicHermite(t, q[rows], v[rows])


@dataclasses.dataclass
class _Slot:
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
def _no_half_space_warning() -> Iterator[None]:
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
    rigid = config.object_compliance == "rigid"
    points = config.pad_contact == "points"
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
            gains = PdControllerGains(p=config.mount_kp, d=config.mount_kd)
        else:
            if i == 3:
                # Rotational joints act about the TCP axes at the pre-grasp orientation.
                parent = axes_frame = plant.AddFrame(
                    FixedOffsetFrame("mount_tcp_axes", parent, RigidTransform(), instance)
                )
            joint = plant.AddJoint(RevoluteJoint(name, parent, child, axes[i - 3], 0.0))
            gains = PdControllerGains(p=config.mount_kp_rot, d=config.mount_kd_rot)
        actuator = plant.AddJointActuator(f"{name}_actuator", joint)
        actuator.set_controller_gains(gains)
        parent = child if i != 5 else parent
    return origin, axes_frame


def _friction_override(geometry: ObjectGeometry, friction: float | None) -> ObjectGeometry:
    return geometry if friction is None else dataclasses.replace(geometry, friction=friction)


def _plant_config(config: TrialConfig) -> MultibodyPlantConfig:
    return MultibodyPlantConfig(
        time_step=config.time_step,
        contact_model=config.contact_model,
        discrete_contact_approximation="sap",
        sap_near_rigid_threshold=config.near_rigid_threshold,
        # Outputs are read twice a trial: compute them then, not at every step.
        use_sampled_output_ports=False,
    )


@dataclasses.dataclass
class _Scene:
    """A built batch: plant, diagram handles and per-slot bodies."""

    builder_plant: MultibodyPlant
    scene_graph: SceneGraph
    slots: list[_Slot]
    offsets: list[np.ndarray]
    body_of_geometry: dict[Any, int]


def _build_scene(
    builder: DiagramBuilder,
    geometry: ObjectGeometry,
    X_WO: np.ndarray,
    obstacles: Sequence[tuple[ObjectGeometry, np.ndarray]],
    spec: GripperSpec,
    num_slots: int,
    config: TrialConfig,
) -> _Scene:
    plant, scene_graph = AddMultibodyPlant(_plant_config(config), builder)
    if spec_pad := config.pad_friction:
        spec = dataclasses.replace(spec, pad_friction=spec_pad)
    geometry = _friction_override(geometry, config.object_friction)
    slots, offsets = [], []
    for k in range(num_slots):
        offset = np.array([k * config.slot_spacing, 0.0, 0.0])
        offsets.append(offset)
        shift = np.eye(4)
        shift[:3, 3] = offset
        obj_inst = plant.AddModelInstance(f"object_{k}")
        body = add_object_to_plant(plant, geometry, obj_inst)
        _adapt_contact(plant, scene_graph, body, config)
        X = shift @ X_WO
        plant.SetDefaultFloatingBaseBodyPose(body, RigidTransform(X))
        if config.support_plane and config.support_shape == "box":
            s = config.table_size
            _add_table(
                plant,
                f"table_{k}",
                (s, s, 0.05),
                RigidTransform([X[0, 3], X[1, 3], -0.025]),
                config.table_friction,
                compliant=config.object_compliance == "rigid",
            )
        for j, (og, X_WB) in enumerate(obstacles):
            inst = plant.AddModelInstance(f"obstacle_{k}_{j}")
            ob = add_object_to_plant(plant, og, inst)
            _adapt_contact(plant, scene_graph, ob, config)
            plant.WeldFrames(plant.world_frame(), ob.body_frame(), RigidTransform(shift @ X_WB))
        gi = add_gripper(
            plant,
            spec,
            config.force_limit,
            config.finger_kp,
            config.finger_kd,
            f"gripper_{k}",
            config.pad_contact,
            config.pad_grid,
            config.pad_stiffness_for(spec),
        )
        origin, axes_frame = _add_mount(plant, gi, config)
        plant.set_gravity_enabled(gi, False)
        slots.append(
            _Slot(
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
    if config.support_plane and config.support_shape == "half_space":
        _add_half_space(plant, config.table_friction)  # one plane z = 0 under every slot
    if not config.gravity:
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
    return _Scene(plant, scene_graph, slots, offsets, body_of_geometry)


# --------------------------------------------------------------------------- start check


def _start_collisions(
    geometry: ObjectGeometry,
    X_WO: np.ndarray,
    obstacles: Sequence[tuple[ObjectGeometry, np.ndarray]],
    spec: GripperSpec,
    plans: Sequence[_TrialPlan],
    config: TrialConfig,
) -> np.ndarray:
    """(N,) True where the open gripper at the pre-grasp pose penetrates anything by more
    than ``config.start_tolerance`` (signed distance, one geometry-only plant)."""
    if not plans:
        return np.zeros(0, dtype=bool)
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(time_step=0.0), builder)
    body = add_object_to_plant(plant, geometry, plant.AddModelInstance("object"))
    plant.WeldFrames(plant.world_frame(), body.body_frame(), RigidTransform(X_WO))
    if config.support_plane:
        s = config.table_size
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
                if pair.distance < -config.start_tolerance:
                    out[i] = True
                    break
    return out


# --------------------------------------------------------------------------- simulation


@dataclasses.dataclass
class _BatchOutput:
    outcomes: np.ndarray
    final_widths: np.ndarray
    grasp_widths: np.ndarray
    object_lift: np.ndarray


def _touching(plant: MultibodyPlant, pctx, scene: _Scene) -> np.ndarray:
    """(K, 2) whether the left / right finger of each slot touches that slot's object."""
    results = plant.get_contact_results_output_port().Eval(pctx)
    pairs: set[tuple[int, int]] = set()
    for i in range(results.num_point_pair_contacts()):
        info = results.point_pair_contact_info(i)
        a, b = int(info.bodyA_index()), int(info.bodyB_index())
        pairs.add((min(a, b), max(a, b)))
    for i in range(results.num_hydroelastic_contacts()):
        surface = results.hydroelastic_contact_info(i).contact_surface()
        a, b = scene.body_of_geometry[surface.id_M()], scene.body_of_geometry[surface.id_N()]
        pairs.add((min(a, b), max(a, b)))
    out = np.zeros((len(scene.slots), 2), dtype=bool)
    for k, s in enumerate(scene.slots):
        o = int(s.object_body.index())
        for j, f in enumerate((s.left, s.right)):
            fi = int(f.index())
            out[k, j] = (min(o, fi), max(o, fi)) in pairs
    return out


class _SolverFailure(Exception):
    """The discrete solver failed (for example SAP did not converge)."""


def _advance(sim: Simulator, t: float) -> None:
    try:
        sim.AdvanceTo(t)
    except RuntimeError as e:
        raise _SolverFailure(str(e)) from e


class _Rig:
    """One batch plant for ``num_slots`` trials of one object, reused for every batch.

    The diagram (plant, scene graph, one ``TrajectorySource`` per slot) is built once; each
    batch resets the context to its defaults, then sets the trial's mount frames (context
    parameters), set-point trajectories and open fingers. Reusing it took the rate from 14.0
    to 15.8 trials/s (4 x 3 pad points, 5 ms; module notes), with the same outcomes.
    """

    def __init__(
        self,
        geometry: ObjectGeometry,
        X_WO: np.ndarray,
        obstacles: Sequence[tuple[ObjectGeometry, np.ndarray]],
        spec: GripperSpec,
        num_slots: int,
        config: TrialConfig,
    ):
        with _no_half_space_warning():  # building warns; see the function
            c = config
            builder = DiagramBuilder()
            self.scene = _build_scene(builder, geometry, X_WO, obstacles, spec, num_slots, c)
            self.plant = self.scene.builder_plant
            self.config = c
            self.close_speed = spec.max_speed if c.close_speed is None else c.close_speed
            idle = _TrialPlan(np.eye(4), np.zeros(3), spec.clamp_width(spec.max_opening))
            for slot in self.scene.slots:
                traj = _mount_trajectory(idle, c, self.close_speed, slot.order)
                slot.source = builder.AddSystem(TrajectorySource(traj, output_derivative_order=1))
                builder.Connect(
                    slot.source.get_output_port(),
                    self.plant.get_desired_state_input_port(slot.gripper),
                )
            self.diagram = builder.Build()
            self.simulator = Simulator(self.diagram)
            self.context = self.simulator.get_mutable_context()
            self.plant_context = self.plant.GetMyMutableContextFromRoot(self.context)

    def reset(self, plans: Sequence[_TrialPlan]) -> None:
        """Default state and parameters, then each slot's trial (len(plans) == slots)."""
        self.diagram.SetDefaultContext(self.context)
        self.context.SetTime(0.0)
        pctx = self.plant_context
        for slot, plan, offset in zip(self.scene.slots, plans, self.scene.offsets, strict=True):
            slot.mount_origin.SetPoseInParentFrame(pctx, RigidTransform(plan.p_WT_start + offset))
            slot.mount_axes.SetPoseInParentFrame(
                pctx, RigidTransform(RotationMatrix(plan.X_WT_grasp[:3, :3]), np.zeros(3))
            )
            slot.source.UpdateTrajectory(
                _mount_trajectory(plan, self.config, self.close_speed, slot.order)
            )
            slot.left_joint.set_translation(pctx, 0.5 * plan.open_width)
            slot.right_joint.set_translation(pctx, 0.5 * plan.open_width)

    def run(self, plans: Sequence[_TrialPlan]) -> _BatchOutput:
        """Simulate ``plans`` side by side; raises _SolverFailure if the solver fails."""
        c, scene, plant, pctx = self.config, self.scene, self.plant, self.plant_context
        self.reset(plans)
        z0 = np.array([s.object_body.EvalPoseInWorld(pctx).translation()[2] for s in scene.slots])
        self.simulator.Initialize()

        def widths() -> np.ndarray:
            return np.array(
                [
                    s.left_joint.get_translation(pctx) + s.right_joint.get_translation(pctx)
                    for s in scene.slots
                ]
            )

        def unstable() -> np.ndarray:
            bad = np.zeros(len(scene.slots), dtype=bool)
            for k, s in enumerate(scene.slots):
                for b in s.bodies:
                    V = b.EvalSpatialVelocityInWorld(pctx)
                    x = b.EvalPoseInWorld(pctx).translation()
                    speed = np.linalg.norm(V.translational())
                    if not (np.all(np.isfinite(x)) and np.isfinite(speed)) or speed > c.max_speed:
                        bad[k] = True
                        break
            return bad

        _advance(self.simulator, c.lift_start)
        grasp_w = widths()
        held_at_lift = _touching(plant, pctx, scene).all(axis=1) & (grasp_w > c.min_width)
        bad = unstable()
        _advance(self.simulator, c.duration)
        bad |= unstable()
        final_w = widths()
        z1 = np.array([s.object_body.EvalPoseInWorld(pctx).translation()[2] for s in scene.slots])
        lift = z1 - z0
        held_at_end = (
            _touching(plant, pctx, scene).all(axis=1)
            & (final_w > c.min_width)
            & (lift >= c.lift_fraction * c.lift_height)
        )
        outcomes = np.where(
            held_at_end,
            TrialOutcome.SUCCESS,
            np.where(held_at_lift, TrialOutcome.DROPPED, TrialOutcome.MISSED),
        ).astype(np.int8)
        outcomes[bad] = TrialOutcome.UNSTABLE
        return _BatchOutput(outcomes, final_w, grasp_w, lift)


class _Rigs:
    """Rigs of one object by slot count, built on first use."""

    def __init__(self, geometry, X_WO, obstacles, spec, config):
        self._args = (geometry, X_WO, obstacles, spec)
        self._config = config
        self._rigs: dict[int, _Rig] = {}

    def run(self, plans: Sequence[_TrialPlan]) -> _BatchOutput:
        n = len(plans)
        if n not in self._rigs:
            self._rigs[n] = _Rig(*self._args, n, self._config)
        return self._rigs[n].run(plans)


def run_grasp_trials(
    geometry: ObjectGeometry,
    X_WO: Any,
    grasps: GraspSet,
    spec: GripperSpec,
    config: TrialConfig | None = None,
    seed: int = 0,
    obstacles: Sequence[tuple[ObjectGeometry, Any]] = (),
) -> TrialResult:
    """Simulate one GPNet-protocol trial per grasp (see the module docstring).

    Args:
      geometry: the object to grasp; X_WO its pose in W (4x4 or RigidTransform), resting on
        the support plane z = 0 when ``config.support_plane``.
      grasps: grasps in frame ``world`` (graspnetAPI convention).
      spec: the gripper.
      config: trial parameters; default ``TrialConfig()``.
      seed: recorded for reproducibility; the trial itself is deterministic (no sampling),
        so the same inputs give the same result whatever the seed.
      obstacles: other objects of the scene, welded in place at their poses in W.
    Returns: a ``TrialResult`` in grasp order.
    """
    c = TrialConfig() if config is None else config
    if grasps.frame != "world":
        raise ScenarioError(
            f"run_grasp_trials needs grasps in frame 'world', got {grasps.frame!r}; use "
            "GraspSet.transformed(X_WF, 'world')"
        )
    if not isinstance(seed, (int, np.integer)):
        raise ScenarioError(f"seed must be an integer, got {seed!r}")
    X = _as_matrix(X_WO, "X_WO")
    obs = [(g, _as_matrix(Xo, f"obstacle {j} pose")) for j, (g, Xo) in enumerate(obstacles)]
    from station.trials.closing import check_close_time  # imports this module

    check_close_time(spec, c, grasps.widths)
    plans = _plans(grasps, spec, c)
    n = len(plans)
    outcomes = np.full(n, TrialOutcome.START_IN_COLLISION, dtype=np.int8)
    final_w = np.full(n, np.nan)
    grasp_w = np.full(n, np.nan)
    lift = np.full(n, np.nan)
    collide = _start_collisions(geometry, X, obs, spec, plans, c)
    todo = np.flatnonzero(~collide)
    rigs = _Rigs(geometry, X, obs, spec, c)
    for start in range(0, len(todo), c.batch_size):
        idx = todo[start : start + c.batch_size]
        out = _run_robust(rigs, [plans[i] for i in idx])
        outcomes[idx], final_w[idx], grasp_w[idx], lift[idx] = (
            out.outcomes,
            out.final_widths,
            out.grasp_widths,
            out.object_lift,
        )
    return TrialResult(
        outcomes, outcomes == TrialOutcome.SUCCESS, final_w, grasp_w, lift, c, int(seed)
    )


def _run_robust(rigs: _Rigs, plans: Sequence[_TrialPlan]) -> _BatchOutput:
    """A batch; if the solver fails, each trial alone (a failing one is UNSTABLE)."""
    try:
        return rigs.run(plans)
    except _SolverFailure:
        if len(plans) == 1:
            nan = np.array([np.nan])
            return _BatchOutput(np.array([TrialOutcome.UNSTABLE], np.int8), nan, nan, nan)
    parts = [_run_robust(rigs, [p]) for p in plans]
    return _BatchOutput(
        *(
            np.concatenate([getattr(p, f.name) for p in parts])
            for f in dataclasses.fields(_BatchOutput)
        )
    )
