"""Grasp evaluation in a scene: compose ground truth, trials and ``perception.evaluation.metrics``.

A :class:`StationEvalScene` holds what the evaluator and the trials need about one scene,
in the world frame W (z up, table top z = 0): each object's geometry and settled pose X_WO,
ground-truth labels (antipodal grasps sampled per object on its posed mesh), the gripper,
and optionally one camera view (for camera-frame grasps and the picture). It comes from

* a scenario (:func:`scene_from_scenario`): the station is built and its clutter dropped
  and settled exactly as ``pickstation scene`` does (same seed, same episode), or
* a scene dataset (:func:`scene_from_dataset`): a ``perception.dataset.SceneDataset`` scene.

:func:`evaluate_scene_grasps` runs ``perception.evaluation.metrics.evaluate_grasp_set`` with
simulated trials from an injectable ``trial_fn``; the default runs
``station.trials.run_grasp_trials`` on objects with a station geometry and reports the
simulation metrics as unavailable, with the reason, for dataset meshes.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from perception.dataset import SceneDataset
from perception.errors import PerceptionError
from perception.evaluation.metrics import (
    NO_OBJECT,
    EvalScene,
    GraspEvalConfig,
    GraspEvalReport,
    SceneObject,
    assign_grasps_to_objects,
    evaluate_grasp_set,
    scene_collisions,
)
from perception.frames import RgbdFrame
from perception.grasps.antipodal import AntipodalSamplerConfig, sample_antipodal_grasps
from perception.grasps.grasp_set import GraspSet
from perception.grasps.gripper import GripperSpec, robotiq_2f85
from perception.grasps.gripper_geometry import GripperBoxModel
from station.camera_frames import camera_frame
from station.errors import StationError
from station.evaluation.box_models import (
    DEFAULT_EVAL_BOX_MODEL,
    eval_box_model,
    eval_label_config,
)
from station.objects.geometry import ObjectGeometry
from station.poses import pose_matrix_of
from station.trials.protocol import (
    SimulatedTrials,
    TrialFn,
    TrialsUnavailable,
    run_trials,
    targets_of,
)

WORLD = "world"
TABLE_Z = 0.0
"""Height of the table top in W [m] (README: table top at z = 0)."""


@dataclasses.dataclass(frozen=True)
class EvalObject:
    """An object of the scene: name, id (labels' ``object_id``), mesh in O, pose X_WO.

    ``geometry`` is the station's ``ObjectGeometry`` when known (needed by trials); dataset
    objects have only a mesh.
    """

    name: str
    object_id: int
    mesh: trimesh.Trimesh
    X_WO: np.ndarray
    geometry: ObjectGeometry | None = None


@dataclasses.dataclass(frozen=True)
class StationEvalScene:
    """Everything the evaluation needs about one scene, in W.

    Attributes:
      objects: the objects and their poses.
      labels: ground-truth grasps in W (``object_id`` = ``EvalObject.object_id``).
      gripper: the gripper the labels were made for and trials use.
      seed: the scene's seed (trials derive theirs from it).
      source: a one-line description ("scenario clutter seed 0", "dataset DIR scene 3").
      camera: a rendered view, when the scene has a camera.
      plane_z: support plane height in W [m].
      box_model: the gripper boxes of the labels and of the collision metric (by default
        the station gripper's, ``station.evaluation.box_models``).
    """

    objects: tuple[EvalObject, ...]
    labels: GraspSet
    gripper: GripperSpec
    seed: int
    source: str
    camera: RgbdFrame | None = None
    plane_z: float = TABLE_Z
    box_model: GripperBoxModel | None = None

    def eval_config(self, **overrides: Any) -> GraspEvalConfig:
        """``GraspEvalConfig(box_model=self.box_model, **overrides)`` (the spec boxes of the
        scene's gripper when the scene has none)."""
        model = self.box_model or eval_box_model(DEFAULT_EVAL_BOX_MODEL, self.gripper)
        return GraspEvalConfig(**{"box_model": model, **overrides})

    def eval_scene(self) -> EvalScene:
        """The pure-perception view of this scene."""
        return EvalScene(
            WORLD,
            tuple(SceneObject(o.name, o.mesh, o.X_WO, o.object_id) for o in self.objects),
            labels=self.labels,
            plane_z=self.plane_z,
        )


# --------------------------------------------------------------------------- labels


def label_objects(
    objects: Sequence[EvalObject],
    gripper: GripperSpec,
    rng: np.random.Generator,
    config: AntipodalSamplerConfig | None = None,
    *,
    plane_z: float = TABLE_Z,
    drop_scene_collisions: bool = True,
) -> GraspSet:
    """Antipodal labels of every object, sampled on its mesh posed in W.

    ``config`` None: ``eval_label_config("spec", gripper)``, the station gripper's boxes
    swept over the trial's approach, depths fitted to the table. Sampling on the posed
    mesh lets the sampler drop grasps through the table (its support plane is z =
    ``plane_z`` of W); ``drop_scene_collisions`` then drops labels whose gripper
    boxes hit any object or the table by the evaluator's test (``scene_collisions``).
    """
    base = config or eval_label_config(DEFAULT_EVAL_BOX_MODEL, gripper)
    cfg = dataclasses.replace(base, plane_z=plane_z, check_support_plane=True)
    sets = []
    for o in objects:
        mesh_W = o.mesh.copy()
        mesh_W.apply_transform(o.X_WO)
        sets.append(
            sample_antipodal_grasps(
                mesh_W, gripper, rng, cfg, frame=WORLD, object_id=int(o.object_id)
            )
        )
    labels = GraspSet.concatenate(sets, frame=WORLD)
    if drop_scene_collisions and len(labels):
        # The evaluator's own test (every object and the table), so labels never count as
        # collisions when scored against themselves.
        scene = EvalScene(
            WORLD,
            tuple(SceneObject(p.name, p.mesh, p.X_WO, p.object_id) for p in objects),
            plane_z=plane_z,
        )
        hit, _ = scene_collisions(labels, scene, GraspEvalConfig(box_model=cfg.box_model))
        labels = labels[~hit]
    return labels


# --------------------------------------------------------------------------- scenario scenes


def scene_from_scenario(
    scenario: Any,
    *,
    base_dir: Path | None = None,
    label_config: AntipodalSamplerConfig | None = None,
    camera: str | None = None,
    render: bool = True,
    box_model: str = DEFAULT_EVAL_BOX_MODEL,
) -> StationEvalScene:
    """Build, drop and settle a scenario as ``pickstation scene`` does; label its objects.

    Args:
      scenario: a ``station.Scenario``.
      base_dir: where relative mesh paths in the scenario are looked up.
      label_config: antipodal label parameters (seeded from ``scenario.random_seed``);
        default ``eval_label_config(box_model, gripper)``.
      box_model: ``spec`` or ``graspnet`` (``station.evaluation.box_models``): the labels'
        and the collision metric's boxes (``label_config``'s when given).
      camera: the camera to render (default: the scenario's first), when ``render``.
      render: render the camera view (for camera-frame grasps and pictures).
    Raises:
      StationError: an object has no geometry (a user model file) or no camera exists.
    """
    from station.clutter import drop_and_settle

    settled = drop_and_settle(scenario, base_dir=base_dir)
    station, simulator, report = settled.station, settled.simulator, settled.report
    root = simulator.get_mutable_context()
    if root.get_time() < scenario.simulation_duration:
        simulator.AdvanceTo(scenario.simulation_duration)
    from station.clutter import object_poses

    poses = object_poses(station, root)
    objects = []
    for i, so in enumerate(station.objects):
        if so.geometry is None:
            raise StationError(
                f"object {so.name!r} comes from a model file and has no mesh for evaluation; "
                "use procedural (category) or MeshObject objects"
            )
        if so.name in report.lost:
            continue  # fell off the table: not part of the scene any more
        objects.append(
            EvalObject(
                so.name,
                i,
                so.geometry.collision_surface_mesh(),
                poses[so.name].GetAsMatrix4(),
                so.geometry,
            )
        )
    rng = np.random.default_rng([scenario.random_seed, 1])
    spec = station.gripper_spec
    label_config = label_config or eval_label_config(box_model, spec)
    labels = label_objects(objects, spec, rng, label_config)
    view = None
    if render and station.cameras:
        view = camera_frame(station, root, camera)
    elif camera is not None:
        raise StationError(f"camera {camera!r} was asked for but the scenario has no cameras")
    return StationEvalScene(
        tuple(objects),
        labels,
        station.gripper_spec,
        int(scenario.random_seed),
        f"scenario seed {scenario.random_seed}, {len(objects)} objects",
        view,
        box_model=label_config.box_model,
    )


def scene_from_objects(
    placed: Sequence[tuple[ObjectGeometry, Any]],
    *,
    gripper: GripperSpec | None = None,
    seed: int = 0,
    label_config: AntipodalSamplerConfig | None = None,
    box_model: str = DEFAULT_EVAL_BOX_MODEL,
) -> StationEvalScene:
    """A scene of objects at given poses, no simulation (e.g. one singulated object).

    Args:
      placed: (geometry, X_WO) pairs; X_WO a 4x4 array or RigidTransform, resting on the
        table z = 0 for the support-plane checks to mean something.
      gripper: the labels' gripper (default Robotiq 2F-85).
      seed: seeds the labels.
      label_config, box_model: as for :func:`scene_from_scenario`.
    """
    objects = []
    for i, (geometry, X) in enumerate(placed):
        M = pose_matrix_of(X, f"placed[{i}] X_WO")
        mesh = geometry.collision_surface_mesh()
        objects.append(EvalObject(geometry.name, i, mesh, M, geometry))
    spec = gripper or robotiq_2f85()
    label_config = label_config or eval_label_config(box_model, spec)
    labels = label_objects(objects, spec, np.random.default_rng([seed, 1]), label_config)
    return StationEvalScene(
        tuple(objects),
        labels,
        spec,
        int(seed),
        f"{len(objects)} placed objects, seed {seed}",
        box_model=label_config.box_model,
    )


# --------------------------------------------------------------------------- dataset scenes


def scene_from_dataset(
    reader: SceneDataset,
    index: int,
    gripper: GripperSpec | None = None,
    box_model: str = DEFAULT_EVAL_BOX_MODEL,
) -> StationEvalScene:
    """A dataset scene as a :class:`StationEvalScene` (no camera view, no geometries, so
    the default trials are unavailable; inject a ``trial_fn`` that can simulate meshes);
    ``box_model`` (``spec`` or ``graspnet``) gives the collision metric's boxes."""
    try:
        scene = reader.scene(index)
        labels = reader.labels_world(index)
        objects = []
        for so in scene.objects:
            oid = int(so.object_id)
            objects.append(EvalObject(so.name, oid, reader.object_mesh(index, oid), so.X_WO))
    except (IndexError, KeyError) as e:
        raise StationError(f"dataset scene {index} could not be read: {e}") from e
    if not isinstance(labels, GraspSet) or labels.frame != WORLD:
        raise StationError(
            f"dataset labels_world({index}) must be a GraspSet in frame 'world', got "
            f"{getattr(labels, 'frame', type(labels).__name__)!r}"
        )
    spec = gripper or robotiq_2f85()
    return StationEvalScene(
        tuple(objects),
        labels,
        spec,
        int(index),
        f"dataset scene {index}, {len(objects)} objects",
        box_model=eval_box_model(box_model, spec),
    )


def open_dataset(root: Path) -> SceneDataset:
    """``perception.dataset.SceneDataset(root)``; a StationError if there is no folder."""
    if not Path(root).is_dir():
        raise StationError(f"dataset folder {str(root)!r} does not exist")
    return SceneDataset(root)


# --------------------------------------------------------------------------- trials


def grasp_owners(scene: StationEvalScene, grasps: GraspSet) -> np.ndarray:
    """(N,) index into ``scene.objects`` of the object each grasp closes on, -1 for none."""
    owner, _ = assign_grasps_to_objects(grasps, scene.eval_scene().objects)
    return owner


def scene_trials(scene: StationEvalScene, trial_fn: TrialFn, grasps: GraspSet) -> np.ndarray:
    """(N,) bool: each grasp tried on the object its jaws close on, with the scene's other
    objects as obstacles (grasps closing on nothing fail without a trial). One
    ``trial_fn(target, grasps)`` call per grasped object; a progress bar for long runs."""
    from tqdm import tqdm

    success = np.zeros(len(grasps), dtype=bool)
    owner = grasp_owners(scene, grasps)
    targets = targets_of(
        [o.name for o in scene.objects],
        [o.geometry for o in scene.objects],
        [o.X_WO for o in scene.objects],
        scene.gripper,
        scene.seed,
    )
    total = int(np.sum(owner >= 0))
    # Trials take a fraction of a second each: show progress (on stderr) for long runs.
    with tqdm(total=total, desc="trials", unit="grasp", mininterval=1.0, disable=total < 20) as bar:
        for j, target in enumerate(targets):
            idx = np.flatnonzero(owner == j)
            if len(idx):
                success[idx] = run_trials(trial_fn, target, grasps[idx])
                bar.update(len(idx))
    return success


_DEFAULT = object()


def evaluate_scene_grasps(
    grasps: GraspSet,
    scene: StationEvalScene,
    config: GraspEvalConfig | None = None,
    *,
    trial_fn: TrialFn | None | object = _DEFAULT,
    run_sim: bool = True,
) -> GraspEvalReport:
    """Evaluate world-frame grasps on a scene (``perception.evaluation.metrics`` definitions).

    Args:
      grasps: grasps in frame "world".
      scene: the ground truth.
      config: evaluation parameters; default ``scene.eval_config()`` (the scene's box
        model: the station gripper's unless the scene was built with ``graspnet``).
      trial_fn: the trials of the kept grasps, called once per grasped object (see
        :func:`scene_trials`); default ``SimulatedTrials()``; None or ``run_sim=False``
        skips the simulation metrics.
    """
    if grasps.frame != WORLD:
        raise StationError(
            f"grasps must be in frame 'world' for a scene evaluation, got {grasps.frame!r}; "
            "transform them with the camera pose (GraspSet.transformed(X_WC, 'world'))"
        )
    reason = None
    fn: TrialFn | None = None
    if not run_sim:
        reason = "simulation skipped (--no-sim)"
    elif trial_fn is _DEFAULT:
        fn = SimulatedTrials()
    elif trial_fn is None:
        reason = "no trial function was given"
    else:
        fn = trial_fn  # type: ignore[assignment]

    ev = scene.eval_scene()
    config = config or scene.eval_config()
    if fn is None:
        return evaluate_grasp_set(grasps, ev, config, sim_unavailable_reason=reason)
    unavailable: list[str] = []

    def sim(kept: GraspSet) -> np.ndarray:
        try:
            return scene_trials(scene, fn, kept)
        except TrialsUnavailable as e:
            unavailable.append(str(e))
            return np.zeros(len(kept), dtype=bool)

    report = evaluate_grasp_set(grasps, ev, config, sim_success=sim)
    if unavailable:  # the trials could not run after all: report that, not zeros
        report = evaluate_grasp_set(grasps, ev, config, sim_unavailable_reason=unavailable[0])
    return report


def grasps_in_world(grasps: GraspSet, X_WC: np.ndarray | None) -> GraspSet:
    """Grasps in "world": as they are, or camera-frame grasps moved by X_WC."""
    if grasps.frame == WORLD:
        return grasps
    if X_WC is None:
        raise StationError(
            f"grasps in frame {grasps.frame!r} need a camera pose X_WC to move them to 'world'"
        )
    try:
        return grasps.transformed(X_WC, WORLD)
    except PerceptionError as e:
        raise StationError(f"invalid camera pose: {e}") from e


__all__ = [
    "NO_OBJECT",
    "EvalObject",
    "StationEvalScene",
    "scene_trials",
    "evaluate_scene_grasps",
    "grasp_owners",
    "grasps_in_world",
    "label_objects",
    "open_dataset",
    "scene_from_dataset",
    "scene_from_objects",
    "scene_from_scenario",
]
