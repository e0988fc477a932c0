"""The grasp data engine on tiny configs (2 objects, 160x120 images, few labels)."""

import filecmp
import importlib.util
import json
import shutil

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from perception.dataset import SCENE_FILE, SceneDataset, depth_to_points, scene_dir_name
from perception.grasps.gripper_geometry import GripperBoxModel
from station.bench.datagen import bench_datagen
from station.cli.main import main as datagen_main
from station.datagen import DatagenError, generate_dataset, generate_scene, load_datagen_config
from station.datagen.config import scene_scenario
from station.errors import ScenarioError
from station.station_builder import gripper_spec_of
from station.trials import TrialConfig

TINY = """
num_scenes: 2
objects_per_scene: 2
settle_time: 1.0
image_size: [160, 120]
views: {count: 1}
labels: {per_object: 16, num_contact_samples: 80, num_rotations: 4, depths: [0.01, 0.02],
         box_model: graspnet}
seed: 5
"""


def fake_trial(target, grasps):
    """A deterministic stand-in for the physics trials: top-down-ish grasps succeed."""
    assert target.obstacles == ()  # datagen's outcomes are singulated trials
    return grasps.approaches[:, 2] < -0.5


def bad_trial(target, grasps):
    return np.zeros(len(grasps) + 1, dtype=bool)


def _tiny(text: str = ""):
    return load_datagen_config(text=TINY + text)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("ds") / "one_worker"
    summary = generate_dataset(_tiny(), out, workers=1, trial_fn=fake_trial, progress=False)
    assert summary.failed == [], summary.text()
    return out, summary


def _tree_files(root):
    return sorted(p.relative_to(root) for p in root.rglob("*") if p.is_file())


def _assert_same_tree(a, b):
    files = _tree_files(a)
    assert files == _tree_files(b)
    mismatch = [str(f) for f in files if not filecmp.cmp(a / f, b / f, shallow=False)]
    assert mismatch == []


def test_round_trip_write_read(dataset):
    out, summary = dataset
    assert (summary.written, summary.skipped, len(summary.failed)) == (2, 0, 0)
    ds = SceneDataset(out)
    assert len(ds) == 2
    info = json.loads((out / "dataset.json").read_text())
    assert info["counts"] == {"scenes": 2, "labels": summary.labels, "views": 4}
    assert info["generator"]["config"]["seed"] == 5
    assert summary.labels > 0
    for i in range(2):
        rec = ds.scene(i)
        assert rec.index == i and len(rec.objects) == 2
        assert [v.kind for v in rec.views] == ["fixed", "random"]
        for k, v in enumerate(rec.views):
            frame = ds.frame(i, k)
            assert frame.rgb.shape == (120, 160, 3) and frame.depth.shape == (120, 160)
            assert v.K[0, 2] == pytest.approx(79.5)
        assert ds.check(i).ok  # every file matches the scene's manifest
        labels = ds.labels_world(i)
        assert labels.frame == "world" and len(labels) == rec.num_labels
        assert sorted(set(labels.object_ids.tolist())) <= [0, 1]
        assert np.all(labels.scores > 0)  # force closure (Ferrari-Canny epsilon > 0)
        # The stored objects are the scenario's: same meshes, same names.
        scenario = scene_scenario(_tiny(), i)
        assert scenario.random_seed == rec.scenario_seed
        for obj in rec.objects:
            mesh = ds.object_mesh(i, obj.object_id)
            assert len(mesh.faces) > 0 and obj.category in obj.name
            outcomes = ds.outcomes(i, obj.object_id)
            grasps = ds.labels_of_object(i, obj.object_id, "world")
            np.testing.assert_array_equal(outcomes, grasps.approaches[:, 2] < -0.5)


def test_camera_frame_labels_equal_world_labels_transformed(dataset):
    ds = SceneDataset(dataset[0])
    for i in range(len(ds)):
        world = ds.labels_world(i)
        for v, view in enumerate(ds.scene(i).views):
            cam = ds.labels_in_camera(i, v)
            expected = np.linalg.inv(view.X_WC) @ world.as_matrices()
            np.testing.assert_allclose(cam.as_matrices(), expected, rtol=0, atol=1e-9)
            assert cam.transformed(view.X_WC, "world").allclose(world, atol=1e-12)


def test_kept_labels_clear_the_table_and_the_other_objects(dataset):
    """Independent of the generator's checker: dense fresh surface samples of every other
    object, a direct point-in-box test in each grasp frame, and box corners vs z = 0; the
    boxes swept over the approach from the pre-grasp pose (labels.approach_clearance)."""
    ds = SceneDataset(dataset[0])
    clearance = _tiny().labels.approach_clearance
    assert clearance > 0
    model = GripperBoxModel.graspnet().with_approach_clearance(clearance)
    dropped = 0
    checked = 0
    for i in range(len(ds)):
        rec = ds.scene(i)
        dropped += rec.labels.dropped_table + rec.labels.dropped_objects
        labels = ds.labels_world(i)
        boxes, _ = model.local_boxes(labels)  # (N, 3, 2, 3) in each grasp frame
        X = labels.as_matrices()
        # Table: all 8 corners of every box at or above z = 0.
        signs = np.array(np.meshgrid([0, 1], [0, 1], [0, 1], indexing="ij")).reshape(3, 8).T
        corners_G = np.where(signs[None, None] == 0, boxes[:, :, :1], boxes[:, :, 1:])
        corners_W = np.einsum("nij,nbkj->nbki", X[:, :3, :3], corners_G) + X[:, None, None, :3, 3]
        assert corners_W[..., 2].min() >= -1e-9
        for obj in rec.objects:
            others = labels.object_ids != obj.object_id
            if not others.any():
                continue
            mesh = ds.object_mesh(i, obj.object_id)
            pts_O, _ = trimesh.sample.sample_surface(mesh, 20000, seed=123)
            pts_W = np.vstack([pts_O, mesh.vertices]) @ obj.X_WO[:3, :3].T + obj.X_WO[:3, 3]
            for n in np.flatnonzero(others):
                p_G = (pts_W - X[n, :3, 3]) @ X[n, :3, :3]
                inside = np.all((p_G[:, None] > boxes[n, :, 0] + 1e-4), axis=2) & np.all(
                    p_G[:, None] < boxes[n, :, 1] - 1e-4, axis=2
                )
                assert not inside.any(), f"scene {i} label {n} hits object {obj.object_id}"
                checked += 1
    assert dropped > 0  # the filter had something to do
    assert checked > 0


def test_depth_agrees_with_the_mask(dataset):
    ds = SceneDataset(dataset[0])
    for i in range(len(ds)):
        rec = ds.scene(i)
        for k, view in enumerate(rec.views):
            frame = ds.frame(i, k)
            depth, mask = frame.depth, frame.labels
            assert set(np.unique(mask).tolist()) <= {-1, 0, 1}
            objects = mask >= 0
            assert objects.any(), "the tiny scene's objects should be in view"
            assert np.all(depth[objects] > 0)
            pts_C, px = depth_to_points(depth, view.K, objects)
            pts_W = pts_C @ view.X_WC[:3, :3].T + view.X_WC[:3, 3]
            # Object pixels are nearer than the table plane along their pixel rays.
            ray_W = (pts_C / pts_C[:, 2:]) @ view.X_WC[:3, :3].T
            table_depth = -view.X_WC[2, 3] / ray_W[:, 2]
            assert np.all(depth[px[:, 0], px[:, 1]] < table_depth + 1e-4)
            assert pts_W[:, 2].min() > -1e-3
            # And each object's pixels lie on that object's surface.
            for obj in rec.objects:
                sel = mask[px[:, 0], px[:, 1]] == obj.object_id
                if not sel.any():
                    continue
                mesh = ds.object_mesh(i, obj.object_id)
                p = pts_W[sel][:300]
                p_O = (p - obj.X_WO[:3, 3]) @ obj.X_WO[:3, :3]
                surface, _ = trimesh.sample.sample_surface(mesh, 40000, seed=7)
                dist, _ = cKDTree(surface).query(p_O)  # ~1 mm sample spacing
                assert np.median(dist) < 1e-3 and np.quantile(dist, 0.9) < 2e-3


def test_resume_skips_finished_and_completes_half_written(dataset, tmp_path):
    src, _ = dataset
    out = tmp_path / "resume"
    shutil.copytree(src, out)
    finished = out / scene_dir_name(0) / SCENE_FILE
    mtime = finished.stat().st_mtime_ns
    # Scene 1 half-written: its folder lacks scene.json, and a stale temp folder is left.
    (out / scene_dir_name(1) / SCENE_FILE).unlink()
    (out / scene_dir_name(1) / "view_000_rgb.png").write_bytes(b"garbage")
    (out / f".{scene_dir_name(1)}.tmp-dead").mkdir()
    summary = generate_dataset(_tiny(), out, workers=1, trial_fn=fake_trial, progress=False)
    assert (summary.written, summary.skipped, summary.failed) == (1, 1, [])
    assert finished.stat().st_mtime_ns == mtime
    assert not list(out.glob(".scene_*"))
    _assert_same_tree(src, out)


@pytest.mark.parametrize(
    "damage",
    [
        lambda d: d.joinpath("view_000_depth.npy").write_bytes(
            d.joinpath("view_000_depth.npy").read_bytes()[:-100]
        ),
        lambda d: d.joinpath("labels_world.npy").unlink(),
    ],
    ids=["truncated depth", "deleted labels"],
)
def test_resume_redoes_a_scene_whose_files_fail_the_manifest(dataset, tmp_path, damage):
    src, _ = dataset
    out = tmp_path / "damaged"
    shutil.copytree(src, out)
    damage(out / scene_dir_name(1))  # scene.json itself is intact
    summary = generate_dataset(_tiny(), out, workers=1, trial_fn=fake_trial, progress=False)
    assert (summary.written, summary.skipped, summary.failed) == (1, 1, [])
    _assert_same_tree(src, out)


def test_same_seed_identical_with_one_and_two_workers(dataset, tmp_path):
    src, _ = dataset
    out = tmp_path / "two_workers"
    summary = generate_dataset(_tiny(), out, workers=2, trial_fn=fake_trial, progress=False)
    assert summary.failed == [] and summary.workers == 2
    _assert_same_tree(src, out)


@pytest.mark.skipif(
    importlib.util.find_spec("ray") is None,
    reason="ray is not installed (the optional extra: pip install '.[ray]')",
)
def test_same_seed_identical_on_the_ray_backend(dataset, tmp_path):
    src, local = dataset
    out = tmp_path / "ray"
    summary = generate_dataset(
        _tiny(), out, backend="ray", workers=2, trial_fn=fake_trial, progress=False
    )
    assert summary.failed == [], summary.text()
    assert (summary.backend, summary.workers, summary.labels) == ("ray", 2, local.labels)
    _assert_same_tree(src, out)


def test_another_seed_gives_another_scene(dataset, tmp_path):
    generate_scene(_tiny("seed: 6\n"), 0, tmp_path)
    a = np.load(dataset[0] / scene_dir_name(0) / "view_000_depth.npy")
    b = np.load(tmp_path / scene_dir_name(0) / "view_000_depth.npy")
    assert not np.array_equal(a, b)


def test_depth_noise_is_seeded(tmp_path):
    cfg = _tiny("depth_noise: {enabled: true}\nnum_scenes: 1\n")
    generate_scene(cfg, 0, tmp_path / "a")
    generate_scene(cfg, 0, tmp_path / "b")
    _assert_same_tree(tmp_path / "a", tmp_path / "b")
    meta = json.loads((tmp_path / "a" / scene_dir_name(0) / SCENE_FILE).read_text())
    assert all(v["depth_noise"] for v in meta["views"])
    generate_scene(_tiny("num_scenes: 1\n"), 0, tmp_path / "ideal")
    name = f"{scene_dir_name(0)}/view_000_depth.npy"
    noisy, ideal = np.load(tmp_path / "a" / name), np.load(tmp_path / "ideal" / name)
    assert not np.array_equal(noisy, ideal)
    assert np.median(np.abs(noisy - ideal)[(noisy > 0) & (ideal > 0)]) < 0.01


def test_trial_fn_with_a_wrong_shape_fails_the_scene_with_its_traceback(tmp_path):
    summary = generate_dataset(
        _tiny("num_scenes: 1\n"), tmp_path, workers=1, trial_fn=bad_trial, progress=False
    )
    assert summary.written == 0 and len(summary.failed) == 1
    index, error, tb = summary.failed[0]
    assert index == 0 and "TrialOutputError" in error and "must return" in error
    assert "Traceback" in tb
    assert not (tmp_path / scene_dir_name(0)).exists()
    assert not list(tmp_path.glob(".scene_*"))


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("no_such_key: 1\n", "no_such_key"),
        ("objects_per_scene: -1\n", "objects_per_scene must be >= 1"),
        ("views: {count: -2}\n", "views.count must be >= 0"),
        ("views: {elevation_deg: [80, 10]}\n", "views.elevation_deg must be"),
        ("labels: {box_model: robotiq}\n", "valid: spec, graspnet"),
        ("labels: {friction: 0}\n", "labels.friction must be > 0"),
        ("labels: {approach_clearance: -0.01}\n", "labels.approach_clearance must be a finite"),
        ("image_size: [160]\n", "image_size must be"),
        ("num_scenes: many\n", "datagen config"),
    ],
)
def test_bad_config_errors(text, match):
    with pytest.raises(ScenarioError, match=match):
        _tiny(text)


def test_bad_scenario_and_foreign_dataset_errors(dataset, tmp_path):
    with pytest.raises(ScenarioError, match="does not exist"):
        load_datagen_config(tmp_path / "missing.yaml")
    with pytest.raises(ScenarioError, match="needs at least one camera"):
        generate_dataset(_tiny('scenario_text: "{cameras: []}"\n'), tmp_path / "x", workers=1)
    with pytest.raises(ScenarioError, match="spaceship.*valid: bottle"):
        generate_dataset(_tiny("categories: [spaceship]\n"), tmp_path / "y", workers=1)
    out = tmp_path / "copy"
    shutil.copytree(dataset[0], out)
    with pytest.raises(DatagenError, match="another config"):
        generate_dataset(_tiny("seed: 99\n"), out, workers=1, progress=False)


def test_cli_datagen_summary_and_one_line_errors(tmp_path, capsys):
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(TINY)
    out = tmp_path / "cli"
    args = ["datagen", "--config", str(cfg), "--out", str(out), "--workers", "1", "--quiet"]
    assert datagen_main([*args, "--scenes", "1"]) == 0
    text = capsys.readouterr().out
    assert "1 scenes written, 0 skipped, 0 failed" in text and "views" in text
    assert datagen_main([*args, "--scenes", "1"]) == 0
    assert "0 scenes written, 1 skipped" in capsys.readouterr().out
    cfg.write_text("labels: {box_model: robotiq}\n")
    assert datagen_main(args) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "valid: spec, graspnet" in err
    cfg.write_text(TINY)
    assert datagen_main([*args, "--backend", "dask"]) == 2
    assert "valid: local, ray" in capsys.readouterr().err


def test_register_adds_the_subcommand():
    import argparse

    from station.cli.datagen import register

    parser = argparse.ArgumentParser()
    register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["datagen", "--config", "c.yaml", "--out", "o", "--scenes", "3"])
    assert (args.command, args.scenes, args.backend) == ("datagen", 3, "local")


def test_bench_datagen_reports_scenes_per_minute():
    result = bench_datagen(_tiny("num_scenes: 1\n"), workers=1)
    assert result["scenes"] == 1 and result["failed"] == 0
    assert result["scenes_per_min"] > 0 and result["views_per_scene"] == 2


def test_spec_box_model_is_the_station_gripper():
    from station.datagen.labels import LabelConfig, box_model_of
    from station.trials import TrialConfig

    spec = gripper_spec_of(scene_scenario(_tiny(), 0))
    # Swept over the simulated trial's approach by default, so the labels are executable.
    approach = TrialConfig().protocol.approach_distance
    assert LabelConfig().approach_clearance == approach
    # ... and grown by the margin the trials, the evaluation and the planner share.
    from station.grasp_clearance import APPROACH_MARGIN

    assert box_model_of(LabelConfig(box_model="spec"), spec) == GripperBoxModel.from_spec(
        spec, approach_clearance=approach, padding=APPROACH_MARGIN
    )
    assert (
        box_model_of(LabelConfig(box_model="graspnet", approach_clearance=0.0), spec)
        == GripperBoxModel.graspnet()
    )
    with pytest.raises(ScenarioError, match="approach_clearance must be a finite"):
        box_model_of(LabelConfig(approach_clearance=float("inf")), spec)


def test_simulated_outcomes_are_stored_per_label(tmp_path):
    """simulate_outcomes runs the real trials; the reader returns one bool per label."""
    from perception.dataset import SceneDataset

    cfg = _tiny("simulate_outcomes: true\n")
    cfg.num_scenes = 1
    cfg.objects_per_scene = 1
    cfg.labels.per_object = 4
    summary = generate_dataset(cfg, tmp_path / "ds", workers=1, progress=False)
    assert summary.written == 1
    ds = SceneDataset(tmp_path / "ds")
    total = 0
    for k in range(len(ds.scene(0).objects)):
        labels = ds.labels_of_object(0, k, "world")
        out = ds.outcomes(0, k)
        assert out is not None and out.dtype == bool and out.shape == (len(labels),)
        total += len(labels)
    assert total > 0


def test_trial_config_loads_from_the_datagen_yaml():
    c = load_datagen_config(
        text="{simulate_outcomes: true, trials: {physics: {time_step: 0.002}, "
        "protocol: {close_time: 0.2}}}"
    )
    assert (c.trials.physics.time_step, c.trials.protocol.close_time) == (0.002, 0.2)
    assert c.trials.criteria == TrialConfig().criteria
    with pytest.raises(ScenarioError, match="trials.physics.time_step must be a finite number"):
        load_datagen_config(text="{trials: {physics: {time_step: -1}}}")
