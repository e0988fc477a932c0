"""The pick pipeline's typed config (YAML-loadable like the scenarios: no postponed
annotations here, pydrake's YAML reader needs the real types)."""

import dataclasses
import math
from typing import Optional

from station.errors import StationError


class PipelineConfigError(StationError, ValueError):
    """A pipeline config field is out of range; the message names it and what is valid."""


def _positive(name: str, v: object, *, zero: bool = False) -> None:
    ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
    ok = ok and (v >= 0 if zero else v > 0)
    if not ok:
        raise PipelineConfigError(
            f"PipelineConfig.{name} must be a finite number {'>= 0' if zero else '> 0'}, got {v!r}"
        )


@dataclasses.dataclass
class PipelineConfig:
    """How the pick pipeline clears a table (SI units).

    Attributes:
      detector: the registered detector that finds grasps (``antipodal``, ``ngs``, ...).
      detector_config: YAML over that detector's defaults ("" = its defaults).
      fallback_detector: a registered detector that looks at the same frame when
        ``detector`` finds no grasp, only grasps where earlier attempts failed, or none
        that the planner can plan (its defaults; "" or ``detector`` itself: none). Only a
        detector the pipeline builds from ``detector`` falls back: a user's own detector
        object, grasp files and callables are used alone. Each attempt records which one
        gave its grasps.
      camera: the scenario camera that captures (empty = the first).
      max_attempts: attempts per scene before giving up (the paper's protocol: 15).
      max_objects_tried: per attempt, the objects (grasp clusters, best grasp first) tried
        before the attempt fails for want of a plan.
      max_grasps_per_object: candidates per object given to the planner, best first.
      max_failures_per_object: an object (a perceived segment) on which this many closes
        missed or slipped is given up: its grasps are left out, and when no other grasp is
        left the episode ends ("no grasp"), instead of spending the attempts on an object
        the gripper cannot hold. Planning failures do not count.
      lift_height: the straight lift after closing [m].
      lift_factor: the lift's share of the planner's joint velocity and acceleration
        limits (``PickConfig.vel_limits``, ``acc_limits``; the transit and the transport
        take all of them, the approach ``PickConfig.slow_factor``), in (0, 1]. On the
        development scenes (seeds 200-211) 0.25 gave 0.91 attempt success (69 of 76), 0.5
        0.97 (70 of 72) and 1.0 0.92 (69 of 75; two slips in the lift of one scene); on
        the benchmark's scenes 0.5 gave 0.90 and 8 of 10 cleared against 0.94 and 10 of 10
        (a neighbour knocked off the table, a bowl given up), for 0.4 simulated s less an
        attempt (README, Benchmarks, run 17), so the default stays 0.25.
      lift_allowance: how much deeper [m] than at the grasp the held object (the convex hull
        of its perceived points) may go into perceived obstacles it touches there during the
        lift (a hull of a partial view is not the object: its slanted faces slide into
        neighbours beside it as it rises).
      drop_position: [x, y, z] in W where the TCP opens over the bin [m]; None = above the
        centre of the scenario's welded ``bin`` model, ``drop_height`` over its floor.
      drop_height: the TCP's height over the bin's floor when it opens [m].
      hold_min_width: a closed gripper reading more than this holds something [m].
      hold_min_force: ... and squeezes with at least this per finger [N].
      squeeze_time: how long the width set point goes on closing, at the gripper's speed,
        past the grasp's width (less ``planner.CLOSE_SLACK``, and not below zero) before
        the fingers are given ``planner.FINGER_SETTLE`` to follow and the lift starts [s];
        the close then lasts at most ``PickConfig``'s ``close_dwell`` (1 s). With the default
        finger gains (kp 20000 N/m) and speed (0.1 m/s) the squeeze reaches the 2F-85's
        100 N force limit in 0.1 s.
      squeeze_share: the close ends, and the lift starts, once the gripper has read at
        least this share of its force limit on two control periods in a row (the squeeze
        has built) or its fingers have met (nothing between them), at most
        ``PickConfig``'s ``close_dwell`` (1 s) after the close began; in [0, 1], 0: the
        close lasts its planned time instead (``squeeze_time``; the default). A planned
        time comes from the detector's grasp width, and where the object is narrower the
        fingers reach it later: 10 of the 16 slips in the benchmark's runs 17-19 began the
        lift at 5-37 N of the 100 N. On the development scenes (seeds 200-211) 0.9 gave
        0.91 attempt success (68 of 75) and completion 0.75 against 0.97 (70 of 72) and
        0.83 with the planned close: a toy car in a bowl, held by a lift that began while
        the fingers still closed, was missed three times once the close waited for them
        to meet (README, Benchmarks, 2026-12-22), so it is off by default.
      control_period: how often the supervisor looks at the cell [s].
      settle_after_drop: time the arm waits over the bin after the pads have let go (the
        opening's travel past the held width comes first: ``PipelinePlanner.open_time``)
        before it goes home [s]; the default covers the 0.25 s an object released at the
        default ``drop_height`` takes to reach the bin's floor.
      motion_timeout: extra time over a plan's duration before its motion counts as stuck
        (a collision during execution) [s].
      max_tracking_error: a joint further than this from its command during a motion
        means the arm hit something [rad].
      obstacle_voxel: voxel edge of the perceived obstacles the planner avoids [m].
      max_episode_time: simulated seconds after which an episode ends [s].
      seed: seeds detection and planning (with the attempt number).
    """

    detector: str = "antipodal"
    detector_config: str = ""
    fallback_detector: str = "antipodal"
    camera: str = ""
    max_attempts: int = 15
    max_objects_tried: int = 3
    max_grasps_per_object: int = 10
    max_failures_per_object: int = 3
    lift_height: float = 0.15
    lift_factor: float = 0.25
    lift_allowance: float = 0.005
    drop_position: Optional[list[float]] = None  # noqa: UP045 - pydrake's YAML reads typing.Optional
    drop_height: float = 0.30
    hold_min_width: float = 0.001
    hold_min_force: float = 1.0
    squeeze_time: float = 0.3
    squeeze_share: float = 0.0
    control_period: float = 0.05
    settle_after_drop: float = 0.3
    motion_timeout: float = 3.0
    max_tracking_error: float = 0.15
    obstacle_voxel: float = 0.015
    max_episode_time: float = 600.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in (
            "max_attempts",
            "max_objects_tried",
            "max_grasps_per_object",
            "max_failures_per_object",
        ):
            v = getattr(self, name)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
                raise PipelineConfigError(
                    f"PipelineConfig.{name} must be an integer >= 1, got {v!r}"
                )
        if not (isinstance(self.seed, int) and not isinstance(self.seed, bool) and self.seed >= 0):
            raise PipelineConfigError(
                f"PipelineConfig.seed must be an integer >= 0, got {self.seed!r}"
            )
        for name in ("lift_height", "drop_height", "control_period", "max_tracking_error",
                     "obstacle_voxel", "max_episode_time"):  # fmt: skip
            _positive(name, getattr(self, name))
        for name in ("hold_min_width", "hold_min_force", "settle_after_drop", "squeeze_time",
                     "motion_timeout", "lift_allowance"):  # fmt: skip
            _positive(name, getattr(self, name), zero=True)
        sq = self.squeeze_share
        if not (isinstance(sq, (int, float)) and not isinstance(sq, bool) and 0 <= sq <= 1):
            raise PipelineConfigError(f"PipelineConfig.squeeze_share must be in [0, 1], got {sq!r}")
        lf = self.lift_factor
        if not (isinstance(lf, (int, float)) and not isinstance(lf, bool) and 0 < lf <= 1):
            raise PipelineConfigError(f"PipelineConfig.lift_factor must be in (0, 1], got {lf!r}")
        if self.drop_position is not None:
            p = self.drop_position
            if not (
                isinstance(p, (list, tuple))
                and len(p) == 3
                and all(isinstance(x, (int, float)) and math.isfinite(x) for x in p)
            ):
                raise PipelineConfigError(
                    f"PipelineConfig.drop_position must be [x, y, z] in W [m] or null, got {p!r}"
                )
        for name in ("detector", "detector_config", "fallback_detector", "camera"):
            if not isinstance(getattr(self, name), str):
                raise PipelineConfigError(
                    f"PipelineConfig.{name} must be a string, got {getattr(self, name)!r}"
                )
