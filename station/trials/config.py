"""The grasp trial's configuration in three parts, each loadable from YAML (a datagen config's
``trials:`` section, or on its own): what the gripper does (:class:`TrialProtocol`), how it is
simulated (:class:`TrialPhysics`) and what counts as success (:class:`TrialCriteria`).

String choices are enums (:class:`ContactModel`, :class:`ObjectCompliance`,
:class:`SupportShape`, ``station.gripper_model.PadContact``); the fields hold their string
values so that YAML reads and writes them as plain words. Mutable dataclasses like the other
configs (pydrake's YAML loader sets fields); :func:`validate_trial_config` checks a config
after it is loaded or changed, and construction checks it too. SI units throughout.
"""

import dataclasses
import enum
import math
from typing import Any, Optional

import numpy as np

from perception.grasps.gripper import GripperSpec
from station.errors import ScenarioError
from station.gripper_model import PadContact, pad_spring_stiffness


class TrialConfigError(ScenarioError):
    """A trial configuration value is invalid; the message names the field and what is valid."""


class ContactModel(str, enum.Enum):
    """Drake's contact model for the trial plant."""

    HYDROELASTIC_WITH_FALLBACK = "hydroelastic_with_fallback"
    POINT = "point"


class ObjectCompliance(str, enum.Enum):
    """``compliant``: the object is compliant hydroelastic (10 MPa) on a rigid table;
    ``rigid``: a rigid hydroelastic object on a compliant table."""

    COMPLIANT = "compliant"
    RIGID = "rigid"


class SupportShape(str, enum.Enum):
    """The table under the object: the rigid half space z <= 0, or a square box patch."""

    HALF_SPACE = "half_space"
    BOX = "box"


def _choice(enum_type: type[enum.Enum], value: Any, where: str) -> enum.Enum:
    try:
        return enum_type(value)
    except ValueError:
        valid = ", ".join(m.value for m in enum_type)
        raise TrialConfigError(f"{where} must be one of {valid}, got {value!r}") from None


def _numbers(
    obj: Any,
    where: str,
    positive: tuple[str, ...] = (),
    non_negative: tuple[str, ...] = (),
    positive_or_none: tuple[str, ...] = (),
) -> None:
    """Check fields of ``obj``: finite and > 0, finite and >= 0, or None or finite > 0."""
    for names, ok, text in (
        (positive, lambda v: v > 0, "a finite number > 0"),
        (non_negative, lambda v: v >= 0, "a finite number >= 0"),
    ):
        for name in names:
            v = getattr(obj, name)
            good = isinstance(v, (int, float)) and not isinstance(v, bool)
            if not (good and math.isfinite(v) and ok(v)):
                raise TrialConfigError(f"{where}.{name} must be {text}, got {v!r}")
    for name in positive_or_none:
        v = getattr(obj, name)
        if v is not None and not (
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0
        ):
            raise TrialConfigError(f"{where}.{name} must be a finite number > 0 or null, got {v!r}")


@dataclasses.dataclass
class TrialProtocol:
    """What the gripper does, in order: approach, close, lift, shake.

    Attributes:
      approach_distance: pre-grasp offset back along -x of the grasp [m]; the gripper moves
        in along the approach at an average ``approach_speed`` [m/s] (smooth start and stop).
      close_speed: closing speed of the width set point [m/s]; None = the spec's max_speed.
      close_time: time from the start of closing to the start of the lift [s]; it must let
        the fingers travel from their opening to the object (see
        :func:`validate_trial_config`).
      lift_height, lift_time: straight up in W [m] over [s], smooth.
      shake_amplitude [m], shake_angle [rad], shake_frequency [Hz], shake_duration [s]: a
        displacement ``amplitude * sin^3(2 pi f t)`` along W x and a rotation
        ``angle * sin^3(2 pi f t)`` about the grasp's z axis.
      open_width_margin: the fingers start open at the grasp width plus this [m], clipped to
        the gripper's max_opening; ``open_to_max`` opens them fully instead.
      force_limit: grip force per finger [N]; None = the spec's force_limit.
    """

    approach_distance: float = 0.05
    approach_speed: float = 0.5
    close_speed: Optional[float] = None  # noqa: UP045 - pydrake's YAML reads typing.Optional
    close_time: float = 0.15
    lift_height: float = 0.10
    lift_time: float = 0.2
    shake_amplitude: float = 0.03
    shake_angle: float = math.radians(5.0)
    shake_frequency: float = 2.0
    shake_duration: float = 0.5
    open_width_margin: float = 0.0
    open_to_max: bool = False
    force_limit: Optional[float] = None  # noqa: UP045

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


@dataclasses.dataclass
class TrialPhysics:
    """How a trial is simulated.

    Attributes:
      time_step: plant step [s] (5 ms; 7.5 and 10 ms changed a third of the outcomes, see
        ``station.trials.run``'s evidence notes).
      contact_model: a :class:`ContactModel` value.
      object_compliance: an :class:`ObjectCompliance` value.
      gravity: gravity on for the object (the gripper is gravity compensated).
      support_plane: a table (top at z = 0 of W) under the object.
      support_shape: a :class:`SupportShape` value; ``half_space`` needs a compliant object
        (Drake 1.51 fails on a compliant half space against a rigid mesh).
      table_size: extent in x and y of the box table [m]; the start-pose check always uses
        such a box. table_friction: its Coulomb friction.
      object_friction, pad_friction: overrides of the object's and the pads' friction; None
        keeps ``ObjectGeometry.friction`` and ``GripperSpec.pad_friction``.
      pad_contact: a ``PadContact`` value: ``points`` (each pad a ``pad_grid`` [rows, cols]
        of point contacts) or ``hydroelastic`` (a compliant 5 MPa box, as in the station).
      pad_stiffness: total normal stiffness of one point-contact pad [N/m]; None: the pad's
        rubber as a spring (``station.gripper_model.pad_spring_stiffness``).
      near_rigid_threshold: SAP's ``sap_near_rigid_threshold`` (0: every contact keeps its
        stiffness; see the evidence notes).
      finger_kp [N/m], finger_kd [N s/m]: finger PD gains (implicit PD).
      mount_kp, mount_kd, mount_kp_rot, mount_kd_rot: the floating mount's translational
        [N/m, N s/m] and rotational [N m/rad, N m s/rad] gains.
      batch_size: trials simulated together in one plant; slot_spacing: distance between
        their copies [m].
    """

    time_step: float = 0.005
    contact_model: str = ContactModel.HYDROELASTIC_WITH_FALLBACK.value
    object_compliance: str = ObjectCompliance.COMPLIANT.value
    gravity: bool = True
    support_plane: bool = True
    support_shape: str = SupportShape.HALF_SPACE.value
    table_size: float = 1.0
    table_friction: float = 0.5
    object_friction: Optional[float] = None  # noqa: UP045
    pad_friction: Optional[float] = None  # noqa: UP045
    pad_contact: str = PadContact.POINTS.value
    pad_grid: list[int] = dataclasses.field(default_factory=lambda: [3, 3])
    pad_stiffness: Optional[float] = None  # noqa: UP045
    near_rigid_threshold: float = 0.0
    finger_kp: float = 2.0e4
    finger_kd: float = 100.0
    mount_kp: float = 2.0e4
    mount_kd: float = 300.0
    mount_kp_rot: float = 200.0
    mount_kd_rot: float = 4.0
    batch_size: int = 1
    slot_spacing: float = 3.0


@dataclasses.dataclass
class TrialCriteria:
    """What counts as success, and when a trial is not simulated or is unstable.

    Attributes:
      lift_fraction: the object must have risen by this share (0, 1] of the lift height.
      min_width: a final opening below this means the fingers closed on nothing [m].
      start_tolerance: penetration allowed at the start pose before it counts as a
        collision [m].
      max_speed: any body faster than this is UNSTABLE [m/s].
    """

    lift_fraction: float = 0.5
    min_width: float = 0.001
    start_tolerance: float = 5.0e-4
    max_speed: float = 10.0


_PARTS = {
    "protocol": TrialProtocol,
    "physics": TrialPhysics,
    "criteria": TrialCriteria,
}


@dataclasses.dataclass
class TrialConfig:
    """A grasp trial's configuration: protocol, physics and success criteria."""

    protocol: TrialProtocol = dataclasses.field(default_factory=TrialProtocol)
    physics: TrialPhysics = dataclasses.field(default_factory=TrialPhysics)
    criteria: TrialCriteria = dataclasses.field(default_factory=TrialCriteria)

    def __post_init__(self) -> None:
        validate_trial_config(self)

    @classmethod
    def of(cls, **fields: Any) -> "TrialConfig":
        """The default config with some fields changed, by field name whatever the part:
        ``TrialConfig.of(time_step=0.002, close_time=0.25)``."""
        parts: dict[str, dict[str, Any]] = {name: {} for name in _PARTS}
        for key, value in fields.items():
            part = next(
                (p for p, t in _PARTS.items() if key in {f.name for f in dataclasses.fields(t)}),
                None,
            )
            if part is None:
                valid = sorted(f.name for t in _PARTS.values() for f in dataclasses.fields(t))
                raise TrialConfigError(
                    f"TrialConfig has no field {key!r}; valid: {', '.join(valid)}"
                )
            parts[part][key] = value
        return cls(**{p: _PARTS[p](**kw) for p, kw in parts.items()})

    @classmethod
    def reference(cls, **overrides: Any) -> "TrialConfig":
        """The high-fidelity trial the defaults are checked against (see the evidence notes
        in ``station.trials.run``): the station's contact (compliant hydroelastic pads and
        objects on a rigid box table) at a 2 ms step (the station's until 2026-12-17; it
        steps at 3 ms now), the longer close (0.25 s)
        and lift (0.3 s), four trials a plant; about 8x slower. Then ``overrides``."""
        return cls.of(
            **{
                "time_step": 0.002,
                "close_time": 0.25,
                "lift_time": 0.3,
                "pad_contact": PadContact.HYDROELASTIC.value,
                "support_shape": SupportShape.BOX.value,
                "batch_size": 4,
                "near_rigid_threshold": 1.0,
                **overrides,
            }
        )

    def pad_stiffness_for(self, spec: GripperSpec) -> float:
        """The point-contact pad stiffness in effect for ``spec`` [N/m]."""
        if self.physics.pad_stiffness is not None:
            return float(self.physics.pad_stiffness)
        return pad_spring_stiffness(spec)

    def close_speed_for(self, spec: GripperSpec) -> float:
        """The closing speed in effect for ``spec`` [m/s]."""
        p = self.protocol
        return float(spec.max_speed if p.close_speed is None else p.close_speed)


def validate_trial_config(c: TrialConfig) -> TrialConfig:
    """Check every field of ``c``; returns ``c``, or raises TrialConfigError naming the field."""
    for part, schema in _PARTS.items():
        if not isinstance(getattr(c, part), schema):
            raise TrialConfigError(
                f"TrialConfig.{part} must be a {schema.__name__}, got {type(getattr(c, part))}"
            )
    p, ph, cr = c.protocol, c.physics, c.criteria
    _numbers(
        p,
        "protocol",
        positive=("approach_speed", "close_time", "lift_height", "lift_time", "shake_frequency"),
        non_negative=(
            "approach_distance",
            "shake_amplitude",
            "shake_angle",
            "shake_duration",
            "open_width_margin",
        ),
        positive_or_none=("close_speed", "force_limit"),
    )
    _numbers(
        ph,
        "physics",
        positive=("time_step", "table_size", "table_friction", "finger_kp", "mount_kp"),
        non_negative=("near_rigid_threshold", "finger_kd", "mount_kd", "mount_kd_rot"),
        positive_or_none=("object_friction", "pad_friction", "pad_stiffness"),
    )
    _numbers(ph, "physics", positive=("mount_kp_rot", "slot_spacing"))
    _numbers(cr, "criteria", positive=("lift_fraction", "max_speed"))
    _numbers(cr, "criteria", non_negative=("min_width", "start_tolerance"))
    _choice(ContactModel, ph.contact_model, "physics.contact_model")
    compliance = _choice(ObjectCompliance, ph.object_compliance, "physics.object_compliance")
    shape = _choice(SupportShape, ph.support_shape, "physics.support_shape")
    _choice(PadContact, ph.pad_contact, "physics.pad_contact")
    if shape is SupportShape.HALF_SPACE and compliance is not ObjectCompliance.COMPLIANT:
        raise TrialConfigError(
            "physics.support_shape 'half_space' is rigid and needs object_compliance "
            "'compliant'; use support_shape 'box' for a rigid object (Drake 1.51 fails on a "
            "compliant half space against a rigid mesh)"
        )
    grid = ph.pad_grid
    if not (
        isinstance(grid, (list, tuple))
        and len(grid) == 2
        and all(isinstance(n, (int, np.integer)) and not isinstance(n, bool) for n in grid)
        and min(grid) >= 1
    ):
        raise TrialConfigError(
            f"physics.pad_grid must be [rows, cols], two integers >= 1, got {grid!r}"
        )
    if not (isinstance(ph.batch_size, (int, np.integer)) and ph.batch_size >= 1):
        raise TrialConfigError(f"physics.batch_size must be an integer >= 1, got {ph.batch_size!r}")
    if cr.lift_fraction > 1:
        raise TrialConfigError(f"criteria.lift_fraction must be in (0, 1], got {cr.lift_fraction}")
    if ph.slot_spacing < ph.table_size + 0.5:
        raise TrialConfigError(
            "physics.slot_spacing must exceed table_size + 0.5 m so the trials' copies cannot "
            f"touch, got {ph.slot_spacing} with table_size {ph.table_size}"
        )
    return c
