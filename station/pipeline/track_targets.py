"""What the closed loop servoes to: its config (:class:`TrackConfig`), the best reachable grasp
of a frame (:func:`choose_grasp`) and the object's track from its perceived centroids
(:func:`object_fit`, :func:`velocity_from`). Used by ``station.pipeline.tracking``."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from perception.grasps.grasp_set import GraspSet
from perception.grasps.gripper import GripperSpec
from planning import ArmCollisionChecker, UR5eArm
from station.errors import StationError

#: R -> R diag(1, -1, -1): the same parallel-jaw grasp turned half a turn about its approach.
FLIP = np.diag([1.0, -1.0, -1.0])


@dataclasses.dataclass(frozen=True)
class TrackConfig:
    """How the closed loop tracks and grasps (SI units).

    Attributes:
      perception_period: simulated seconds between frames; also the simulated latency of a
        detection (its grasp is used one period after its frame) [s].
      pregrasp_distance: the tracked target sits this far back along the approach [m].
      min_distance, min_angle: within these of the pre-grasp target the approach starts
        (Algorithm 1's distance threshold) [m, rad].
      approach_speed: the target's speed from pre-grasp to grasp [m/s].
      close_time: the gripper's closing time before the lift [s].
      lift_height, lift_time: the lift [m] and the time it is given [s].
      max_time: simulated seconds after the start before the trial ends unfinished [s].
      candidates: the best-scored grasps of a frame considered for reachability.
      max_joint_step: a grasp whose IK configuration is further than this from the arm's
        (any joint) is not servoed to [rad].
      continuity: distance from the tracked grasp that costs as much as the whole score
        range (the choice keeps to the tracked grasp unless another is much better) [m].
      velocity_window: frames whose perceived object centroids give the velocity (a least-
        squares line through them).
      min_visible: a frame whose object shows fewer points than this share of the median
        of the last frames' (the gripper hides part of it) is left out of the object's
        track.
      max_approach_up: grasps whose approach rises more than this (z of the unit approach)
        are skipped (no grasps from below).
      hold_min_width, hold_min_force: a closed gripper reading more than these holds
        something [m, N].
      seed: seeds the detector (with the frame number).
    """

    perception_period: float = 0.2
    pregrasp_distance: float = 0.08
    min_distance: float = 0.02
    min_angle: float = 0.1
    approach_speed: float = 0.1
    close_time: float = 0.8
    lift_height: float = 0.15
    lift_time: float = 2.0
    max_time: float = 25.0
    candidates: int = 30
    max_joint_step: float = 2.0
    continuity: float = 0.02
    velocity_window: int = 8
    min_visible: float = 0.8
    max_approach_up: float = 0.3
    hold_min_width: float = 0.001
    hold_min_force: float = 1.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("perception_period", "pregrasp_distance", "min_distance", "min_angle",
                     "approach_speed", "close_time", "lift_height", "lift_time", "max_time",
                     "max_joint_step", "continuity"):  # fmt: skip
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise StationError(f"TrackConfig.{name} must be a finite number > 0, got {v!r}")
        if not (isinstance(self.candidates, int) and self.candidates >= 1):
            raise StationError(
                f"TrackConfig.candidates must be an integer >= 1, got {self.candidates!r}"
            )
        if not (isinstance(self.velocity_window, int) and self.velocity_window >= 2):
            raise StationError(
                f"TrackConfig.velocity_window must be an integer >= 2, got {self.velocity_window!r}"
            )
        for name in ("hold_min_width", "hold_min_force"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise StationError(f"TrackConfig.{name} must be >= 0, got {getattr(self, name)!r}")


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
