"""Grasp labels of a settled clutter scene: antipodal labels per object, moved into the world
and filtered against the rest of the scene.

Per object (frames: O the object, W the world, z up, table top z = 0; units m):
  1. sample antipodal labels on the object's mesh posed in W with the settled pose X_WO
     (``perception``'s sampler; pass the simulated shape,
     ``ObjectGeometry.collision_surface_mesh``), each depth fitted to the table
     (``fit_depths_to_support``: the fingertips of a low pair stay above z = 0 by the
     margin) and the grasps whose boxes still reach below the table dropped;
  2. the sampler's ``scene_filter`` drops the force-closure candidates whose gripper boxes
     reach below the table or collide with another object's mesh
     (``perception.MeshCollisionChecker`` per other object, in W), before the sampler's NMS
     and epsilon hulls;
     the boxes (steps 1 and 2) are swept back along the approach by
     ``approach_clearance``, so the whole straight approach from the simulated trial's
     pre-grasp pose is clear too; with ``box_model: spec`` they are the station gripper's
     at the trial's opening, grown by the shared margin (``station.grasp_clearance``);
     graspnetAPI's boxes keep that margin from the table and the other objects only;
  3. keep at most ``per_object`` of the survivors (a uniform random subset, best first).

Depth: with the spec boxes a grasp's depth is how far the fingertips reach past the closing
line (the trial places the fingers so), so labels on one closing line at different depths
are different grasps.
"""

import dataclasses
import math

import numpy as np
import trimesh

from perception.grasps.antipodal import AntipodalSamplerConfig, sample_antipodal_grasps
from perception.grasps.grasp_set import GraspSet
from perception.grasps.gripper import GripperSpec
from perception.grasps.gripper_geometry import (
    GRASPNET_BOX_MODEL,
    GripperBoxModel,
    MeshCollisionChecker,
    support_plane_collision,
)
from station.errors import ScenarioError
from station.grasp_clearance import LEVEL_PAIRS_BELOW, MIN_CONTACT_DEPTH, grasp_clearance
from station.trials.config import TrialProtocol

BOX_MODELS = ("spec", "graspnet")
TABLE_Z = 0.0


@dataclasses.dataclass
class LabelConfig:
    """Antipodal label sampling per object (SI units).

    per_object: most labels kept per object after filtering; friction: mu of the antipodal
    test and of the force-closure check; num_contact_samples: first contacts drawn per
    object; num_rotations: approach angles about each contact axis; depths: grasp depths
    [m]; box_model: gripper boxes for every collision test, ``spec`` (the station gripper's
    fingers and housing) or ``graspnet`` (graspnetAPI's evaluator boxes);
    collision_spacing: surface sample spacing of the mesh collision tests [m];
    approach_clearance: the boxes also cover the straight approach from this far back along
    the grasp's -x [m] (the pre-grasp pose; default the simulated trial's
    ``TrialProtocol.approach_distance``, 0 = the grasp pose only).
    """

    per_object: int = 64
    friction: float = 0.5
    num_contact_samples: int = 200
    num_rotations: int = 8
    depths: list[float] = dataclasses.field(default_factory=lambda: [0.01, 0.02, 0.03])
    box_model: str = "spec"
    collision_spacing: float = 0.003
    approach_clearance: float = TrialProtocol.approach_distance


def box_model_of(cfg: LabelConfig, spec: GripperSpec) -> GripperBoxModel:
    """The gripper box model named by ``cfg.box_model``, swept by ``cfg.approach_clearance``."""
    a = cfg.approach_clearance
    if not (isinstance(a, (int, float)) and math.isfinite(a) and a >= 0):
        raise ScenarioError(
            f"labels.approach_clearance must be a finite length >= 0 m (0 = no approach "
            f"sweep), got {a!r}"
        )
    if cfg.box_model == "spec":
        return grasp_clearance(spec, approach_distance=float(a)).box_model(spec)
    if cfg.box_model == "graspnet":
        return GRASPNET_BOX_MODEL.with_approach_clearance(float(a))
    raise ScenarioError(
        f"labels.box_model {cfg.box_model!r} is not known; valid: {', '.join(BOX_MODELS)}"
    )


@dataclasses.dataclass
class ObjectLabels:
    """Labels of one object in W and the counts behind them.

    ``sampled``: force-closure candidates clear of their own object that reached the scene
    check (before NMS); ``dropped_table`` / ``dropped_objects``: those of them rejected for
    the table / for another object."""

    grasps: GraspSet
    sampled: int
    dropped_table: int
    dropped_objects: int


def world_mesh(mesh: trimesh.Trimesh, X_WO: np.ndarray) -> trimesh.Trimesh:
    """A copy of an object-frame mesh posed in W."""
    m = mesh.copy()
    m.apply_transform(np.asarray(X_WO, dtype=float))
    return m


def scene_collision_free(
    grasps_W: GraspSet,
    obstacles_W: list[MeshCollisionChecker],
    model: GripperBoxModel,
    table_z: float = TABLE_Z,
) -> tuple[np.ndarray, int, int]:
    """(N,) bool: the gripper clears the table plane and every obstacle; and the numbers
    dropped for the table and for the obstacles."""
    on_table = support_plane_collision(grasps_W, model, table_z)
    ok = ~on_table
    todo = np.flatnonzero(ok)
    for checker in obstacles_W:
        if len(todo) == 0:
            break
        hit = checker.collides(grasps_W[todo], model)
        ok[todo[hit]] = False
        todo = todo[~hit]
    return ok, int(on_table.sum()), int((~on_table).sum() - ok.sum())


def label_object(
    mesh_O: trimesh.Trimesh,
    X_WO: np.ndarray,
    object_id: int,
    obstacles_W: list[MeshCollisionChecker],
    spec: GripperSpec,
    cfg: LabelConfig,
    rng: np.random.Generator,
) -> ObjectLabels:
    """Labels of one object in W (see the module docstring); ``rng`` is the only
    randomness."""
    model = box_model_of(cfg, spec)
    # The shared margin from the table and the other objects: the spec boxes carry it as
    # their padding; graspnetAPI's boxes get it for the scene only (the table raised by it).
    margin = grasp_clearance(spec, approach_distance=float(cfg.approach_clearance)).margin
    extra = max(0.0, margin - model.padding)
    scene_model = dataclasses.replace(model, padding=model.padding + extra) if extra else model
    sampler = AntipodalSamplerConfig(
        friction=cfg.friction,
        num_contact_samples=cfg.num_contact_samples,
        num_rotations=cfg.num_rotations,
        depths=tuple(float(d) for d in cfg.depths),
        box_model=model,
        check_support_plane=True,
        plane_z=TABLE_Z + extra,
        collision_spacing=cfg.collision_spacing,
        fit_depths_to_support=True,
        min_depth=MIN_CONTACT_DEPTH,
        level_pairs_below=LEVEL_PAIRS_BELOW,
    )
    counts = {"sampled": 0, "table": 0, "objects": 0}

    def clear_of_scene(candidates_W: GraspSet) -> np.ndarray:
        ok, table, objects = scene_collision_free(candidates_W, obstacles_W, scene_model)
        counts["sampled"] += len(candidates_W)
        counts["table"] += table
        counts["objects"] += objects
        return ok

    grasps_W = sample_antipodal_grasps(
        world_mesh(mesh_O, X_WO),
        spec,
        rng,
        sampler,
        frame="world",
        object_id=object_id,
        scene_filter=clear_of_scene,
    )
    kept = np.arange(len(grasps_W))
    if len(kept) > cfg.per_object:
        kept = np.sort(rng.choice(kept, size=cfg.per_object, replace=False))
    return ObjectLabels(grasps_W[kept], counts["sampled"], counts["table"], counts["objects"])
