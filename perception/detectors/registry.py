"""Detectors by name: each registered with its typed config, loadable from YAML like the
scenarios (a file, then inline text applied on top; unknown keys are errors).

``antipodal``, ``ngs`` and ``gpnet`` are registered here (``ngs`` and ``gpnet`` load torch
and their checkpoints only when built). A user's own detector registers the same way::

    register_detector("mine", MyConfig, lambda config, gripper, box_model: Mine(config))
"""

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any

from perception.config_io import load_typed, rebuilt
from perception.detectors.antipodal import AntipodalDetector, AntipodalDetectorConfig
from perception.detectors.base import Detector
from perception.detectors.gpnet.config import GPNetDetectorConfig
from perception.detectors.ngs.config import NGSDetectorConfig
from perception.errors import InvalidParameterError
from perception.grasps.gripper import GripperSpec
from perception.grasps.gripper_geometry import GripperBoxModel

#: factory(config, gripper, box_model) -> Detector
DetectorFactory = Callable[[Any, GripperSpec, GripperBoxModel | None], Detector]


@dataclasses.dataclass(frozen=True)
class DetectorEntry:
    """One registered detector: its config dataclass and its factory."""

    name: str
    config_type: type
    factory: DetectorFactory
    summary: str = ""


_REGISTRY: dict[str, DetectorEntry] = {}


def register_detector(
    name: str, config_type: type, factory: DetectorFactory, summary: str = ""
) -> None:
    """Register (or replace) detector ``name``."""
    if not isinstance(name, str) or not name.isidentifier():
        raise InvalidParameterError(f"a detector name must be an identifier, got {name!r}")
    if not dataclasses.is_dataclass(config_type):
        raise InvalidParameterError(
            f"detector {name!r}: config_type must be a dataclass, got {config_type!r}"
        )
    _REGISTRY[name] = DetectorEntry(name, config_type, factory, summary)


def detector_names() -> list[str]:
    """The registered names, sorted."""
    return sorted(_REGISTRY)


def detector_entry(name: str) -> DetectorEntry:
    """The entry of ``name``; an InvalidParameterError listing the valid names otherwise."""
    if name not in _REGISTRY:
        raise InvalidParameterError(
            f"detector {name!r} is not registered; valid: {', '.join(detector_names())}"
        )
    return _REGISTRY[name]


def load_detector_config(
    name: str, filename: str | Path | None = None, text: str | None = None
) -> Any:
    """Detector ``name``'s config: its defaults, then the YAML file, then the inline YAML."""
    entry = detector_entry(name)
    config = entry.config_type()
    what = f"{name} detector config"
    if filename is not None:
        config = load_typed(entry.config_type, what, filename=filename, defaults=config)
    if text is not None and text.strip() not in ("", "{}"):
        config = load_typed(entry.config_type, what, data=text, defaults=config)
    return rebuilt(config)  # every field's checks on the loaded values


def make_detector(
    name: str,
    config: Any = None,
    gripper: GripperSpec | None = None,
    box_model: GripperBoxModel | None = None,
) -> Detector:
    """A detector ``name`` with ``config`` (None: its defaults) for ``gripper`` (None: the
    2F-85 class), its collision check using ``box_model`` (None: from the config)."""
    entry = detector_entry(name)
    if config is None:
        config = entry.config_type()
    if not isinstance(config, entry.config_type):
        raise InvalidParameterError(
            f"detector {name!r} takes a {entry.config_type.__name__}, got {type(config).__name__}"
        )
    if gripper is None:
        from perception.grasps.gripper import robotiq_2f85

        gripper = robotiq_2f85()
    return entry.factory(config, gripper, box_model)


register_detector(
    "antipodal",
    AntipodalDetectorConfig,
    lambda config, gripper, box_model: AntipodalDetector(config, gripper, box_model),
    "analytic antipodal hands on the observed cloud (no learning)",
)


def _make_ngs(config, gripper, box_model):
    from perception.detectors.ngs.detector import NGSDetector

    return NGSDetector(config, gripper, box_model)


register_detector(
    "ngs",
    NGSDetectorConfig,
    _make_ngs,
    "region-aware Normalized Grasp Space network (RNGNet) on depth-adaptive patches",
)


def _make_gpnet(config, gripper, box_model):
    from perception.detectors.gpnet.detector import GPNetDetector

    return GPNetDetector(config, gripper, box_model)


register_detector(
    "gpnet",
    GPNetDetectorConfig,
    _make_gpnet,
    "Grasp Proposal Network: grid-anchor proposals per object cluster (PointNet++)",
)
