"""Depth-adaptive patch extraction and the Normalized Grasp Space (the RNGNet paper, sec. 3.1).

For a patch centre p_i = (x_i, y_i, z_i) in the camera frame C [m], seen at pixel
(row_i, col_i), the patch covers a square of side ``r_i = w_ref * F / z_i`` pixels
(eq. 1; F the focal length [px], w_ref the reference receptive field [m], 2 x the gripper's
opening by default), sampled on an S x S grid: sample (a, b) of patch i reads the pixel
nearest to

    (row_i + ((a + 0.5) / S - 0.5) r_i,  col_i + ((b + 0.5) / S - 0.5) r_i)

(nearest, not bilinear: interpolating XYZ across a depth edge would invent points between
the object and what lies behind it). Each sample holds RGB (scaled to [0, 1]) and the
back-projected point P, normalised as ``P* = (P - p_i) / w_ref`` (eq. 2). Samples outside
the image or on invalid depth hold zeros in all six channels; ``valid`` marks the others.

Grasps go into the same space: translation ``t* = (t - p_i) / w_ref``, width and depth
divided by w_ref, rotation unchanged (eq. 3); ``denormalize_grasps`` inverts it exactly.
Translating the scene moves p_i with it and leaves P* unchanged; scaling the points and
w_ref by the same factor leaves P* unchanged (eqs. 4, 6).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from perception.errors import InvalidParameterError
from perception.frames import RgbdFrame
from perception.grasps.grasp_set import GraspSet

#: Channels of a patch: R, G, B in [0, 1], then X*, Y*, Z*.
CHANNELS = 6


def ray_factors(K: np.ndarray, h: int, w: int) -> tuple[np.ndarray, np.ndarray]:
    """float32 (W,) (u - cx) / fx per column and (H,) (v - cy) / fy per row: a pixel's point
    in C is (cols[u] z, rows[v] z, z)."""
    cols = (np.arange(w, dtype=np.float32) - np.float32(K[0, 2])) / np.float32(K[0, 0])
    rows = (np.arange(h, dtype=np.float32) - np.float32(K[1, 2])) / np.float32(K[1, 1])
    return cols, rows


def xyz_map(depth: np.ndarray, K: np.ndarray) -> np.ndarray:
    """(H, W, 3) float32 points in C [m] of every pixel (0 or non-finite depth: zeros)."""
    h, w = depth.shape
    z = np.where(np.isfinite(depth) & (depth > 0), depth, 0.0).astype(np.float32)
    cols, rows = ray_factors(K, h, w)
    return np.stack([cols[None] * z, rows[:, None] * z, z], axis=-1)


@dataclasses.dataclass(frozen=True)
class Patches:
    """N normalised patches.

    Attributes:
      data: (N, 6, S, S) float32 tensor: RGB in [0, 1], then P* = (P - p_i) / w_ref.
      valid: (N, S, S) bool tensor: the sample read a valid pixel inside the image.
      centers: (N, 3) float64 patch centres p_i in C [m].
      pixels: (N, 2) float64 centre pixels (row, column).
      w_ref: (N,) float64 receptive field of each patch [m].
      sides: (N,) float64 patch sides r_i [px].
    """

    data: torch.Tensor
    valid: torch.Tensor
    centers: np.ndarray
    pixels: np.ndarray
    w_ref: np.ndarray
    sides: np.ndarray

    def __len__(self) -> int:
        return int(self.data.shape[0])


def patch_sides(z: np.ndarray, w_ref: np.ndarray, focal: float) -> np.ndarray:
    """(N,) patch sides r_i = w_ref * F / z_i [px] (eq. 1)."""
    return np.asarray(w_ref, dtype=np.float64) * float(focal) / np.asarray(z, dtype=np.float64)


def extract_patches(
    frame: RgbdFrame,
    centers: np.ndarray,
    w_ref: float | np.ndarray,
    size: int = 64,
    *,
    xyz: np.ndarray | None = None,
    pixels: np.ndarray | None = None,
    sides: np.ndarray | None = None,
) -> Patches:
    """The normalised patches at ``centers`` ((N, 3) points in C with z > 0 [m]).

    Args:
      w_ref: the receptive field [m], one for all or (N,) per patch (scale randomisation).
      size: S, samples per side.
      xyz: (H, W, 3) points of the pixels in C (default: the frame's ``xyz_map``).
      pixels: (N, 2) centre pixels (row, column); default: the centres' projections.
      sides: (N,) patch sides [px]; default: eq. 1 with F the mean of K's fx and fy.
    """
    c = np.asarray(centers, dtype=np.float64).reshape(-1, 3)
    n = len(c)
    if not (isinstance(size, int) and size >= 2):
        raise InvalidParameterError(f"patch size must be an integer >= 2, got {size!r}")
    if not (np.all(np.isfinite(c)) and np.all(c[:, 2] > 0)):
        raise InvalidParameterError("patch centres must be finite points in front of the camera")
    w = np.broadcast_to(np.asarray(w_ref, dtype=np.float64), (n,)).copy()
    if not (np.all(np.isfinite(w)) and np.all(w > 0)):
        raise InvalidParameterError(f"w_ref must be positive lengths [m], got {w_ref!r}")
    K = frame.K
    if pixels is None:
        z = np.where(c[:, 2] > 0, c[:, 2], 1.0)
        pixels = np.stack(
            [K[1, 1] * c[:, 1] / z + K[1, 2], K[0, 0] * c[:, 0] / z + K[0, 2]], axis=1
        )
    pixels = np.asarray(pixels, dtype=np.float64).reshape(n, 2)
    if sides is None:
        sides = patch_sides(c[:, 2], w, 0.5 * (K[0, 0] + K[1, 1]))
    sides = np.asarray(sides, dtype=np.float64).reshape(n)
    if n == 0:
        return Patches(
            torch.zeros((0, CHANNELS, size, size)),
            torch.zeros((0, size, size), dtype=torch.bool),
            c,
            pixels,
            w,
            sides,
        )
    h, wid = frame.height, frame.width
    u = (np.arange(size) + 0.5) / size - 0.5  # (S,) in units of the side
    ri = np.rint(pixels[:, :1] + u[None] * sides[:, None]).astype(np.int64)[:, :, None]
    ci = np.rint(pixels[:, 1:] + u[None] * sides[:, None]).astype(np.int64)[:, None, :]
    inside = (ri >= 0) & (ri < h) & (ci >= 0) & (ci < wid)  # (N, S, S)
    ri, ci = np.clip(ri, 0, h - 1), np.clip(ci, 0, wid - 1)
    flat = ri * wid + ci
    # Gather first, then compute only the N S^2 samples (not the whole frame's points).
    depth = np.asarray(frame.depth, dtype=np.float32).reshape(-1)[flat]
    good = np.isfinite(depth) & (depth > 0)
    valid = inside & good
    out = np.empty((n, CHANNELS, size, size), dtype=np.float32)  # the network's layout
    rgb = np.asarray(frame.rgb).transpose(2, 0, 1).reshape(3, h * wid)  # channel planes
    for k in range(3):
        out[:, k] = rgb[k][flat]
    out[:, :3] *= np.float32(1 / 255)
    if xyz is None:  # the values of xyz_map, computed at the samples only
        z = np.where(good, depth, np.float32(0.0))
        cols, rows = ray_factors(K, h, wid)
        out[:, 3] = cols[ci] * z
        out[:, 4] = rows[ri] * z
        out[:, 5] = z
    else:
        pts = np.asarray(xyz, dtype=np.float32).reshape(h * wid, 3)
        for k in range(3):
            out[:, 3 + k] = pts[:, k][flat]
    out[:, 3:] -= c.astype(np.float32)[:, :, None, None]
    out[:, 3:] /= w.astype(np.float32)[:, None, None, None]
    out *= valid[:, None]
    data = torch.from_numpy(out)
    return Patches(data, torch.from_numpy(valid), c, pixels, w, sides)


@dataclasses.dataclass(frozen=True)
class NormalizedGrasps:
    """Grasps in one patch's Normalized Grasp Space (eq. 3).

    Attributes:
      rotations: (M, 3, 3) R, as in the camera frame.
      translations: (M, 3) t* = (t - p_i) / w_ref.
      widths: (M,) w / w_ref.
      depths: (M,) depth / w_ref.
    """

    rotations: np.ndarray
    translations: np.ndarray
    widths: np.ndarray
    depths: np.ndarray


def normalize_grasps(grasps: GraspSet, center: np.ndarray, w_ref: float) -> NormalizedGrasps:
    """Camera-frame ``grasps`` in the space of the patch at ``center`` (3,) with ``w_ref``."""
    c = np.asarray(center, dtype=np.float64).reshape(3)
    return NormalizedGrasps(
        np.array(grasps.rotations),
        (grasps.translations - c) / w_ref,
        grasps.widths / w_ref,
        grasps.depths / w_ref,
    )


def denormalize_grasps(
    g: NormalizedGrasps,
    center: np.ndarray,
    w_ref: float,
    *,
    heights: float | np.ndarray = 0.02,
    scores: float | np.ndarray = 0.0,
    frame: str = "camera",
) -> GraspSet:
    """The inverse of :func:`normalize_grasps`: grasps in the camera frame."""
    c = np.asarray(center, dtype=np.float64).reshape(3)
    m = len(g.widths)
    return GraspSet(
        g.rotations,
        g.translations * w_ref + c,
        g.widths * w_ref,
        np.broadcast_to(np.asarray(heights, dtype=np.float64), (m,)).copy(),
        g.depths * w_ref,
        np.broadcast_to(np.asarray(scores, dtype=np.float64), (m,)).copy(),
        np.full(m, -1),
        frame,
    )
