"""Grasp labels of a settled clutter scene: antipodal labels per object, moved into the world
and filtered against the rest of the scene.

Per object (frames: O the object, W the world, z up, table top z = 0; units m):
  1. sample antipodal labels on the object's surface mesh in O (``perception``'s sampler;
     the support-plane test is off there because a settled object need not rest on its
     mesh's z = 0);
  2. the sampler's ``scene_filter`` moves its force-closure candidates to W with the
     settled pose X_WO and
  3. drops those whose gripper boxes reach below the table (z = 0 of W) or collide with
     another object's mesh (``perception.MeshCollisionChecker`` per other object, in W),
     before the sampler's NMS and epsilon hulls;
     the boxes (steps 1 and 3) are swept back along the approach by
     ``approach_clearance``, so the whole straight approach from the simulated trial's
     pre-grasp pose is clear too;
  4. keep at most ``per_object`` of the survivors (a uniform random subset, best first).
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
        return GripperBoxModel.from_spec(spec, approach_clearance=float(a))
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
    sampler = AntipodalSamplerConfig(
        friction=cfg.friction,
        num_contact_samples=cfg.num_contact_samples,
        num_rotations=cfg.num_rotations,
        depths=tuple(float(d) for d in cfg.depths),
        box_model=model,
        check_support_plane=False,
        collision_spacing=cfg.collision_spacing,
    )
    counts = {"sampled": 0, "table": 0, "objects": 0}

    def clear_of_scene(candidates_O: GraspSet) -> np.ndarray:
        ok, table, objects = scene_collision_free(
            candidates_O.transformed(X_WO, "world"), obstacles_W, model
        )
        counts["sampled"] += len(candidates_O)
        counts["table"] += table
        counts["objects"] += objects
        return ok

    grasps_O = sample_antipodal_grasps(
        mesh_O, spec, rng, sampler, object_id=object_id, scene_filter=clear_of_scene
    )
    grasps_W = grasps_O.transformed(X_WO, "world")
    kept = np.arange(len(grasps_W))
    if len(kept) > cfg.per_object:
        kept = np.sort(rng.choice(kept, size=cfg.per_object, replace=False))
    return ObjectLabels(grasps_W[kept], counts["sampled"], counts["table"], counts["objects"])
