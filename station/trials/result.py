"""What a grasp trial reports: the outcome of each trial and the per-grasp result arrays."""

from __future__ import annotations

import dataclasses
import enum

import numpy as np

from station.trials.config import (
    TrialConfig,
)


class TrialOutcome(enum.IntEnum):
    """How one simulated grasp trial ended."""

    SUCCESS = 0
    """The object is held between both fingers and lifted at the end of the shake."""
    DROPPED = 1
    """Both fingers held the object after closing, but it fell out during lift or shake."""
    MISSED = 2
    """When the lift began, the fingers were not both on the object (closed on nothing, on
    the table, or on one side only)."""
    START_IN_COLLISION = 3
    """At the pre-grasp pose the open gripper penetrates the object, table or an obstacle
    (signed-distance query, before simulating)."""
    UNSTABLE = 4
    """The state became non-finite, a body moved implausibly fast, or the solver failed."""


@dataclasses.dataclass(frozen=True)
class TrialResult:
    """Per-grasp results of ``run_grasp_trials`` (arrays of length N, grasp order).

    Attributes:
      outcomes: (N,) int8 ``TrialOutcome`` values.
      success: (N,) bool, outcome == SUCCESS.
      final_widths: (N,) opening between the pads at the end [m] (NaN when not simulated).
      grasp_widths: (N,) opening between the pads when the lift began [m] (NaN likewise).
      object_lift: (N,) rise of the object's origin from start to end [m] (NaN likewise).
      config: the configuration used.
      seed: the seed passed in (the trials are deterministic; it is recorded).
    """

    outcomes: np.ndarray
    success: np.ndarray
    final_widths: np.ndarray
    grasp_widths: np.ndarray
    object_lift: np.ndarray
    config: TrialConfig
    seed: int = 0

    def __len__(self) -> int:
        return len(self.outcomes)

    def counts(self) -> dict[str, int]:
        """Number of trials per outcome name."""
        return {o.name: int(np.sum(self.outcomes == o)) for o in TrialOutcome}

    def success_rate(self) -> float:
        """Share of successful trials (0 for an empty result)."""
        return float(self.success.mean()) if len(self.success) else 0.0

    def summary(self) -> str:
        """One line: trial count, success rate and the count of every outcome."""
        parts = ", ".join(f"{k.lower()} {v}" for k, v in self.counts().items() if v)
        return f"{len(self)} trials, success rate {self.success_rate():.2f} ({parts or 'none'})"
