"""A trial's timeline: the per-grasp plan (TCP pose, pre-grasp pose, opening) and the floating
mount's set-point trajectory through approach, close, lift and shake."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
from pydrake.trajectories import PiecewisePolynomial

from perception.grasps.grasp_set import GraspSet
from perception.grasps.gripper import GripperSpec
from perception.grasps.gripper_geometry import tcp_poses
from station.grasp_clearance import grasp_clearance
from station.trials.config import (
    TrialConfig,
)


def _smoothstep(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """3 s^2 - 2 s^3 and its derivative, s clipped to [0, 1]."""
    s = np.clip(s, 0.0, 1.0)
    return 3 * s**2 - 2 * s**3, 6 * s - 6 * s**2


@dataclasses.dataclass(frozen=True)
class TrialPlan:
    """One trial's poses: TCP at the grasp, start opening (derived from a grasp)."""

    X_WT_grasp: np.ndarray  # 4x4 TCP pose at the grasp (closing line centre)
    p_WT_start: np.ndarray  # TCP position at the pre-grasp
    open_width: float  # [m]


def trial_plans(grasps: GraspSet, spec: GripperSpec, config: TrialConfig) -> list[TrialPlan]:
    """Per grasp: the TCP (pad centre) where the label and evaluation box model puts the
    fingers (the tips ``depth`` past the closing line, ``tcp_poses``), the pre-grasp pose
    ``approach_distance`` back along the approach, and the opening from the shared
    clearance numbers (``station.grasp_clearance``)."""
    X_WT = tcp_poses(grasps, spec)
    widths = grasp_clearance(spec, config).opening(grasps.widths)
    out = []
    for i in range(len(grasps)):
        X, p = X_WT[i], X_WT[i, :3, 3]
        out.append(TrialPlan(X, p - config.protocol.approach_distance * X[:3, 0], float(widths[i])))
    return out


def mount_trajectory(
    plan: TrialPlan, config: TrialConfig, close_speed: float, order: Sequence[int]
) -> PiecewisePolynomial:
    """Set points of [q_mount (6), q_left, q_right] over the trial as a cubic Hermite spline,
    rows permuted by ``order`` (row a of the result is coordinate ``order[a]``).

    Mount coordinates are relative to the pre-grasp TCP pose: displacement in W [m] and
    rotation about the TCP axes [rad]."""
    c = config
    dt = min(0.01, c.physics.time_step * 5)
    t = np.arange(0.0, c.protocol.duration + 0.5 * dt, dt)
    t[-1] = c.protocol.duration
    approach = plan.X_WT_grasp[:3, 0]
    q = np.zeros((8, len(t)))
    v = np.zeros((8, len(t)))
    # Approach.
    if c.protocol.approach_time > 0:
        s, ds = _smoothstep(t / c.protocol.approach_time)
        q[:3] += np.outer(approach, s * c.protocol.approach_distance)
        v[:3] += np.outer(approach, ds * c.protocol.approach_distance / c.protocol.approach_time)
    else:
        q[:3] += approach[:, None] * c.protocol.approach_distance
    # Lift straight up in W.
    s, ds = _smoothstep((t - c.protocol.lift_start) / c.protocol.lift_time)
    q[2] += c.protocol.lift_height * s
    v[2] += c.protocol.lift_height * ds / c.protocol.lift_time
    # Shake: sin^3 along W x and about the grasp's z axis (= the TCP's z).
    t0 = c.protocol.lift_start + c.protocol.lift_time
    ts = np.clip(t - t0, 0.0, c.protocol.shake_duration)
    active = (t > t0) & (t < t0 + c.protocol.shake_duration)
    w = 2 * np.pi * c.protocol.shake_frequency
    sn, cs = np.sin(w * ts), np.cos(w * ts)
    shape, dshape = sn**3, np.where(active, 3 * sn**2 * cs * w, 0.0)
    q[0] += c.protocol.shake_amplitude * shape
    v[0] += c.protocol.shake_amplitude * dshape
    q[5] += c.protocol.shake_angle * shape
    v[5] += c.protocol.shake_angle * dshape
    # Fingers: each half the width set point, ramping to 0 at the closing speed.
    closing = t >= c.protocol.approach_time
    half = 0.5 * np.maximum(plan.open_width - close_speed * (t - c.protocol.approach_time), 0.0)
    q[6] = q[7] = np.where(closing, half, 0.5 * plan.open_width)
    v[6] = v[7] = np.where(closing & (half > 0), -0.5 * close_speed, 0.0)
    rows = list(order)
    return PiecewisePolynomial.CubicHermite(t, q[rows], v[rows])
