"""Which grasps an attempt of the open loop plans with.

The source's grasps of the captured frame, in W; less those on objects given up (where
``max_failures`` closes missed or slipped: ``lost_at``); the fresh ones (away from places
where planning failed: ``failed_at``) when there are any. When every grasp is stale (or every
one lay on an object given up) and the source has a fallback detector, the fallback's fresh
grasps of the same frame are taken instead. After no plan for any of the primary's grasps,
:func:`fallback_pick` selects and plans the fallback's. Used by ``PickSupervisor``.
"""

from __future__ import annotations

import dataclasses
import time
from typing import TYPE_CHECKING

import numpy as np

from station.pipeline.failure_memory import Place, fresh_grasps, retryable_grasps
from station.pipeline.selection import perceive
from station.pipeline.sources import GraspSource, grasps_in_world

if TYPE_CHECKING:
    from perception.cloud import CloudConfig
    from perception.frames import RgbdFrame
    from perception.grasps.grasp_set import GraspSet
    from station.pipeline.planner import PipelinePlanner, PlannedPick
    from station.pipeline.selection import GraspSelector, PerceivedScene


@dataclasses.dataclass
class AttemptGrasps:
    """The grasps an attempt plans with and how they were found.

    grasps_W: the grasps in W (possibly empty); scene: the perceived scene when it was
    needed to leave out objects given up, else None; perceive_s: the wall time of that
    perception [s]; given_up: every grasp of the primary source lay on an object given up.
    """

    grasps_W: GraspSet
    scene: PerceivedScene | None
    perceive_s: float
    given_up: bool


def fallback_candidates(
    source: GraspSource,
    frame: RgbdFrame,
    k: int,
    rng: np.random.Generator,
    scene: PerceivedScene | None,
    lost_at: tuple[Place, ...],
    failed_at: tuple[Place, ...],
    max_failures: int,
) -> tuple[GraspSet, GraspSet | None]:
    """The fallback detector's grasps of ``frame`` in W for attempt ``k``, less those on
    objects given up (when ``scene`` is given and closes have failed), and the fresh ones
    among them (None when none is fresh)."""
    alt = grasps_in_world(source.fallback_grasps(frame, k, rng), frame)
    if scene is not None and lost_at and len(alt):
        alt = retryable_grasps(alt, lost_at, scene, max_failures)
    return alt, (fresh_grasps(alt, failed_at) if len(alt) else None)


def attempt_grasps(
    source: GraspSource,
    frame: RgbdFrame,
    k: int,
    rng: np.random.Generator,
    lost_at: tuple[Place, ...],
    failed_at: tuple[Place, ...],
    max_failures: int,
    cloud_config: CloudConfig,
) -> AttemptGrasps:
    """The grasps attempt ``k`` plans with, from ``source`` on the captured ``frame`` (module
    docstring); ``rng`` seeds the detectors."""
    grasps_W = grasps_in_world(source.grasps(frame, k, rng), frame)
    scene, perceive_s = None, 0.0
    if lost_at and len(grasps_W):
        tp = time.perf_counter()
        scene = perceive(frame, cloud_config)
        perceive_s = time.perf_counter() - tp
        grasps_W = retryable_grasps(grasps_W, lost_at, scene, max_failures)
    given_up = scene is not None and len(grasps_W) == 0  # (the fallback may still help)
    fresh = fresh_grasps(grasps_W, failed_at) if len(grasps_W) else None
    stale = given_up or (len(grasps_W) > 0 and fresh is None)
    if stale and hasattr(source, "fallback_grasps"):
        # every grasp lies where an attempt failed before, or on an object given up: the
        # fallback's, if it has fresh ones (or the primary has none left), else the same
        alt, alt_fresh = fallback_candidates(
            source, frame, k, rng, scene, lost_at, failed_at, max_failures
        )
        if alt_fresh is not None:
            grasps_W, fresh = alt, alt_fresh
        elif given_up and len(alt):
            grasps_W = alt
        else:
            source.keep_primary()
    if fresh is not None:
        grasps_W = fresh
    return AttemptGrasps(grasps_W, scene, perceive_s, given_up)


def fallback_pick(
    source: GraspSource,
    selector: GraspSelector,
    planner: PipelinePlanner,
    frame: RgbdFrame,
    k: int,
    rng: np.random.Generator,
    scene: PerceivedScene,
    lost_at: tuple[Place, ...],
    failed_at: tuple[Place, ...],
    max_failures: int,
    q: np.ndarray,
    seed: int,
) -> tuple[tuple[PlannedPick, GraspSet] | None, float]:
    """After no plan for any of the primary's grasps in attempt ``k``: the fallback
    detector's grasps of the same ``frame`` (those on objects not given up, the fresh ones
    where any are), selected and planned from ``q`` (6,) with planner seed ``seed``. Returns
    ((its plan or failure, the grasps in W its indices refer to), or None when the selector
    kept none of them; the wall time of the fallback's detection [ms]). The source names the
    primary again unless the fallback's plan is used."""
    t0 = time.perf_counter()
    alt, fresh = fallback_candidates(source, frame, k, rng, scene, lost_at, failed_at, max_failures)
    alt = fresh if fresh is not None else alt
    detect_ms = 1e3 * (time.perf_counter() - t0)
    objects = selector.select(alt, scene, planner.gripper) if len(alt) else []
    if not objects:
        source.keep_primary()
        return None, detect_ms
    planned = planner.pick(q, objects, scene, seed)
    if planned.plan is None:
        source.keep_primary()
    return (planned, alt), detect_ms
