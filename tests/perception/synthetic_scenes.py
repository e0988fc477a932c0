"""Exact RGBD frames of simple scenes, ray-cast analytically (no renderer): a table plane
z = 0 in W and axis-aligned boxes standing on it, seen by a pinhole camera looking down at
the table from the front. Every pixel's depth is the nearest ray hit."""

from __future__ import annotations

import numpy as np

from perception.frames import RgbdFrame


def look_at(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """X_WC of a camera at ``eye`` looking at ``target`` (C: x right, y down, z forward)."""
    z = target - eye
    z = z / np.linalg.norm(z)
    x = np.cross(z, np.array([0.0, 0.0, 1.0]))
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    X = np.eye(4)
    X[:3, :3] = np.stack([x, y, z], axis=1)
    X[:3, 3] = eye
    return X


def intrinsics(width: int, height: int, fov_y_deg: float = 45.0) -> np.ndarray:
    """Pinhole K with the principal point at the image centre [px]."""
    f = 0.5 * height / np.tan(np.radians(fov_y_deg) / 2)
    return np.array([[f, 0, (width - 1) / 2], [0, f, (height - 1) / 2], [0, 0, 1.0]])


def render(
    boxes: list[tuple[np.ndarray, np.ndarray]],
    *,
    width: int = 320,
    height: int = 240,
    eye: tuple[float, float, float] = (0.0, -0.35, 0.55),
    target: tuple[float, float, float] = (0.0, 0.0, 0.0),
    table: bool = True,
) -> RgbdFrame:
    """The frame of ``boxes`` ((lower corner, upper corner) in W [m]) on the table. Pixels
    that hit nothing have depth 0 (invalid); labels are -1 for the table, i for box i."""
    K = intrinsics(width, height)
    X_WC = look_at(np.asarray(eye, float), np.asarray(target, float))
    rows, cols = np.mgrid[0:height, 0:width]
    d_C = np.stack(
        [(cols - K[0, 2]) / K[0, 0], (rows - K[1, 2]) / K[1, 1], np.ones_like(rows, float)], -1
    )
    d_W = d_C @ X_WC[:3, :3].T  # ray directions (not unit: t is depth along C's z)
    o = X_WC[:3, 3]
    best = np.full((height, width), np.inf)
    label = np.full((height, width), -2, dtype=np.int32)
    if table:
        with np.errstate(divide="ignore", invalid="ignore"):
            t = -o[2] / d_W[..., 2]
        ok = np.isfinite(t) & (t > 0)
        best[ok] = t[ok]
        label[ok] = -1
    for i, (lo, hi) in enumerate(boxes):
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (np.asarray(lo) - o) / d_W
            t2 = (np.asarray(hi) - o) / d_W
        t_near = np.nanmax(np.minimum(t1, t2), axis=-1)
        t_far = np.nanmin(np.maximum(t1, t2), axis=-1)
        hit = (t_near <= t_far) & (t_near > 0) & (t_near < best)
        best[hit] = t_near[hit]
        label[hit] = i
    depth = np.where(np.isfinite(best), best, 0.0).astype(np.float32)
    rgb = np.full((height, width, 3), 120, np.uint8)
    for i in range(len(boxes)):
        rgb[label == i] = (40 + 50 * i % 200, 200, 60)
    return RgbdFrame(rgb, depth, K, X_WC, camera="synthetic", labels=label)


def box_on_table(
    cx: float, cy: float, sx: float, sy: float, sz: float
) -> tuple[np.ndarray, np.ndarray]:
    """A box of size (sx, sy, sz) [m] centred at (cx, cy) standing on z = 0."""
    return (
        np.array([cx - sx / 2, cy - sy / 2, 0.0]),
        np.array([cx + sx / 2, cy + sy / 2, sz]),
    )
