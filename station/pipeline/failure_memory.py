"""What an episode remembers of its failed attempts, and which grasps it still tries.

Two memories, both places in W (the closing centre, t + depth x, of a failed attempt's
grasp):

- ``failed_at``: the latest ``FAILED_MEMORY`` places where planning failed or a close missed
  or slipped. Grasps more than ``FAILED_RADIUS`` from each are *fresh* and preferred
  (:func:`fresh_grasps`): an object the planner could not pick, or the gripper missed, is
  tried again only when nothing else is left.
- ``lost_at``: the latest ``FAILED_HISTORY`` places where a close missed or slipped. An
  object (a perceived segment) holding ``PipelineConfig.max_failures_per_object`` of them is
  given up (:func:`retryable_grasps`). Planning failures do not count: they depend on the
  neighbours, which later attempts take away.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from perception.grasps.grasp_set import GraspSet
from station.pipeline.selection import PerceivedScene, closing_centres

#: How many places where any attempt failed are remembered for :func:`fresh_grasps`.
FAILED_MEMORY = 6
#: A grasp within this of a failed place is not fresh; a lost place within this of an
#: object's points counts for that object [m].
FAILED_RADIUS = 0.04
#: How many places where a close missed or slipped are remembered for the give-up count.
FAILED_HISTORY = 45

Place = tuple[float, float, float]


def grasp_place(grasp_W: np.ndarray | None) -> tuple[Place, ...]:
    """The closing centre in W of a graspnetAPI row (17,) in W as one place to remember, or
    no place for None."""
    if grasp_W is None:
        return ()
    g = GraspSet.from_graspnet_array(np.asarray([grasp_W], float), "world")
    return (tuple(float(x) for x in closing_centres(g)[0]),)


def remembered(places: tuple[Place, ...], new: tuple[Place, ...], limit: int) -> tuple[Place, ...]:
    """``places`` with ``new`` appended, the latest ``limit`` kept."""
    return (*places, *new)[-limit:]


def fresh_grasps(grasps_W: GraspSet, failed_at: tuple[Place, ...]) -> GraspSet | None:
    """The grasps whose closing centres lie more than ``FAILED_RADIUS`` from each of
    ``failed_at``; all of them when nothing failed; None when none is fresh."""
    if not failed_at or len(grasps_W) == 0:
        return grasps_W
    d, _ = cKDTree(np.asarray(failed_at, float)).query(closing_centres(grasps_W))
    fresh = d > FAILED_RADIUS
    return grasps_W[np.flatnonzero(fresh)] if fresh.any() else None


def retryable_grasps(
    grasps_W: GraspSet, lost_at: tuple[Place, ...], scene: PerceivedScene, max_failures: int
) -> GraspSet:
    """The grasps on objects where fewer than ``max_failures`` closes missed or slipped
    (``lost_at``). A grasp's object is the perceived segment (``PerceivedScene.segments``,
    the clusters where there are none: touching objects apart) of the point nearest its
    closing centre (within ``NEAR_RADIUS``); a lost place counts for the segment with a
    point within ``FAILED_RADIUS`` of it, wherever on the object it was (a bowl fails at
    one rim, then at the other). A grasp near no segment counts the lost places within
    ``FAILED_RADIUS`` of it."""
    if len(grasps_W) == 0:
        return grasps_W
    centres = closing_centres(grasps_W)
    places = np.asarray(lost_at, float).reshape(-1, 3)
    keys = scene.cluster_near(centres, segments=True)
    lost_on = scene.cluster_near(places, FAILED_RADIUS, segments=True)
    around = cKDTree(places).query_ball_point(centres, FAILED_RADIUS) if len(places) else None
    counts = np.array(
        [
            np.count_nonzero(lost_on == k)
            if k >= 0
            else (len(around[i]) if around is not None else 0)
            for i, k in enumerate(keys)
        ]
    )
    return grasps_W[np.flatnonzero(counts < max_failures)]
