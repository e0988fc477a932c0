"""The one source of the gripper's approach numbers: opening, margin, approach distance.

Labels (``station.datagen.labels``, ``station.evaluation.scenes``), the evaluation's collision
metric, the simulated trial (``station.trials``) and the pick planner (through the
numbers :meth:`GraspClearance.pick_parameters` gives; ``planning`` does not import the
station) all take them from :func:`grasp_clearance`, so a label the filters accept is one
the trial starts clear of and the planner's approach check accepts.

Numbers (SI, metres), derived from a ``GripperSpec`` and a ``TrialConfig``:

* approach distance: the trial's pre-grasp offset back along the grasp's -x
  (``TrialProtocol.approach_distance``); the label and evaluation boxes are swept over it.
* opening: the fingers' opening on the approach: the spec's ``max_opening`` when
  ``TrialProtocol.open_to_max``, else each grasp's width + ``TrialProtocol.open_width_margin``,
  clipped to ``max_opening`` (as the trial opens them).
* margin: the gap every finger and palm box keeps from the table and other objects
  (``APPROACH_MARGIN``, the planner's approach padding).
* depth range: grasp depths (how far the fingertips reach past the closing line, see
  ``perception.grasps.gripper_geometry``) whose contacts lie on the pads: from
  ``MIN_CONTACT_DEPTH`` to the pad length.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING

import numpy as np

from perception.grasps.gripper import GripperSpec
from perception.grasps.gripper_geometry import GripperBoxModel
from station.errors import ScenarioError

if TYPE_CHECKING:
    from station.trials.config import TrialConfig

APPROACH_MARGIN = 0.002
"""Clearance of the gripper's boxes from the table and obstacles on the approach [m]."""
LEVEL_PAIRS_BELOW = 0.04
"""Contacts lower than this over the support also try a level closing axis [m] (see
``perception.grasps.antipodal.AntipodalSamplerConfig.level_pairs_below``)."""
MIN_CONTACT_DEPTH = 0.004
"""Smallest grasp depth [m]: the contacts at least this far in from the fingertips (the
pads' first row of contact points sits 1 mm in)."""


@dataclasses.dataclass(frozen=True)
class GraspClearance:
    """The approach numbers of one gripper and trial (see the module docstring; metres).

    Attributes:
      approach_distance: pre-grasp offset along the grasp's -x.
      margin: clearance of every finger and palm box.
      open_width: the fingers' opening on the approach for every grasp; None = per grasp.
      open_width_margin: added to a grasp's width when ``open_width`` is None.
      max_opening: the gripper's largest opening (the per-grasp opening is clipped to it).
      min_depth, max_depth: grasp depths whose contacts lie on the pads.
    """

    approach_distance: float
    margin: float
    open_width: float | None
    open_width_margin: float
    max_opening: float
    min_depth: float
    max_depth: float

    def opening(self, widths: np.ndarray | float) -> np.ndarray:
        """Opening of the fingers on the approach for grasps of ``widths`` [m]."""
        w = np.asarray(widths, dtype=np.float64)
        if self.open_width is not None:
            return np.full(w.shape, self.open_width)
        return np.clip(w + self.open_width_margin, 0.0, self.max_opening)

    def box_model(self, spec: GripperSpec) -> GripperBoxModel:
        """The spec's finger and housing boxes at this opening, swept over the approach and
        grown by the margin: the model labels and evaluation test collisions with."""
        return GripperBoxModel.from_spec(
            spec,
            approach_clearance=self.approach_distance,
            open_width=self.open_width,
            open_width_margin=self.open_width_margin,
            padding=self.margin,
        )

    def pick_parameters(self, grasp_width: float) -> dict[str, float]:
        """``planning.PickConfig`` keyword arguments for a grasp of ``grasp_width`` [m]: the
        fingers' ``approach_opening``, the ``approach_margin`` and the ``pregrasp_distance``
        (the approach the labels were swept over), so the planner checks what the labels
        and the trials assumed. The planner's target poses are the TCP poses of
        ``perception.grasps.gripper_geometry.tcp_poses``."""
        return {
            "approach_opening": float(self.opening(grasp_width)),
            "approach_margin": float(self.margin),
            "pregrasp_distance": float(self.approach_distance),
        }


def grasp_clearance(
    spec: GripperSpec,
    trial: TrialConfig | None = None,
    *,
    margin: float = APPROACH_MARGIN,
    approach_distance: float | None = None,
) -> GraspClearance:
    """The approach numbers of ``spec`` in ``trial`` (default ``TrialConfig()``).

    ``approach_distance`` overrides the trial's (e.g. a label config's own sweep length).
    Raises ScenarioError for a negative or non-finite margin or approach distance.
    """
    if trial is None:
        from station.trials.config import TrialConfig

        trial = TrialConfig()
    a = trial.protocol.approach_distance if approach_distance is None else approach_distance
    for name, v in (("margin", margin), ("approach_distance", a)):
        if not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)):
            raise ScenarioError(f"grasp clearance {name} must be a finite length [m], got {v!r}")
        if v < 0:
            raise ScenarioError(f"grasp clearance {name} must be >= 0 m, got {v!r}")
    return GraspClearance(
        approach_distance=float(a),
        margin=float(margin),
        open_width=float(spec.max_opening) if trial.protocol.open_to_max else None,
        open_width_margin=float(trial.protocol.open_width_margin),
        max_opening=float(spec.max_opening),
        min_depth=MIN_CONTACT_DEPTH,
        max_depth=float(spec.pad_length),
    )
