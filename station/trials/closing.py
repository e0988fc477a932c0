"""Is the trial's close long enough for the opening it starts from?

The width set point ramps down at the closing speed from the opening (``TrialConfig``:
the grasp's width + ``open_width_margin``, or the gripper's ``max_opening`` with
``open_to_max``), and the lift starts ``close_time`` after the close began. The defaults
(open at the grasp's width, ``SQUEEZE_TIME`` of closing) are what the trial's evidence
notes validate; an opening wider than the grasp first spends (opening - width) / speed
reaching the grasp's width. With ``open_to_max`` and the default 0.15 s close the 2F-85's
fingers were still 63 mm apart at lift. :func:`check_close_time` refuses such a
combination, naming the shortest close time that works.
"""

from __future__ import annotations

import numpy as np

from perception.grasps.gripper import GripperSpec
from station.errors import ScenarioError
from station.grasp_clearance import grasp_clearance
from station.trials.trial import TrialConfig

SQUEEZE_TIME = TrialConfig.close_time
"""Closing time past the grasp's width the default trial gives (and was validated with) [s]."""


def close_speed_of(spec: GripperSpec, config: TrialConfig) -> float:
    """The closing speed of the width set point in effect [m/s]."""
    return float(spec.max_speed if config.close_speed is None else config.close_speed)


def min_close_time(spec: GripperSpec, config: TrialConfig, widths: np.ndarray) -> float:
    """Shortest ``close_time`` [s] for grasps of ``widths`` [m]: travel from the opening to the
    narrowest grasp's width at the closing speed, then ``SQUEEZE_TIME``; 0 when every grasp
    starts at its own width (the default, nothing to check)."""
    w = np.asarray(widths, dtype=np.float64)
    if w.size == 0:
        return 0.0
    extra = float(np.max(grasp_clearance(spec, config).opening(w) - w))
    if extra <= 1e-12:
        return 0.0
    return extra / close_speed_of(spec, config) + SQUEEZE_TIME


def check_close_time(spec: GripperSpec, config: TrialConfig, widths: np.ndarray) -> None:
    """Raise ScenarioError when ``config.close_time`` is shorter than :func:`min_close_time`."""
    need = min_close_time(spec, config, widths)
    if config.close_time < need:
        w = float(np.min(widths))
        opening = float(np.max(grasp_clearance(spec, config).opening(widths)))
        raise ScenarioError(
            f"TrialConfig.close_time {config.close_time:g} s is too short: the fingers open to "
            f"{opening * 1e3:.1f} mm (open_to_max={config.open_to_max}, open_width_margin="
            f"{config.open_width_margin:g} m) and close at {close_speed_of(spec, config):g} m/s, "
            f"so grasps as narrow as {w * 1e3:.1f} mm need close_time >= {need:.3f} s "
            f"(reaching the grasp width, then {SQUEEZE_TIME:g} s of squeeze); raise close_time "
            "or close_speed, or open at the grasp width (open_to_max=False)"
        )
