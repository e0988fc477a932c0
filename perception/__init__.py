"""Sensor data to grasps: RGBD frames, grasp types, gripper geometry, detectors, evaluation."""

from perception.antipodal import AntipodalSamplerConfig, sample_antipodal_grasps
from perception.errors import (
    FrameMismatchError,
    InvalidGraspSetError,
    InvalidGripperSpecError,
    InvalidMeshError,
    InvalidParameterError,
    PerceptionError,
)
from perception.grasp_nms import nms, nms_indices, symmetric_rotation_distance
from perception.grasp_quality import (
    GRASPNET_FRICTION_GRID,
    NO_FORCE_CLOSURE,
    ContactStatus,
    GraspContacts,
    GraspQuality,
    GraspQualityConfig,
    QualityReason,
    closing_centres,
    contact_wrenches,
    evaluate_grasps,
    ferrari_canny_epsilon,
    find_contacts,
    is_force_closure,
    pair_required_friction,
)
from perception.grasp_set import GRASPNET_ROW_LENGTH, UNKNOWN_OBJECT_ID, GraspSet
from perception.gripper import GRIPPER_PRESETS, GripperSpec, robotiq_2f85, robotiq_2f140
from perception.gripper_geometry import (
    BOX_NAMES,
    GRASPNET_BOX_MODEL,
    CollisionCheck,
    GripperBoxes,
    GripperBoxModel,
    MeshCollisionChecker,
    check_mesh,
    check_point_cloud,
    gripper_boxes,
    support_plane_collision,
)
from perception.mesh_query import MeshQuery, RayHits

__all__ = [
    "GRIPPER_PRESETS",
    "GripperSpec",
    "InvalidGripperSpecError",
    "PerceptionError",
    "robotiq_2f85",
    "robotiq_2f140",
    "AntipodalSamplerConfig",
    "BOX_NAMES",
    "CollisionCheck",
    "ContactStatus",
    "FrameMismatchError",
    "GRASPNET_BOX_MODEL",
    "GRASPNET_FRICTION_GRID",
    "GRASPNET_ROW_LENGTH",
    "GraspContacts",
    "GraspQuality",
    "GraspQualityConfig",
    "GraspSet",
    "GripperBoxModel",
    "GripperBoxes",
    "InvalidGraspSetError",
    "InvalidMeshError",
    "InvalidParameterError",
    "MeshCollisionChecker",
    "MeshQuery",
    "NO_FORCE_CLOSURE",
    "QualityReason",
    "RayHits",
    "UNKNOWN_OBJECT_ID",
    "check_mesh",
    "check_point_cloud",
    "closing_centres",
    "contact_wrenches",
    "evaluate_grasps",
    "ferrari_canny_epsilon",
    "find_contacts",
    "gripper_boxes",
    "is_force_closure",
    "nms",
    "nms_indices",
    "pair_required_friction",
    "sample_antipodal_grasps",
    "support_plane_collision",
    "symmetric_rotation_distance",
]

# Grasp evaluation (appended; see perception/grasp_eval.py).
from perception.grasp_eval import (  # noqa: E402
    AP_TOP_K,
    RULE_ROTATION_RAD,
    RULE_TRANSLATION,
    SUCCESS_PERCENTS,
    CentreConvention,
    CollisionSource,
    EvalScene,
    GraspEvalConfig,
    GraspEvalReport,
    PerGraspResults,
    RuleMatch,
    SceneObject,
    assign_grasps_to_objects,
    evaluate_grasp_set,
    force_closure_ap,
    graspnet_scores_in_scene,
    rule_match,
    scene_collisions,
    success_at_k,
    top_count,
)

__all__ += [
    "AP_TOP_K",
    "RULE_ROTATION_RAD",
    "RULE_TRANSLATION",
    "SUCCESS_PERCENTS",
    "CentreConvention",
    "CollisionSource",
    "EvalScene",
    "GraspEvalConfig",
    "GraspEvalReport",
    "PerGraspResults",
    "RuleMatch",
    "SceneObject",
    "assign_grasps_to_objects",
    "evaluate_grasp_set",
    "force_closure_ap",
    "graspnet_scores_in_scene",
    "rule_match",
    "scene_collisions",
    "success_at_k",
    "top_count",
]

# The scene dataset format and its reader.
from perception.scene_dataset import (  # noqa: E402
    FORMAT_VERSION as SCENE_DATASET_FORMAT_VERSION,
)
from perception.scene_dataset import (  # noqa: E402
    DatasetFormatError,
    ObjectRecord,
    ObjectSample,
    SceneDataset,
    SceneRecord,
    ViewRecord,
    depth_to_points,
)

__all__ += [
    "SCENE_DATASET_FORMAT_VERSION",
    "DatasetFormatError",
    "ObjectRecord",
    "ObjectSample",
    "SceneDataset",
    "SceneRecord",
    "ViewRecord",
    "depth_to_points",
]
