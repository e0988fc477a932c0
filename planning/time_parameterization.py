"""Time-optimal parameterization of joint-space paths (TOPP-RA) for the arm.

A path is a sequence of joint waypoints, shape (M, n) in rad (n = 6 for the UR5e). It is
interpolated by a C2 cubic spline q(s) whose parameter s is the cumulative chord length of
the waypoints in joint space (rad), so the spline passes exactly through every waypoint.
TOPP-RA (the ``toppra`` package, seidel solver) then finds the fastest path velocity
sd(s) >= 0 with zero velocity at both ends under per-joint velocity and acceleration limits.
The velocity constraint given to TOPP-RA uses the exact largest |dq/ds| over the grid
intervals next to each gridpoint, so velocity limits hold everywhere, not only at gridpoints;
acceleration limits hold at gridpoints (toppra's interpolation scheme) and are checked
between them.

The result is a :class:`JointTrajectory`: q(t) is built exactly from the spline and a path
parameter s(t) whose acceleration is constant between gridpoints, so every segment is a
polynomial (degree 6) in time. It can be sampled for q, qd, qdd at arbitrary times and
converted losslessly to a Drake ``PiecewisePolynomial``.

Failure modes are handled, never passed downstream: near-duplicate consecutive waypoints are
removed, a single point gives a stationary trajectory, a TOPP-RA failure (no solution, an
error inside toppra, or the path velocity stalling at zero) is retried on a denser grid and
then replaced by a conservative trapezoidal time scaling along the spline that provably
respects the limits. A spline that swings far from its waypoints (very unevenly spaced
waypoints) is replaced by straight joint-space segments timed rest to rest, which is also
available on request (``interpolation="polyline"``). Finally the trajectory is checked at
points inside every segment (denser where it is near a limit) and uniformly slowed down if
the discretization between gridpoints left a limit exceeded; a slow-down of more than 1%
triggers the dense-grid retry. The outcome is described by :class:`TimingReason` and
:class:`TimingNote` values in the :class:`TimingResult`.

Torque limits are not supported (they need a robot model; see ``timing_benchmark`` for the
comparison with Drake's model-based ``Toppra``).
"""

from __future__ import annotations

import dataclasses
import enum
import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import CubicSpline, PPoly

from planning.timing_errors import TimingInputError

if TYPE_CHECKING:
    from pydrake.trajectories import PiecewisePolynomial

#: Default joint speed limit of the UR5e, rad/s (each joint).
DEFAULT_VEL_LIMIT = math.pi
#: Default joint acceleration limit, rad/s^2 (each joint).
DEFAULT_ACC_LIMIT = 5.0
#: Default tolerance below which consecutive waypoints count as duplicates, rad (2-norm).
DEFAULT_DEDUPE_TOL = 1e-6
#: Default minimum number of TOPP-RA grid intervals over the whole path.
DEFAULT_GRID_INTERVALS = 100

# A path velocity sum below this (chord-rad/s) in a grid interval counts as a stall.
_STALL_SD = 1e-6
# Joint-limit slack for waypoints, rad (numerical noise from IK and YAML round trips).
_JOINT_LIMIT_TOL = 1e-9
# Relative margin kept below the limits at the check samples (covers peaks between them).
_CHECK_MARGIN = 1e-4
# Every spline piece gets at least this many TOPP-RA grid intervals.
_MIN_INTERVALS_PER_PIECE = 4
# A check slow-down larger than this (relative) triggers the dense-grid TOPP-RA retry.
_RETRY_SCALE = 0.01
# Slow-downs larger than this (relative) are reported with TimingNote.TIME_SCALED.
_TIME_SCALED_NOTE = 1e-3
# Relative margin kept below the torque limits at the samples.
_TORQUE_MARGIN = 5e-3
# A chord-length spline whose |dq/ds| (2-norm) exceeds this is ill-conditioned.
_MAX_SPLINE_SPEED = 10.0
# Duration of the Drake trajectory that stands for a zero-duration (stationary) trajectory.
_DRAKE_MIN_DURATION = 1e-6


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


class JointTrajectory:
    """A piecewise-polynomial joint trajectory q(t), t in [0, duration] s, q in rad.

    Segment k covers ``breaks[k] <= t <= breaks[k+1]`` and is
    ``q(t) = sum_m coeffs[k, m, :] * (t - breaks[k])**m``. Outside [0, duration] the
    trajectory holds its end positions with zero velocity and acceleration.

    Args:
        breaks: (K+1,) non-decreasing segment boundaries, s; breaks[0] must be 0.
        coeffs: (K, D+1, n) ascending-power coefficients per segment and joint.

    Instances are immutable (their arrays are read-only) and safe to share.
    """

    def __init__(self, breaks: ArrayLike, coeffs: ArrayLike) -> None:
        b = np.array(breaks, dtype=float)
        c = np.array(coeffs, dtype=float)
        if b.ndim != 1 or b.size < 2:
            raise TimingInputError(f"breaks must have shape (K+1,) with K >= 1, got {b.shape}")
        if c.ndim != 3 or c.shape[0] != b.size - 1:
            raise TimingInputError(
                f"coeffs must have shape (K, D+1, n) = ({b.size - 1}, D+1, n), got {c.shape}"
            )
        if b[0] != 0.0 or np.any(np.diff(b) < 0) or not np.all(np.isfinite(b)):
            raise TimingInputError("breaks must be finite, start at 0 and be non-decreasing")
        if not np.all(np.isfinite(c)):
            raise TimingInputError("coeffs must be finite")
        self._breaks = b
        self._c = [c]
        for _ in range(2):  # first and second derivative coefficients
            prev = self._c[-1]
            if prev.shape[1] > 1:
                m = np.arange(1, prev.shape[1], dtype=float)[None, :, None]
                self._c.append(prev[:, 1:, :] * m)
            else:
                self._c.append(np.zeros_like(prev))
        for arr in (self._breaks, *self._c):
            arr.flags.writeable = False

    @classmethod
    def stationary(cls, q: ArrayLike, duration: float = 0.0) -> JointTrajectory:
        """A trajectory holding q (n,) rad at zero velocity for ``duration`` s (>= 0)."""
        qq = np.asarray(q, dtype=float).reshape(1, 1, -1)
        if not (duration >= 0.0 and math.isfinite(duration)):
            raise TimingInputError(f"duration must be finite and >= 0, got {duration}")
        return cls([0.0, float(duration)], qq)

    def __deepcopy__(self, memo: dict) -> JointTrajectory:
        return self  # immutable

    @property
    def duration(self) -> float:
        """Total duration, s."""
        return float(self._breaks[-1])

    @property
    def num_joints(self) -> int:
        """Number of joints n."""
        return int(self._c[0].shape[2])

    @property
    def breaks(self) -> NDArray[np.float64]:
        """(K+1,) segment boundaries, s (read-only)."""
        return self._breaks

    @property
    def coefficients(self) -> NDArray[np.float64]:
        """(K, D+1, n) ascending-power position coefficients (read-only)."""
        return self._c[0]

    @property
    def start_position(self) -> NDArray[np.float64]:
        """q(0), (n,) rad."""
        return self.value(0.0)

    @property
    def end_position(self) -> NDArray[np.float64]:
        """q(duration), (n,) rad."""
        return self.value(self.duration)

    def _eval(self, t: ArrayLike, order: int) -> NDArray[np.float64]:
        tt = np.asarray(t, dtype=float)
        scalar = tt.ndim == 0
        tt = np.atleast_1d(tt)
        if tt.ndim != 1:
            raise TimingInputError(f"t must be a scalar or shape (N,), got {tt.shape}")
        if not np.all(np.isfinite(tt)):
            raise TimingInputError("t must be finite")
        c = self._c[order]
        T = self.duration
        tc = np.clip(tt, 0.0, T)
        k = np.clip(np.searchsorted(self._breaks, tc, side="right") - 1, 0, c.shape[0] - 1)
        tau = (tc - self._breaks[k])[:, None]
        ck = c[k]  # (N, D+1, n)
        out = ck[:, -1, :].copy()
        for m in range(c.shape[1] - 2, -1, -1):
            out = out * tau + ck[:, m, :]
        if order > 0:
            out[(tt < 0.0) | (tt > T)] = 0.0
        return out[0] if scalar else out

    def value(self, t: ArrayLike) -> NDArray[np.float64]:
        """Positions, rad: (n,) for scalar t (s), (N, n) for t of shape (N,)."""
        return self._eval(t, 0)

    def velocity(self, t: ArrayLike) -> NDArray[np.float64]:
        """Velocities qd, rad/s, shaped like :meth:`value`."""
        return self._eval(t, 1)

    def acceleration(self, t: ArrayLike) -> NDArray[np.float64]:
        """Accelerations qdd, rad/s^2, shaped like :meth:`value` (right-continuous)."""
        return self._eval(t, 2)

    def sample(
        self, t: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """(q, qd, qdd) at t; each (n,) for scalar t or (N, n) for t of shape (N,)."""
        return self._eval(t, 0), self._eval(t, 1), self._eval(t, 2)

    def time_scaled(self, factor: float) -> JointTrajectory:
        """The same path traversed ``factor`` (>= 1 slows down) times slower: q'(t) = q(t/f)."""
        if not (factor > 0.0 and math.isfinite(factor)):
            raise TimingInputError(f"factor must be finite and > 0, got {factor}")
        c = self._c[0]
        scale = factor ** -np.arange(c.shape[1], dtype=float)
        return JointTrajectory(self._breaks * factor, c * scale[None, :, None])

    def to_piecewise_polynomial(self) -> PiecewisePolynomial:
        """Convert to a Drake ``PiecewisePolynomial`` (n x 1 values) with the same segments.

        A zero-duration trajectory becomes a constant over [0, 1e-6] s, since Drake needs
        strictly increasing breaks. Zero-length segments are dropped for the same reason.
        """
        from pydrake.polynomial import Polynomial
        from pydrake.trajectories import PiecewisePolynomial

        if self.duration <= 0.0:
            q = self.value(0.0).reshape(-1, 1)
            return PiecewisePolynomial.ZeroOrderHold([0.0, _DRAKE_MIN_DURATION], np.hstack([q, q]))
        c = self._c[0]
        keep = np.diff(self._breaks) > 0.0
        polys = []
        for k in np.flatnonzero(keep):
            mat = np.empty((c.shape[2], 1), dtype=object)
            for j in range(c.shape[2]):
                mat[j, 0] = Polynomial(c[k, :, j].copy())
            polys.append(mat)
        breaks = np.concatenate([[0.0], np.cumsum(np.diff(self._breaks)[keep])])
        return PiecewisePolynomial(polys, breaks.tolist())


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


def _as_limits(value: ArrayLike, n: int, name: str) -> NDArray[np.float64]:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise TimingInputError(f"{name} must be a scalar or shape ({n},), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0.0):
        raise TimingInputError(f"{name} must be finite and > 0 for every joint, got {arr}")
    return arr


def _validate_path(path_q: ArrayLike) -> NDArray[np.float64]:
    try:
        q = np.array(path_q, dtype=float)
    except (TypeError, ValueError) as exc:
        raise TimingInputError(f"path_q must be a numeric (M, n) array: {exc}") from exc
    if q.ndim != 2 or q.shape[0] < 1 or q.shape[1] < 1:
        raise TimingInputError(
            f"path_q must have shape (M, n) with M >= 1 waypoints of n >= 1 joints "
            f"(n = 6 for the UR5e), got shape {q.shape}"
        )
    bad = ~np.all(np.isfinite(q), axis=1)
    if np.any(bad):
        raise TimingInputError(
            f"path_q must be finite; waypoints {np.flatnonzero(bad).tolist()} contain NaN or inf"
        )
    return q


def _check_joint_limits(
    q: NDArray[np.float64], joint_limits: tuple[ArrayLike, ArrayLike]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    n = q.shape[1]
    try:
        lower, upper = joint_limits
    except (TypeError, ValueError) as exc:
        raise TimingInputError("joint_limits must be a pair (lower (n,), upper (n,))") from exc
    lo = np.asarray(lower, dtype=float)
    hi = np.asarray(upper, dtype=float)
    if lo.shape != (n,) or hi.shape != (n,):
        raise TimingInputError(
            f"joint_limits must be (lower, upper) of shape ({n},) each, got {lo.shape}, {hi.shape}"
        )
    if np.any(np.isnan(lo)) or np.any(np.isnan(hi)) or np.any(lo > hi):
        raise TimingInputError(f"joint_limits need lower <= upper, got lower={lo}, upper={hi}")
    outside = (q < lo - _JOINT_LIMIT_TOL) | (q > hi + _JOINT_LIMIT_TOL)
    if np.any(outside):
        i, j = np.argwhere(outside)[0]
        raise TimingInputError(
            f"waypoint {i} joint {j} is {q[i, j]:.6g} rad, outside the joint limits "
            f"[{lo[j]:.6g}, {hi[j]:.6g}] rad ({int(outside.any(axis=1).sum())} waypoints outside)"
        )
    return lo, hi


def dedupe_waypoints(path_q: ArrayLike, tol: float = DEFAULT_DEDUPE_TOL) -> NDArray[np.float64]:
    """Remove consecutive waypoints closer than ``tol`` (rad, 2-norm) to the last one kept.

    The first waypoint is always kept, and so is the last one exactly (it replaces the
    previously kept waypoint when the two are near-duplicates). Returns (M', n), M' >= 1.
    """
    q = _validate_path(path_q)
    if not (tol >= 0.0 and math.isfinite(tol)):
        raise TimingInputError(f"dedupe tolerance must be finite and >= 0, got {tol}")
    kept = [0]
    for i in range(1, q.shape[0]):
        if np.linalg.norm(q[i] - q[kept[-1]]) > tol:
            kept.append(i)
    last = q.shape[0] - 1
    if kept[-1] != last and len(kept) > 1:
        kept[-1] = last
    return q[kept]


def _grid(knots: NDArray[np.float64], n_intervals: int, extra=()) -> NDArray[np.float64]:
    """Gridpoints containing every knot (and ``extra`` points), spacing <= length/n, and at
    least ``_MIN_INTERVALS_PER_PIECE`` intervals per spline piece (short pieces between close
    waypoints are where the curvature is largest)."""
    length = knots[-1]
    h = length / n_intervals
    parts = [knots[:1]]
    for a, b in zip(knots[:-1], knots[1:], strict=True):
        k = max(_MIN_INTERVALS_PER_PIECE, math.ceil((b - a) / h - 1e-9))
        parts.append(np.linspace(a, b, k + 1)[1:])
    grid = np.concatenate(parts)
    if len(extra):
        grid = np.union1d(grid, np.asarray(extra, dtype=float))
    grid[-1] = length
    # Drop points closer than a tiny fraction of the spacing (from ``extra``).
    keep = np.concatenate([[True], np.diff(grid) > 1e-9 * max(length, 1.0)])
    keep[-1] = True
    grid = grid[keep]
    if grid.size > 2 and grid[-1] - grid[-2] <= 1e-9 * max(length, 1.0):
        grid = np.delete(grid, -2)
    return grid


def _chord_spline(ss: NDArray[np.float64], wp: NDArray[np.float64]) -> PPoly:
    """The not-a-knot cubic spline through waypoints wp (M, n) at chord lengths ss (M,).

    Coefficients (4, M-1, n), descending powers of (s - ss[piece]). For M = 3 the not-a-knot
    spline is the interpolating parabola, built here directly (scipy solves a dense system
    for that case, which is slow when BLAS threads contend).
    """
    if wp.shape[0] != 3:
        return CubicSpline(ss, wp, bc_type="not-a-knot")
    h0, h1 = ss[1] - ss[0], ss[2] - ss[1]
    f01 = (wp[1] - wp[0]) / h0
    f12 = (wp[2] - wp[1]) / h1
    curv = (f12 - f01) / (h0 + h1)
    c = np.zeros((4, 2, wp.shape[1]))
    c[1] = curv
    c[2, 0] = f01 - curv * h0
    c[2, 1] = f01 + curv * h0
    c[3, 0] = wp[0]
    c[3, 1] = wp[1]
    return PPoly(c, ss)


def _compose(spline: PPoly, grid: NDArray[np.float64], sd: NDArray[np.float64]) -> JointTrajectory:
    """Exact q(s(t)) for constant path acceleration between gridpoints (grid contains knots)."""
    knots = spline.x
    c = spline.c  # (4, P, n), descending powers of (s - knot)
    ds = np.diff(grid)
    sd0, sd1 = sd[:-1], sd[1:]
    dt = 2.0 * ds / (sd0 + sd1)
    sdd = (sd1**2 - sd0**2) / (2.0 * ds)
    mid = 0.5 * (grid[:-1] + grid[1:])
    piece = np.clip(np.searchsorted(knots, mid, side="right") - 1, 0, c.shape[1] - 1)
    kseg = grid.size - 1
    # u(tau) = s(tau) - knot = (s_i - knot) + sd_i tau + sdd/2 tau^2, ascending coefficients.
    u = np.stack([grid[:-1] - knots[piece], sd0, 0.5 * sdd], axis=1)
    upow = [np.zeros((kseg, 7))]
    upow[0][:, 0] = 1.0
    for _ in range(3):
        prev = upow[-1]
        nxt = np.zeros((kseg, 7))
        for r in range(3):
            nxt[:, r:] += prev[:, : 7 - r] * u[:, r : r + 1]
        upow.append(nxt)
    coeffs = np.zeros((kseg, 7, c.shape[2]))
    for m in range(4):
        cm = c[3 - m, piece, :]  # (K, n) coefficient of (s - knot)^m
        coeffs += upow[m][:, :, None] * cm[:, None, :]
    breaks = np.concatenate([[0.0], np.cumsum(dt)])
    return JointTrajectory(breaks, coeffs)


class _SplinePath:
    """Adapter exposing a scipy cubic spline q(s) to toppra (its geometric-path protocol)."""

    def __init__(self, spline: PPoly) -> None:
        self.spline = spline
        self._d = (spline, spline.derivative(1), spline.derivative(2))
        self.path_interval = np.array([spline.x[0], spline.x[-1]])
        self.dof = int(spline.c.shape[2])
        self.waypoints = None

    def __call__(self, s: ArrayLike, order: int = 0) -> NDArray[np.float64]:
        return self._d[order](s)

    # The older toppra path interface, used by its torque constraint.
    def eval(self, s: ArrayLike) -> NDArray[np.float64]:
        return self._d[0](s)

    def evald(self, s: ArrayLike) -> NDArray[np.float64]:
        return self._d[1](s)

    def evaldd(self, s: ArrayLike) -> NDArray[np.float64]:
        return self._d[2](s)


def _interval_speed_max(spline: PPoly, grid: NDArray[np.float64]) -> NDArray[np.float64]:
    """(N, n): exact max over each grid interval of |q'_j(s)| (grid contains the knots)."""
    knots, c = spline.x, spline.c
    piece = np.clip(
        np.searchsorted(knots, 0.5 * (grid[:-1] + grid[1:]), side="right") - 1,
        0,
        c.shape[1] - 1,
    )
    a, b, c1 = 3.0 * c[0, piece], 2.0 * c[1, piece], c[2, piece]  # q' = a u^2 + b u + c1
    u0 = (grid[:-1] - knots[piece])[:, None]
    u1 = (grid[1:] - knots[piece])[:, None]
    best = np.maximum(np.abs((a * u0 + b) * u0 + c1), np.abs((a * u1 + b) * u1 + c1))
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = np.where(a != 0.0, -b / (2.0 * a), u0)
    inside = (uv > u0) & (uv < u1)
    uv = np.where(inside, uv, u0)
    return np.maximum(best, np.abs((a * uv + b) * uv + c1))


def _interval_velocity_constraint(vel: NDArray[np.float64]):
    """A toppra joint-velocity constraint that holds on the whole path, not just at gridpoints.

    At gridpoint i it bounds x = sd^2 by min_j (v_j / M_ij)^2, M_ij the largest |q'_j| over
    the grid intervals next to s_i. TOPP-RA's x is linear in s between gridpoints, so on
    every interval x <= (v_j / max |q'_j|)^2 and |q'_j| sd <= v_j everywhere.
    """
    import toppra.constraint as constraint

    class IntervalJointVelocityConstraint(constraint.JointVelocityConstraint):
        def compute_constraint_params(self, path, gridpoints):
            if not isinstance(path, _SplinePath):
                return super().compute_constraint_params(path, gridpoints)
            m = _interval_speed_max(path.spline, np.asarray(gridpoints, dtype=float))
            adj = np.maximum(np.vstack([m[:1], m]), np.vstack([m, m[-1:]]))  # (N+1, n)
            with np.errstate(divide="ignore"):
                sd_max = np.min(self.vlim[:, 1] / adj, axis=1)
            x_max = np.minimum(sd_max, 1e8) ** 2  # toppra's own cap on sd
            xbound = np.column_stack([np.zeros_like(x_max), x_max])
            return None, None, None, None, None, None, xbound

    return IntervalJointVelocityConstraint(vel)


@functools.lru_cache(maxsize=32)
def _toppra_constraints(vel: tuple[float, ...], acc: tuple[float, ...]) -> tuple:
    """toppra constraint objects for given limits (stateless; cached: they are slow to build)."""
    import toppra.constraint as constraint

    return (
        _interval_velocity_constraint(np.array(vel)),
        constraint.JointAccelerationConstraint(np.array(acc)),
    )


def _toppra_profile(
    spline: PPoly,
    grid: NDArray[np.float64],
    vel: NDArray[np.float64],
    acc: NDArray[np.float64],
    extra: tuple = (),
) -> tuple[NDArray[np.float64] | None, TimingNote | None, str]:
    """Run TOPP-RA (seidel) for zero start and end path velocity.

    Returns (sd at the gridpoints, None, log) on success, or (None, the note saying why it
    failed, log). Errors raised inside toppra count as failures (the caller falls back).
    """
    import toppra.algorithm as algo

    where = f"toppra on {grid.size} gridpoints"
    cons = list(_toppra_constraints(tuple(vel.tolist()), tuple(acc.tolist()))) + list(extra)
    try:
        inst = algo.TOPPRA(cons, _SplinePath(spline), gridpoints=grid, solver_wrapper="seidel")
        _, sd, _ = inst.compute_parameterization(0.0, 0.0)
    except (ValueError, RuntimeError, ArithmeticError, IndexError, np.linalg.LinAlgError) as exc:
        return None, TimingNote.TOPPRA_FAILED, f"{where}: raised {type(exc).__name__}: {exc}"
    if sd is None:
        code = inst.problem_data.return_code
        return None, TimingNote.TOPPRA_FAILED, f"{where}: no solution ({code.name})"
    sd = np.maximum(np.asarray(sd, dtype=float).reshape(-1), 0.0)
    if sd.shape != grid.shape or not np.all(np.isfinite(sd)):
        return None, TimingNote.TOPPRA_FAILED, f"{where}: malformed profile"
    if np.any(sd[:-1] + sd[1:] < _STALL_SD):
        return None, TimingNote.PATH_VELOCITY_STALLED, f"{where}: path velocity stalled at 0"
    return sd, None, f"{where}: ok"


def _spline_derivative_bounds(
    spline: PPoly,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Exact max |q'(s)| and max |q''(s)| per joint of a cubic spline."""
    knots = spline.x
    c = spline.c  # (4, P, n)
    h = np.diff(knots)[:, None]
    d1 = spline.derivative(1)
    d2 = spline.derivative(2)
    # q'' is piecewise linear: its extremes are at knots.
    d2max = np.max(np.abs(d2(knots)), axis=0)
    # q' is piecewise quadratic 3a x^2 + 2b x + c1: extremes at knots or at x = -b / (3a).
    a, b = c[0], c[1]
    with np.errstate(divide="ignore", invalid="ignore"):
        xv = np.where(np.abs(a) > 0, -b / (3.0 * a), -1.0)
    inside = (xv > 0) & (xv < h)
    xs = np.where(inside, xv, 0.0)
    vert = 3 * a * xs**2 + 2 * b * xs + c[2]
    d1max = np.max(np.abs(d1(knots)), axis=0)
    d1max = np.maximum(d1max, np.max(np.where(inside, np.abs(vert), 0.0), axis=0))
    return d1max, d2max


def _trapezoid_profile(
    spline: PPoly, vel: NDArray[np.float64], acc: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Conservative trapezoidal sd(s) that respects the limits everywhere on the path.

    With D1 = max|q'|, D2 = max|q''| per joint: |qd| = |q'| sd <= D1 sd_max <= vel and
    |qdd| = |q'' sd^2 + q' sdd| <= D2 sd_max^2 + D1 sdd_max <= acc. Returns (grid, sd).
    """
    knots = spline.x
    length = knots[-1]
    d1, d2 = _spline_derivative_bounds(spline)
    d1 = np.maximum(d1, 1e-12)
    sd_max = float(np.min(vel / d1))
    pos = d2 > 0
    if np.any(pos):
        sd_max = min(sd_max, float(np.min(np.sqrt(acc[pos] / (2.0 * d2[pos])))))
    sdd_max = float(np.min((acc - d2 * sd_max**2) / d1))
    s_acc = sd_max**2 / (2.0 * sdd_max)
    if 2.0 * s_acc >= length:  # triangular profile
        extra = [0.5 * length]
    else:
        extra = [s_acc, length - s_acc]
    grid = _grid(knots, DEFAULT_GRID_INTERVALS, extra)
    sd = np.sqrt(
        np.maximum(
            np.minimum.reduce(
                [np.full_like(grid, sd_max**2), 2 * sdd_max * grid, 2 * sdd_max * (length - grid)]
            ),
            0.0,
        )
    )
    return grid, sd


def _polyline_trajectory(
    wp: NDArray[np.float64], vel: NDArray[np.float64], acc: NDArray[np.float64]
) -> JointTrajectory:
    """Straight segments between waypoints (M, n), each a time-optimal rest-to-rest trapezoid.

    Along q = q_a + u s (unit u), |qd_j| = |u_j| sd and |qdd_j| = |u_j| |sdd|, so the box
    limits become sd <= min_j vel_j/|u_j| and |sdd| <= min_j acc_j/|u_j|: exact, not
    conservative.
    """
    n = wp.shape[1]
    breaks = [0.0]
    coeffs = []
    for qa, qb in zip(wp[:-1], wp[1:], strict=True):
        d = qb - qa
        length = float(np.linalg.norm(d))
        u = d / length
        au = np.abs(u)
        nz = au > 0
        # (1 - 1e-9): land inside the limits despite rounding.
        v_max = float(np.min(vel[nz] / au[nz])) * (1.0 - 1e-9)
        a_max = float(np.min(acc[nz] / au[nz])) * (1.0 - 1e-9)
        if v_max**2 / a_max >= length:  # triangular: never reaches v_max
            t_a = math.sqrt(length / a_max)
            pieces = [(0.0, 0.0, a_max, t_a), (0.5 * length, a_max * t_a, -a_max, t_a)]
        else:
            t_a = v_max / a_max
            s_a = 0.5 * v_max * t_a
            t_c = (length - 2 * s_a) / v_max
            pieces = [
                (0.0, 0.0, a_max, t_a),
                (s_a, v_max, 0.0, t_c),
                (length - s_a, v_max, -a_max, t_a),
            ]
        for s0, sd0, sdd, dt in pieces:
            c = np.zeros((3, n))
            c[0] = qa + u * s0
            c[1] = u * sd0
            c[2] = 0.5 * u * sdd
            coeffs.append(c)
            breaks.append(breaks[-1] + dt)
        # Land exactly on the waypoint at the end of the segment.
        coeffs[-1][0] = qb - coeffs[-1][1] * pieces[-1][3] - coeffs[-1][2] * pieces[-1][3] ** 2
    return JointTrajectory(np.array(breaks), np.array(coeffs))


def _segment_maxima(
    c: NDArray[np.float64], dt: NDArray[np.float64], frac: NDArray[np.float64], lim
) -> NDArray[np.float64]:
    """Per segment, max over tau = frac * dt and joints of |poly(tau)| / lim: (K,)."""
    tau = (dt[:, None] * frac[None, :])[:, :, None]  # (K, P, 1)
    out = np.broadcast_to(c[:, None, -1, :], (c.shape[0], frac.size, c.shape[2])).copy()
    for m in range(c.shape[1] - 2, -1, -1):
        out = out * tau + c[:, None, m, :]
    return np.max(np.abs(out) / lim, axis=(1, 2))


def limit_ratios(
    traj: JointTrajectory,
    vel_limits: ArrayLike,
    acc_limits: ArrayLike,
    rate_hz: float | None = 1000.0,
    points_per_segment: int = 0,
    refine_points: int = 33,
) -> tuple[float, float]:
    """Max over samples of |qd|/vel_limit and |qdd|/acc_limit (1.0 = at the limit).

    Samples at ``rate_hz`` (None: not at all) from 0 to the duration (end included). With
    ``points_per_segment`` > 0 also that many evenly spaced points inside every segment, ends
    included and evaluated with that segment's polynomial (both one-sided limits at the
    breaks); segments whose samples come within 3% of the largest are sampled again at
    ``refine_points`` points, to catch peaks between samples where the limit is active.
    """
    n = traj.num_joints
    vel = _as_limits(vel_limits, n, "vel_limits")
    acc = _as_limits(acc_limits, n, "acc_limits")
    T = traj.duration
    if T <= 0.0:
        return 0.0, 0.0
    rv = ra = 0.0
    if rate_hz is not None:
        if not (rate_hz > 0.0 and math.isfinite(rate_hz)):
            raise TimingInputError(f"rate_hz must be finite and > 0 or None, got {rate_hz}")
        t_all = np.append(np.arange(0.0, T, 1.0 / rate_hz), T)
        for t in np.array_split(t_all, max(1, t_all.size // 100_000)):  # bounded memory
            rv = max(rv, float(np.max(np.abs(traj.velocity(t)) / vel)))
            ra = max(ra, float(np.max(np.abs(traj.acceleration(t)) / acc)))
    if points_per_segment > 0:
        dt = np.diff(traj.breaks)
        frac = np.linspace(0.0, 1.0, max(2, points_per_segment))
        dense = np.linspace(0.0, 1.0, max(2, refine_points))
        for order, lim in ((1, vel), (2, acc)):
            c = traj._c[order]
            per_seg = _segment_maxima(c, dt, frac, lim)
            r = float(np.max(per_seg))
            near = per_seg >= 0.97 * r
            if refine_points > points_per_segment and np.any(near):
                r = max(r, float(np.max(_segment_maxima(c[near], dt[near], dense, lim))))
            if order == 1:
                rv = max(rv, r)
            else:
                ra = max(ra, r)
    return rv, ra


def _meet_limits(
    traj: JointTrajectory,
    vel: NDArray[np.float64],
    acc: NDArray[np.float64],
    points_per_segment: int,
) -> tuple[JointTrajectory, float]:
    """Slow ``traj`` down uniformly (if needed) so it meets the limits at the check samples,
    with a small margin for the peaks between samples. Returns (trajectory, factor >= 1)."""
    rv, ra = limit_ratios(traj, vel, acc, None, points_per_segment)
    scale = max(1.0, rv * (1.0 + _CHECK_MARGIN), math.sqrt(ra * (1.0 + _CHECK_MARGIN)))
    return (traj.time_scaled(scale) if scale > 1.0 else traj), scale


def _torque_setup(torque_limits, inverse_dynamics, n: int):  # noqa: ANN001, ANN202
    """(limits (n,), inverse dynamics, toppra constraint) or None when no torque limits."""
    if torque_limits is None and inverse_dynamics is None:
        return None
    if torque_limits is None or inverse_dynamics is None:
        raise TimingInputError("torque_limits and inverse_dynamics must be given together")
    tau = _as_limits(torque_limits, n, "torque_limits")
    import toppra.constraint as constraint

    def inv_dyn(q, qd, qdd):  # noqa: ANN001, ANN202 - toppra's calling convention
        return np.asarray(inverse_dynamics(q, qd, qdd), dtype=float)

    cons = constraint.JointTorqueConstraint(inv_dyn, np.c_[-tau, tau], np.zeros(n))
    return tau, inverse_dynamics, cons


def torque_ratio(
    traj: JointTrajectory, tau: NDArray, inverse_dynamics, samples: int = 400
) -> float:  # noqa: ANN001
    """Largest |tau_j(t)| / limit_j over ``samples`` evenly spaced times of ``traj``."""
    t = np.linspace(0.0, traj.duration, samples)
    q, qd, qdd = traj.sample(t)
    worst = 0.0
    for k in range(len(t)):
        worst = max(worst, float(np.max(np.abs(inverse_dynamics(q[k], qd[k], qdd[k])) / tau)))
    return worst


def _meet_torque(result: TimingResult, tau: NDArray, inverse_dynamics) -> TimingResult:  # noqa: ANN001
    traj = result.trajectory
    if torque_ratio(traj, tau, inverse_dynamics) <= 1.0 - _TORQUE_MARGIN:
        return result
    notes = set(result.notes)
    lo, hi = 1.0, 10.0
    if torque_ratio(traj.time_scaled(hi), tau, inverse_dynamics) > 1.0:
        notes.add(TimingNote.TORQUE_INFEASIBLE)
        return dataclasses.replace(result, notes=frozenset(notes))
    for _ in range(20):  # bisection on the slow-down factor
        mid = 0.5 * (lo + hi)
        # A 0.5% margin covers peaks between the samples.
        if torque_ratio(traj.time_scaled(mid), tau, inverse_dynamics) > 1.0 - _TORQUE_MARGIN:
            lo = mid
        else:
            hi = mid
    notes.add(TimingNote.TORQUE_SCALED)
    return dataclasses.replace(
        result,
        trajectory=traj.time_scaled(hi),
        notes=frozenset(notes),
        time_scale=result.time_scale * hi,
        attempts=(*result.attempts, f"slowed down by {hi:.4f} to meet the torque limits"),
    )


def parameterize(
    path_q: ArrayLike,
    vel_limits: ArrayLike = DEFAULT_VEL_LIMIT,
    acc_limits: ArrayLike = DEFAULT_ACC_LIMIT,
    *,
    joint_limits: tuple[ArrayLike, ArrayLike] | None = None,
    dedupe_tol: float = DEFAULT_DEDUPE_TOL,
    grid_intervals: int = DEFAULT_GRID_INTERVALS,
    dense_factor: int = 4,
    check_points_per_segment: int = 9,
    interpolation: str = "spline",
    torque_limits: ArrayLike | None = None,
    inverse_dynamics: Callable[[NDArray, NDArray, NDArray], NDArray] | None = None,
) -> TimingResult:
    """Time-parameterize a joint path so it starts and ends at rest, as fast as the limits allow.

    Args:
        path_q: (M, n) joint waypoints, rad, M >= 1 (n = 6 for the UR5e).
        vel_limits: joint speed limits, rad/s, scalar or (n,), each > 0 (default pi).
        acc_limits: joint acceleration limits, rad/s^2, scalar or (n,), each > 0 (default 5).
        joint_limits: optional (lower (n,), upper (n,)) position limits, rad; every waypoint
            must lie inside them.
        dedupe_tol: consecutive waypoints closer than this (rad, 2-norm) are merged.
        grid_intervals: minimum number of TOPP-RA grid intervals over the path (>= 2).
        dense_factor: grid refinement (>= 2) of the TOPP-RA retry, made after a failure or
            when the result had to be slowed down by more than 1% to meet the limits.
        check_points_per_segment: evenly spaced samples per polynomial segment (ends
            included, >= 2) at which the final limit check evaluates qd and qdd (segments
            near the limits are then sampled at 33 points).
        interpolation: "spline" (default: C2 cubic spline through the waypoints, the arm
            does not stop at them) or "polyline" (straight joint-space segments, the arm
            stops at every waypoint; exactly the segments a collision checker saw).
        torque_limits: optional (n,) joint torque limits, N m (> 0), with
            ``inverse_dynamics(q, qd, qdd) -> tau`` (each (n,)), e.g. from
            :func:`planning.dynamics.drake_inverse_dynamics`. TOPP-RA then also honours
            |tau| <= limit; the result is checked along the trajectory and slowed down if a
            sample exceeds a limit (TimingNote.TORQUE_SCALED), or flagged
            TimingNote.TORQUE_INFEASIBLE if even a 10x slow-down cannot meet it (gravity alone
            exceeds the limit).

    Returns:
        A :class:`TimingResult`; it always holds a trajectory that respects the limits at the
        check samples.

    Raises:
        TimingInputError: malformed path or limits, or a waypoint outside ``joint_limits``.
    """
    q = _validate_path(path_q)
    n = q.shape[1]
    vel = _as_limits(vel_limits, n, "vel_limits")
    acc = _as_limits(acc_limits, n, "acc_limits")
    if not (isinstance(grid_intervals, int | np.integer) and grid_intervals >= 2):
        raise TimingInputError(f"grid_intervals must be an integer >= 2, got {grid_intervals!r}")
    if not (isinstance(dense_factor, int | np.integer) and dense_factor >= 2):
        raise TimingInputError(f"dense_factor must be an integer >= 2, got {dense_factor!r}")
    if not (
        isinstance(check_points_per_segment, int | np.integer) and check_points_per_segment >= 2
    ):
        raise TimingInputError(
            f"check_points_per_segment must be an integer >= 2, got {check_points_per_segment!r}"
        )
    if interpolation not in ("spline", "polyline"):
        raise TimingInputError(
            f"interpolation must be 'spline' or 'polyline', got {interpolation!r}"
        )
    limits = _check_joint_limits(q, joint_limits) if joint_limits is not None else None
    torque = _torque_setup(torque_limits, inverse_dynamics, n)
    extra_constraints = () if torque is None else (torque[2],)
    result = _parameterize_body(
        q,
        vel,
        acc,
        limits,
        dedupe_tol,
        grid_intervals,
        dense_factor,
        check_points_per_segment,
        interpolation,
        extra_constraints,
    )
    if torque is None or result.reason is TimingReason.STATIONARY:
        return result
    return _meet_torque(result, torque[0], torque[1])


def _parameterize_body(
    q: NDArray[np.float64],
    vel: NDArray[np.float64],
    acc: NDArray[np.float64],
    limits,  # noqa: ANN001
    dedupe_tol: float,
    grid_intervals: int,
    dense_factor: int,
    check_points_per_segment: int,
    interpolation: str,
    extra_constraints: tuple,
) -> TimingResult:
    notes: set[TimingNote] = set()
    wp = dedupe_waypoints(q, dedupe_tol)
    if wp.shape[0] < q.shape[0]:
        notes.add(TimingNote.DEDUPLICATED_WAYPOINTS)
    if wp.shape[0] == 1:
        return TimingResult(
            trajectory=JointTrajectory.stationary(wp[0]),
            reason=TimingReason.STATIONARY,
            notes=frozenset(notes),
            waypoints=wp,
            attempts=("single distinct waypoint: stationary",),
        )

    ss = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(wp, axis=0), axis=1))])
    attempts: list[str] = []
    spline = None
    if interpolation == "spline":
        spline = _chord_spline(ss, wp)
        speed = float(np.max(np.linalg.norm(spline(_grid(ss, grid_intervals), 1), axis=1)))
        if speed > _MAX_SPLINE_SPEED:
            notes.add(TimingNote.ILL_CONDITIONED_SPLINE)
            attempts.append(f"spline |dq/ds| reaches {speed:.3g}: ill-conditioned")
            spline = None
    if spline is None:
        attempts.append("straight segments, rest to rest")
        return TimingResult(
            trajectory=_polyline_trajectory(wp, vel, acc),
            reason=TimingReason.POLYLINE,
            notes=frozenset(notes),
            waypoints=wp,
            path_length=float(ss[-1]),
            attempts=tuple(attempts),
        )
    # TOPP-RA on the default grid; on failure, or when the grid was too coarse for the path's
    # curvature (the check then slows the result down a lot), again on a denser grid.
    best = None
    for k, reason_k in ((1, TimingReason.TOPPRA), (dense_factor, TimingReason.TOPPRA_DENSE_GRID)):
        grid = _grid(ss, grid_intervals * k)
        sd, failure, log = _toppra_profile(spline, grid, vel, acc, extra_constraints)
        attempts.append(log)
        if sd is None:
            notes.add(failure)
            continue
        traj, scale = _meet_limits(_compose(spline, grid, sd), vel, acc, check_points_per_segment)
        if scale > 1.0 + _TIME_SCALED_NOTE:
            attempts.append(f"slowed down by {scale:.6f} to meet the limits")
        if best is None or traj.duration < best[0].duration:
            best = (traj, scale, reason_k)
        if scale <= 1.0 + _RETRY_SCALE:
            break
    if best is None:
        grid, sd = _trapezoid_profile(spline, vel, acc)
        attempts.append(f"trapezoidal fallback on {grid.size} gridpoints")
        traj, scale = _meet_limits(_compose(spline, grid, sd), vel, acc, check_points_per_segment)
        best = (traj, scale, TimingReason.TRAPEZOIDAL_FALLBACK)
    traj, scale, reason = best
    if scale > 1.0 + _TIME_SCALED_NOTE:
        notes.add(TimingNote.TIME_SCALED)

    if limits is not None:
        qs = spline(_grid(ss, 4 * grid_intervals))
        if np.any(qs < limits[0] - _JOINT_LIMIT_TOL) or np.any(qs > limits[1] + _JOINT_LIMIT_TOL):
            notes.add(TimingNote.LEAVES_JOINT_LIMITS)

    return TimingResult(
        trajectory=traj,
        reason=reason,
        notes=frozenset(notes),
        waypoints=wp,
        path_length=float(ss[-1]),
        time_scale=scale,
        attempts=tuple(attempts),
    )
