"""Comparison of :func:`planning.timing.toppra.parameterize` with Drake's ``Toppra``.

Drake's ``pydrake.multibody.optimization.Toppra`` needs a ``MultibodyPlant``; with joint-space
constraints only (``AddJointVelocityLimit``, ``AddJointAccelerationLimit``) the plant's
dynamics do not matter, so a chain of n revolute joints built in code stands in for the arm.
Both solvers get the same spline path, the same gridpoints and the same limits.
"""

from __future__ import annotations

import math
import time

import numpy as np
from numpy.typing import ArrayLike
from scipy.interpolate import PPoly

from planning.timing import (
    DEFAULT_ACC_LIMIT,
    DEFAULT_GRID_INTERVALS,
    DEFAULT_VEL_LIMIT,
    JointTrajectory,
    TimingReason,
    limit_ratios,
    parameterize,
)
from planning.timing.errors import TimingInputError
from planning.timing.grid import path_grid
from planning.timing.limits import as_limits
from planning.timing.toppra import chord_spline, compose_trajectory


def revolute_chain_plant(num_joints: int = 6):
    """A finalized ``MultibodyPlant`` of ``num_joints`` revolute joints in a serial chain.

    Links are 1 kg, 0.1 m apart, joint axes alternate z / y. Only its joint count matters for
    joint-space TOPP-RA constraints.
    """
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.multibody.tree import RevoluteJoint, SpatialInertia, UnitInertia

    if num_joints < 1:
        raise TimingInputError(f"num_joints must be >= 1, got {num_joints}")
    plant = MultibodyPlant(0.0)
    inertia = SpatialInertia(1.0, np.zeros(3), UnitInertia.SolidSphere(0.05))
    parent = plant.world_body()
    for i in range(num_joints):
        body = plant.AddRigidBody(f"link{i + 1}", inertia)
        axis = np.array([0.0, 0.0, 1.0]) if i % 2 == 0 else np.array([0.0, 1.0, 0.0])
        plant.AddJoint(
            RevoluteJoint(
                f"joint{i + 1}",
                parent.body_frame(),
                body.body_frame(),
                axis,
            )
        )
        parent = body
    plant.Finalize()
    return plant


def _drake_path(spline: PPoly):
    """The spline q(s) as a Drake ``PiecewisePolynomial`` (exactly the same polynomials)."""
    from pydrake.polynomial import Polynomial
    from pydrake.trajectories import PiecewisePolynomial

    c = spline.c  # (4, P, n) descending
    polys = []
    for p in range(c.shape[1]):
        mat = np.empty((c.shape[2], 1), dtype=object)
        for j in range(c.shape[2]):
            mat[j, 0] = Polynomial(c[::-1, p, j].copy())
        polys.append(mat)
    return PiecewisePolynomial(polys, spline.x.tolist())


def compare_with_drake(
    path: ArrayLike,
    vel_limits: ArrayLike = DEFAULT_VEL_LIMIT,
    acc_limits: ArrayLike = DEFAULT_ACC_LIMIT,
    *,
    grid_intervals: int = DEFAULT_GRID_INTERVALS,
    plant=None,
) -> dict:
    """Time-parameterize ``path`` (M, n) rad with ours and with Drake's Toppra.

    Both use the chord-length cubic spline through the (de-duplicated) waypoints, our
    gridpoints, and the same velocity (rad/s) and acceleration (rad/s^2) limits.

    Returns a dict: ``ours_s``, ``drake_s`` (durations, s; ``drake_s`` is NaN when Drake
    finds no solution), ``ratio`` (ours / Drake's), ``reason`` (ours, a ``TimingReason``
    value), ``ours_ms``, ``drake_ms`` (wall time of each solve, ms), ``drake_ok`` (bool),
    ``same_path`` (False when ours used straight segments, ``TimingReason.POLYLINE``, while
    Drake timed the spline). When Drake solves, also ``drake_limit_ratio`` (max of
    |qd|/v_lim and |qdd|/a_lim of Drake's trajectory at 1 kHz; above 1 means Drake's result
    breaks a limit), ``drake_feasible_s`` (Drake's duration after the uniform slow-down that
    makes it respect the limits) and ``ratio_vs_feasible`` (ours / that).
    """
    from pydrake.multibody.optimization import Toppra

    t0 = time.perf_counter()
    res = parameterize(path, vel_limits, acc_limits, grid_intervals=grid_intervals)
    ours_ms = 1e3 * (time.perf_counter() - t0)
    out = {
        "ours_s": res.duration,
        "reason": res.reason.value,
        "ours_ms": ours_ms,
        "drake_s": math.nan,
        "drake_ms": math.nan,
        "drake_ok": False,
        "ratio": math.nan,
    }
    wp = res.waypoints
    n = wp.shape[1]
    if res.reason is TimingReason.STATIONARY:
        out.update(drake_s=0.0, drake_ok=True, ratio=1.0, same_path=True)
        return out
    out["same_path"] = res.reason is not TimingReason.POLYLINE
    vel = as_limits(vel_limits, n, "vel_limits")
    acc = as_limits(acc_limits, n, "acc_limits")
    ss = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(wp, axis=0), axis=1))])
    spline = chord_spline(ss, wp)
    plant = plant if plant is not None else revolute_chain_plant(n)
    grid = path_grid(ss, grid_intervals)
    t0 = time.perf_counter()
    # Drake's Toppra keeps references to the path and the plant: both must outlive it.
    drake_path = _drake_path(spline)
    toppra = Toppra(drake_path, plant, grid.reshape(-1, 1))
    toppra.AddJointVelocityLimit(-vel, vel)
    toppra.AddJointAccelerationLimit(-acc, acc)
    s_traj = toppra.SolvePathParameterization()
    out["drake_ms"] = 1e3 * (time.perf_counter() - t0)
    if s_traj is not None:
        drake_s = s_traj.end_time() - s_traj.start_time()
        out.update(drake_s=drake_s, drake_ok=True, ratio=res.duration / drake_s)
        # Drake's q(s(t)) on the same constant-path-acceleration model, checked at 1 kHz.
        breaks = np.asarray(s_traj.get_segment_times())
        sdot = s_traj.derivative(1)
        sd = np.maximum([sdot.value(t)[0, 0] for t in breaks], 0.0)
        if breaks.size == grid.size:
            rv, ra = limit_ratios(compose_trajectory(spline, grid, sd), vel, acc, 1000.0)
            worst = max(rv, ra)
            feasible_s = drake_s * max(1.0, rv, math.sqrt(ra))
            out.update(
                drake_limit_ratio=worst,
                drake_feasible_s=feasible_s,
                ratio_vs_feasible=res.duration / feasible_s,
            )
    return out


def random_path(rng: np.random.Generator, num_joints: int = 6) -> np.ndarray:
    """A random arm-like joint path: 3 to 8 waypoints, steps of about 0.6 rad per joint."""
    m = int(rng.integers(3, 9))
    start = rng.uniform(-math.pi, math.pi, num_joints)
    steps = rng.normal(0.0, 0.6, (m - 1, num_joints))
    return np.vstack([start, start + np.cumsum(steps, axis=0)])


def benchmark_toppra(
    n_paths: int = 50,
    seed: int = 0,
    vel_limits: ArrayLike = DEFAULT_VEL_LIMIT,
    acc_limits: ArrayLike = DEFAULT_ACC_LIMIT,
) -> dict:
    """Benchmark :func:`parameterize` against Drake's Toppra on ``n_paths`` random paths.

    Returns a dict with ``median_ms`` (our wall time per trajectory, ms), ``p90_ms``,
    ``median_cpu_ms`` (our process CPU time per trajectory, ms: less sensitive to other load),
    ``duration_ratio_vs_drake`` (median of ours / Drake's duration), ``max_duration_ratio``,
    ``max_limit_violation`` (max over paths of max(|qd|/v_lim, |qdd|/a_lim) - 1, clipped at
    0, sampled at 1 kHz), ``max_limit_ratio`` (the unclipped max),
    ``duration_ratio_vs_drake_feasible`` (median of ours / Drake's slowed to meet the limits),
    ``drake_max_limit_ratio`` (worst limit ratio of Drake's own trajectories), ``drake_median_ms``,
    ``drake_failures``, ``not_compared`` (ours used straight segments), ``reasons`` (count per
    reason) and ``n_paths``.

    Run: ``python -c "from planning import benchmark_toppra; print(benchmark_toppra(200, 0))"``
    """
    if n_paths < 1:
        raise TimingInputError(f"n_paths must be >= 1, got {n_paths}")
    rng = np.random.default_rng(seed)
    paths = [random_path(rng) for _ in range(n_paths)]
    plant = revolute_chain_plant(6)
    parameterize(paths[0], vel_limits, acc_limits)  # warm up imports and caches
    ours_ms, ours_cpu_ms, drake_ms, ratios, worst = [], [], [], [], 0.0
    feasible_ratios, drake_worst = [], 0.0
    reasons: dict[str, int] = {}
    failures = not_compared = 0
    for p in paths:
        t0, c0 = time.perf_counter(), time.process_time()
        res = parameterize(p, vel_limits, acc_limits)
        ours_cpu_ms.append(1e3 * (time.process_time() - c0))
        ours_ms.append(1e3 * (time.perf_counter() - t0))
        reasons[res.reason.value] = reasons.get(res.reason.value, 0) + 1
        traj: JointTrajectory = res.trajectory
        rv, ra = limit_ratios(traj, vel_limits, acc_limits, rate_hz=1000.0)
        worst = max(worst, rv, ra)
        cmp = compare_with_drake(p, vel_limits, acc_limits, plant=plant)
        drake_ms.append(cmp["drake_ms"])
        if not cmp["drake_ok"]:
            failures += 1
        elif not cmp["same_path"]:
            not_compared += 1
        else:
            ratios.append(cmp["ratio"])
            if "ratio_vs_feasible" in cmp:
                feasible_ratios.append(cmp["ratio_vs_feasible"])
                drake_worst = max(drake_worst, cmp["drake_limit_ratio"])
    return {
        "n_paths": n_paths,
        "median_ms": float(np.median(ours_ms)),
        "p90_ms": float(np.percentile(ours_ms, 90)),
        "median_cpu_ms": float(np.median(ours_cpu_ms)),
        "duration_ratio_vs_drake": float(np.median(ratios)) if ratios else math.nan,
        "max_duration_ratio": float(np.max(ratios)) if ratios else math.nan,
        "max_limit_violation": max(0.0, worst - 1.0),
        "max_limit_ratio": worst,
        "duration_ratio_vs_drake_feasible": (
            float(np.median(feasible_ratios)) if feasible_ratios else math.nan
        ),
        "drake_max_limit_ratio": drake_worst,
        "drake_median_ms": float(np.nanmedian(drake_ms)),
        "drake_failures": failures,
        "not_compared": not_compared,
        "reasons": reasons,
    }
