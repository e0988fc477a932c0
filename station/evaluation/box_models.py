"""Which gripper boxes an evaluation builds its labels and its collision metric with.

``spec`` (the default): the station's gripper, the one the trials simulate: its fingers and
housing at the trial's opening, swept over the trial's approach distance and grown by the
shared margin (``station.grasp_clearance``); label depths are fitted to the table so low
objects get labels. ``graspnet``: graspnetAPI's evaluator boxes (no sweep, no margin) and
the sampler's defaults, for comparison with published numbers.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from perception.grasps.antipodal import AntipodalSamplerConfig
from perception.grasps.gripper import GripperSpec
from perception.grasps.gripper_geometry import GRASPNET_BOX_MODEL, GripperBoxModel
from station.errors import StationError
from station.grasp_clearance import LEVEL_PAIRS_BELOW, grasp_clearance

if TYPE_CHECKING:
    from station.trials.config import TrialConfig

EVAL_BOX_MODELS = ("spec", "graspnet")
DEFAULT_EVAL_BOX_MODEL = "spec"


def _check(name: str) -> None:
    if name not in EVAL_BOX_MODELS:
        raise StationError(f"box model {name!r} is not known; valid: {', '.join(EVAL_BOX_MODELS)}")


def eval_box_model(
    name: str, spec: GripperSpec, trial: TrialConfig | None = None
) -> GripperBoxModel:
    """The collision boxes of box model ``name`` for ``spec`` (and ``trial``'s approach)."""
    _check(name)
    if name == "graspnet":
        return GRASPNET_BOX_MODEL
    return grasp_clearance(spec, trial).box_model(spec)


def eval_label_config(
    name: str, spec: GripperSpec, trial: TrialConfig | None = None
) -> AntipodalSamplerConfig:
    """Antipodal label parameters of box model ``name``: ``graspnet`` is the sampler's
    defaults; ``spec`` the same with the station gripper's boxes and depths fitted to the
    support plane (down to the clearance's ``min_depth``)."""
    _check(name)
    if name == "graspnet":
        return AntipodalSamplerConfig()
    clearance = grasp_clearance(spec, trial)
    return AntipodalSamplerConfig(
        box_model=clearance.box_model(spec),
        fit_depths_to_support=True,
        min_depth=clearance.min_depth,
        level_pairs_below=LEVEL_PAIRS_BELOW,
    )
