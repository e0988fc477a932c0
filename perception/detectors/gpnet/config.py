"""GPNet's configs: the network's shape and the detector's settings (no torch and no
postponed annotations here: the registry imports this module, and pydrake's YAML reader
needs the real types)."""

import dataclasses
import math
from pathlib import Path

from perception.cloud import CloudConfig
from perception.detectors.postprocess import PostprocessConfig
from perception.errors import InvalidParameterError


@dataclasses.dataclass
class GPNetConfig:
    """The network's shape.

    Attributes:
      resolution: anchors per axis r (m = r^3 anchors).
      side: the anchor cube's side b [m].
      epsilon: the neighbourhood threshold of equation (3) [m].
      neighbourhood_points: neighbours per proposal after resampling.
      candidates: points within epsilon of a contact looked at (the ball query's k).
      features: per-point backbone features.
      pool_width: width of the per-neighbour features max-pooled into a proposal's feature.
      hidden: width of the headers.
      naive: leave the anchor coordinates out of the proposal features (the paper's
        GPNet-Naive ablation).
    """

    resolution: int = 10
    side: float = 0.22
    epsilon: float = 0.022 * math.sqrt(3.0)
    neighbourhood_points: int = 100
    candidates: int = 128
    features: int = 64
    pool_width: int = 32
    hidden: int = 64
    naive: bool = False

    def __post_init__(self) -> None:
        for name in (
            "resolution",
            "neighbourhood_points",
            "candidates",
            "features",
            "pool_width",
            "hidden",
        ):
            v = getattr(self, name)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
                raise InvalidParameterError(
                    f"GPNetConfig.{name} must be an integer >= 1, got {v!r}"
                )
        for name in ("side", "epsilon"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InvalidParameterError(f"GPNetConfig.{name} must be > 0 m, got {v!r}")

    @property
    def cell(self) -> float:
        """The anchor grid's spacing [m]."""
        return self.side / (self.resolution - 1) if self.resolution > 1 else self.side


SHIPPED_CHECKPOINT = "checkpoints/gpnet.safetensors"  # inside the pickstation_models package


def shipped_checkpoint() -> Path:
    """Where the shipped gpnet checkpoint lives (it may not exist)."""
    from importlib.resources import files

    return Path(str(files("pickstation_models"))) / SHIPPED_CHECKPOINT


@dataclasses.dataclass
class GPNetDetectorConfig:
    """Parameters of the ``gpnet`` detector (``perception.detectors.gpnet.detector``).

    Attributes:
      checkpoint: weights (.safetensors with its .json card); empty = the shipped one.
      points: points per object cloud given to the network.
      contacts: contact points per object (farthest-point samples of its cloud).
      min_object_points: clusters with fewer points are not objects.
      max_objects: the largest this many clusters are objects.
      validity_threshold: proposals whose validity probability is below this are dropped.
      depths: the graspnetAPI depths [m] an output grasp may take, tried deepest first: the
        network gives the closing line (its centre and the approach), and each grasp gets
        the deepest of these at which its gripper passes the post-processing's plane,
        occlusion and cloud checks (the fingertips reach its depth past the closing line;
        the labels' depths). None passing: the deepest (the post-processing drops it).
      width_clearance: the output width is twice the contact's distance to the centre plus
        this [m], clipped to the gripper's opening.
      nms_distance, nms_angle_deg: per object, a grasp whose centre is within nms_distance
        [m] and rotation within nms_angle_deg of a better one is dropped (the paper: 40 mm,
        60 degrees).
      threads: torch CPU threads for the network (0 = torch's default).
      cloud: the cloud preparation (clusters: the objects; obstacles: the collision check).
      postprocess: the shared post-processing (collision and occlusion checks, top k).
    """

    checkpoint: str = ""
    points: int = 1024
    contacts: int = 64
    min_object_points: int = 40
    max_objects: int = 12
    validity_threshold: float = 0.5
    depths: list[float] = dataclasses.field(default_factory=lambda: [0.03, 0.02, 0.01])
    width_clearance: float = 0.02
    nms_distance: float = 0.04
    nms_angle_deg: float = 60.0
    threads: int = 0
    cloud: CloudConfig = dataclasses.field(
        default_factory=lambda: CloudConfig(
            voxel_size=0.004, cluster=True, normals=False, pixel_stride=2
        )
    )
    postprocess: PostprocessConfig = dataclasses.field(default_factory=PostprocessConfig)

    def __post_init__(self) -> None:
        for name in ("points", "contacts", "min_object_points", "max_objects"):
            v = getattr(self, name)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
                raise InvalidParameterError(
                    f"GPNetDetectorConfig.{name} must be an integer >= 1, got {v!r}"
                )
        if not (isinstance(self.threads, int) and self.threads >= 0):
            raise InvalidParameterError(
                f"GPNetDetectorConfig.threads must be an integer >= 0, got {self.threads!r}"
            )
        v = self.validity_threshold
        if not (isinstance(v, (int, float)) and 0 < v < 1):
            raise InvalidParameterError(
                f"GPNetDetectorConfig.validity_threshold must be in (0, 1), got {v!r}"
            )
        if not (
            isinstance(self.depths, (list, tuple))
            and self.depths
            and all(isinstance(d, (int, float)) and math.isfinite(d) and 0 <= d <= 0.1
                    for d in self.depths)
        ):  # fmt: skip
            raise InvalidParameterError(
                "GPNetDetectorConfig.depths must be a non-empty list of lengths in [0, 0.1] m, "
                f"got {self.depths!r}"
            )
        for name, hi in (("width_clearance", 0.1), ("nms_distance", 1.0),
                         ("nms_angle_deg", 180.0)):  # fmt: skip
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and 0 <= v <= hi):
                raise InvalidParameterError(
                    f"GPNetDetectorConfig.{name} must be in [0, {hi}], got {v!r}"
                )
