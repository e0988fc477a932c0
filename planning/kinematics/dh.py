"""Closed-form kinematics of the UR5e: forward kinematics, geometric Jacobian, analytic IK.

Everything here is numpy only and vectorised over a leading batch axis of N configurations or
N poses. Units are SI (metres, radians).

Frames (monogram notation, ``X_AB`` is frame B measured and expressed in frame A):
  * ``D``: the DH base frame, frame 0 of the standard Denavit-Hartenberg parameters (UR's own
    convention), z along the shoulder-pan axis.
  * ``6``: DH frame 6, the flange. It coincides with the UR description's ``tool0``.
  * ``T``: a tool frame rigidly attached to the flange, ``X_6T`` (for example the gripper TCP);
    without a tool offset ``T`` is the flange.
  * ``B``: the UR description's ``base_link``, the DH base rotated by pi about z:
    ``X_BD = X_BaseLink_DHBase = Rz(pi)``. The rest of the stack works in ``B``; use the
    ``*_base_link`` functions there.

IK branches. Every pose has up to 8 analytic solutions, indexed ``branch = 4*s + 2*w + e``:
  * ``s`` (shoulder, bit 2): with ``p_D5`` the wrist point (DH frame 5 origin) and
    ``phi = atan2(p_D5.y, p_D5.x)``, ``s = 0`` has ``cos(q1 - phi) >= 0``, ``s = 1`` has it < 0.
  * ``w`` (wrist, bit 1): ``w = 0`` has ``sin q5 >= 0``, ``w = 1`` has ``sin q5 <= 0``.
  * ``e`` (elbow, bit 0): ``e = 0`` has ``sin q3 >= 0``, ``e = 1`` has ``sin q3 <= 0``.
Analytic solutions have every joint in [-pi, pi); the IK also returns the +-2 pi twins of each
joint that lie inside the joint limits (``include_twins=True``).

Jacobian rows are angular first: ``[w; v]`` (Drake's SpatialVelocity order), the spatial
velocity of frame T (its origin's translational velocity) expressed in the base frame.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numpy.typing import NDArray

from planning.errors import InvalidInputError

TWO_PI = 2.0 * math.pi
UR_ALPHA = (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)
ALPHA_TOL = 1e-12
N_BRANCHES = 8


def _readonly(a: NDArray) -> NDArray:
    a.setflags(write=False)
    return a


X_BaseLink_DHBase: NDArray[np.float64] = _readonly(np.diag([-1.0, -1.0, 1.0, 1.0]))
"""``X_BD``: the DH base frame D in the UR ``base_link`` frame B, a rotation by pi about z."""

X_DHBase_BaseLink: NDArray[np.float64] = _readonly(np.diag([-1.0, -1.0, 1.0, 1.0]))
"""``X_DB``, the inverse of ``X_BaseLink_DHBase`` (Rz(pi) is its own inverse)."""


@dataclasses.dataclass(frozen=True)
class UR5eDH:
    """Standard DH parameters (UR convention) and joint limits of a UR arm; UR5e by default.

    Lengths in metres, angles in radians, velocities in rad/s. The closed-form IK assumes the
    UR structure: ``a1 = a4 = a5 = a6 = 0``, ``d2 = d3 = 0`` and ``alpha = UR_ALPHA``; other
    UR arms (UR3e, UR10e, ...) only differ in the six lengths.

    Attributes:
      d1, a2, a3, d4, d5, d6: the non-zero DH lengths [m].
      alpha: DH twist angles alpha_1..alpha_6 [rad]; must equal ``UR_ALPHA``.
      q_lower, q_upper: joint position limits [rad], six each.
      v_max: joint velocity limits [rad/s], six.
    """

    d1: float = 0.1625
    a2: float = -0.425
    a3: float = -0.3922
    d4: float = 0.1333
    d5: float = 0.0997
    d6: float = 0.0996
    alpha: tuple[float, ...] = UR_ALPHA
    q_lower: tuple[float, ...] = (-TWO_PI, -TWO_PI, -math.pi, -TWO_PI, -TWO_PI, -TWO_PI)
    q_upper: tuple[float, ...] = (TWO_PI, TWO_PI, math.pi, TWO_PI, TWO_PI, TWO_PI)
    v_max: tuple[float, ...] = (math.pi,) * 6

    def __post_init__(self) -> None:
        for name in ("d1", "a2", "a3", "d4", "d5", "d6"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise InvalidInputError(f"UR5eDH.{name} must be a finite number, got {value!r}")
        for name in ("a2", "a3", "d4", "d6"):
            if getattr(self, name) == 0.0:
                raise InvalidInputError(
                    f"UR5eDH.{name} must be non-zero for the closed-form IK, got 0"
                )
        if abs(abs(self.a2) - abs(self.a3)) < 1e-9:
            raise InvalidInputError(
                f"UR5eDH needs |a2| != |a3| for the closed-form IK, got a2={self.a2}, a3={self.a3}"
            )
        for name in ("alpha", "q_lower", "q_upper", "v_max"):
            value = getattr(self, name)
            arr = np.asarray(value, dtype=float)
            if arr.shape != (6,) or not np.all(np.isfinite(arr)):
                raise InvalidInputError(f"UR5eDH.{name} must be six finite numbers, got {value!r}")
        if np.max(np.abs(np.asarray(self.alpha) - np.asarray(UR_ALPHA))) > ALPHA_TOL:
            raise InvalidInputError(
                f"UR5eDH.alpha must be the UR twist angles {UR_ALPHA} (the closed-form IK "
                f"relies on them), got {self.alpha!r}"
            )
        if not np.all(np.asarray(self.q_lower) < np.asarray(self.q_upper)):
            raise InvalidInputError(
                f"UR5eDH.q_lower must be below q_upper joint by joint, got "
                f"q_lower={self.q_lower!r}, q_upper={self.q_upper!r}"
            )
        if not np.all(np.asarray(self.v_max) > 0):
            raise InvalidInputError(f"UR5eDH.v_max must be positive, got {self.v_max!r}")

    @property
    def d(self) -> NDArray[np.float64]:
        """DH offsets d_1..d_6 [m], shape (6,)."""
        return np.array([self.d1, 0.0, 0.0, self.d4, self.d5, self.d6])

    @property
    def a(self) -> NDArray[np.float64]:
        """DH lengths a_1..a_6 [m], shape (6,)."""
        return np.array([0.0, self.a2, self.a3, 0.0, 0.0, 0.0])

    @property
    def q_limits(self) -> NDArray[np.float64]:
        """Joint position limits [rad], shape (6, 2): column 0 lower, column 1 upper."""
        return np.column_stack([self.q_lower, self.q_upper]).astype(float)


UR5E = UR5eDH()
"""The UR5e's parameters."""
