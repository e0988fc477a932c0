"""Grasp evaluation in a settled scenario, a (fake) dataset scene, and the eval CLI."""

from __future__ import annotations

import argparse
import dataclasses
import json
import types

import cv2
import numpy as np
import pytest
import trimesh

from perception.evaluation.metrics import GraspEvalConfig
from perception.grasps.grasp_set import GraspSet
from station.cli.evaluation import register
from station.cli.main import main
from station.evaluation import scenes as eg
from station.scenario import load_scenario

TEXT = (
    "{clutter: {settle_time: 0.3}, simulation_duration: 0.3, "
    "objects: [{category: cuboid}, {category: soda_can}]}"
)
NO_NMS = GraspEvalConfig(apply_nms=False, ap_max_per_object=None)


@pytest.fixture(scope="module")
def scene() -> eg.StationEvalScene:
    s = eg.scene_from_scenario(load_scenario(scenario_text=TEXT))
    assert [o.object_id for o in s.objects] == [0, 1] and s.camera is not None
    assert set(np.unique(s.labels.object_ids)) == {0, 1} and len(s.labels) > 50
    return s


def test_settled_scenario_labels_score_themselves_perfectly(scene):
    # Simulation is tested below with injected and with real trials; here it would take
    # minutes (hundreds of labels).
    # Scored with the scene's own boxes (the station gripper's, the default).
    own = scene.eval_config(apply_nms=False, ap_max_per_object=None)
    assert own.box_model == scene.box_model and own.box_model.depth_sets_tips
    r = eg.evaluate_scene_grasps(scene.labels, scene, own, run_sim=False)
    assert r.rule_success_at[100] == 1.0 and r.coverage_at[100] == 1.0
    assert r.ap > 0.8 and r.collision_rate == 0.0
    assert r.sim_success_at is None
    # Labels live on the objects' posed meshes, above the table.
    for o in scene.objects:
        lab = scene.labels[scene.labels.object_ids == o.object_id]
        centre = lab.translations + lab.depths[:, None] * lab.approaches
        assert (
            np.all(centre[:, 2] > 0) and np.linalg.norm(centre - o.X_WO[:3, 3], axis=1).max() < 0.2
        )


def test_scenario_scene_is_the_scene_job_episode(tmp_path, scene):
    from station.scene_job import run_scene

    scenario = load_scenario(scenario_text=TEXT)
    result = run_scene(scenario, tmp_path, replay=False, show_progress=False)
    for o in scene.objects:
        X = result.report.poses[o.name].GetAsMatrix4()
        np.testing.assert_allclose(o.X_WO, X, atol=1e-9)
    cam = json.loads((tmp_path / "scene_camera_camera.json").read_text())
    np.testing.assert_allclose(scene.camera.X_WC, cam["X_WC"], atol=1e-12)


def test_injected_trials_see_the_kept_world_grasps(scene):
    seen: list[GraspSet] = []

    def trials(target, kept: GraspSet) -> np.ndarray:
        obj = next(o for o in scene.objects if o.name == target.name)
        assert np.all(kept.object_ids == obj.object_id)  # one call per grasped object
        np.testing.assert_array_equal(target.X_WO, obj.X_WO)
        assert len(target.obstacles) == len(scene.objects) - 1
        seen.append(kept)
        return kept.object_ids == 0  # only the cuboid's grasps "succeed"

    r = eg.evaluate_scene_grasps(scene.labels, scene, trial_fn=trials)
    kept = GraspSet.concatenate(seen)
    assert kept.frame == "world" and len(kept) == r.num_kept < len(scene.labels)
    assert all(np.all(np.diff(k.scores) <= 0) for k in seen)  # best first per object
    assert r.sim_success_at[100] == pytest.approx(np.mean(kept.object_ids == 0))
    no = eg.evaluate_scene_grasps(scene.labels, scene, trial_fn=trials, run_sim=False)
    assert no.sim_success_at is None and "--no-sim" in no.unavailable["sim"]

    def broken(target, kept):
        raise eg.TrialsUnavailable("the trial runner is down")

    rb = eg.evaluate_scene_grasps(scene.labels, scene, trial_fn=broken)
    assert rb.sim_success_at is None and rb.unavailable["sim"] == "the trial runner is down"


def test_default_trials_call_run_grasp_trials_per_object(scene, monkeypatch):
    calls = []

    def run_grasp_trials(geometry, X_WO, grasps, *, spec, config, seed, obstacles):
        calls.append((geometry.name, X_WO.GetAsMatrix4(), grasps, len(obstacles), seed))
        return types.SimpleNamespace(success=np.full(len(grasps), geometry.name == "cuboid_0"))

    from station.trials import run as grasp_trial

    monkeypatch.setattr(grasp_trial, "run_grasp_trials", run_grasp_trials)
    lab = scene.labels
    top = GraspSet.concatenate([lab[lab.object_ids == k].top_k(20) for k in (0, 1)])
    r = eg.evaluate_scene_grasps(top, scene, NO_NMS)
    assert sorted(c[0] for c in calls) == ["cuboid_0", "soda_can_0"]
    for name, X, g, n_obstacles, _ in calls:
        obj = next(o for o in scene.objects if o.name == name)
        np.testing.assert_allclose(X, obj.X_WO)
        assert g.frame == "world" and np.all(g.object_ids == obj.object_id)
        assert n_obstacles == 1
    # Every label closes on its own object, so success = "is a cuboid grasp".
    assert r.sim_success_at[100] == pytest.approx(np.mean(top.object_ids == 0))


def test_singulated_object_without_simulation():
    from station.objects.library import make_object

    mug = make_object("mug", "mug_0", np.random.default_rng(2))
    X = np.eye(4)
    X[:3, 3] = [0.5, 0.1, 0.0]
    # graspnetAPI's boxes: the 2F-85's fingers and housing leave this mug few labels (see
    # test_grasp_clearance for the spec boxes on singulated objects).
    s = eg.scene_from_objects([(mug, X)], seed=3, box_model="graspnet")
    assert len(s.objects) == 1 and len(s.labels) > 20 and np.all(s.labels.object_ids == 0)
    r = eg.evaluate_scene_grasps(s.labels, s, NO_NMS, run_sim=False)
    assert r.rule_success_at[100] == 1.0 and r.ap > 0.5
    # Labels are above the table and near the mug.
    c = s.labels.translations + s.labels.depths[:, None] * s.labels.approaches
    assert np.all(c[:, 2] > 0) and np.all(np.linalg.norm(c[:, :2] - [0.5, 0.1], axis=1) < 0.1)
    # Grasps of the wrong object (shifted 10 cm) miss the labels and the mug.
    off = dataclasses.replace(s.labels, translations=s.labels.translations + [0.0, 0.1, 0.0])
    r_off = eg.evaluate_scene_grasps(off, s, NO_NMS, run_sim=False)
    assert r_off.rule_success_at[100] == 0.0 and r_off.ap == 0.0


# ----------------------------------------------------------------------------- dataset


class FakeDataset:
    """A stand-in with the SceneDataset methods the adapter uses: two boxes side by side."""

    def __init__(self):
        self.mesh = trimesh.creation.box((0.04, 0.06, 0.08))
        self.mesh.apply_translation([0, 0, 0.04])
        self.poses = {3: _at([0.5, 0.0, 0.0]), 7: _at([0.5, 0.2, 0.0])}

    def scene(self, i):
        if i != 0:
            raise IndexError(f"scene {i} out of range (1 scene)")
        objs = [
            types.SimpleNamespace(object_id=k, name=f"box_{k}", X_WO=X)
            for k, X in self.poses.items()
        ]
        return types.SimpleNamespace(objects=objs)

    def labels_world(self, i):
        from perception.grasps.antipodal import AntipodalSamplerConfig, sample_antipodal_grasps
        from perception.grasps.gripper import robotiq_2f85

        cfg = AntipodalSamplerConfig(num_contact_samples=100, num_rotations=4)
        sets = [
            sample_antipodal_grasps(
                self.mesh, robotiq_2f85(), np.random.default_rng(k), cfg, object_id=k
            ).transformed(X, "world")
            for k, X in self.poses.items()
        ]
        return GraspSet.concatenate(sets)

    def object_mesh(self, i, object_id):
        return self.mesh


def _at(p) -> np.ndarray:
    X = np.eye(4)
    X[:3, 3] = p
    return X


def test_dataset_scene_through_the_adapter():
    ds = FakeDataset()
    s = eg.scene_from_dataset(ds, 0)
    assert [o.object_id for o in s.objects] == [3, 7] and s.camera is None
    r = eg.evaluate_scene_grasps(s.labels, s, NO_NMS)
    assert r.rule_success_at[100] == 1.0 and r.coverage_at[100] == 1.0 and r.ap > 0.8
    moved = dataclasses.replace(s.labels, translations=s.labels.translations + [0, 0, 0.3])
    assert eg.evaluate_scene_grasps(moved, s, NO_NMS).rule_success_at[100] == 0.0
    with pytest.raises(eg.StationError, match="scene 5"):
        eg.scene_from_dataset(ds, 5)
    ds.labels_world = lambda i: GraspSet.empty("camera")
    with pytest.raises(eg.StationError, match="frame 'world'"):
        eg.scene_from_dataset(ds, 0)


# ----------------------------------------------------------------------------- CLI


def test_cli_scores_a_camera_frame_npy(tmp_path, scene, capsys):
    cam = tmp_path / "scene_camera_camera.json"
    cam.write_text(json.dumps({"X_WC": scene.camera.X_WC.tolist()}))
    grasps = tmp_path / "g.npy"
    scene.labels.transformed(np.linalg.inv(scene.camera.X_WC), "camera").save_npy(grasps)
    out, png = tmp_path / "report.json", tmp_path / "grasps.png"
    argv = ["eval", "grasps", "--grasps", str(grasps), "--frame", "camera"]
    argv += ["--camera-pose", str(cam), "--scenario-text", TEXT, "--json", str(out)]
    assert main([*argv, "--png", str(png), "--no-sim", "--per-grasp"]) == 0
    text = capsys.readouterr().out
    assert "rule success: @10% 100.0%" in text and "--no-sim" in text
    data = json.loads(out.read_text())
    assert data["rule_success_at"]["100"] == 1.0 and data["sim_success_at"] is None
    assert len(data["per_grasp"]["rule_matched"]) == data["num_kept"]
    img = cv2.imread(str(png))[:, :, ::-1]
    green = np.all(img == (40, 200, 60), axis=2) | (
        (img[:, :, 1] > 150) & (img[:, :, 0] < 90) & (img[:, :, 2] < 110)
    )
    assert green.sum() > 200


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--grasps", "missing.npy", "--scenario-text", "{}"], "does not exist"),
        (["--grasps", "G", "--dataset", "D", "--scene", "0", "--scenario-text", "{}"], "not both"),
        (["--grasps", "G", "--dataset", "D"], "go together"),
        (["--grasps", "G", "--dataset", "D", "--scene", "0", "--png", "p.png"], "--png"),
        (["--grasps", "BAD"], "(N, 17)"),
    ],
)
def test_cli_bad_input_is_one_line(tmp_path, capsys, extra, message):
    g = tmp_path / "g.npy"
    GraspSet.empty("world").save_npy(g)
    bad = tmp_path / "bad.npy"
    np.save(bad, np.zeros((3, 5)))
    (tmp_path / "D").mkdir()
    extra = [{"G": str(g), "BAD": str(bad), "D": str(tmp_path / "D")}.get(a, a) for a in extra]
    assert main(["eval", "grasps", *extra]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("pickstation: error:") and message in err


def test_register_plugs_into_the_main_parser():
    from station.cli.main import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    if "eval" not in sub.choices:  # until the integrator wires it
        register(sub)
    args = parser.parse_args(["eval", "grasps", "--grasps", "g.npy", "--no-sim"])
    assert args.func.__name__ == "cmd_eval_grasps" and args.no_sim and args.frame == "world"


def test_a_generated_dataset_scene_scores_its_own_labels(tmp_path):
    """The real pipeline: datagen writes a scene, the reader loads it, the evaluator scores
    the scene's labels against themselves."""
    from perception.dataset import SceneDataset
    from station.datagen import generate_dataset, load_datagen_config

    cfg = load_datagen_config(
        text="num_scenes: 1\nobjects_per_scene: 2\nsettle_time: 1.0\nimage_size: [160, 120]\n"
        "views: {count: 0}\nlabels: {per_object: 12, num_contact_samples: 60, num_rotations: 4,"
        " depths: [0.02], box_model: graspnet}\nseed: 2\n"
    )
    summary = generate_dataset(cfg, tmp_path / "ds", workers=1, progress=False)
    assert summary.written == 1
    ds = SceneDataset(tmp_path / "ds")
    scene = eg.scene_from_dataset(ds, 0)
    labels = ds.labels_world(0)
    assert len(labels) > 0
    report = eg.evaluate_scene_grasps(
        labels, scene, GraspEvalConfig(apply_nms=False), run_sim=False
    )
    assert report.rule_success_at[100] == 1.0 and report.coverage_at[100] == 1.0
    far = labels.transformed(
        np.array([[1, 0, 0, 0.5], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]]), "world"
    )
    miss = eg.evaluate_scene_grasps(far, scene, GraspEvalConfig(apply_nms=False), run_sim=False)
    assert miss.rule_success_at[100] == 0.0


def test_simulated_success_with_the_real_trials():
    """The default trial function runs station.trials.run: labels on a singulated box
    mostly succeed, the same grasps moved 10 cm up into the air all miss."""
    from station.objects.library import make_object

    box = make_object("cuboid", "box", np.random.default_rng(3))
    X = np.eye(4)
    X[:3, 3] = [0.5, 0.0, 0.0]
    scene = eg.scene_from_objects([(box, X)], seed=0)
    cfg = GraspEvalConfig(max_grasps=8)
    good = eg.evaluate_scene_grasps(scene.labels, scene, cfg)
    assert good.sim_success_at is not None and good.sim_success_at[100] >= 0.5
    up = np.eye(4)
    up[2, 3] = 0.1
    air = eg.evaluate_scene_grasps(scene.labels.transformed(up, "world"), scene, cfg)
    assert air.sim_success_at is not None and air.sim_success_at[100] == 0.0
