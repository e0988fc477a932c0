"""What the closed loop servoes to: its config (:class:`TrackConfig`), the best reachable grasp
of a frame (:func:`choose_grasp`) and the object's track from its perceived centroids
(:func:`object_fit`, :func:`velocity_from`). Used by ``station.pipeline.tracking``."""

from __future__ import annotations

import math

import numpy as np

from perception.grasps.grasp_set import GraspSet
from perception.grasps.gripper import GripperSpec
from planning import ArmCollisionChecker, UR5eArm
from station.pipeline.track_config import TrackConfig

#: R -> R diag(1, -1, -1): the same parallel-jaw grasp turned half a turn about its approach.
FLIP = np.diag([1.0, -1.0, -1.0])


def object_fit(
    history: tuple[tuple[float, np.ndarray], ...], previous: np.ndarray
) -> tuple[tuple[float, np.ndarray], np.ndarray] | None:
    """((t_last, p at t_last), v): the least-squares line through the (time, centroid)
    samples, evaluated at the last sample; None without samples."""
    if not history:
        return None
    v = velocity_from(history, previous)
    t = np.array([h[0] for h in history])
    P = np.stack([h[1] for h in history])
    if len(history) < 2 or v is previous:
        return (float(t[-1]), P[-1]), v
    p_last = P.mean(axis=0) + v * (t[-1] - t.mean())
    return (float(t[-1]), p_last), v


def velocity_from(
    history: tuple[tuple[float, np.ndarray], ...], previous: np.ndarray
) -> np.ndarray:
    """(3,) velocity [m/s, W]: the slope of a least-squares line through the (time, centroid)
    samples; ``previous`` when fewer than two samples span time."""
    if len(history) < 2:
        return previous
    t = np.array([h[0] for h in history])
    P = np.stack([h[1] for h in history])
    dt = t - t.mean()
    den = float(dt @ dt)
    if den <= 1e-12:
        return previous
    v = dt @ (P - P.mean(axis=0)) / den
    return v if np.linalg.norm(v) < 1.0 else previous  # faster: a segmentation change


def choose_grasp(
    grasps_W: GraspSet,
    gripper: GripperSpec,
    arm: UR5eArm,
    q_now: np.ndarray,
    checker: ArmCollisionChecker | None,
    config: TrackConfig,
    previous: np.ndarray | None = None,
) -> tuple[np.ndarray, float] | None:
    """The best grasp to servo to: (X_WT (4, 4) TCP pose in W, score) or None.

    Of the ``candidates`` best-scored grasps, each in both turns about its approach (a
    parallel-jaw grasp is the same half a turn round); skipped when approaching from below, when
    the grasp or its pre-grasp has no IK solution within ``max_joint_step`` of ``q_now``, or
    when that configuration collides with the cell. Cost = -score (normalized to the best)
    + distance to ``previous`` (the tracked TCP pose, extrapolated) / ``continuity`` + the IK
    configuration's largest joint step / pi."""
    if len(grasps_W) == 0:
        return None
    g = grasps_W.sorted_by_score()[: config.candidates]
    X_all = g.tcp_poses(gripper)
    keep, poses = [], []
    for i, X in enumerate(X_all):
        if X[2, 0] > config.max_approach_up:
            continue
        flipped = X.copy()
        flipped[:3, :3] = X[:3, :3] @ FLIP
        for Xt in (X, flipped):  # both turns; the joint step in the cost picks one
            pre = Xt.copy()
            pre[:3, 3] -= config.pregrasp_distance * Xt[:3, 0]
            keep.append(i)
            poses += [pre, Xt]
    if not keep:
        return None
    sol = arm.ik(np.stack(poses))
    top = float(max(g.scores.max(), 1e-9))
    best = None
    for k, i in enumerate(keep):
        steps = []
        for j in (2 * k, 2 * k + 1):
            Q = sol.solutions(j)
            if len(Q) == 0:
                break
            d = np.max(np.abs(Q - q_now), axis=1)
            m = int(np.argmin(d))
            if d[m] > config.max_joint_step or (
                checker is not None and not checker.config_free(Q[m])
            ):
                break
            steps.append(float(d[m]))
        if len(steps) < 2:
            continue
        X = poses[2 * k + 1]
        cost = -float(g.scores[i]) / top + max(steps) / math.pi
        if previous is not None:
            cost += float(np.linalg.norm(X[:3, 3] - previous[:3, 3])) / config.continuity
        if best is None or cost < best[2]:
            best = (X, float(g.scores[i]), cost)
    return None if best is None else (best[0], best[1])


def register_translation(
    template: np.ndarray,
    points: np.ndarray,
    guess: np.ndarray,
    *,
    max_distance: float = 0.02,
    iterations: int = 15,
    min_points: int = 30,
) -> np.ndarray | None:
    """Where the object is when part of it is hidden: the translation p (3,) [m, W] that
    puts ``template`` ((M, 3) the object's points relative to its centroid, from a frame
    that showed all of it) onto the visible ``points`` ((N, 3) in W), by translation-only
    ICP from ``guess`` (the predicted centroid). Each visible point is matched to its
    nearest template point; pairs further apart than ``max_distance`` are left out; p moves
    by the mean residual until a step is under 0.1 mm. Matching the visible points into the
    whole template, the hidden part does not pull the estimate as it pulls a centroid.
    None when fewer than ``min_points`` pairs match."""
    from scipy.spatial import cKDTree

    template = np.asarray(template, float).reshape(-1, 3)
    points = np.asarray(points, float).reshape(-1, 3)
    if len(template) < 3 or len(points) < min_points:
        return None
    tree = cKDTree(template)
    p = np.asarray(guess, float).reshape(3).copy()
    for _ in range(iterations):
        d, idx = tree.query(points - p, distance_upper_bound=max_distance)
        ok = np.isfinite(d)
        if np.count_nonzero(ok) < min_points:
            return None
        step = np.mean(points[ok] - p - template[idx[ok]], axis=0)
        p += step
        if np.linalg.norm(step) < 1e-4:
            break
    return p
