"""What every grasp detector is: the ``Detector`` protocol, its stage timings and the checks of
its optional inputs (target centres, a mask).

A detector turns one :class:`~perception.frames.RgbdFrame` into a
:class:`~perception.grasps.GraspSet` in the camera frame C (``frame == "camera"``), best score
first, in graspnetAPI's convention, for the gripper it was built for. Optional inputs:

* ``centers``: where to look. (K, 3) points in C [m], or (K, 2) integer pixels (row, column)
  that are back-projected through the frame's depth (the nearest valid pixel within a few
  pixels; pixels without one are dropped). A detector that can look locally proposes grasps
  near them only (target-oriented grasping).
* ``mask``: (H, W) bool; grasp centres are sampled only on pixels inside it (closed loop).
* ``rng``: a ``numpy.random.Generator``; the same generator state gives the same grasps.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Protocol, runtime_checkable

import numpy as np

from perception.errors import InvalidParameterError
from perception.frames import RgbdFrame
from perception.grasps.grasp_set import GraspSet
from perception.grasps.gripper import GripperSpec

CAMERA_FRAME = "camera"
"""Name of the frame detectors return grasps in."""


@dataclasses.dataclass(frozen=True)
class StageTimings:
    """Wall time of each stage of one detection, in the order run.

    Attributes:
      stages: ((name, seconds), ...).
    """

    stages: tuple[tuple[str, float], ...] = ()

    @property
    def total_s(self) -> float:
        """Sum of the stages [s]."""
        return float(sum(s for _, s in self.stages))

    def as_ms(self) -> dict[str, float]:
        """{stage: milliseconds}, plus ``total``."""
        out = {name: 1e3 * s for name, s in self.stages}
        out["total"] = 1e3 * self.total_s
        return out


class StageTimer:
    """Collects :class:`StageTimings`: ``with timer.stage("cloud"): ...``."""

    def __init__(self) -> None:
        self._stages: list[tuple[str, float]] = []

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        """Time the block as stage ``name`` (a repeated name adds up)."""
        t0 = time.perf_counter()
        try:
            yield
        finally:
            dt = time.perf_counter() - t0
            for i, (n, s) in enumerate(self._stages):
                if n == name:
                    self._stages[i] = (n, s + dt)
                    break
            else:
                self._stages.append((name, dt))

    def timings(self) -> StageTimings:
        """What was timed so far."""
        return StageTimings(tuple(self._stages))


@runtime_checkable
class Detector(Protocol):
    """A grasp detector (see the module docstring for the inputs).

    Attributes:
      name: the registry name (``antipodal``, ``ngs``, ...).
      gripper: the gripper the grasps are for (widths fit its opening).
      last_timings: stage timings of the latest ``detect`` call.
    """

    name: str
    gripper: GripperSpec

    @property
    def last_timings(self) -> StageTimings: ...

    def detect(
        self,
        frame: RgbdFrame,
        *,
        centers: np.ndarray | None = None,
        mask: np.ndarray | None = None,
        rng: np.random.Generator | None = None,
    ) -> GraspSet:
        """Grasps in the camera frame, best first."""
        ...


def check_frame(frame: object) -> RgbdFrame:
    """``frame`` if it is an RgbdFrame, else an InvalidParameterError."""
    if not isinstance(frame, RgbdFrame):
        raise InvalidParameterError(
            f"a detector needs a perception.RgbdFrame, got {type(frame).__name__}"
        )
    return frame


def check_mask(frame: RgbdFrame, mask: np.ndarray | None) -> np.ndarray | None:
    """``mask`` as an (H, W) bool array matching the frame, or None."""
    if mask is None:
        return None
    m = np.asarray(mask)
    if m.shape != (frame.height, frame.width):
        raise InvalidParameterError(
            f"mask must be (H, W) = {(frame.height, frame.width)} like the frame, got {m.shape}"
        )
    if m.dtype != bool:
        if m.dtype.kind not in "biu":
            raise InvalidParameterError(f"mask must be bool or integer (0/1), got {m.dtype}")
        m = m != 0
    return m


#: Half-size of the window searched for a valid depth around a pixel centre [px].
PIXEL_SEARCH = 3


def resolve_centers(frame: RgbdFrame, centers: np.ndarray | None) -> np.ndarray | None:
    """``centers`` as (K, 3) points in C [m] (see the module docstring), or None.

    (K, 2) integer arrays are pixels (row, column) inside the image; each takes the depth of
    the nearest valid pixel within ``PIXEL_SEARCH`` pixels (dropped when there is none).
    (K, 3) float arrays are points in C and must be finite.
    """
    if centers is None:
        return None
    c = np.asarray(centers)
    if c.ndim != 2 or c.shape[1] not in (2, 3):
        raise InvalidParameterError(
            "centers must be (K, 3) points in the camera frame [m] or (K, 2) integer pixels "
            f"(row, column), got shape {c.shape}"
        )
    if c.shape[1] == 3:
        c = c.astype(np.float64)
        if not np.all(np.isfinite(c)):
            raise InvalidParameterError("centers (K, 3) must be finite points [m]")
        return c
    if c.dtype.kind not in "iu":
        raise InvalidParameterError(
            f"pixel centers (K, 2) must be integers (row, column), got dtype {c.dtype}"
        )
    h, w = frame.height, frame.width
    inside = (c[:, 0] >= 0) & (c[:, 0] < h) & (c[:, 1] >= 0) & (c[:, 1] < w)
    if not inside.all():
        bad = c[~inside][0].tolist()
        raise InvalidParameterError(
            f"pixel center {bad} is outside the {h}x{w} image (row in [0, {h}), column in [0, {w}))"
        )
    valid = frame.valid_depth()
    K = frame.K
    out = []
    r = PIXEL_SEARCH
    for row, col in c:
        r0, r1, c0, c1 = max(0, row - r), min(h, row + r + 1), max(0, col - r), min(w, col + r + 1)
        rr, cc = np.nonzero(valid[r0:r1, c0:c1])
        if len(rr) == 0:
            continue
        k = np.argmin((rr + r0 - row) ** 2 + (cc + c0 - col) ** 2)
        pr, pc = rr[k] + r0, cc[k] + c0
        z = float(frame.depth[pr, pc])
        out.append([(pc - K[0, 2]) * z / K[0, 0], (pr - K[1, 2]) * z / K[1, 1], z])
    return np.asarray(out, dtype=np.float64).reshape(-1, 3)


@dataclasses.dataclass(frozen=True)
class DetectInputs:
    """A detection's checked inputs: the frame, the mask (or None), the centres as points in
    C (or None) and the generator."""

    frame: RgbdFrame
    mask: np.ndarray | None
    centers_C: np.ndarray | None
    rng: np.random.Generator


def check_inputs(
    frame: object,
    centers: np.ndarray | None,
    mask: np.ndarray | None,
    rng: np.random.Generator | None,
) -> DetectInputs:
    """Every detector's input checks (module docstring); ``rng`` None: a seed-0 generator."""
    f = check_frame(frame)
    return DetectInputs(
        f,
        check_mask(f, mask),
        resolve_centers(f, centers),
        rng if rng is not None else np.random.default_rng(0),
    )


def empty_grasps() -> GraspSet:
    """No grasps, in the camera frame."""
    return GraspSet.empty(CAMERA_FRAME)
