"""The ``ngs`` detector's config and where its shipped checkpoint lives (no torch here: the
registry imports this module, the detector itself loads lazily)."""

import dataclasses
import math
from pathlib import Path

from perception.cloud import CloudConfig
from perception.detectors.postprocess import PostprocessConfig
from perception.errors import InvalidParameterError

SHIPPED_CHECKPOINT = "checkpoints/ngs.safetensors"  # inside the pickstation_models package


def shipped_checkpoint() -> Path:
    """Where the shipped ngs checkpoint lives (it may not exist)."""
    from importlib.resources import files

    return Path(str(files("pickstation_models"))) / SHIPPED_CHECKPOINT


@dataclasses.dataclass
class NGSDetectorConfig:
    """Parameters of the ``ngs`` detector (module docstring).

    Attributes:
      checkpoint: weights (.safetensors with its .json card); empty = the shipped one.
      num_centers: patch centres per frame (farthest-point sampling).
      per_patch: grasps decoded per patch.
      min_score: grasps below this score are dropped before post-processing.
      w_ref_factor: w_ref = this x the gripper's opening (the paper: 2).
      threads: torch CPU threads for the network (0 = torch's default).
      cloud: the cloud preparation (centres, collision check).
      postprocess: the shared post-processing.
    """

    checkpoint: str = ""
    num_centers: int = 48
    per_patch: int = 3
    min_score: float = 0.02
    w_ref_factor: float = 2.0
    threads: int = 0
    cloud: CloudConfig = dataclasses.field(
        default_factory=lambda: CloudConfig(voxel_size=0.005, cluster=False)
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
        for name, lo in (("min_score", 0.0), ("w_ref_factor", 1e-9)):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= lo):
                raise InvalidParameterError(f"NGSDetectorConfig.{name} must be >= {lo}, got {v!r}")
