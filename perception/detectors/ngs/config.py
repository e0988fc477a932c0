"""The ``ngs`` detector's config and where its shipped checkpoint lives (no torch here: the
registry imports this module, the detector itself loads lazily)."""

import dataclasses
import math
from pathlib import Path
from typing import Optional

from perception.cloud import CloudConfig
from perception.detectors.postprocess import PostprocessConfig
from perception.errors import InvalidParameterError

SHIPPED_CHECKPOINT = "checkpoints/ngs.safetensors"  # inside the pickstation_models package
SHIPPED_HEATMAP = "checkpoints/ghm.safetensors"
CENTER_MODES = ("heatmap", "fps")


def shipped_checkpoint(name: str = SHIPPED_CHECKPOINT) -> Path:
    """Where a shipped checkpoint lives (it may not exist): the ngs network's by default,
    the grasp heatmap model's with ``SHIPPED_HEATMAP``."""
    from importlib.resources import files

    return Path(str(files("pickstation_models"))) / name


@dataclasses.dataclass
class NGSDetectorConfig:
    """Parameters of the ``ngs`` detector (module docstring).

    Attributes:
      checkpoint: weights (.safetensors with its .json card); empty = the shipped one.
      centers: where patch centres come from without caller centres or a mask: ``heatmap``
        (the grasp heatmap model's peaks) or ``fps`` (farthest-point sampling of the
        table-free cloud, the paper's no-heatmap alternative).
      heatmap_checkpoint: the grasp heatmap model (.safetensors with its card); empty = the
        shipped one.
      heatmap_min_prob: heatmap peaks below this are not centres.
      heatmap_min_distance_px: heatmap peaks are at least this far apart [px].
      num_centers: patch centres per frame (at most).
      center_depth_offset: the detector's own centres (heatmap, fps, mask) move this far
        behind the observed surface along their camera ray [m], as in training; None = the
        checkpoint's training value (``training.data.center_depth_offset`` on its card).
      per_patch: grasps decoded per patch.
      min_score: grasps below this score are dropped before post-processing.
      w_ref_factor: w_ref = this x the gripper's opening (the paper: 2).
      threads: torch CPU threads for the network (0 = torch's default).
      cloud: the cloud preparation (centres, collision check).
      postprocess: the shared post-processing. ``support_points: 60`` (ngs's cloud has 5 mm
        voxels) ranks ngs's grasps better frame by frame (held-out clutter success@10 0.80
        -> 0.90), but the pick pipeline did worse with it, so it is off by default (README,
        Benchmarks).
    """

    checkpoint: str = ""
    centers: str = "heatmap"
    heatmap_checkpoint: str = ""
    heatmap_min_prob: float = 0.05
    heatmap_min_distance_px: float = 12.0
    num_centers: int = 48
    center_depth_offset: Optional[float] = None  # noqa: UP045 - pydrake's YAML reads typing.Optional
    per_patch: int = 3
    min_score: float = 0.02
    w_ref_factor: float = 2.0
    threads: int = 0
    cloud: CloudConfig = dataclasses.field(
        default_factory=lambda: CloudConfig(
            voxel_size=0.005, cluster=False, normals=False, pixel_stride=2
        )
    )
    postprocess: PostprocessConfig = dataclasses.field(default_factory=PostprocessConfig)

    def __post_init__(self) -> None:
        for name in ("num_centers", "per_patch"):
            v = getattr(self, name)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
                raise InvalidParameterError(
                    f"NGSDetectorConfig.{name} must be an integer >= 1, got {v!r}"
                )
        if not (isinstance(self.threads, int) and self.threads >= 0):
            raise InvalidParameterError(
                f"NGSDetectorConfig.threads must be an integer >= 0, got {self.threads!r}"
            )
        if self.centers not in CENTER_MODES:
            raise InvalidParameterError(
                f"NGSDetectorConfig.centers must be one of {', '.join(CENTER_MODES)}, got "
                f"{self.centers!r}"
            )
        v = self.heatmap_min_prob
        if not (isinstance(v, (int, float)) and 0 <= v <= 1):
            raise InvalidParameterError(
                f"NGSDetectorConfig.heatmap_min_prob must be in [0, 1], got {v!r}"
            )
        v = self.center_depth_offset
        if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v)):
            raise InvalidParameterError(
                "NGSDetectorConfig.center_depth_offset must be a finite length [m] or null, "
                f"got {v!r}"
            )
        for name, lo in (
            ("min_score", 0.0),
            ("w_ref_factor", 1e-9),
            ("heatmap_min_distance_px", 0.0),
        ):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= lo):
                raise InvalidParameterError(f"NGSDetectorConfig.{name} must be >= {lo}, got {v!r}")
