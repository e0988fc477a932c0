"""Grasp detectors: the ``Detector`` protocol, the registry by name, the shared
post-processing and the analytic ``antipodal`` baseline."""

from perception.detectors.antipodal import AntipodalDetector, AntipodalDetectorConfig
from perception.detectors.base import (
    CAMERA_FRAME,
    Detector,
    StageTimer,
    StageTimings,
    resolve_centers,
)
from perception.detectors.postprocess import PostprocessConfig, PostprocessCounts, postprocess
from perception.detectors.registry import (
    DetectorEntry,
    detector_entry,
    detector_names,
    load_detector_config,
    make_detector,
    register_detector,
)

__all__ = [
    "AntipodalDetector",
    "AntipodalDetectorConfig",
    "CAMERA_FRAME",
    "Detector",
    "DetectorEntry",
    "PostprocessConfig",
    "PostprocessCounts",
    "StageTimer",
    "StageTimings",
    "detector_entry",
    "detector_names",
    "load_detector_config",
    "make_detector",
    "postprocess",
    "register_detector",
    "resolve_centers",
]
