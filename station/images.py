"""Camera images to files: RGB PNGs, colour-mapped depth and label PNGs, raw depth arrays."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np


def rgb_array(image) -> np.ndarray:  # noqa: ANN001 - pydrake ImageRgba8U
    """HxWx3 uint8 RGB from a Drake colour image."""
    return np.array(image.data, copy=True)[:, :, :3]


def depth_array(image) -> np.ndarray:  # noqa: ANN001 - pydrake ImageDepth32F
    """HxW float32 depth [m] from a Drake depth image; invalid pixels are 0, NaN or inf."""
    return np.array(image.data, copy=True)[:, :, 0].astype(np.float32)


def label_array(image) -> np.ndarray:  # noqa: ANN001 - pydrake ImageLabel16I
    """HxW int16 labels from a Drake label image."""
    return np.array(image.data, copy=True)[:, :, 0]


def colorize_depth(
    depth: np.ndarray, z_min: float | None = None, z_max: float | None = None
) -> np.ndarray:
    """HxWx3 uint8 RGB picture of a depth image (near = warm); invalid pixels black."""
    d = np.asarray(depth, dtype=np.float32)
    valid = np.isfinite(d) & (d > 0)
    if not valid.any():
        return np.zeros((*d.shape, 3), np.uint8)
    lo = float(np.percentile(d[valid], 1)) if z_min is None else z_min
    hi = float(np.percentile(d[valid], 99)) if z_max is None else z_max
    t = np.clip((np.where(valid, d, hi) - lo) / max(hi - lo, 1e-6), 0, 1)
    bgr = cv2.applyColorMap((255 * (1 - t)).astype(np.uint8), cv2.COLORMAP_TURBO)
    bgr[~valid] = 0
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def colorize_labels(labels: np.ndarray) -> np.ndarray:
    """HxWx3 uint8 RGB picture of a label image: one stable colour per label."""
    lab = np.asarray(labels).astype(np.int64)
    rng = np.random.default_rng(7)
    lut = rng.integers(40, 255, size=(int(lab.max(initial=0)) + 2, 3)).astype(np.uint8)
    out = lut[np.clip(lab, 0, None)]
    out[lab < 0] = 0
    return out


def write_png(path: str | Path, rgb: np.ndarray) -> Path:
    """Write an HxWx3 RGB uint8 array as PNG; returns the path."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(p), cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR)):
        raise OSError(f"could not write {p}")
    return p
