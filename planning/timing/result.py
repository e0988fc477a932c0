"""The outcome of time parameterization: reasons, notes and :class:`TimingResult`."""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from planning.timing.trajectory import JointTrajectory

if TYPE_CHECKING:
    pass


class TimingReason(enum.Enum):
    """How the timing of a :class:`TimingResult` was obtained."""

    TOPPRA = "toppra"
    """TOPP-RA solved on the default grid: time-optimal up to discretization."""
    TOPPRA_DENSE_GRID = "toppra_dense_grid"
    """TOPP-RA on a denser grid: the default grid failed, or its result had to be slowed down
    by more than 1% to meet the limits between gridpoints and the denser grid did better."""
    TRAPEZOIDAL_FALLBACK = "trapezoidal_fallback"
    """TOPP-RA failed; a conservative trapezoidal profile along the path is used (slower)."""
    POLYLINE = "polyline"
    """Straight joint-space segments between waypoints, each time-optimal rest to rest (the
    arm stops at every waypoint): asked for with ``interpolation="polyline"``, or used because
    the spline through the waypoints is ill-conditioned (see TimingNote.ILL_CONDITIONED_SPLINE).
    """
    STATIONARY = "stationary"
    """The path has a single distinct waypoint: the trajectory stands still (duration 0)."""


class TimingNote(enum.Enum):
    """Things worth knowing about a :class:`TimingResult` beyond its reason."""

    DEDUPLICATED_WAYPOINTS = "deduplicated_waypoints"
    """Near-duplicate consecutive waypoints were removed before interpolation."""
    TOPPRA_FAILED = "toppra_failed"
    """TOPP-RA reported no solution on at least one grid."""
    PATH_VELOCITY_STALLED = "path_velocity_stalled"
    """TOPP-RA's path velocity fell to zero inside the path on at least one grid."""
    TIME_SCALED = "time_scaled"
    """The trajectory was slowed down uniformly by more than 0.1% to meet the limits at the
    check samples (smaller slow-downs, e.g. the 1e-4 safety margin, are only in time_scale)."""
    ILL_CONDITIONED_SPLINE = "ill_conditioned_spline"
    """The spline through the waypoints swings far from them (its speed along the chord
    length exceeds 10, e.g. from very unevenly spaced waypoints); straight segments were used."""
    LEAVES_JOINT_LIMITS = "leaves_joint_limits"
    """The spline between waypoints leaves the given joint limits (waypoints are inside)."""
    TORQUE_SCALED = "torque_scaled"
    """The trajectory was slowed down uniformly to meet the torque limits at the samples."""
    TORQUE_INFEASIBLE = "torque_infeasible"
    """Even 10x slower, a torque sample exceeds its limit (gravity alone exceeds it)."""


@dataclass(frozen=True)
class TimingResult:
    """Outcome of :func:`parameterize`; always carries a usable trajectory.

    Attributes:
        trajectory: the timed trajectory, starting and ending at rest.
        reason: how the timing was obtained.
        notes: further facts (duplicates removed, retries, time scaling, ...).
        waypoints: (M', n) rad, the waypoints actually interpolated (after de-duplication).
        path_length: chord length of the path in joint space, rad.
        time_scale: uniform slow-down factor applied after the check (1.0 if none).
        attempts: human-readable log of the solver attempts.
    """

    trajectory: JointTrajectory
    reason: TimingReason
    notes: frozenset[TimingNote] = field(default_factory=frozenset)
    waypoints: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 0)))
    path_length: float = 0.0
    time_scale: float = 1.0
    attempts: tuple[str, ...] = ()

    @property
    def duration(self) -> float:
        """Trajectory duration, s."""
        return self.trajectory.duration

    @property
    def time_optimal(self) -> bool:
        """True when TOPP-RA's (near) time-optimal profile was used, or the path is a point."""
        return self.reason is not TimingReason.TRAPEZOIDAL_FALLBACK
