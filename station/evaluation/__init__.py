"""Scoring grasps on station scenes (scenario, singulated object, dataset) and pictures of it."""

from station.evaluation.picture import evaluation_picture
from station.evaluation.scenes import (
    StationEvalScene,
    evaluate_scene_grasps,
    scene_from_dataset,
    scene_from_objects,
    scene_from_scenario,
    scene_trials,
)

__all__ = [
    "StationEvalScene",
    "scene_trials",
    "evaluate_scene_grasps",
    "evaluation_picture",
    "scene_from_dataset",
    "scene_from_objects",
    "scene_from_scenario",
]
