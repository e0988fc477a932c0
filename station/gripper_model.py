"""The parallel-jaw gripper as a Drake model, generated from a :class:`GripperSpec`.

The model has a housing body ``gripper_base`` (its frame is the flange ``tool0`` frame when
welded) and two fingers on prismatic joints along the housing's y axis. Each joint's position is
that finger's pad offset from the centre line, so the opening width is ``q_left + q_right``.
The fingers are position controlled by Drake's implicit PD actuators (stable at any gain with
the SAP solver) whose effort limit is the grip force limit: the jaws squeeze with at most that
force per finger. A frame ``tcp`` marks the tool centre point (see ``perception.grasps.gripper``).
"""

from __future__ import annotations

import enum
import math

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from perception.grasps.gripper import GripperSpec
from planning.system_lifetime import weak_callback
from station.errors import ScenarioError
from station.paths import make_parser

# Rubber-like finger pads: compliant hydroelastic contact gives a pressure patch, so a grasp
# holds with a torsional friction moment like a real pad, not on a single point.
PAD_HYDRO_MODULUS = 5.0e6  # Pa


class PadContact(str, enum.Enum):
    """How the finger pads touch: a compliant hydroelastic box (a pressure patch), or a grid
    of point contacts whose springs add up to the pad's rubber."""

    HYDROELASTIC = "hydroelastic"
    POINTS = "points"


PAD_CONTACTS = tuple(m.value for m in PadContact)
"""The valid ``pad_contact`` values."""
PAD_POINT_RADIUS = 0.001  # [m]
RIGID_PART_STIFFNESS = 1.0e7  # point-contact stiffness of fingers and housing [N/m]
LEFT_JOINT = "left_finger_joint"
RIGHT_JOINT = "right_finger_joint"


def _box_inertia(m: float, sx: float, sy: float, sz: float) -> tuple[float, float, float]:
    return (m * (sy**2 + sz**2) / 12, m * (sx**2 + sz**2) / 12, m * (sx**2 + sy**2) / 12)


def pad_spring_stiffness(spec: GripperSpec) -> float:
    """Normal stiffness of one pad's rubber as a spring [N/m]: ``PAD_HYDRO_MODULUS`` times
    the pad's face area over its thickness (5.9e5 N/m for the 2F-85 class)."""
    return PAD_HYDRO_MODULUS * spec.pad_width * spec.pad_length / spec.pad_thickness


def pad_point_offsets(spec: GripperSpec, grid: tuple[int, int]) -> np.ndarray:
    """(rows * cols, 2) sphere centres of a point-contact pad in the pad's face: offsets
    along the finger's x (across the pad, ``pad_width``) and z (along the approach,
    ``pad_length``) from the pad centre [m]; the outermost spheres sit one radius inside the
    pad's edges."""
    rows, cols = grid
    r = PAD_POINT_RADIUS

    def line(n: int, extent: float) -> np.ndarray:
        half = max(0.5 * extent - r, 0.0)
        return np.zeros(1) if n == 1 else np.linspace(-half, half, n)

    zz, xx = np.meshgrid(line(rows, spec.pad_length), line(cols, spec.pad_width), indexing="ij")
    return np.stack([xx.ravel(), zz.ravel()], axis=1)


def gripper_sdf(
    spec: GripperSpec,
    force_limit: float | None = None,
    name: str = "gripper",
    pad_contact: str = "hydroelastic",
    pad_grid: tuple[int, int] = (3, 3),
    pad_stiffness: float | None = None,
) -> str:
    """SDFormat text of the gripper described by ``spec``.

    Args:
      spec: the gripper's dimensions and limits (SI units).
      force_limit: grip force limit per finger [N]; defaults to ``spec.force_limit``.
      name: the model name.
      pad_contact: one of ``PAD_CONTACTS``: ``hydroelastic`` (a compliant box, 5 MPa) or
        ``points`` (``pad_grid`` = (rows along the approach, columns across the pad) spheres
        of radius ``PAD_POINT_RADIUS`` whose surfaces lie in the pad's face, each in point
        contact with stiffness ``pad_stiffness`` / (rows * cols) [N/m]; None:
        ``pad_spring_stiffness(spec)``).
    """
    if pad_stiffness is None:
        pad_stiffness = pad_spring_stiffness(spec)
    if pad_contact not in PAD_CONTACTS:
        raise ScenarioError(
            f"pad_contact must be one of {', '.join(PAD_CONTACTS)}, got {pad_contact!r}"
        )
    if len(pad_grid) != 2 or min(pad_grid) < 1:
        raise ScenarioError(f"pad_grid must be (rows, cols) >= 1, got {pad_grid!r}")
    if not (math.isfinite(pad_stiffness) and pad_stiffness > 0):
        raise ScenarioError(f"pad_stiffness must be > 0 N/m, got {pad_stiffness}")
    f_lim = spec.force_limit if force_limit is None else float(force_limit)
    if not (0 < f_lim <= spec.max_force):
        raise ScenarioError(
            f"gripper force_limit must be in (0, {spec.max_force}] N for {spec.name}, got {f_lim}"
        )
    L, W, D = spec.body_length, spec.body_width, spec.body_depth
    bm = spec.body_mass
    bI = _box_inertia(bm, D, W, L)
    fm = spec.finger_mass
    pad_z = spec.fingertip_offset - 0.5 * spec.pad_length
    fin_z = L + 0.5 * spec.finger_length
    # One finger, in its own frame (= housing frame at q = 0), on the +y side.
    pad_y = 0.5 * spec.pad_thickness
    fin_y = spec.pad_thickness + 0.5 * spec.finger_thickness
    # The knuckle joining the finger to the housing, so open fingers stay visibly attached.
    fI = _box_inertia(fm, spec.pad_width, spec.finger_thickness, spec.finger_length)
    fcom_z = fin_z
    half_stroke = 0.5 * spec.max_opening
    finger_size = f"{spec.pad_width} {spec.finger_thickness} {spec.finger_length}"
    pad_size = f"{spec.pad_width} {spec.pad_thickness} {spec.pad_length}"

    # With point-contact pads the aluminium fingers and the housing get a stiff point
    # contact too (Drake's default stiffness is derived from the penetration allowance).
    rigid_points = ""
    housing_props = ""
    if pad_contact == "points":
        tag = "drake:point_contact_stiffness"
        stiff = f"<{tag}>{RIGID_PART_STIFFNESS:g}</{tag}>"
        rigid_points = stiff
        housing_props = f"<drake:proximity_properties>{stiff}</drake:proximity_properties>"

    def pad_collision(side: str, sign: float) -> str:
        if pad_contact == "hydroelastic":
            return f"""      <collision name="{side}_pad_collision">
        <pose>{0:.1f} {sign * pad_y:.6f} {pad_z:.6f} 0 0 0</pose>
        <geometry><box><size>{pad_size}</size></box></geometry>
        <drake:proximity_properties>
          <drake:compliant_hydroelastic/>
          <drake:hydroelastic_modulus>{PAD_HYDRO_MODULUS:g}</drake:hydroelastic_modulus>
          <drake:hunt_crossley_dissipation>5.0</drake:hunt_crossley_dissipation>
          <drake:mu_dynamic>{spec.pad_friction}</drake:mu_dynamic>
          <drake:mu_static>{spec.pad_friction}</drake:mu_static>
        </drake:proximity_properties>
      </collision>"""
        points = pad_point_offsets(spec, pad_grid)
        k = pad_stiffness / len(points)
        r = PAD_POINT_RADIUS
        return "".join(
            f"""
      <collision name="{side}_pad_point{i}">
        <pose>{x:.6f} {sign * r:.6f} {pad_z + z:.6f} 0 0 0</pose>
        <geometry><sphere><radius>{r}</radius></sphere></geometry>
        <drake:proximity_properties>
          <drake:point_contact_stiffness>{k:g}</drake:point_contact_stiffness>
          <drake:hunt_crossley_dissipation>5.0</drake:hunt_crossley_dissipation>
          <drake:mu_dynamic>{spec.pad_friction}</drake:mu_dynamic>
          <drake:mu_static>{spec.pad_friction}</drake:mu_static>
        </drake:proximity_properties>
      </collision>"""
            for i, (x, z) in enumerate(points)
        )

    def finger(side: str, sign: float) -> str:
        def pose(y: float, z: float) -> str:
            return f"0 {sign * y:.6f} {z:.6f} 0 0 0"

        return f"""
    <link name="{side}_finger">
      <inertial>
        <pose>{pose(fin_y, fcom_z)}</pose>
        <mass>{fm}</mass>
        <inertia><ixx>{fI[0]:.6g}</ixx><iyy>{fI[1]:.6g}</iyy><izz>{fI[2]:.6g}</izz>
          <ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia>
      </inertial>
      <visual name="{side}_finger_visual">
        <pose>{pose(fin_y, fin_z)}</pose>
        <geometry><box><size>{finger_size}</size></box></geometry>
        <material><diffuse>0.15 0.15 0.17 1</diffuse></material>
      </visual>
      <visual name="{side}_pad_visual">
        <pose>{pose(pad_y, pad_z)}</pose>
        <geometry><box><size>{pad_size}</size></box></geometry>
        <material><diffuse>0.05 0.05 0.05 1</diffuse></material>
      </visual>
      <collision name="{side}_finger_collision">
        <pose>{pose(fin_y, fin_z)}</pose>
        <geometry><box><size>{finger_size}</size></box></geometry>
        <drake:proximity_properties><drake:mu_dynamic>0.5</drake:mu_dynamic><drake:mu_static>0.5</drake:mu_static>{rigid_points}</drake:proximity_properties>
      </collision>
{pad_collision(side, sign)}
    </link>
    <joint name="{side}_finger_joint" type="prismatic">
      <parent>gripper_base</parent>
      <child>{side}_finger</child>
      <axis>
        <xyz expressed_in="gripper_base">0 {sign:.0f} 0</xyz>
        <limit><lower>0</lower><upper>{half_stroke:.6f}</upper>
          <effort>{f_lim}</effort><velocity>{spec.max_speed:.6f}</velocity></limit>
        <dynamics><damping>2.0</damping></dynamics>
      </axis>
    </joint>"""

    return f"""<?xml version="1.0"?>
<sdf version="1.9" xmlns:drake="http://drake.mit.edu">
  <model name="{name}">
    <link name="gripper_base">
      <inertial>
        <pose>0 0 {0.5 * L:.6f} 0 0 0</pose>
        <mass>{bm}</mass>
        <inertia><ixx>{bI[0]:.6g}</ixx><iyy>{bI[1]:.6g}</iyy><izz>{bI[2]:.6g}</izz>
          <ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia>
      </inertial>
      <visual name="coupling_visual">
        <pose>0 0 0.006 0 0 0</pose>
        <geometry><cylinder><radius>0.0375</radius><length>0.012</length></cylinder></geometry>
        <material><diffuse>0.2 0.2 0.22 1</diffuse></material>
      </visual>
      <visual name="housing_visual">
        <pose>0 0 {0.5 * (L + 0.012):.6f} 0 0 0</pose>
        <geometry><box><size>{D} {W} {L - 0.012:.6f}</size></box></geometry>
        <material><diffuse>0.12 0.12 0.14 1</diffuse></material>
      </visual>
      <collision name="housing_collision">
        <pose>0 0 {0.5 * L:.6f} 0 0 0</pose>
        <geometry><box><size>{D} {W} {L}</size></box></geometry>
        {housing_props}
      </collision>
    </link>
    <frame name="tcp" attached_to="gripper_base">
      <pose>0 0 {spec.tcp_offset:.6f} 0 {-math.pi / 2:.17g} 0</pose>
    </frame>{finger("left", 1.0)}{finger("right", -1.0)}
    <drake:collision_filter_group name="gripper_self">
      <drake:member>gripper_base</drake:member>
      <drake:member>left_finger</drake:member>
      <drake:member>right_finger</drake:member>
      <drake:ignored_collision_filter_group>gripper_self</drake:ignored_collision_filter_group>
    </drake:collision_filter_group>
  </model>
</sdf>
"""


def add_gripper(
    plant: MultibodyPlant,
    spec: GripperSpec,
    force_limit: float | None = None,
    kp: float = 4000.0,
    kd: float = 40.0,
    name: str = "gripper",
    pad_contact: str = "hydroelastic",
    pad_grid: tuple[int, int] = (3, 3),
    pad_stiffness: float | None = None,
) -> ModelInstanceIndex:
    """Parse the gripper into ``plant`` and give its finger actuators implicit PD gains.

    Args:
      kp: finger position gain [N/m]; kd: finger velocity gain [N s/m].
      pad_contact, pad_grid, pad_stiffness: the pads' contact model (see ``gripper_sdf``).
    Returns the gripper's model instance. The caller welds ``gripper_base`` to the flange.
    """
    from pydrake.multibody.tree import JointActuatorIndex, PdControllerGains

    if kp <= 0 or kd < 0:
        raise ScenarioError(f"gripper gains need kp > 0 and kd >= 0, got kp={kp}, kd={kd}")
    parser = make_parser(plant)
    (instance,) = parser.AddModelsFromString(
        gripper_sdf(spec, force_limit, name, pad_contact, pad_grid, pad_stiffness), "sdf"
    )
    # GetJointActuatorIndices() needs a finalized plant; look at every actuator instead.
    for i in range(plant.num_actuators()):
        actuator = plant.get_joint_actuator(JointActuatorIndex(i))
        if actuator.model_instance() == instance:
            actuator.set_controller_gains(PdControllerGains(p=kp, d=kd))
    return instance


class GripperCommandInterpolator(LeafSystem):
    """Turns a commanded opening width into rate-limited finger set points.

    Input ``command`` (1): desired opening between the pads [m], clipped to
    [0, max_opening]. Output ``desired_state`` (4): [q_left, q_right, v_left, v_right], the
    finger joints' set points (each finger moves half the width) for the plant's PD actuators.
    The width set point moves toward the command at ``speed`` [m/s] (a discrete state updated
    every ``period`` seconds), like a real gripper's closing speed. When the fingers are
    blocked by an object the set point runs on to the command and the PD force saturates at
    the force limit: that is the squeeze.

    With ``open_from_fingers`` and the optional input ``measured_width`` (1) [m], the
    fingers' opening, given: a command to open while the fingers are held apart wider than
    the set point (by a squeezed object) first brings the set point up to where the fingers
    are, so the squeeze eases at once, instead of after the set point has come back from
    inside the object (``held width / speed``).
    """

    __slots__ = ()  # see planning.system_lifetime: lets a deleted diagram be freed

    def __init__(
        self,
        spec: GripperSpec,
        speed: float,
        period: float,
        initial_width: float,
        open_from_fingers: bool = False,
    ):
        super().__init__()
        if not (spec.min_speed <= speed <= spec.max_speed):
            raise ScenarioError(
                f"gripper speed must be in [{spec.min_speed}, {spec.max_speed}] m/s for "
                f"{spec.name}, got {speed}"
            )
        if period <= 0:
            raise ScenarioError(f"gripper period must be > 0 s, got {period}")
        self._spec = spec
        self._speed = float(speed)
        self._period = float(period)
        self._from_fingers = bool(open_from_fingers)
        w0 = spec.clamp_width(initial_width)
        self.DeclareVectorInputPort("command", 1)
        self._measured = self.DeclareVectorInputPort("measured_width", 1)
        self._width = self.DeclareDiscreteState(np.array([w0, 0.0]))
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareVectorOutputPort("desired_state", 4, weak_callback(self._calc_desired))
        self.DeclareVectorOutputPort("width_setpoint", 1, weak_callback(self._calc_setpoint))

    def _update(self, context: Context, discrete_state) -> None:
        w, _ = context.get_discrete_state(self._width).value()
        target = self._spec.clamp_width(float(self.get_input_port(0).Eval(context)[0]))
        if self._from_fingers and target > w and self._measured.HasValue(context):
            w = max(w, min(target, float(self._measured.Eval(context)[0])))
        step = self._speed * self._period
        delta = float(np.clip(target - w, -step, step))
        discrete_state.get_mutable_vector(self._width).SetFromVector(
            [w + delta, delta / self._period]
        )

    def _calc_desired(self, context: Context, output: BasicVector) -> None:
        w, wd = context.get_discrete_state(self._width).value()
        output.SetFromVector([0.5 * w, 0.5 * w, 0.5 * wd, 0.5 * wd])

    def _calc_setpoint(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector([context.get_discrete_state(self._width).value()[0]])


class GripperSensor(LeafSystem):
    """Measured opening and grip force from the finger state and net actuation.

    Inputs ``state`` (4: q_left, q_right, v_left, v_right) and ``net_actuation`` (2: the
    fingers' actuator forces, opening positive [N]). Outputs ``measured_width`` (1) [m] and
    ``measured_force`` (1): the squeeze per finger [N], positive when closing on something.
    """

    __slots__ = ()  # see planning.system_lifetime: lets a deleted diagram be freed

    def __init__(self):
        super().__init__()
        self.DeclareVectorInputPort("state", 4)
        self.DeclareVectorInputPort("net_actuation", 2)
        self.DeclareVectorOutputPort("measured_width", 1, weak_callback(self._calc_width))
        self.DeclareVectorOutputPort("measured_force", 1, weak_callback(self._calc_force))

    def _calc_width(self, context: Context, output: BasicVector) -> None:
        x = self.get_input_port(0).Eval(context)
        output.SetFromVector([x[0] + x[1]])

    def _calc_force(self, context: Context, output: BasicVector) -> None:
        u = self.get_input_port(1).Eval(context)
        output.SetFromVector([max(0.0, -0.5 * (u[0] + u[1]))])
