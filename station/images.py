"""Camera images to files: RGB PNGs, colour-mapped depth and label PNGs, raw depth arrays."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np


def rgb_array(image) -> np.ndarray:
    """HxWx3 uint8 RGB from a Drake colour image."""
    return np.array(image.data, copy=True)[:, :, :3]


def depth_array(image) -> np.ndarray:
    """HxW float32 depth [m] from a Drake depth image; every invalid pixel (Drake's too-close
    0, too-far inf, NaN) is 0, as everywhere in pickstation's outputs."""
    d = np.array(image.data, copy=True)[:, :, 0].astype(np.float32)
    return np.where(np.isfinite(d) & (d > 0), d, np.float32(0.0)).astype(np.float32)


def label_array(image) -> np.ndarray:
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


def label_color(label: int) -> tuple[int, int, int]:
    """The stable RGB colour :func:`colorize_labels` gives ``label``."""
    rng = np.random.default_rng([7, int(label)])
    return tuple(int(c) for c in rng.integers(40, 255, size=3))


def colorize_labels(labels: np.ndarray) -> np.ndarray:
    """HxWx3 uint8 RGB picture of a label image: one stable colour per label, negative
    (reserved: empty, do-not-render) labels black."""
    lab = np.asarray(labels).astype(np.int64)
    out = np.zeros((*lab.shape, 3), np.uint8)
    for value in np.unique(lab):
        if value >= 0:
            out[lab == value] = label_color(int(value))
    return out


def write_png(path: str | Path, rgb: np.ndarray) -> Path:
    """Write an HxWx3 RGB uint8 array as PNG; returns the path."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(p), cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR)):
        raise OSError(f"could not write {p}")
    return p


def contact_sheet(
    panels: list[tuple[str, np.ndarray]],
    legend: list[tuple[str, tuple[int, int, int]]] | None = None,
) -> np.ndarray:
    """Side-by-side RGB panels with a title bar each, and an optional colour legend below.

    panels: (title, HxWx3 uint8 RGB) of equal height. legend: (text, RGB colour) rows.
    """
    bar = 28
    tiles = []
    for title, img in panels:
        tile = np.full((img.shape[0] + bar, img.shape[1], 3), 255, np.uint8)
        tile[bar:] = img
        cv2.putText(
            tile, title, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (20, 20, 20), 1, cv2.LINE_AA
        )
        tiles.append(tile)
    sheet = np.hstack(tiles)
    if legend:
        cols = 4
        rows = (len(legend) + cols - 1) // cols
        pad = np.full((rows * 24 + 8, sheet.shape[1], 3), 255, np.uint8)
        w = sheet.shape[1] // cols
        for k, (text, color) in enumerate(legend):
            x, y = (k % cols) * w + 10, (k // cols) * 24 + 8
            cv2.rectangle(pad, (x, y), (x + 16, y + 16), tuple(int(c) for c in color), -1)
            cv2.putText(
                pad,
                text,
                (x + 22, y + 13),
                cv2.FONT_HERSHEY_SIMPLEX,
                0.5,
                (20, 20, 20),
                1,
                cv2.LINE_AA,
            )
        sheet = np.vstack([sheet, pad])
    return sheet
