"""Checking a timed trajectory against velocity, acceleration and torque limits, and uniform
slow-downs that make it meet them."""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planning.timing.errors import TimingInputError
from planning.timing.result import TimingNote, TimingResult
from planning.timing.trajectory import JointTrajectory

if TYPE_CHECKING:
    pass


# Relative margin kept below the limits at the check samples (covers peaks between them).
CHECK_MARGIN = 1e-4
# Relative margin kept below the torque limits at the samples.
TORQUE_MARGIN = 5e-3


def as_limits(value: ArrayLike, n: int, name: str) -> NDArray[np.float64]:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise TimingInputError(f"{name} must be a scalar or shape ({n},), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0.0):
        raise TimingInputError(f"{name} must be finite and > 0 for every joint, got {arr}")
    return arr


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
    vel = as_limits(vel_limits, n, "vel_limits")
    acc = as_limits(acc_limits, n, "acc_limits")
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


def meet_limits(
    traj: JointTrajectory,
    vel: NDArray[np.float64],
    acc: NDArray[np.float64],
    points_per_segment: int,
) -> tuple[JointTrajectory, float]:
    """Slow ``traj`` down uniformly (if needed) so it meets the limits at the check samples,
    with a small margin for the peaks between samples. Returns (trajectory, factor >= 1)."""
    rv, ra = limit_ratios(traj, vel, acc, None, points_per_segment)
    scale = max(1.0, rv * (1.0 + CHECK_MARGIN), math.sqrt(ra * (1.0 + CHECK_MARGIN)))
    return (traj.time_scaled(scale) if scale > 1.0 else traj), scale


def torque_setup(torque_limits, inverse_dynamics, n: int):
    """(limits (n,), inverse dynamics, toppra constraint) or None when no torque limits."""
    if torque_limits is None and inverse_dynamics is None:
        return None
    if torque_limits is None or inverse_dynamics is None:
        raise TimingInputError("torque_limits and inverse_dynamics must be given together")
    tau = as_limits(torque_limits, n, "torque_limits")
    import toppra.constraint as constraint

    def inv_dyn(q, qd, qdd):
        return np.asarray(inverse_dynamics(q, qd, qdd), dtype=float)

    cons = constraint.JointTorqueConstraint(inv_dyn, np.c_[-tau, tau], np.zeros(n))
    return tau, inverse_dynamics, cons


def torque_ratio(
    traj: JointTrajectory, tau: NDArray, inverse_dynamics, samples: int = 400
) -> float:
    """Largest |tau_j(t)| / limit_j over ``samples`` evenly spaced times of ``traj``."""
    t = np.linspace(0.0, traj.duration, samples)
    q, qd, qdd = traj.sample(t)
    worst = 0.0
    for k in range(len(t)):
        worst = max(worst, float(np.max(np.abs(inverse_dynamics(q[k], qd[k], qdd[k])) / tau)))
    return worst


def meet_torque(result: TimingResult, tau: NDArray, inverse_dynamics) -> TimingResult:
    traj = result.trajectory
    if torque_ratio(traj, tau, inverse_dynamics) <= 1.0 - TORQUE_MARGIN:
        return result
    notes = set(result.notes)
    lo, hi = 1.0, 10.0
    if torque_ratio(traj.time_scaled(hi), tau, inverse_dynamics) > 1.0:
        notes.add(TimingNote.TORQUE_INFEASIBLE)
        return dataclasses.replace(result, notes=frozenset(notes))
    for _ in range(20):  # bisection on the slow-down factor
        mid = 0.5 * (lo + hi)
        # A 0.5% margin covers peaks between the samples.
        if torque_ratio(traj.time_scaled(mid), tau, inverse_dynamics) > 1.0 - TORQUE_MARGIN:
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
