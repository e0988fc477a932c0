"""One gripper model, opening and margin for labels, evaluation, trials and planning; labels
of low objects and of open meshes; the close-time check of fully opened fingers."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import trimesh

from perception.evaluation.metrics import GraspEvalConfig, scene_collisions
from perception.grasps.gripper import robotiq_2f85, robotiq_2f140
from perception.grasps.gripper_geometry import (
    GripperBoxModel,
    MeshCollisionChecker,
    gripper_boxes,
    support_plane_collision,
)
from station.datagen.labels import LabelConfig, box_model_of, label_object
from station.errors import ScenarioError, StationError
from station.evaluation import scenes as eg
from station.evaluation.box_models import eval_box_model
from station.grasp_clearance import APPROACH_MARGIN, grasp_clearance
from station.objects.geometry import Piece, pose_matrix
from station.objects.library import make_object
from station.objects.mesh_import import mesh_object
from station.trials import TrialConfig, TrialOutcome, run_grasp_trials
from station.trials.closing import check_close_time, min_close_time
from station.trials.config import TrialProtocol

SPEC = robotiq_2f85()
FAST = TrialConfig.of(lift_time=0.1, shake_duration=0.0)  # the same start poses, less to simulate


def _box(height: float, name: str = "low_box"):
    g = make_object("cuboid", name, np.random.default_rng(0))
    return dataclasses.replace(
        g,
        pieces=[Piece("box", (0.08, 0.05, height), pose_matrix(xyz=(0, 0, height / 2)))],
        dimensions={"x": 0.08, "y": 0.05, "z": height},
    )


def test_clearance_numbers_come_from_the_spec_and_the_trial():
    c = grasp_clearance(SPEC)
    assert c.approach_distance == TrialProtocol.approach_distance
    assert c.margin == APPROACH_MARGIN and c.open_width is None
    assert c.max_depth == SPEC.pad_length and 0 < c.min_depth < c.max_depth
    np.testing.assert_allclose(c.opening([0.03, 0.2]), [0.03, SPEC.max_opening])
    assert c.pick_parameters(0.05) == {
        "approach_opening": 0.05,
        "approach_margin": APPROACH_MARGIN,
        "pregrasp_distance": TrialProtocol.approach_distance,
    }
    from planning import PickConfig

    pick = PickConfig(**c.pick_parameters(0.05))  # the planner takes them as they are
    assert (pick.approach_opening, pick.approach_margin) == (0.05, APPROACH_MARGIN)
    wide = grasp_clearance(
        robotiq_2f140(), TrialConfig.of(open_to_max=True, approach_distance=0.08)
    )
    assert wide.open_width == 0.140 and wide.approach_distance == 0.08
    assert wide.pick_parameters(0.05)["approach_opening"] == 0.140
    model = c.box_model(SPEC)
    assert model == GripperBoxModel.from_spec(SPEC, 0.05, padding=APPROACH_MARGIN)
    # Labels (spec) and evaluation use that model.
    assert box_model_of(LabelConfig(), SPEC) == model == eval_box_model("spec", SPEC)
    with pytest.raises(ScenarioError, match="margin must be >= 0"):
        grasp_clearance(SPEC, margin=-0.001)
    with pytest.raises(StationError, match="valid: spec, graspnet"):
        eval_box_model("robotiq", SPEC)


def test_fully_open_fingers_need_a_longer_close():
    widths = np.array([0.06, 0.07])
    assert min_close_time(SPEC, TrialConfig(), widths) == 0.0
    check_close_time(SPEC, TrialConfig(), widths)  # the default: nothing to refuse
    cfg = TrialConfig.of(open_to_max=True)
    need = min_close_time(SPEC, cfg, widths)
    assert need == pytest.approx((SPEC.max_opening - 0.06) / SPEC.max_speed + 0.15)
    with pytest.raises(ScenarioError, match=f"close_time >= {need:.3f} s"):
        check_close_time(SPEC, cfg, widths)
    check_close_time(SPEC, TrialConfig.of(open_to_max=True, close_time=need), widths)
    # run_grasp_trials refuses the combination before simulating anything.
    box = _box(0.05)
    labels = label_object(
        box.collision_surface_mesh(),
        np.eye(4),
        0,
        [],
        SPEC,
        LabelConfig(per_object=2),
        np.random.default_rng(0),
    ).grasps
    assert len(labels) == 2
    with pytest.raises(ScenarioError, match="close_time"):
        run_grasp_trials(box, np.eye(4), labels, SPEC, cfg)


@pytest.mark.parametrize("height", [0.015, 0.018])
def test_a_low_box_gets_labels_whose_fingers_stay_above_the_table(height):
    box = _box(height)
    res = label_object(
        box.collision_surface_mesh(),
        np.eye(4),
        0,
        [],
        SPEC,
        LabelConfig(),
        np.random.default_rng(3),
    )
    g = res.grasps
    assert len(g) >= 5
    # Fingertips (the real boxes, no sweep, no margin) above z = 0 by the margin.
    corners = gripper_boxes(g, GripperBoxModel.from_spec(SPEC)).corners()
    assert corners[:, :2, :, 2].min() >= APPROACH_MARGIN - 1e-5
    assert not support_plane_collision(g, box_model_of(LabelConfig(), SPEC)).any()
    # Depths were fitted below the configured ones.
    assert g.depths.min() < min(LabelConfig().depths)
    r = run_grasp_trials(box, np.eye(4), g[:3], SPEC, FAST)
    assert r.counts()["START_IN_COLLISION"] == 0


@pytest.fixture(scope="module")
def open_l(tmp_path_factory):
    """An L-shaped prism (concave) missing one face: not watertight, so its collision is the
    convex hull."""
    a = trimesh.creation.box((0.08, 0.03, 0.06))
    a.apply_translation((0, 0, 0.03))
    b = trimesh.creation.box((0.03, 0.03, 0.12))
    b.apply_translation((0.025, 0, 0.06))
    m = trimesh.util.concatenate([a, b])
    m.update_faces(np.arange(len(m.faces)) != 0)
    path = tmp_path_factory.mktemp("mesh") / "open_l.obj"
    m.export(path)
    g = mesh_object("open_l", path)
    assert g.dimensions["watertight"] == 0.0
    return g


def test_open_mesh_labels_are_sampled_on_the_simulated_hull(open_l):
    hull = open_l.collision_surface_mesh()
    visual = open_l.surface_mesh()
    l_volume = 0.08 * 0.03 * 0.06 + 0.03 * 0.03 * 0.06  # the L: the base and the post above
    assert hull.volume > 1.2 * l_volume  # the hull, not the L
    np.testing.assert_allclose(hull.volume, visual.convex_hull.volume, rtol=1e-6)
    # The real fingers and housing swept over the approach (the labels keep the margin on
    # top of that), tested by a denser, independently sampled checker.
    model = GripperBoxModel.from_spec(SPEC, approach_clearance=TrialProtocol.approach_distance)
    on_hull = MeshCollisionChecker(hull, spacing=0.001, rng=np.random.default_rng(5))

    def labels(mesh):
        return label_object(mesh, np.eye(4), 0, [], SPEC, LabelConfig(), np.random.default_rng(4))

    from_visual, from_hull = labels(visual).grasps, labels(hull).grasps
    assert len(from_hull) >= 20
    assert on_hull.collides(from_visual, model).any()  # the visual's labels go into the hull
    assert not on_hull.collides(from_hull, model).any()
    r = run_grasp_trials(open_l, np.eye(4), from_hull[:6], SPEC, FAST)
    assert r.counts()["START_IN_COLLISION"] == 0


def test_spec_boxes_report_the_collisions_the_trials_start_in():
    """graspnetAPI-box labels scored with graspnetAPI boxes look collision free; the spec
    boxes (the default) flag every label the trial finds starting in collision."""
    cuboid = make_object("cuboid", "cuboid", np.random.default_rng(2))
    scene = eg.scene_from_objects([(cuboid, np.eye(4))], seed=0, box_model="graspnet")
    labels = scene.labels
    no_nms = {"apply_nms": False, "ap_max_per_object": None}
    gn = eg.evaluate_scene_grasps(labels, scene, GraspEvalConfig(**no_nms), run_sim=False)
    assert gn.collision_rate == 0.0
    spec_cfg = GraspEvalConfig(box_model=eval_box_model("spec", SPEC), **no_nms)
    hit, _ = scene_collisions(labels, scene.eval_scene(), spec_cfg)
    assert 0.2 < hit.mean() < 1.0
    rng = np.random.default_rng(0)
    flagged = rng.choice(np.flatnonzero(hit), size=min(30, int(hit.sum())), replace=False)
    clear = rng.choice(np.flatnonzero(~hit), size=min(4, int((~hit).sum())), replace=False)
    outcomes = run_grasp_trials(cuboid, np.eye(4), labels[flagged], SPEC, FAST).outcomes
    assert np.any(outcomes == TrialOutcome.START_IN_COLLISION)
    clear_out = run_grasp_trials(cuboid, np.eye(4), labels[clear], SPEC, FAST).outcomes
    assert not np.any(clear_out == TrialOutcome.START_IN_COLLISION)
    # The default spec scene: its own labels are collision free with the spec boxes and
    # the trials agree.
    own = eg.scene_from_objects([(cuboid, np.eye(4))], seed=0)
    rep = eg.evaluate_scene_grasps(own.labels, own, own.eval_config(**no_nms), run_sim=False)
    assert rep.collision_rate == 0.0 and len(own.labels) > 10
    pick = rng.choice(len(own.labels), size=6, replace=False)
    r = run_grasp_trials(cuboid, np.eye(4), own.labels[pick], SPEC, FAST)
    assert r.counts()["START_IN_COLLISION"] == 0
