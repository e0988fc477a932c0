"""One RGBD camera frame, as a real camera gives it, and its back-projection to points.

Frames: C is the camera (Drake's and OpenCV's convention: x right, y down, z forward), W the
world. Depth is metres along C's z; 0 or NaN (any non-finite value) marks an invalid pixel,
and every function here treats both alike.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from perception.errors import InvalidFrameError


def depth_to_points(
    depth: np.ndarray, K: np.ndarray, mask: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Back-project valid depth pixels to 3-D points in the camera frame C [m].

    Args:
      depth: HxW depth along C's z [m]; 0 or non-finite = invalid.
      K: 3x3 pinhole intrinsics [px].
      mask: optional HxW bool, pixels to use.
    Returns:
      points (P, 3) float64 in C, and pixels (P, 2) int as (row, column).
    """
    z = np.asarray(depth, dtype=np.float64)
    ok = np.isfinite(z) & (z > 0)
    if mask is not None:
        ok &= np.asarray(mask, dtype=bool)
    rows, cols = np.nonzero(ok)
    zz = z[rows, cols]
    x = (cols - K[0, 2]) * zz / K[0, 0]
    y = (rows - K[1, 2]) * zz / K[1, 1]
    return np.stack([x, y, zz], axis=1), np.stack([rows, cols], axis=1)


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


@dataclasses.dataclass(frozen=True, eq=False)
class RgbdFrame:
    """One RGBD frame: what detectors, datasets and evaluation exchange.

    Attributes:
      rgb: (H, W, 3) uint8 colour image.
      depth: (H, W) float32 depth along C's z [m]; 0 or NaN = invalid.
      K: (3, 3) pinhole intrinsics [px] (fx, fy on the diagonal, principal point in the last
        column).
      X_WC: (4, 4) pose of the camera frame C in the world W [m].
      camera: the sensor's name.
      labels: optional (H, W) integer label image (object id per pixel, -1 background, or a
        renderer's raw labels); for data generation and evaluation only: a real camera has
        none, and detectors never read it.

    The arrays are stored as read-only copies, so a frame never changes under its user.
    """

    rgb: np.ndarray
    depth: np.ndarray
    K: np.ndarray
    X_WC: np.ndarray
    camera: str = "camera"
    labels: np.ndarray | None = None

    def __post_init__(self) -> None:
        rgb = np.array(self.rgb)
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise InvalidFrameError(
                f"RgbdFrame.rgb must be an (H, W, 3) uint8 image, got shape {rgb.shape} "
                f"dtype {rgb.dtype}"
            )
        h, w = rgb.shape[:2]
        depth = np.array(self.depth, dtype=np.float32)
        if depth.shape != (h, w):
            raise InvalidFrameError(
                f"RgbdFrame.depth must be (H, W) = {(h, w)} like rgb, got shape {depth.shape}"
            )
        K = np.array(self.K, dtype=np.float64)
        if K.shape != (3, 3) or not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
            raise InvalidFrameError(
                f"RgbdFrame.K must be finite 3x3 intrinsics with fx, fy > 0, got {K.tolist()}"
            )
        X = np.array(self.X_WC, dtype=np.float64)
        if X.shape != (4, 4) or not np.all(np.isfinite(X)):
            raise InvalidFrameError(f"RgbdFrame.X_WC must be a finite 4x4 pose, got {X.shape}")
        R = X[:3, :3]
        if np.abs(R.T @ R - np.eye(3)).max() > 1e-6 or np.linalg.det(R) < 0:
            raise InvalidFrameError("RgbdFrame.X_WC's rotation must be orthonormal, det +1")
        if not isinstance(self.camera, str) or not self.camera:
            raise InvalidFrameError(
                f"RgbdFrame.camera must be a non-empty name, got {self.camera!r}"
            )
        labels = None
        if self.labels is not None:
            labels = np.array(self.labels)
            if labels.shape != (h, w) or labels.dtype.kind not in "iu":
                raise InvalidFrameError(
                    f"RgbdFrame.labels must be an (H, W) = {(h, w)} integer image, got shape "
                    f"{labels.shape} dtype {labels.dtype}"
                )
            labels = _readonly(labels)
        for name, value in (("rgb", rgb), ("depth", depth), ("K", K), ("X_WC", X)):
            object.__setattr__(self, name, _readonly(value))
        object.__setattr__(self, "labels", labels)

    @property
    def height(self) -> int:
        """Image rows H [px]."""
        return int(self.rgb.shape[0])

    @property
    def width(self) -> int:
        """Image columns W [px]."""
        return int(self.rgb.shape[1])

    def valid_depth(self) -> np.ndarray:
        """(H, W) bool: pixels with a finite depth > 0."""
        return np.isfinite(self.depth) & (self.depth > 0)

    def points_C(self, mask: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Valid pixels (inside ``mask`` if given) back-projected into C: (P, 3) points [m]
        and (P, 2) pixels (row, column)."""
        return depth_to_points(self.depth, self.K, mask)

    def points_W(self, mask: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Like :meth:`points_C`, with the points moved to W by X_WC."""
        p_C, px = self.points_C(mask)
        return p_C @ self.X_WC[:3, :3].T + self.X_WC[:3, 3], px

    def replace(self, **changes: object) -> RgbdFrame:
        """A copy with some fields changed (e.g. a noisy ``depth``), validated again."""
        return dataclasses.replace(self, **changes)
