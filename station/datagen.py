"""The grasp data engine: clutter scenes with rendered views and filtered grasp labels,
written in the scene dataset format (``perception.scene_dataset``, documented in
``docs/dataset_format.md``).

One scene (``generate_scene``): build the station for the scene's scenario (cameras on),
drop ``objects_per_scene`` random objects and settle them, label every object with antipodal
grasps filtered against the table and the other objects (``station.scene_labels``), render
the scenario's fixed cameras and ``views.count`` random hemisphere views
(``station.scene_views``), optionally run simulated grasp trials (``trial_fn``), and write
the scene folder atomically (a temporary folder renamed into place), so a rerun skips
finished scenes and redoes half-written ones.

Randomness: everything derives from ``DatagenConfig.seed`` and the scene index: the
scenario seed (objects and their dimensions), drop poses, view poses, depth noise, and the
labels of object k from ``numpy.random.default_rng([seed, index, k])``. The same config
gives byte-identical files, whatever the backend or worker count.
"""

import dataclasses
import functools
import json
import os
import shutil
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.systems.analysis import Simulator

from perception.grasp_set import GraspSet
from perception.gripper import GripperSpec
from perception.gripper_geometry import MeshCollisionChecker
from perception.scene_dataset import (
    DATASET_FILE,
    FORMAT_NAME,
    FORMAT_VERSION,
    LABELS_FILE,
    SCENE_FILE,
    mesh_file_name,
    outcomes_file_name,
    scene_dir_name,
    view_file_names,
    write_mask_png,
    write_npy,
    write_npz,
    write_rgb_png,
)
from station.clutter import drop_and_settle
from station.depth_noise import apply_depth_noise
from station.errors import ScenarioError, StationError
from station.mesh_validation import check_scenario_meshes
from station.object_geometry import ObjectGeometry
from station.scenario import DepthNoise, Scenario, load_scenario
from station.scene_labels import LabelConfig, box_model_of, label_object, world_mesh
from station.scene_views import (
    RenderedView,
    ViewSampling,
    instance_mask,
    object_render_labels,
    render_at,
    render_fixed_camera,
    sample_view_poses,
)
from station.station_builder import Station

TrialFn = Callable[[ObjectGeometry, np.ndarray, GraspSet], np.ndarray]
"""trial_fn(geometry, X_WO (4x4), grasps in frame ``world``) -> (N,) bool success."""

# Stream tags of the per-scene generators (the labels use [seed, index, object index]).
_DROP, _VIEWS, _NOISE, _SCENARIO, _CHECKER = 10**6, 10**6 + 1, 2 * 10**6, 3 * 10**6, 4 * 10**6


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
    simulate_outcomes: run a simulated trial (``station.grasp_trial``) of every kept label and
    store its outcome (GPNet trains on those; about 28 trials per second per core);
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
    seed: int = 0


def _range(name: str, v: list[float], lo: float, hi: float) -> None:
    if len(v) != 2 or not (lo <= v[0] <= v[1] <= hi):
        raise ScenarioError(f"{name} must be [min, max] with {lo} <= min <= max <= {hi}, got {v}")


def validate_datagen_config(c: DatagenConfig) -> DatagenConfig:
    """Check values YAML types cannot; raise :class:`ScenarioError` saying what is valid."""
    if c.num_scenes < 0:
        raise ScenarioError(f"num_scenes must be >= 0, got {c.num_scenes}")
    if c.objects_per_scene < 0 or (c.objects_per_scene == 0 and not c.keep_scenario_objects):
        raise ScenarioError(
            f"objects_per_scene must be >= 1 (or >= 0 with keep_scenario_objects), got "
            f"{c.objects_per_scene}"
        )
    if c.settle_time < 0:
        raise ScenarioError(f"settle_time must be >= 0 s (0 = the scenario's), got {c.settle_time}")
    if c.image_size and (len(c.image_size) != 2 or min(c.image_size) < 8):
        raise ScenarioError(f"image_size must be [width, height] >= 8 px, got {c.image_size}")
    v = c.views
    if v.count < 0:
        raise ScenarioError(f"views.count must be >= 0, got {v.count}")
    _range("views.distance", v.distance, 0.05, 10.0)
    _range("views.elevation_deg", v.elevation_deg, 1.0, 90.0)
    _range("views.azimuth_deg", v.azimuth_deg, -360.0, 360.0)
    if len(v.target) != 3 or v.target_jitter < 0:
        raise ScenarioError("views.target must be [x, y, z] and views.target_jitter >= 0 m")
    lab = c.labels
    if lab.per_object < 0:
        raise ScenarioError(f"labels.per_object must be >= 0, got {lab.per_object}")
    if not lab.friction > 0:
        raise ScenarioError(f"labels.friction must be > 0, got {lab.friction}")
    if lab.num_contact_samples < 1 or lab.num_rotations < 1:
        raise ScenarioError("labels.num_contact_samples and labels.num_rotations must be >= 1")
    if not lab.depths or min(lab.depths) < 0:
        raise ScenarioError(f"labels.depths must be non-empty lengths >= 0 m, got {lab.depths}")
    if not lab.collision_spacing > 0:
        raise ScenarioError(f"labels.collision_spacing must be > 0 m, got {lab.collision_spacing}")
    box_model_of(lab, GripperSpec())  # checks box_model and approach_clearance
    return c


def load_datagen_config(
    filename: str | Path | None = None, text: str | None = None
) -> DatagenConfig:
    """A config from a YAML file and/or YAML text (text overrides the file's values)."""
    config = DatagenConfig()
    try:
        if filename is not None:
            if not Path(filename).is_file():
                raise ScenarioError(f"datagen config file {str(filename)!r} does not exist")
            config = yaml_load_typed(filename=str(filename), defaults=config)
        if text and text.strip() not in ("", "{}"):
            config = yaml_load_typed(data=text, defaults=config)
    except RuntimeError as e:
        raise ScenarioError(f"datagen config: {e}") from None
    except (ValueError, TypeError, AssertionError) as e:
        if isinstance(e, ScenarioError):
            raise
        raise ScenarioError(
            f"datagen config has a value of the wrong type or shape: {e!r}; see "
            "station.datagen.DatagenConfig for the fields"
        ) from None
    return validate_datagen_config(config)


def dump_datagen_config(config: DatagenConfig) -> str:
    """YAML text that :func:`load_datagen_config` reads back to an equal config."""
    return yaml_dump_typed(config)


# ---------------------------------------------------------------------------- scenario
def scenario_seed(config: DatagenConfig, index: int) -> int:
    """The scenario ``random_seed`` of scene ``index``."""
    return int(np.random.default_rng([config.seed, index, _SCENARIO]).integers(2**31))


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
@dataclasses.dataclass
class SceneOutcome:
    """What ``generate_scene`` did: ``status`` is ``written`` or ``skipped``."""

    index: int
    status: str
    labels: int
    views: int
    wall_s: float


def scene_is_finished(scene_dir: Path) -> bool:
    """A scene folder is finished when its ``scene.json`` parses with a known version."""
    try:
        meta = json.loads((scene_dir / SCENE_FILE).read_text())
    except (OSError, json.JSONDecodeError):
        return False
    return isinstance(meta.get("format_version"), int) and meta["format_version"] <= FORMAT_VERSION


def _settled_station(config: DatagenConfig, index: int) -> tuple[Station, Simulator, dict]:
    scenario = scene_scenario(config, index)

    def refuse_model_files(station: Station, simulator: Simulator) -> None:
        for o in station.objects:
            if o.geometry is None:
                raise DatagenError(
                    f"object {o.name!r} comes from a model file and has no mesh; datagen needs "
                    "procedural (category) or !MeshObject objects"
                )

    scene = drop_and_settle(
        scenario,
        np.random.default_rng([config.seed, index, _DROP]),
        before_settle=refuse_model_files,
    )
    station, simulator, report = scene.station, scene.simulator, scene.report
    settle_meta = {
        "settled": report.settled,
        "time_s": report.time,
        "max_speed_m_per_s": report.max_speed,
        "lost": report.lost,
    }
    return station, simulator, settle_meta


def _views(config: DatagenConfig, index: int, station: Station, root) -> list[RenderedView]:  # noqa: ANN001
    views = [render_fixed_camera(station, root, spec) for spec in station.cameras]
    rng = np.random.default_rng([config.seed, index, _VIEWS])
    spec = station.cameras[0]
    for k, X_WC in enumerate(sample_view_poses(config.views, rng)):
        views.append(render_at(station, root, spec, X_WC, f"random_{k}"))
    return views


def _json_matrix(X: np.ndarray) -> list[list[float]]:
    return [[float(v) for v in row] for row in np.asarray(X, dtype=float)]


def generate_scene(
    config: DatagenConfig, index: int, out_dir: str | Path, trial_fn: TrialFn | None = None
) -> SceneOutcome:
    """Generate scene ``index`` into ``out_dir/scene_<index>`` (see the module docstring);
    skip it when that folder is already finished."""
    t0 = time.perf_counter()
    out = Path(out_dir)
    final = out / scene_dir_name(index)
    if scene_is_finished(final):
        meta = json.loads((final / SCENE_FILE).read_text())
        return SceneOutcome(index, "skipped", meta["labels"]["count"], len(meta["views"]), 0.0)
    out.mkdir(parents=True, exist_ok=True)
    for stale in out.glob(f".{final.name}.tmp-*"):
        shutil.rmtree(stale, ignore_errors=True)

    station, simulator, settle_meta = _settled_station(config, index)
    if trial_fn is None and config.simulate_outcomes:
        trial_fn = functools.partial(simulated_outcomes, spec=station.gripper_spec)
    root = simulator.get_mutable_context()
    pc = station.plant_context(root)
    poses = [station.plant.EvalBodyPoseInWorld(pc, o.body).GetAsMatrix4() for o in station.objects]
    meshes = [o.geometry.surface_mesh() for o in station.objects]
    checkers = [
        MeshCollisionChecker(
            world_mesh(m, X),
            spacing=config.labels.collision_spacing,
            rng=np.random.default_rng([config.seed, index, _CHECKER + k]),
        )
        for k, (m, X) in enumerate(zip(meshes, poses, strict=True))
    ]
    lost = set(settle_meta["lost"])

    tmp = Path(tempfile.mkdtemp(prefix=f".{final.name}.tmp-", dir=out))
    try:
        label_sets, objects_meta = [], []
        totals = {"sampled": 0, "dropped_table": 0, "dropped_objects": 0}
        for k, o in enumerate(station.objects):
            g = o.geometry
            if o.name in lost:
                grasps = GraspSet.empty("world")
            else:
                others = [c for j, c in enumerate(checkers) if j != k]
                res = label_object(
                    meshes[k],
                    poses[k],
                    k,
                    others,
                    station.gripper_spec,
                    config.labels,
                    np.random.default_rng([config.seed, index, k]),
                )
                grasps = res.grasps
                totals["sampled"] += res.sampled
                totals["dropped_table"] += res.dropped_table
                totals["dropped_objects"] += res.dropped_objects
            label_sets.append(grasps)
            write_npz(
                tmp / mesh_file_name(k),
                vertices=np.asarray(meshes[k].vertices, dtype=np.float64),
                faces=np.asarray(meshes[k].faces, dtype=np.int64),
            )
            outcomes_name = None
            if trial_fn is not None:
                success = _run_trials(trial_fn, g, poses[k], grasps, o.name)
                outcomes_name = outcomes_file_name(k)
                write_npy(tmp / outcomes_name, success)
            objects_meta.append(
                {
                    "object_id": k,
                    "name": o.name,
                    "category": g.category,
                    "X_WO": _json_matrix(poses[k]),
                    "dimensions": {str(a): float(b) for a, b in g.dimensions.items()},
                    "mass": float(g.mass),
                    "friction": float(g.friction),
                    "lost": o.name in lost,
                    "mesh": mesh_file_name(k),
                    "num_labels": len(grasps),
                    "outcomes": outcomes_name,
                }
            )
        labels = GraspSet.concatenate(label_sets, frame="world")
        write_npy(tmp / LABELS_FILE, labels.to_graspnet_array())

        render_labels = object_render_labels(station)
        views_meta = []
        for v, view in enumerate(_views(config, index, station, root)):
            files = view_file_names(v)
            depth = view.depth
            if config.depth_noise.enabled:
                rng = np.random.default_rng([config.seed, index, _NOISE + v])
                depth = apply_depth_noise(depth, config.depth_noise, rng)
            write_rgb_png(tmp / files["rgb"], view.rgb)
            write_npy(tmp / files["depth"], depth.astype(np.float32))
            write_mask_png(tmp / files["mask"], instance_mask(view.labels, render_labels))
            views_meta.append(
                {
                    "view_id": v,
                    "camera": view.camera,
                    "kind": view.kind,
                    "K": _json_matrix(view.K),
                    "width": view.width,
                    "height": view.height,
                    "X_WC": _json_matrix(view.X_WC),
                    "depth_noise": bool(config.depth_noise.enabled),
                    **files,
                }
            )
        meta = {
            "format_version": FORMAT_VERSION,
            "index": int(index),
            "name": final.name,
            "scenario_seed": station.scenario.random_seed,
            "objects": objects_meta,
            "views": views_meta,
            "labels": {"file": LABELS_FILE, "frame": "world", "count": len(labels), **totals},
            "settle": settle_meta,
        }
        (tmp / SCENE_FILE).write_text(json.dumps(meta, indent=1) + "\n")  # last: marks done
        if final.exists():  # a folder without a valid scene.json: half-written by hand
            shutil.rmtree(final)
        tmp.chmod(0o755)  # mkdtemp makes it private
        os.rename(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return SceneOutcome(index, "written", len(labels), len(views_meta), time.perf_counter() - t0)


def _run_trials(
    trial_fn: TrialFn, geometry: ObjectGeometry, X_WO: np.ndarray, grasps: GraspSet, name: str
) -> np.ndarray:
    if len(grasps) == 0:
        return np.zeros(0, dtype=bool)
    success = np.asarray(trial_fn(geometry, X_WO.copy(), grasps))
    if success.shape != (len(grasps),) or success.dtype.kind not in "biu":
        raise DatagenError(
            f"trial_fn returned {success.shape} {success.dtype} for {name}'s {len(grasps)} "
            f"grasps; it must return ({len(grasps)},) bool"
        )
    return success.astype(bool)


def simulated_outcomes(
    geometry: ObjectGeometry, X_WO: np.ndarray, grasps: GraspSet, spec: GripperSpec
) -> np.ndarray:
    """The ``trial_fn`` of ``simulate_outcomes``: ``station.grasp_trial.run_grasp_trials`` of
    each label with the scene's gripper, the object alone on the table. (N,) bool."""
    from station.grasp_trial import run_grasp_trials

    return run_grasp_trials(geometry, X_WO, grasps, spec).success


# ---------------------------------------------------------------------------- a dataset
@dataclasses.dataclass
class SceneJob:
    """The picklable task config of the batch runner: config, output folder, trials."""

    config: DatagenConfig
    out_dir: str
    trial_fn: TrialFn | None = None


def scene_task(job: SceneJob, index: int) -> SceneOutcome:
    """Batch-runner task: ``generate_scene`` for one index."""
    return generate_scene(job.config, index, job.out_dir, job.trial_fn)


def _config_record(config: DatagenConfig) -> dict:
    c = dataclasses.asdict(config)
    c.pop("num_scenes")
    return c


def _write_json_atomic(path: Path, data: dict) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    tmp.write_text(json.dumps(data, indent=1) + "\n")
    os.replace(tmp, path)


def prepare_dataset(config: DatagenConfig, out_dir: str | Path) -> dict:
    """Create ``out_dir/dataset.json``, or check that an existing one was made by the same
    config (``num_scenes`` may differ: a dataset can be extended)."""
    out = Path(out_dir)
    path = out / DATASET_FILE
    record = _config_record(config)
    if path.is_file():
        try:
            info = json.loads(path.read_text())
        except json.JSONDecodeError as e:
            raise DatagenError(f"{str(path)!r} is not valid JSON ({e}); use a new --out") from None
        if info.get("format") != FORMAT_NAME:
            raise DatagenError(f"{str(out)!r} holds something else than a scene dataset")
        if info.get("generator", {}).get("config") != json.loads(json.dumps(record)):
            raise DatagenError(
                f"{str(out)!r} holds a dataset made with another config; use a new --out or "
                "the config in its dataset.json"
            )
        info["num_scenes"] = max(int(info.get("num_scenes", 0)), config.num_scenes)
    else:
        out.mkdir(parents=True, exist_ok=True)
        info = {
            "format": FORMAT_NAME,
            "format_version": FORMAT_VERSION,
            "generator": {
                "module": __name__,
                "config": record,
                "config_yaml": dump_datagen_config(config),
            },
            "seed": config.seed,
            "num_scenes": config.num_scenes,
            "counts": {"scenes": 0, "labels": 0, "views": 0},
        }
    _write_json_atomic(path, info)
    return info


def finalize_dataset(out_dir: str | Path) -> dict:
    """Recount the finished scenes into ``dataset.json``; returns the counts."""
    out = Path(out_dir)
    counts = {"scenes": 0, "labels": 0, "views": 0}
    for d in sorted(out.glob("scene_[0-9][0-9][0-9][0-9][0-9][0-9]")):
        if scene_is_finished(d):
            meta = json.loads((d / SCENE_FILE).read_text())
            counts["scenes"] += 1
            counts["labels"] += int(meta["labels"]["count"])
            counts["views"] += len(meta["views"])
    info = json.loads((out / DATASET_FILE).read_text())
    info["counts"] = counts
    _write_json_atomic(out / DATASET_FILE, info)
    return counts


@dataclasses.dataclass
class DatagenSummary:
    """The outcome of a dataset run: scenes written, skipped and failed (index, error,
    traceback), labels and views of this run's scenes (written + skipped), wall time [s]."""

    out_dir: Path
    written: int
    skipped: int
    failed: list[tuple[int, str, str]]
    labels: int
    views: int
    wall_s: float
    backend: str
    workers: int

    def text(self) -> str:
        lines = [
            f"{self.written} scenes written, {self.skipped} skipped, {len(self.failed)} failed; "
            f"{self.labels} labels, {self.views} views; {self.wall_s:.1f} s wall "
            f"({self.backend}, {self.workers} workers) in {self.out_dir}"
        ]
        lines += [f"  scene {i} failed: {err}" for i, err, _ in self.failed]
        return "\n".join(lines)


def generate_dataset(
    config: DatagenConfig,
    out_dir: str | Path,
    *,
    backend: str = "local",
    workers: int | None = None,
    trial_fn: TrialFn | None = None,
    progress: bool = True,
) -> DatagenSummary:
    """Generate (or resume) ``config.num_scenes`` scenes into ``out_dir`` through the batch
    runner; failures are collected per scene, never raised midway."""
    from station.batch_runner import run_batch

    t0 = time.perf_counter()
    validate_datagen_config(config)
    # A bad scenario or mesh file fails here, once, with one message.
    check_scenario_meshes(scene_scenario(config, 0))
    prepare_dataset(config, out_dir)
    # Absolute: workers (a Ray cluster's included) may run in another working directory.
    job = SceneJob(config, str(Path(out_dir).resolve()), trial_fn)
    batch = run_batch(
        scene_task,
        job,
        config.num_scenes,
        backend=backend,
        workers=workers,
        progress=progress,
        desc="scenes",
    )
    finalize_dataset(out_dir)
    done = [r.value for r in batch.results if r.ok]
    return DatagenSummary(
        out_dir=Path(out_dir),
        written=sum(o.status == "written" for o in done),
        skipped=sum(o.status == "skipped" for o in done),
        failed=[(r.index, r.error or "", r.traceback or "") for r in batch.results if not r.ok],
        labels=sum(o.labels for o in done),
        views=sum(o.views for o in done),
        wall_s=time.perf_counter() - t0,
        backend=batch.backend,
        workers=batch.workers,
    )
