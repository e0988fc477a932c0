"""Parallel-jaw gripper parameters: one dataclass describes a gripper class.

The same parameter set drives the Drake model the station builds (see
``station.gripper_model``) and the geometry perception uses for grasp collision
checks, so a 140 mm-class gripper is a different ``GripperSpec``, not a new file.

Frames (all SI, metres):
  * B, the gripper base frame, coincides with the robot flange ``tool0``: z points
    out of the flange (the approach direction), y is the closing axis.
  * TCP, the tool centre point, lies on the closing line halfway between the pads,
    at the middle of the pads' length, ``tcp_offset`` along B's z. Its axes follow
    the grasp convention of graspnetAPI: x = approach (= B's z), y = closing (= B's
    y), z = x cross y (= -B's x).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from perception.errors import InvalidGripperSpecError


@dataclasses.dataclass(frozen=True)
class GripperSpec:
    """Dimensions, mass and actuation limits of a parallel-jaw gripper (SI units).

    Attributes:
      name: a label for cards and logs.
      max_opening: largest distance between the finger pads [m].
      pad_length: pad extent along the approach axis [m].
      pad_width: pad extent along the TCP z axis (across the finger) [m].
      pad_thickness: pad extent along the closing axis [m].
      finger_length: finger extent along the approach axis, pad included [m].
      finger_thickness: finger extent along the closing axis, pad excluded [m].
      body_length: palm/housing extent along the approach axis from the flange [m].
      body_width: housing extent along the closing axis [m].
      body_depth: housing extent along the TCP z axis [m].
      mass: total mass of housing and fingers [kg].
      finger_mass: mass of one finger [kg], part of ``mass``.
      force_limit: default grip force limit per finger [N].
      max_force: hardware maximum of the force limit [N].
      min_speed, max_speed: closing-speed range [m/s] (opening change per second).
      default_speed: closing speed used unless a command says otherwise [m/s].
      pad_friction: Coulomb friction coefficient of the pads.
    """

    name: str = "robotiq_2f85"
    max_opening: float = 0.085
    pad_length: float = 0.0375
    pad_width: float = 0.022
    pad_thickness: float = 0.007
    finger_length: float = 0.055
    finger_thickness: float = 0.012
    body_length: float = 0.105
    body_width: float = 0.075
    body_depth: float = 0.06
    mass: float = 0.925
    finger_mass: float = 0.08
    force_limit: float = 100.0
    max_force: float = 235.0
    min_speed: float = 0.020
    max_speed: float = 0.150
    default_speed: float = 0.100
    pad_friction: float = 1.0

    def __post_init__(self) -> None:
        positive = (
            "max_opening pad_length pad_width pad_thickness finger_length finger_thickness "
            "body_length body_width body_depth mass finger_mass force_limit max_force "
            "min_speed max_speed default_speed pad_friction"
        ).split()
        for field in positive:
            value = getattr(self, field)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise InvalidGripperSpecError(
                    f"GripperSpec.{field} must be a positive finite number, got {value!r}"
                )
        if self.pad_length > self.finger_length:
            raise InvalidGripperSpecError(
                f"GripperSpec.pad_length ({self.pad_length}) must not exceed finger_length "
                f"({self.finger_length})"
            )
        if 2 * self.finger_mass >= self.mass:
            raise InvalidGripperSpecError(
                f"GripperSpec.finger_mass ({self.finger_mass}) x 2 must be below mass ({self.mass})"
            )
        if self.force_limit > self.max_force:
            raise InvalidGripperSpecError(
                f"GripperSpec.force_limit ({self.force_limit} N) must be at most max_force "
                f"({self.max_force} N)"
            )
        if not (self.min_speed <= self.default_speed <= self.max_speed):
            raise InvalidGripperSpecError(
                f"GripperSpec.default_speed ({self.default_speed} m/s) must lie in "
                f"[min_speed, max_speed] = [{self.min_speed}, {self.max_speed}]"
            )

    @property
    def tcp_offset(self) -> float:
        """Distance from the flange (B origin) to the TCP along the approach axis [m]."""
        return self.body_length + self.finger_length - 0.5 * self.pad_length

    @property
    def fingertip_offset(self) -> float:
        """Distance from the flange to the fingertips along the approach axis [m]."""
        return self.body_length + self.finger_length

    @property
    def body_mass(self) -> float:
        """Mass of the housing alone [kg]."""
        return self.mass - 2 * self.finger_mass

    def X_BT(self) -> np.ndarray:
        """4x4 pose of the TCP frame in the gripper base frame B (= tool0)."""
        X = np.eye(4)
        # Columns: TCP x = B z (approach), TCP y = B y (closing), TCP z = -B x.
        X[:3, :3] = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
        X[2, 3] = self.tcp_offset
        return X

    def clamp_width(self, width: float) -> float:
        """Clip a commanded opening to [0, max_opening] [m]."""
        return float(min(max(width, 0.0), self.max_opening))


def robotiq_2f85() -> GripperSpec:
    """A Robotiq 2F-85-class gripper: 85 mm stroke, 0.925 kg, 20-235 N, 20-150 mm/s."""
    return GripperSpec()


def robotiq_2f140() -> GripperSpec:
    """A Robotiq 2F-140-class gripper: 140 mm stroke, 1.025 kg, 10-125 N, 30-250 mm/s."""
    return GripperSpec(
        name="robotiq_2f140",
        max_opening=0.140,
        pad_length=0.050,
        pad_width=0.027,
        finger_length=0.075,
        body_length=0.125,
        body_width=0.095,
        mass=1.025,
        finger_mass=0.10,
        force_limit=100.0,
        max_force=125.0,
        min_speed=0.030,
        max_speed=0.250,
        default_speed=0.100,
    )


GRIPPER_PRESETS = {"robotiq_2f85": robotiq_2f85, "robotiq_2f140": robotiq_2f140}
