"""The grasp data engine: a config, one scene at a time (settle, label, render, write)."""

from station.datagen.config import (
    DatagenConfig,
    DatagenError,
    dump_datagen_config,
    load_datagen_config,
    validate_datagen_config,
)
from station.datagen.labels import LabelConfig
from station.datagen.scenes import DatagenSummary, SceneOutcome, generate_dataset, generate_scene
from station.datagen.views import ViewSampling

__all__ = [
    "DatagenConfig",
    "DatagenError",
    "DatagenSummary",
    "LabelConfig",
    "SceneOutcome",
    "ViewSampling",
    "dump_datagen_config",
    "generate_dataset",
    "generate_scene",
    "load_datagen_config",
    "validate_datagen_config",
]
