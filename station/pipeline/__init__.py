"""The pick pipeline: one Drake diagram from camera to lifted object (clutter clearance)."""

from station.pipeline.batch import EpisodeJob, episode_task, run_episodes
from station.pipeline.capture import Capture, capture, object_render_labels, robot_render_labels
from station.pipeline.config import PipelineConfig, PipelineConfigError
from station.pipeline.diagram import PickDiagram, make_pick_diagram
from station.pipeline.episode import run_episode
from station.pipeline.picture import outcomes_picture
from station.pipeline.planner import PipelinePlanner, PlannedPick, bin_drop_position
from station.pipeline.records import STAGES, AttemptRecord, EpisodeResult, Outcome, summarize
from station.pipeline.selection import (
    GraspSelector,
    ObjectCandidates,
    PerceivedScene,
    ScoreSelector,
    closing_centres,
    perceive,
    scene_cloud_config,
)
from station.pipeline.sources import (
    CallableSource,
    DetectorSource,
    FallbackSource,
    FileSource,
    GraspSource,
    grasps_in_world,
)
from station.pipeline.supervisor import Phase, PickSupervisor, SupervisorState

__all__ = [
    "STAGES",
    "AttemptRecord",
    "CallableSource",
    "Capture",
    "DetectorSource",
    "FallbackSource",
    "EpisodeJob",
    "EpisodeResult",
    "FileSource",
    "GraspSelector",
    "GraspSource",
    "ObjectCandidates",
    "Outcome",
    "PerceivedScene",
    "Phase",
    "PickDiagram",
    "PickSupervisor",
    "PipelineConfig",
    "PipelineConfigError",
    "PipelinePlanner",
    "PlannedPick",
    "ScoreSelector",
    "SupervisorState",
    "bin_drop_position",
    "capture",
    "closing_centres",
    "episode_task",
    "grasps_in_world",
    "make_pick_diagram",
    "object_render_labels",
    "outcomes_picture",
    "perceive",
    "scene_cloud_config",
    "robot_render_labels",
    "run_episode",
    "run_episodes",
    "summarize",
]
