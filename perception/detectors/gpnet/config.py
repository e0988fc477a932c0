"""GPNet's configs: the network's shape and the detector's settings (no torch and no
postponed annotations here: the registry imports this module, and pydrake's YAML reader
needs the real types)."""

import dataclasses
import math

from perception.errors import InvalidParameterError


@dataclasses.dataclass(frozen=True)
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
