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

Torque limits are optional: given ``torque_limits`` and an ``inverse_dynamics`` callable (e.g.
:func:`planning.timing.dynamics.drake_inverse_dynamics`), the trajectory is slowed down
uniformly until every sampled torque is within its limit (:mod:`planning.timing.limits`).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import CubicSpline, PPoly

from planning.timing.errors import TimingInputError
from planning.timing.fallbacks import polyline_trajectory, trapezoid_profile
from planning.timing.grid import DEFAULT_GRID_INTERVALS, path_grid
from planning.timing.limits import as_limits, meet_limits, meet_torque, torque_setup
from planning.timing.result import TimingNote, TimingReason, TimingResult
from planning.timing.trajectory import JointTrajectory

if TYPE_CHECKING:
    pass


#: Default joint speed limit of the UR5e, rad/s (each joint).
DEFAULT_VEL_LIMIT = math.pi
#: Default joint acceleration limit, rad/s^2 (each joint).
DEFAULT_ACC_LIMIT = 5.0
#: Default tolerance below which consecutive waypoints count as duplicates, rad (2-norm).
DEFAULT_DEDUPE_TOL = 1e-6

# A path velocity sum below this (chord-rad/s) in a grid interval counts as a stall.
_STALL_SD = 1e-6
# Joint-limit slack for waypoints, rad (numerical noise from IK and YAML round trips).
_JOINT_LIMIT_TOL = 1e-9
# A check slow-down larger than this (relative) triggers the dense-grid TOPP-RA retry.
_RETRY_SCALE = 0.01
# Slow-downs larger than this (relative) are reported with TimingNote.TIME_SCALED.
_TIME_SCALED_NOTE = 1e-3
# A chord-length spline whose |dq/ds| (2-norm) exceeds this is ill-conditioned.
_MAX_SPLINE_SPEED = 10.0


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


def chord_spline(ss: NDArray[np.float64], wp: NDArray[np.float64]) -> PPoly:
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


def compose_trajectory(
    spline: PPoly, grid: NDArray[np.float64], sd: NDArray[np.float64]
) -> JointTrajectory:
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


def toppra_profile(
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
            :func:`planning.timing.dynamics.drake_inverse_dynamics`. TOPP-RA then also honours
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
    vel = as_limits(vel_limits, n, "vel_limits")
    acc = as_limits(acc_limits, n, "acc_limits")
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
    torque = torque_setup(torque_limits, inverse_dynamics, n)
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
    return meet_torque(result, torque[0], torque[1])


def _parameterize_body(
    q: NDArray[np.float64],
    vel: NDArray[np.float64],
    acc: NDArray[np.float64],
    limits,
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
        spline = chord_spline(ss, wp)
        speed = float(np.max(np.linalg.norm(spline(path_grid(ss, grid_intervals), 1), axis=1)))
        if speed > _MAX_SPLINE_SPEED:
            notes.add(TimingNote.ILL_CONDITIONED_SPLINE)
            attempts.append(f"spline |dq/ds| reaches {speed:.3g}: ill-conditioned")
            spline = None
    if spline is None:
        attempts.append("straight segments, rest to rest")
        return TimingResult(
            trajectory=polyline_trajectory(wp, vel, acc),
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
        grid = path_grid(ss, grid_intervals * k)
        sd, failure, log = toppra_profile(spline, grid, vel, acc, extra_constraints)
        attempts.append(log)
        if sd is None:
            notes.add(failure)
            continue
        traj, scale = meet_limits(
            compose_trajectory(spline, grid, sd), vel, acc, check_points_per_segment
        )
        if scale > 1.0 + _TIME_SCALED_NOTE:
            attempts.append(f"slowed down by {scale:.6f} to meet the limits")
        if best is None or traj.duration < best[0].duration:
            best = (traj, scale, reason_k)
        if scale <= 1.0 + _RETRY_SCALE:
            break
    if best is None:
        grid, sd = trapezoid_profile(spline, vel, acc)
        attempts.append(f"trapezoidal fallback on {grid.size} gridpoints")
        traj, scale = meet_limits(
            compose_trajectory(spline, grid, sd), vel, acc, check_points_per_segment
        )
        best = (traj, scale, TimingReason.TRAPEZOIDAL_FALLBACK)
    traj, scale, reason = best
    if scale > 1.0 + _TIME_SCALED_NOTE:
        notes.add(TimingNote.TIME_SCALED)

    if limits is not None:
        qs = spline(path_grid(ss, 4 * grid_intervals))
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
