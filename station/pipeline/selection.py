"""Grasp selection: which grasps the planner tries, grouped by the object they are on.

The perceived scene (:func:`perceive`) is the captured frame's cloud in W with the robot and
the table removed, split into clusters (DBSCAN: touching objects share one) and into convex
segments (``perception.segmentation``: touching objects apart, a mug in pieces). A grasp is
on the cluster of the foreground point nearest its closing centre (t + depth x). The planner
then tries the objects in the order of their best grasp, each with its best candidates, with
that object's cluster (near the grasp) left out of the obstacles (the fingers must reach
around it) and the segments between the pads as the carried object (:meth:`PerceivedScene.
held_mask`: the lift and the way to the bin carry the object, not its neighbours).

The default :class:`ScoreSelector` keeps grasps whose approach does not point up (a gripper
cannot come from under the table: approach z <= ``max_approach_up``), ranks by score and
groups. Any object with a ``select(grasps_W, scene)`` method returning the same groups
replaces it (the :class:`GraspSelector` protocol).
"""

from __future__ import annotations

import dataclasses
from typing import Protocol, runtime_checkable

import numpy as np
from scipy.spatial import cKDTree

from perception.cloud import CloudConfig, prepare_cloud
from perception.errors import InvalidParameterError
from perception.frames import RgbdFrame
from perception.grasps.grasp_set import GraspSet
from perception.grasps.gripper import GripperSpec
from perception.segmentation import SegmentationConfig, segment_convex

#: Points within this of a grasp's closing centre belong to its object when it has no
#: cluster (a noise point was nearest) [m].
NEAR_RADIUS = 0.05
#: An object's points are its cluster's within this of the grasp's closing centre [m]:
#: touching objects can merge into one cluster, and the fingers hold only what they reach.
OBJECT_RADIUS = 0.12
#: The box between the pads that finds the held object's segments is this much larger [m].
HELD_MARGIN = 0.004


@dataclasses.dataclass(frozen=True)
class PerceivedScene:
    """The captured cloud in W: ``points`` (N, 3) off the table, ``clusters`` (N,) int
    (-1 noise: DBSCAN, touching objects share one), ``plane`` [a, b, c, d] of the table in W
    (or None), ``segments`` (N,) int (-1 noise: convex segments, ``perception.segmentation``,
    touching objects apart but a mug in pieces; None: the clusters).

    Each has its use: a cluster is generous (what the fingers reach around is never an
    obstacle of the approach), a segment tight (the object that rises with the lift and
    goes to the bin, not its neighbours)."""

    points: np.ndarray
    clusters: np.ndarray
    plane: np.ndarray | None
    segments: np.ndarray | None = None

    @property
    def segment_labels(self) -> np.ndarray:
        """(N,) the segments, or the clusters where there are none."""
        return self.clusters if self.segments is None else self.segments

    def object_mask(self, key: int, centre_W: np.ndarray) -> np.ndarray:
        """(N,) bool: the points of object ``key`` (a cluster) within ``OBJECT_RADIUS`` of
        ``centre_W``, or for key -1 those within ``NEAR_RADIUS`` of it."""
        d = np.linalg.norm(self.points - centre_W, axis=1)
        if key >= 0:
            return (self.clusters == key) & (d < OBJECT_RADIUS)
        return d < NEAR_RADIUS

    def held_mask(self, X_WT: np.ndarray, width: float, gripper: GripperSpec) -> np.ndarray:
        """(N,) bool: the object a grasp at TCP pose ``X_WT`` (4, 4) of ``width`` [m] holds:
        every segment with a point between the pads (the pads' box, ``HELD_MARGIN`` larger,
        at the TCP: x approach, y closing, z across), within ``OBJECT_RADIUS`` of the TCP.
        With no point between the pads, the segment of the point nearest the TCP."""
        X = np.asarray(X_WT, float)
        p_T = (self.points - X[:3, 3]) @ X[:3, :3]
        half = np.array(
            [
                gripper.pad_length / 2 + HELD_MARGIN,
                width / 2 + HELD_MARGIN,
                gripper.pad_width / 2 + HELD_MARGIN,
            ]
        )
        labels = self.segment_labels
        near = np.linalg.norm(p_T, axis=1) < OBJECT_RADIUS
        between = np.all(np.abs(p_T) <= half, axis=1) & near
        touched = np.unique(labels[between & (labels >= 0)])
        if len(touched) == 0:
            if not near.any():
                return near
            k = int(np.argmin(np.where(near, np.linalg.norm(p_T, axis=1), np.inf)))
            if labels[k] < 0:
                return between | (np.arange(len(labels)) == k)
            touched = labels[k : k + 1]
        return np.isin(labels, touched) & near

    def cluster_near(
        self, points: np.ndarray, radius: float = NEAR_RADIUS, *, segments: bool = False
    ) -> np.ndarray:
        """(M,) int: for each of ``points`` (M, 3) in W the cluster (with ``segments``: the
        segment) of the nearest scene point, or -1 where none lies within ``radius`` [m]
        (or that point is noise)."""
        points = np.asarray(points, float).reshape(-1, 3)
        if len(self.points) == 0 or len(points) == 0:
            return np.full(len(points), -1)
        d, nearest = cKDTree(self.points).query(points)
        labels = self.segment_labels if segments else self.clusters
        return np.where(d < radius, labels[nearest], -1)


def scene_cloud_config(workspace: list[float] | None = None) -> CloudConfig:
    """How the pipeline makes its perceived scene: 5 mm voxels from every other pixel, with
    normals (for the segments), DBSCAN clusters, cropped to ``workspace`` (W box [m])."""
    return CloudConfig(
        voxel_size=0.005, pixel_stride=2, normals=True, cluster=True, workspace=workspace
    )


def perceive(
    frame: RgbdFrame,
    config: CloudConfig | None = None,
    segmentation: SegmentationConfig | None = None,
) -> PerceivedScene:
    """The frame's :class:`PerceivedScene` (``scene_cloud_config()`` by default; the robot
    should already be filtered out of the frame, ``station.pipeline.capture``): the cloud's
    clusters, and its convex segments (``segmentation``; none without normals)."""
    cfg = config or scene_cloud_config()
    if not cfg.cluster:
        raise InvalidParameterError("perceive needs a CloudConfig with cluster: true")
    cloud = prepare_cloud(frame, cfg)
    X = np.asarray(frame.X_WC, float)
    pts = cloud.points @ X[:3, :3].T + X[:3, 3]
    plane = None
    if cloud.plane is not None:
        n_W = X[:3, :3] @ cloud.plane[:3]
        plane = np.r_[n_W, cloud.plane[3] - n_W @ X[:3, 3]]
    segments = None
    if cfg.cluster_method == "convex" and segmentation is None:
        segments = np.asarray(cloud.clusters)  # the cloud's clusters are these segments
    elif cfg.normals:
        seg = segmentation or SegmentationConfig.for_voxels(cfg.voxel_size, cfg.cluster_min_points)
        segments = segment_convex(cloud.points, cloud.normals, seg)
    return PerceivedScene(pts, np.asarray(cloud.clusters), plane, segments)


@dataclasses.dataclass(frozen=True)
class ObjectCandidates:
    """The candidates on one object: ``key`` (its cluster, -1: none), ``indices`` into the
    grasp set (best first), their TCP poses ``X_WT`` (K, 4, 4) and widths (K,) [m], and the
    closing centre of the best (3,) in W."""

    key: int
    indices: np.ndarray
    X_WT: np.ndarray
    widths: np.ndarray
    centre_W: np.ndarray


@runtime_checkable
class GraspSelector(Protocol):
    """``select(grasps_W, scene, gripper)`` -> objects to try, best first."""

    def select(
        self, grasps_W: GraspSet, scene: PerceivedScene, gripper: GripperSpec
    ) -> list[ObjectCandidates]: ...


def closing_centres(grasps: GraspSet) -> np.ndarray:
    """(N, 3) the middle of each grasp's closing line, t + depth x, in its frame."""
    return grasps.translations + grasps.depths[:, None] * grasps.rotations[:, :, 0]


@dataclasses.dataclass
class ScoreSelector:
    """Rank by score, group by object (module docstring)."""

    max_objects: int = 3
    per_object: int = 10
    max_approach_up: float = 0.2

    def select(
        self, grasps_W: GraspSet, scene: PerceivedScene, gripper: GripperSpec
    ) -> list[ObjectCandidates]:
        if len(grasps_W) == 0:
            return []
        ok = grasps_W.rotations[:, 2, 0] <= self.max_approach_up
        order = np.flatnonzero(ok)[np.argsort(-grasps_W.scores[ok], kind="stable")]
        if len(order) == 0:
            return []
        g = grasps_W[order]
        centres = closing_centres(g)
        keys = scene.cluster_near(centres)
        X = g.tcp_poses(gripper)
        out: list[ObjectCandidates] = []
        seen: dict[int, list[int]] = {}
        for i, k in enumerate(keys):
            k = int(k)
            if k == -1:  # no cluster: its own object around the grasp
                seen[-1 - i] = [i]
            else:
                seen.setdefault(k, []).append(i)
        for key, members in list(seen.items())[: self.max_objects]:
            m = np.asarray(members[: self.per_object])
            out.append(
                ObjectCandidates(
                    key if key >= 0 else -1, order[m], X[m], g.widths[m], centres[m[0]]
                )
            )
        return out
