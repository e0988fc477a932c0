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
from station.grasp_clearance import grasp_clearance
from station.trials.config import TrialConfig, TrialConfigError, TrialProtocol

SQUEEZE_TIME = TrialProtocol.close_time
"""Closing time past the grasp's width the default trial gives (and was validated with) [s]."""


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
    return extra / config.close_speed_for(spec) + SQUEEZE_TIME


def check_close_time(spec: GripperSpec, config: TrialConfig, widths: np.ndarray) -> None:
    """Raise TrialConfigError when ``protocol.close_time`` is below :func:`min_close_time`."""
    need = min_close_time(spec, config, widths)
    p = config.protocol
    if p.close_time < need:
        w = float(np.min(widths))
        opening = float(np.max(grasp_clearance(spec, config).opening(widths)))
        raise TrialConfigError(
            f"protocol.close_time {p.close_time:g} s is too short: the fingers open to "
            f"{opening * 1e3:.1f} mm (open_to_max={p.open_to_max}, open_width_margin="
            f"{p.open_width_margin:g} m) and close at {config.close_speed_for(spec):g} m/s, "
            f"so grasps as narrow as {w * 1e3:.1f} mm need close_time >= {need:.3f} s "
            f"(reaching the grasp width, then {SQUEEZE_TIME:g} s of squeeze); raise close_time "
            "or close_speed, or open at the grasp width (open_to_max=False)"
        )
