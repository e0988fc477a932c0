"""The closed loop's typed config (YAML-loadable like the scenarios: no postponed
annotations here, pydrake's YAML reader needs the real types)."""

import dataclasses
import math

from station.errors import StationError


@dataclasses.dataclass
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
      continuity_angle: turn from the tracked grasp's orientation that costs as much as the
        whole score range (a grasp at the same place but from another side, or closing
        across other faces, is another grasp: the gripper would swing round the object to
        reach it) [rad].
      velocity_window: frames whose perceived object centroids give the velocity (a least-
        squares line through them).
      min_visible: a frame whose object shows fewer points than this share of the median
        of the last frames' (the gripper hides part of it) is left out of the object's
        track.
      occlusion_registration: such a frame instead gives the track its visible points
        registered (translation-only ICP) to the object's points in the last frame that
        showed all of it.
      max_registration_jump: a registered position further than this from the track's
        prediction is not used [m].
      track_while_closing: frames go on while the gripper closes (the object's track only,
        no detection), so the servo follows the object's changes of course then too.
      transit_turn: while it tracks, the servo goes round the object to a pre-grasp on
        another side of it (more than this from the TCP as seen from the object's centre),
        this much at a time, outside the pre-grasp's standoff (:func:`around_object`); 0:
        straight there [rad].
      clearance: a grasp whose width leaves the open jaws less spare opening than this
        (both sides together) costs in proportion, up to the whole score range at none:
        the fingers straddle a moving object only as well as it is predicted; 0: off [m].
      object_margin: while it tracks (not on the approach), the servo's collision
        look-ahead also keeps the arm off the object as last seen (its points' convex hull
        at the predicted position, grown by this: the object's motion in a frame period
        and the prediction's error); 0: the cell only [m].
      max_approach_up: grasps whose approach rises more than this (z of the unit approach)
        are skipped (no grasps from below).
      hold_min_width, hold_min_force: a closed gripper reading more than these holds
        something [m, N].
      settle_rate: after ``close_time`` a hold is only taken (and the hand asked to let go)
        once the opening changes slower than this over the last 0.1 s: fingers still
        closing on a grasp that slides off read a force but hold nothing [m/s].
      settle_time: how long past ``close_time`` the close waits for the opening to settle;
        a close that has not settled by then, or whose fingers met (nothing between them),
        failed [s].
      retries: failed closes after which the gripper opens, backs off to the pre-grasp and
        tracks again (the hand still holds the object); one more failed close ends the
        trial.
      lost_time: while it tracks, after this long without a frame that showed the object
        (the arm itself may hide it from the camera: the robot is filtered out of the
        frame, and what it covers is not seen), the servo takes the arm back to its start
        pose, from where the camera sees the workspace, until a frame shows it again; 0:
        it stays on the last grasp [s].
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
    continuity_angle: float = 0.35
    clearance: float = 0.03
    velocity_window: int = 4
    min_visible: float = 0.8
    occlusion_registration: bool = True
    max_registration_jump: float = 0.05
    track_while_closing: bool = True
    transit_turn: float = 0.4
    object_margin: float = 0.03
    max_approach_up: float = 0.3
    hold_min_width: float = 0.001
    hold_min_force: float = 1.0
    settle_rate: float = 0.015
    settle_time: float = 0.6
    retries: int = 3
    lost_time: float = 1.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("perception_period", "pregrasp_distance", "min_distance", "min_angle",
                     "approach_speed", "close_time", "lift_height", "lift_time", "max_time",
                     "max_joint_step", "continuity", "continuity_angle", "max_registration_jump",
                     "settle_rate", "settle_time"):  # fmt: skip
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise StationError(f"TrackConfig.{name} must be a finite number > 0, got {v!r}")
        if not (isinstance(self.candidates, int) and self.candidates >= 1):
            raise StationError(
                f"TrackConfig.candidates must be an integer >= 1, got {self.candidates!r}"
            )
        r = self.retries
        if not (isinstance(r, int) and not isinstance(r, bool) and r >= 0):
            raise StationError(f"TrackConfig.retries must be an integer >= 0, got {r!r}")
        if not (isinstance(self.velocity_window, int) and self.velocity_window >= 2):
            raise StationError(
                f"TrackConfig.velocity_window must be an integer >= 2, got {self.velocity_window!r}"
            )
        for name, lo, hi in (("min_visible", 0.0, 1.0), ("max_approach_up", -1.0, 1.0),
                             ("transit_turn", 0.0, math.pi)):  # fmt: skip
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and lo <= v <= hi):
                raise StationError(f"TrackConfig.{name} must be in [{lo}, {hi}], got {v!r}")
        for name in ("occlusion_registration", "track_while_closing"):
            if not isinstance(getattr(self, name), bool):
                raise StationError(
                    f"TrackConfig.{name} must be true or false, got {getattr(self, name)!r}"
                )
        if not (isinstance(self.seed, int) and not isinstance(self.seed, bool) and self.seed >= 0):
            raise StationError(f"TrackConfig.seed must be an integer >= 0, got {self.seed!r}")
        for name in ("hold_min_width", "hold_min_force", "clearance", "object_margin",
                     "lost_time"):  # fmt: skip
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise StationError(f"TrackConfig.{name} must be >= 0, got {getattr(self, name)!r}")
