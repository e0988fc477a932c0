"""The data engine's configuration: :class:`DatagenConfig`, its checks, YAML load and dump,
and each scene's scenario and seed."""

import dataclasses
import math
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_dump_typed

from perception.grasps.gripper import GripperSpec
from station import validation as check
from station.config_io import load_typed
from station.datagen.labels import LabelConfig, box_model_of
from station.datagen.views import (
    ViewSampling,
)
from station.errors import ScenarioError, StationError
from station.scenario import DepthNoise, Scenario, load_scenario, validate_depth_noise
from station.trials.config import TrialConfig, TrialConfigError, validate_trial_config

STREAM_DROP, STREAM_VIEWS, STREAM_NOISE = 10**6, 10**6 + 1, 2 * 10**6
STREAM_SCENARIO, STREAM_CHECKER = 3 * 10**6, 4 * 10**6


class DatagenError(StationError, RuntimeError):
    """Data generation could not go on (an existing dataset of another config, a trial
    function returning the wrong shape, an object without a mesh)."""


@dataclasses.dataclass
class DatagenConfig:
    """What a dataset holds; loads from YAML (:func:`load_datagen_config`).

    scenario_file, scenario_name, scenario_text: the cell, as for ``pickstation scene``
    (empty file = the shipped scenarios); its objects are replaced by
    ``objects_per_scene`` random objects of ``categories`` (empty = every library category)
    unless ``keep_scenario_objects``; settle_time [s] overrides the scenario's when > 0;
    image_size [width, height] rescales every camera's intrinsics when given; num_scenes;
    views: the random views besides the scenario's fixed cameras; depth_noise: the noise
    model applied to every view's depth when enabled; labels: label sampling;
    simulate_outcomes: run a simulated trial (``station.trials.run``) of every kept label and
    store its outcome (GPNet trains on those; about 28 trials per second per core);
    trials: those trials' configuration (``station.trials.TrialConfig``: ``protocol``,
    ``physics``, ``criteria``; YAML like ``trials: {physics: {time_step: 0.002}}``);
    seed.
    """

    scenario_file: str = ""
    scenario_name: str = "clutter"
    scenario_text: str = "{}"
    num_scenes: int = 10
    objects_per_scene: int = 6
    categories: list[str] = dataclasses.field(default_factory=list)
    keep_scenario_objects: bool = False
    settle_time: float = 0.0
    image_size: list[int] = dataclasses.field(default_factory=list)
    views: ViewSampling = dataclasses.field(default_factory=ViewSampling)
    depth_noise: DepthNoise = dataclasses.field(default_factory=DepthNoise)
    labels: LabelConfig = dataclasses.field(default_factory=LabelConfig)
    simulate_outcomes: bool = False
    trials: TrialConfig = dataclasses.field(default_factory=TrialConfig)
    seed: int = 0


def _range(name: str, v: list[float], lo: float, hi: float) -> None:
    check.finite_list(name, v, 2, "[min, max]")
    if not (lo <= v[0] <= v[1] <= hi):
        raise ScenarioError(f"{name} must be [min, max] with {lo} <= min <= max <= {hi}, got {v}")


def validate_datagen_config(c: DatagenConfig) -> DatagenConfig:
    """Check values YAML types cannot; raise :class:`ScenarioError` saying what is valid."""
    check.integer("num_scenes", c.num_scenes, 0)
    check.seed("seed", c.seed)
    if c.objects_per_scene < 0 or (c.objects_per_scene == 0 and not c.keep_scenario_objects):
        raise ScenarioError(
            f"objects_per_scene must be >= 1 (or >= 0 with keep_scenario_objects), got "
            f"{c.objects_per_scene}"
        )
    check.non_negative("settle_time", c.settle_time, "s", note="0 = the scenario's")
    if c.image_size and (
        len(c.image_size) != 2 or min(c.image_size) < 8 or max(c.image_size) > 16384
    ):
        raise ScenarioError(
            f"image_size must be [width, height] with 8 <= each <= 16384 px, got {c.image_size}"
        )
    v = c.views
    check.integer("views.count", v.count, 0)
    _range("views.distance", v.distance, 0.05, 10.0)
    _range("views.elevation_deg", v.elevation_deg, 1.0, 90.0)
    _range("views.azimuth_deg", v.azimuth_deg, -360.0, 360.0)
    check.finite_list("views.target", v.target, 3, "[x, y, z] m")
    check.non_negative("views.target_jitter", v.target_jitter, "m")
    validate_depth_noise("depth_noise", c.depth_noise)
    lab = c.labels
    check.integer("labels.per_object", lab.per_object, 0)
    if not (math.isfinite(lab.friction) and lab.friction > 0):
        raise ScenarioError(f"labels.friction must be > 0 (and finite), got {lab.friction}")
    if lab.num_contact_samples < 1 or lab.num_rotations < 1:
        raise ScenarioError("labels.num_contact_samples and labels.num_rotations must be >= 1")
    if not lab.depths:
        raise ScenarioError(f"labels.depths must be non-empty lengths >= 0 m, got {lab.depths}")
    for k, d in enumerate(lab.depths):
        check.non_negative(f"labels.depths[{k}]", d, "m")
    check.positive("labels.collision_spacing", lab.collision_spacing, "m")
    box_model_of(lab, GripperSpec())  # checks box_model and approach_clearance
    try:
        validate_trial_config(c.trials)
    except TrialConfigError as e:
        raise TrialConfigError(f"trials.{e}") from None
    return c


def load_datagen_config(
    filename: str | Path | None = None, text: str | None = None
) -> DatagenConfig:
    """A config from a YAML file and/or YAML text (text overrides the file's values)."""
    config = DatagenConfig()
    if filename is not None:
        config = load_typed(DatagenConfig, "datagen config", filename=filename, defaults=config)
    if text and text.strip() not in ("", "{}"):
        config = load_typed(DatagenConfig, "datagen config", data=text, defaults=config)
    return validate_datagen_config(config)


def dump_datagen_config(config: DatagenConfig) -> str:
    """YAML text that :func:`load_datagen_config` reads back to an equal config."""
    return yaml_dump_typed(config)


# ---------------------------------------------------------------------------- scenario
def scenario_seed(config: DatagenConfig, index: int) -> int:
    """The scenario ``random_seed`` of scene ``index``."""
    return int(np.random.default_rng([config.seed, index, STREAM_SCENARIO]).integers(2**31))


def scene_scenario(config: DatagenConfig, index: int) -> Scenario:
    """The scenario of scene ``index``: the configured cell, its seed, its random objects."""
    scenario = load_scenario(
        config.scenario_file or None, config.scenario_name, config.scenario_text
    )
    scenario.random_seed = scenario_seed(config, index)
    if not config.keep_scenario_objects:
        scenario.objects = []
    scenario.clutter.random_objects = config.objects_per_scene
    if config.categories:
        scenario.clutter.categories = list(config.categories)
    if config.settle_time > 0:
        scenario.clutter.settle_time = config.settle_time
    if not scenario.cameras:
        raise ScenarioError(
            "datagen needs at least one camera in the scenario (the fixed scene camera; its "
            "intrinsics are also those of the random views)"
        )
    for cam in scenario.cameras:
        cam.label_image = True
        cam.depth_noise.enabled = False  # noise is applied per view, from the datagen seed
        if config.image_size:
            w, h = config.image_size
            sx, sy = w / cam.width, h / cam.height
            cam.fx, cam.fy = cam.fx * sx, cam.fy * sy
            cam.cx, cam.cy = (cam.cx + 0.5) * sx - 0.5, (cam.cy + 0.5) * sy - 0.5
            cam.width, cam.height = int(w), int(h)
    from station.scenario import validate_scenario

    return validate_scenario(scenario)


# ---------------------------------------------------------------------------- one scene
