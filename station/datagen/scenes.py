"""The grasp data engine: clutter scenes with rendered views and filtered grasp labels,
written in the scene dataset format (``perception.dataset``, documented in
``docs/dataset_format.md``).

One scene (``generate_scene``): build the station for the scene's scenario (cameras on),
drop ``objects_per_scene`` random objects and settle them, label every object with antipodal
grasps filtered against the table and the other objects (``station.datagen.labels``), render
the scenario's fixed cameras and ``views.count`` random hemisphere views
(``station.datagen.views``), optionally run simulated grasp trials (``trial_fn``), and write
the scene folder atomically (a temporary folder renamed into place), so a rerun skips
finished scenes and redoes half-written ones.

Randomness: everything derives from ``DatagenConfig.seed`` and the scene index: the
scenario seed (objects and their dimensions), drop poses, view poses, depth noise, and the
labels of object k from ``numpy.random.default_rng([seed, index, k])``. The same config
gives byte-identical files, whatever the backend or worker count.
"""

import dataclasses
import json
import os
import time
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator

from perception.dataset import (
    DATASET_FILE,
    FORMAT_NAME,
    FORMAT_VERSION,
    SCENE_FILE,
    LabelsRecord,
    ObjectRecord,
    SceneRecord,
    SceneWriter,
    SettleRecord,
    check_scene,
    scene_dir_name,
)
from perception.frames import RgbdFrame
from perception.grasps.grasp_set import GraspSet
from perception.grasps.gripper_geometry import MeshCollisionChecker
from station.clutter import drop_and_settle
from station.datagen.config import (
    STREAM_CHECKER,
    STREAM_DROP,
    STREAM_NOISE,
    STREAM_VIEWS,
    DatagenConfig,
    DatagenError,
    dump_datagen_config,
    scene_scenario,
    validate_datagen_config,
)
from station.datagen.labels import label_object, world_mesh
from station.datagen.views import (
    instance_mask,
    object_render_labels,
    render_at,
    render_fixed_camera,
    sample_view_poses,
)
from station.depth_noise import apply_depth_noise
from station.objects.mesh_validation import check_scenario_meshes
from station.station_builder import Station
from station.trials.protocol import SimulatedTrials, TrialFn, TrialTarget, run_trials


@dataclasses.dataclass
class SceneOutcome:
    """What ``generate_scene`` did: ``status`` is ``written`` or ``skipped``."""

    index: int
    status: str
    labels: int
    views: int
    wall_s: float


def scene_is_finished(scene_dir: Path) -> bool:
    """A scene folder is finished when its manifest is there and every file matches it
    (size and SHA-256): a truncated depth file or a deleted label file makes it unfinished,
    and a resumed run redoes it."""
    return check_scene(scene_dir).ok


def _settled_station(config: DatagenConfig, index: int) -> tuple[Station, Simulator, SettleRecord]:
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
        np.random.default_rng([config.seed, index, STREAM_DROP]),
        before_settle=refuse_model_files,
    )
    station, simulator, report = scene.station, scene.simulator, scene.report
    settle = SettleRecord(report.settled, report.time, report.max_speed, tuple(report.lost))
    return station, simulator, settle


def _views(
    config: DatagenConfig, index: int, station: Station, root
) -> list[tuple[str, RgbdFrame]]:
    """(kind, frame) of every view: the fixed cameras, then the random hemisphere views."""
    views = [("fixed", render_fixed_camera(station, root, spec)) for spec in station.cameras]
    rng = np.random.default_rng([config.seed, index, STREAM_VIEWS])
    spec = station.cameras[0]
    for k, X_WC in enumerate(sample_view_poses(config.views, rng)):
        views.append(("random", render_at(station, root, spec, X_WC, f"random_{k}")))
    return views


def generate_scene(
    config: DatagenConfig, index: int, out_dir: str | Path, trial_fn: TrialFn | None = None
) -> SceneOutcome:
    """Generate scene ``index`` into ``out_dir/scene_<index>`` (see the module docstring);
    skip it when that folder is already finished."""
    t0 = time.perf_counter()
    final = Path(out_dir) / scene_dir_name(index)
    if scene_is_finished(final):
        rec = SceneRecord.from_json(json.loads((final / SCENE_FILE).read_text()), str(final))
        return SceneOutcome(index, "skipped", rec.num_labels, len(rec.views), 0.0)

    station, simulator, settle = _settled_station(config, index)
    if trial_fn is None and config.simulate_outcomes:
        trial_fn = SimulatedTrials(config.trials)
    root = simulator.get_mutable_context()
    pc = station.plant_context(root)
    poses = [station.plant.EvalBodyPoseInWorld(pc, o.body).GetAsMatrix4() for o in station.objects]
    meshes = [o.geometry.collision_surface_mesh() for o in station.objects]
    checkers = [
        MeshCollisionChecker(
            world_mesh(m, X),
            spacing=config.labels.collision_spacing,
            rng=np.random.default_rng([config.seed, index, STREAM_CHECKER + k]),
        )
        for k, (m, X) in enumerate(zip(meshes, poses, strict=True))
    ]
    lost = set(settle.lost)

    with SceneWriter(out_dir, index) as writer:
        label_sets, objects = [], []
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
            mesh_file = writer.add_object_mesh(k, meshes[k].vertices, meshes[k].faces)
            outcomes_file = None
            if trial_fn is not None:
                # GPNet's singulated protocol: the object alone on the table.
                target = TrialTarget(o.name, g, poses[k].copy(), station.gripper_spec)
                success = run_trials(trial_fn, target, grasps)
                outcomes_file = writer.add_outcomes(k, success)
            objects.append(
                ObjectRecord(
                    object_id=k,
                    name=o.name,
                    category=g.category,
                    X_WO=poses[k],
                    dimensions=dict(g.dimensions),
                    mass=g.mass,
                    friction=g.friction,
                    lost=o.name in lost,
                    num_labels=len(grasps),
                    mesh_file=mesh_file,
                    outcomes_file=outcomes_file,
                )
            )
        labels = GraspSet.concatenate(label_sets, frame="world")
        writer.add_labels(labels)

        render_labels = object_render_labels(station)
        views = []
        for v, (kind, frame) in enumerate(_views(config, index, station, root)):
            depth = frame.depth
            if config.depth_noise.enabled:
                rng = np.random.default_rng([config.seed, index, STREAM_NOISE + v])
                depth = apply_depth_noise(depth, config.depth_noise, rng)
            stored = frame.replace(depth=depth, labels=instance_mask(frame.labels, render_labels))
            views.append(writer.add_view(v, stored, kind, config.depth_noise.enabled))
        writer.commit(
            SceneRecord(
                index=int(index),
                name=final.name,
                scenario_seed=station.scenario.random_seed,
                objects=tuple(objects),
                views=tuple(views),
                labels=LabelsRecord(count=len(labels), **totals),
                settle=settle,
            )
        )
    return SceneOutcome(index, "written", len(labels), len(views), time.perf_counter() - t0)


# ---------------------------------------------------------------------------- a dataset
@dataclasses.dataclass
class DatagenJob:
    """The picklable task config of the batch runner: config, output folder, trials."""

    config: DatagenConfig
    out_dir: str
    trial_fn: TrialFn | None = None


def scene_task(job: DatagenJob, index: int) -> SceneOutcome:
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
            rec = SceneRecord.from_json(json.loads((d / SCENE_FILE).read_text()), str(d))
            counts["scenes"] += 1
            counts["labels"] += rec.num_labels
            counts["views"] += len(rec.views)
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
    from station.runner import run_batch

    t0 = time.perf_counter()
    validate_datagen_config(config)
    # A bad scenario or mesh file fails here, once, with one message.
    check_scenario_meshes(scene_scenario(config, 0))
    prepare_dataset(config, out_dir)
    # Absolute: workers (a Ray cluster's included) may run in another working directory.
    job = DatagenJob(config, str(Path(out_dir).resolve()), trial_fn)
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
