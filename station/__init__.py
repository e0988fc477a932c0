"""The simulated pick cell: scenarios, the station diagram, objects and clutter, replay, CLI."""

from station.clutter import SettleReport, object_poses, place_clutter, sample_drop_poses, settle
from station.errors import (
    MeshImportError,
    ObjectSpecError,
    ScenarioError,
    SimulationError,
    StationError,
)
from station.grasp_trial import TrialConfig, TrialOutcome, TrialResult, run_grasp_trials
from station.grasp_trial_bench import LabelAgreement, benchmark_trials, label_trial_agreement
from station.mesh_import import mesh_object
from station.object_geometry import ObjectGeometry, Piece, add_object_to_plant
from station.object_library import CATEGORIES, make_object
from station.scenario import (
    ArmConfig,
    CameraSpec,
    ClutterConfig,
    DepthNoise,
    GripperConfig,
    MeshObject,
    ModelFileObject,
    ProceduralObject,
    Scenario,
    dump_scenario,
    load_scenario,
    load_scenario_text,
)
from station.scene_job import SceneResult, run_scene
from station.station_builder import Station, StationObject, make_station

__all__ = [
    "CATEGORIES",
    "ArmConfig",
    "CameraSpec",
    "ClutterConfig",
    "DepthNoise",
    "GripperConfig",
    "MeshImportError",
    "MeshObject",
    "ModelFileObject",
    "ObjectGeometry",
    "ObjectSpecError",
    "Piece",
    "ProceduralObject",
    "Scenario",
    "ScenarioError",
    "SceneResult",
    "SettleReport",
    "SimulationError",
    "Station",
    "StationError",
    "StationObject",
    "add_object_to_plant",
    "dump_scenario",
    "load_scenario",
    "load_scenario_text",
    "make_object",
    "make_station",
    "mesh_object",
    "object_poses",
    "place_clutter",
    "run_scene",
    "sample_drop_poses",
    "settle",
    "LabelAgreement",
    "TrialConfig",
    "TrialOutcome",
    "TrialResult",
    "benchmark_trials",
    "label_trial_agreement",
    "run_grasp_trials",
]

# Grasp evaluation in a scene (appended; see station/eval_grasps.py).
from station.eval_grasps import (  # noqa: E402
    StationEvalScene,
    default_trial_fn,
    evaluate_scene_grasps,
    scene_from_dataset,
    scene_from_objects,
    scene_from_scenario,
)

__all__ += [
    "StationEvalScene",
    "default_trial_fn",
    "evaluate_scene_grasps",
    "scene_from_dataset",
    "scene_from_objects",
    "scene_from_scenario",
]

# Data generation (grasp data engine) and the batch runner.
from station.batch_runner import BatchError, BatchResult, TaskResult, run_batch  # noqa: E402
from station.datagen import (  # noqa: E402
    DatagenConfig,
    DatagenError,
    DatagenSummary,
    SceneOutcome,
    generate_dataset,
    generate_scene,
    load_datagen_config,
)
from station.scene_labels import LabelConfig  # noqa: E402
from station.scene_views import ViewSampling  # noqa: E402

__all__ += [
    "BatchError",
    "BatchResult",
    "DatagenConfig",
    "DatagenError",
    "DatagenSummary",
    "LabelConfig",
    "SceneOutcome",
    "TaskResult",
    "ViewSampling",
    "generate_dataset",
    "generate_scene",
    "load_datagen_config",
    "run_batch",
]
