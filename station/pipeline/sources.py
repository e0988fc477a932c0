"""Where an attempt's grasps come from: a registered detector, graspnetAPI files (one per
attempt, or one for all), or a Python callable: the seam through which a user tests an outside
detector's grasps in the full pipeline.

A source returns a :class:`GraspSet` in the camera frame (``frame == "camera"``) or the world
(``"world"``); the pipeline moves camera-frame grasps to W with the frame's X_WC.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from perception.detectors import Detector
from perception.frames import RgbdFrame
from perception.grasps.grasp_set import GraspSet
from station.errors import StationError


@runtime_checkable
class GraspSource(Protocol):
    """``grasps(frame, attempt, rng)``: the grasps for attempt ``attempt`` (0-based) on
    ``frame`` (the robot filtered out), in the camera frame or the world."""

    name: str

    def grasps(self, frame: RgbdFrame, attempt: int, rng: np.random.Generator) -> GraspSet: ...


@dataclasses.dataclass
class FallbackSource:
    """``primary``'s grasps, or ``fallback``'s when the primary finds none
    (``PipelineConfig.fallback_detector``); ``last_used`` names the source of the latest
    grasps. The supervisor also asks :meth:`fallback_grasps` when every primary grasp lies
    where an earlier attempt failed, and when none of them has a plan."""

    primary: GraspSource
    fallback: GraspSource
    last_used: str = ""

    @property
    def name(self) -> str:
        return f"{self.primary.name} (fallback {self.fallback.name})"

    @property
    def timings_ms(self) -> dict[str, float]:
        return getattr(self.primary, "timings_ms", {})

    def grasps(self, frame: RgbdFrame, attempt: int, rng: np.random.Generator) -> GraspSet:
        g = self.primary.grasps(frame, attempt, rng)
        self.last_used = self.primary.name
        if len(g) == 0:
            g = self.fallback_grasps(frame, attempt, rng)
        return g

    def fallback_grasps(self, frame: RgbdFrame, attempt: int, rng: np.random.Generator) -> GraspSet:
        self.last_used = self.fallback.name
        return self.fallback.grasps(frame, attempt, rng)

    def keep_primary(self) -> None:
        """The primary's grasps are used after all (the fallback's were no better)."""
        self.last_used = self.primary.name


def used_source(source: GraspSource) -> str:
    """The name of the source that gave ``source``'s latest grasps."""
    return getattr(source, "last_used", "") or source.name


@dataclasses.dataclass
class DetectorSource:
    """Grasps from a :class:`Detector`; ``timings_ms`` holds the last detection's stages."""

    detector: Detector
    timings_ms: dict[str, float] = dataclasses.field(default_factory=dict)

    @property
    def name(self) -> str:
        return self.detector.name

    def grasps(self, frame: RgbdFrame, attempt: int, rng: np.random.Generator) -> GraspSet:
        g = self.detector.detect(frame, rng=rng)
        self.timings_ms = self.detector.last_timings.as_ms()
        return g


@dataclasses.dataclass
class FileSource:
    """graspnetAPI ``(N, 17)`` ``.npy`` files in ``frame`` (``camera`` or ``world``): ``path``
    is one file (every attempt) or a folder of ``attempt_000.npy``, ``attempt_001.npy``, ...
    (a missing attempt's file means no grasps for it)."""

    path: Path
    frame: str = "camera"
    name: str = "grasp files"

    def __post_init__(self) -> None:
        self.path = Path(self.path)
        if self.frame not in ("camera", "world"):
            raise StationError(f"grasp file frame must be camera or world, got {self.frame!r}")
        if not self.path.exists():
            raise StationError(f"grasps {str(self.path)!r} does not exist")
        if self.path.is_file() and self.path.suffix != ".npy":
            raise StationError(f"grasps {str(self.path)!r} is not a .npy file")

    def file_for(self, attempt: int) -> Path:
        return self.path if self.path.is_file() else self.path / f"attempt_{attempt:03d}.npy"

    def grasps(self, frame: RgbdFrame, attempt: int, rng: np.random.Generator) -> GraspSet:
        f = self.file_for(attempt)
        if not f.is_file():
            return GraspSet.empty(self.frame)
        return GraspSet.load_npy(f, self.frame)


@dataclasses.dataclass
class CallableSource:
    """Grasps from ``fn(frame, attempt)``: a :class:`GraspSet`, or a graspnetAPI ``(N, 17)``
    array in ``frame``."""

    fn: Callable[[RgbdFrame, int], GraspSet | np.ndarray]
    frame: str = "camera"
    name: str = "callable"

    def grasps(self, frame: RgbdFrame, attempt: int, rng: np.random.Generator) -> GraspSet:
        out = self.fn(frame, attempt)
        if isinstance(out, GraspSet):
            return out
        arr = np.asarray(out, dtype=float)
        if arr.size == 0:
            return GraspSet.empty(self.frame)
        return GraspSet.from_graspnet_array(arr, self.frame)


def grasps_in_world(grasps: GraspSet, frame: RgbdFrame) -> GraspSet:
    """``grasps`` in W (camera-frame ones through the frame's X_WC)."""
    if grasps.frame == "world":
        return grasps
    if grasps.frame != "camera":
        raise StationError(
            f"a grasp source returned grasps in frame {grasps.frame!r}; valid: camera, world"
        )
    return grasps.transformed(frame.X_WC, "world")
