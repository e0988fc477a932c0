"""The one rule by which a gripper reading says it holds something, for the pick supervisor
and the closed loop alike."""

from __future__ import annotations

import math

from station.errors import StationError


def gripper_holds(width: float, force: float, min_width: float, min_force: float) -> bool:
    """Whether a closed gripper reading ``width`` [m] open and squeezing with ``force`` [N
    per finger] holds something: wider than ``min_width`` (the fingers did not meet) and
    at least ``min_force``. A reading that is not finite holds nothing."""
    if not (min_width >= 0 and min_force >= 0):
        raise StationError(
            f"gripper_holds needs min_width >= 0 and min_force >= 0, got {min_width}, {min_force}"
        )
    if not (math.isfinite(width) and math.isfinite(force)):
        return False
    return width > min_width and force >= min_force
