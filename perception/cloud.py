"""Point-cloud preparation from one RGBD frame: what every detector starts from.

Steps (each optional where it says so; all in the camera frame C [m], SI units):

1. Invalid depth: 0 and non-finite pixels are dropped; with ``flying_pixel_threshold`` > 0,
   pixels whose depth differs from their 3x3 median by more than it (the mixed depths a real
   sensor returns along object edges) are dropped too (OpenCV's median filter).
2. Crop: depth in [``min_depth``, ``max_depth``]; with ``workspace`` the points outside that
   world-frame box (the frame's ``X_WC`` moves them to W) are dropped. With
   ``pixel_stride`` > 1 only every stride-th pixel of every stride-th row is back-projected
   (a cloud voxelled coarser than the pixel spacing loses little, and costs a stride^2
   less).
3. Voxel downsampling (open3d) at ``voxel_size``.
4. Support-plane removal: open3d's RANSAC plane fit; the plane is accepted when its normal is
   within ``plane_max_tilt_deg`` of the world's up axis and it holds at least
   ``plane_min_share`` of the points. Points within ``plane_distance`` of it or behind it are
   not foreground. The collision cloud keeps them (fingers must not hit the table).
5. Normals (open3d, hybrid radius/k-nearest search) oriented towards the camera; with
   ``normals`` off each point gets the unit vector towards the camera instead (for a
   detector that does not use them; it saves most of the preparation's time).
6. Clusters of the foreground, label -1 noise: with ``cluster_method`` "dbscan" open3d's
   DBSCAN (``cluster_eps``, ``cluster_min_points``: touching objects are one cluster);
   with "convex" the segments of ``perception.segmentation.segment_convex`` (objects cut
   apart where they meet in a concave crease or a step; needs ``normals``).

Randomness: the plane fit is RANSAC; its seed comes from the ``numpy.random.Generator``
passed in, so a seed fixes the result.
"""

import dataclasses
import math
from typing import Optional

import cv2
import numpy as np

from perception.errors import InvalidParameterError
from perception.frames import RgbdFrame
from perception.segmentation import SegmentationConfig, segment_convex


def _check(cond: bool, message: str) -> None:
    if not cond:
        raise InvalidParameterError(message)


def _length(name: str, v: object, *, allow_zero: bool = False) -> None:
    ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
    ok = ok and (v >= 0 if allow_zero else v > 0)
    what = "a finite length >= 0" if allow_zero else "a positive length"
    _check(ok, f"CloudConfig.{name} must be {what} [m], got {v!r}")


#: The ways step 6 clusters the foreground.
CLUSTER_METHODS = ("dbscan", "convex")


@dataclasses.dataclass
class CloudConfig:
    """How a frame becomes a point cloud (see the module docstring for the steps).

    Attributes:
      min_depth, max_depth: depth range kept [m].
      workspace: [x_min, x_max, y_min, y_max, z_min, z_max] box in the world frame W [m];
        None keeps everything in the depth range.
      flying_pixel_threshold: drop pixels this far from their 3x3 median depth [m]; 0 = off.
      pixel_stride: back-project every this-many-th pixel in each direction (1 = all).
      voxel_size: voxel edge of the downsampling [m]; 0 = no downsampling.
      remove_plane: fit and remove the support plane.
      plane_distance: points within this of the plane are the plane [m].
      plane_iterations: RANSAC iterations.
      plane_max_tilt_deg: the plane's normal must be within this of W's +z [deg].
      plane_min_share: the plane must hold at least this share of the points.
      normals: estimate normals (else: unit vectors towards the camera).
      normal_radius: neighbourhood radius of the normal estimate [m].
      normal_neighbours: at most this many neighbours per normal.
      cluster: label the foreground's clusters.
      cluster_method: "dbscan" or "convex" (step 6).
      cluster_eps: DBSCAN neighbourhood radius [m].
      cluster_min_points: DBSCAN core-point count; with "convex" the smallest segment.
    """

    min_depth: float = 0.1
    max_depth: float = 3.0
    workspace: Optional[list[float]] = None  # noqa: UP045 - pydrake's YAML reads typing.Optional
    flying_pixel_threshold: float = 0.02
    pixel_stride: int = 1
    voxel_size: float = 0.004
    remove_plane: bool = True
    plane_distance: float = 0.006
    plane_iterations: int = 200
    plane_max_tilt_deg: float = 20.0
    plane_min_share: float = 0.05
    normals: bool = True
    normal_radius: float = 0.015
    normal_neighbours: int = 30
    cluster: bool = True
    cluster_method: str = "dbscan"
    cluster_eps: float = 0.012
    cluster_min_points: int = 10

    def __post_init__(self) -> None:
        for name in ("min_depth", "max_depth", "plane_distance", "normal_radius", "cluster_eps"):
            _length(name, getattr(self, name))
        for name in ("flying_pixel_threshold", "voxel_size"):
            _length(name, getattr(self, name), allow_zero=True)
        _check(
            self.max_depth > self.min_depth,
            f"CloudConfig.max_depth ({self.max_depth}) must exceed min_depth ({self.min_depth})",
        )
        for name in ("plane_iterations", "normal_neighbours", "cluster_min_points", "pixel_stride"):
            v = getattr(self, name)
            _check(
                isinstance(v, int) and not isinstance(v, bool) and v >= 1,
                f"CloudConfig.{name} must be an integer >= 1, got {v!r}",
            )
        t = self.plane_max_tilt_deg
        _check(
            isinstance(t, (int, float)) and math.isfinite(t) and 0 < t <= 90,
            f"CloudConfig.plane_max_tilt_deg must be in (0, 90] degrees, got {t!r}",
        )
        s = self.plane_min_share
        _check(
            isinstance(s, (int, float)) and math.isfinite(s) and 0 <= s <= 1,
            f"CloudConfig.plane_min_share must be in [0, 1], got {s!r}",
        )
        if self.workspace is not None:
            w = np.asarray(self.workspace, dtype=float)
            _check(
                w.shape == (6,) and np.all(np.isfinite(w)) and np.all(w[1::2] > w[0::2]),
                "CloudConfig.workspace must be [x_min, x_max, y_min, y_max, z_min, z_max] in "
                f"the world frame with each max > min [m], got {self.workspace!r}",
            )
        _check(
            self.cluster_method in CLUSTER_METHODS,
            f"CloudConfig.cluster_method must be one of {list(CLUSTER_METHODS)}, got "
            f"{self.cluster_method!r}",
        )
        _check(
            not (self.cluster and self.cluster_method == "convex" and not self.normals),
            'CloudConfig.cluster_method "convex" needs normals: true',
        )
        for name in ("remove_plane", "cluster", "normals"):
            _check(
                isinstance(getattr(self, name), bool),
                f"CloudConfig.{name} must be true or false, got {getattr(self, name)!r}",
            )


@dataclasses.dataclass(frozen=True, eq=False)
class PreparedCloud:
    """A frame's cloud, ready for detection (camera frame C, metres).

    Attributes:
      points: (N, 3) foreground points (support plane removed).
      normals: (N, 3) their unit normals, pointing towards the camera.
      clusters: (N,) int cluster label per foreground point, -1 = noise (all 0 without
        clustering).
      scene_points: (M, 3) every kept point, the plane included.
      obstacles: (Q, 3) every kept point off the support plane (the foreground and what lies
        beyond the foreground's crop, e.g. walls): with ``plane`` what collision checks use.
      plane: (4,) [a, b, c, d] of the removed plane a x + b y + c z + d = 0 in C, unit normal
        pointing towards the camera; None when none was removed.
      X_WC: (4, 4) the frame's camera pose.
    """

    points: np.ndarray
    normals: np.ndarray
    clusters: np.ndarray
    scene_points: np.ndarray
    obstacles: np.ndarray
    plane: np.ndarray | None
    X_WC: np.ndarray

    def __len__(self) -> int:
        return len(self.points)


def valid_depth_mask(depth: np.ndarray, flying_pixel_threshold: float) -> np.ndarray:
    """(H, W) bool: finite depth > 0 and, with ``flying_pixel_threshold`` > 0 [m], within it
    of the 3x3 median of the valid depths around (invalid neighbours count as 0, so a pixel
    on the edge of a hole is kept only where the median stays close)."""
    d = np.where(np.isfinite(depth) & (depth > 0), depth, 0.0).astype(np.float32)
    ok = d > 0
    if flying_pixel_threshold > 0 and ok.any():
        med = cv2.medianBlur(d, 3)
        ok &= np.abs(d - med) <= flying_pixel_threshold
    return ok


def _o3d_cloud(points: np.ndarray):
    import open3d as o3d

    pc = o3d.geometry.PointCloud()
    pc.points = o3d.utility.Vector3dVector(np.ascontiguousarray(points, dtype=np.float64))
    return pc


def _fit_plane(
    points: np.ndarray, X_WC: np.ndarray, cfg: CloudConfig, rng: np.random.Generator
) -> np.ndarray | None:
    """The support plane [a, b, c, d] in C (unit normal towards the camera), or None."""
    import open3d as o3d

    if len(points) < 3:
        return None
    o3d.utility.random.seed(int(rng.integers(0, 2**31 - 1)))
    model, inliers = _o3d_cloud(points).segment_plane(
        distance_threshold=cfg.plane_distance, ransac_n=3, num_iterations=cfg.plane_iterations
    )
    plane = np.asarray(model, dtype=np.float64)
    norm = np.linalg.norm(plane[:3])
    if not (norm > 0 and np.isfinite(plane).all()):
        return None
    plane = plane / norm
    if plane[3] < 0:  # the camera (the origin of C) on the positive side
        plane = -plane
    up_C = X_WC[:3, :3].T @ np.array([0.0, 0.0, 1.0])
    tilt = math.degrees(math.acos(float(np.clip(abs(plane[:3] @ up_C), -1.0, 1.0))))
    if tilt > cfg.plane_max_tilt_deg or len(inliers) < cfg.plane_min_share * len(points):
        return None
    return plane


def prepare_cloud(
    frame: RgbdFrame,
    config: CloudConfig | None = None,
    *,
    rng: np.random.Generator | None = None,
) -> PreparedCloud:
    """The frame's foreground cloud with normals and clusters, and its collision cloud.

    An empty or all-invalid frame gives empty arrays (never an error).
    """
    import open3d as o3d

    cfg = config or CloudConfig()
    rng = rng if rng is not None else np.random.default_rng(0)
    ok = valid_depth_mask(frame.depth, cfg.flying_pixel_threshold)
    z = frame.depth
    ok &= (z >= cfg.min_depth) & (z <= cfg.max_depth)
    if cfg.pixel_stride > 1:
        keep = np.zeros_like(ok)
        keep[:: cfg.pixel_stride, :: cfg.pixel_stride] = True
        ok &= keep
    p_C, _ = frame.points_C(ok)
    X_WC = np.array(frame.X_WC)
    if cfg.workspace is not None and len(p_C):
        w = np.asarray(cfg.workspace, dtype=float)
        p_W = p_C @ X_WC[:3, :3].T + X_WC[:3, 3]
        inside = np.all((p_W >= w[0::2]) & (p_W <= w[1::2]), axis=1)
        p_C = p_C[inside]
    if cfg.voxel_size > 0 and len(p_C):
        p_C = np.asarray(_o3d_cloud(p_C).voxel_down_sample(cfg.voxel_size).points)
    scene = np.ascontiguousarray(p_C, dtype=np.float64)
    plane = _fit_plane(scene, X_WC, cfg, rng) if cfg.remove_plane else None
    fg = scene
    if plane is not None:
        fg = scene[scene @ plane[:3] + plane[3] > cfg.plane_distance]
    empty3 = np.zeros((0, 3))
    if len(fg) == 0:
        return PreparedCloud(empty3, empty3, np.zeros(0, np.int64), scene, fg, plane, X_WC)
    pc = _o3d_cloud(fg) if (cfg.normals or cfg.cluster) else None
    if cfg.normals:
        pc.estimate_normals(
            o3d.geometry.KDTreeSearchParamHybrid(
                radius=cfg.normal_radius, max_nn=cfg.normal_neighbours
            )
        )
        pc.orient_normals_towards_camera_location(np.zeros(3))
        normals = np.asarray(pc.normals, dtype=np.float64)
        bad = ~np.isfinite(normals).all(axis=1) | (np.linalg.norm(normals, axis=1) < 0.5)
    else:
        normals = np.empty_like(fg)
        bad = np.ones(len(fg), dtype=bool)
    normals[bad] = -fg[bad] / np.linalg.norm(fg[bad], axis=1, keepdims=True)  # face the camera
    if cfg.cluster and cfg.cluster_method == "convex":
        seg = SegmentationConfig.for_voxels(cfg.voxel_size, cfg.cluster_min_points)
        labels = segment_convex(fg, normals, seg)
    elif cfg.cluster and len(fg) >= cfg.cluster_min_points:
        labels = np.asarray(
            pc.cluster_dbscan(eps=cfg.cluster_eps, min_points=cfg.cluster_min_points),
            dtype=np.int64,
        )
    else:
        labels = np.zeros(len(fg), np.int64)
    return PreparedCloud(fg, normals, labels, scene, fg, plane, X_WC)


def project_points(points_C: np.ndarray, K: np.ndarray) -> np.ndarray:
    """(N, 2) int pixels (row, column) of points in C (z > 0) under intrinsics K; points at
    or behind the camera get (-1, -1)."""
    p = np.asarray(points_C, dtype=np.float64).reshape(-1, 3)
    out = np.full((len(p), 2), -1, dtype=np.int64)
    front = p[:, 2] > 1e-9
    if front.any():
        q = p[front]
        col = K[0, 0] * q[:, 0] / q[:, 2] + K[0, 2]
        row = K[1, 1] * q[:, 1] / q[:, 2] + K[1, 2]
        out[front] = np.stack([np.rint(row), np.rint(col)], axis=1).astype(np.int64)
    return out


def in_mask(points_C: np.ndarray, K: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(N,) bool: each point in C projects into the image onto a ``mask`` pixel."""
    px = project_points(points_C, K)
    h, w = mask.shape
    r, c = px[:, 0], px[:, 1]
    inside = (r >= 0) & (r < h) & (c >= 0) & (c < w)
    out = np.zeros(len(px), dtype=bool)
    out[inside] = mask[r[inside], c[inside]]
    return out
