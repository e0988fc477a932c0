from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import trimesh

from perception.errors import InvalidParameterError
from perception.grasps.antipodal import AntipodalSamplerConfig, sample_antipodal_grasps
from perception.grasps.gripper import robotiq_2f85
from perception.grasps.gripper_geometry import MeshCollisionChecker, support_plane_collision
from perception.grasps.nms import nms
from perception.grasps.quality import GraspQualityConfig, evaluate_grasps, find_contacts

SPEC = robotiq_2f85()
CFG = AntipodalSamplerConfig(friction=0.4, num_contact_samples=150, num_rotations=6)


def assert_at_most_grazing(g, mesh, model, max_depth: float = 0.001) -> None:
    """No point of a dense, independent surface sample lies deeper than max_depth in a box."""
    dense = MeshCollisionChecker(mesh, spacing=0.001, rng=np.random.default_rng(99))
    res = dense.check(g, model)
    assert res.collision.mean() < 0.2
    boxes, _ = model.local_boxes(g)
    for i in np.flatnonzero(res.collision):
        local = (dense.surface_points - g.translations[i]) @ g.rotations[i]
        for lo, hi in boxes[i]:
            inside = np.all((local > lo) & (local < hi), axis=1)
            if inside.any():
                depth = np.minimum(local[inside] - lo, hi - local[inside]).min(axis=1)
                assert depth.max() < max_depth


@pytest.fixture(params=["box_mesh", "cylinder_mesh"])
def mesh(request) -> trimesh.Trimesh:
    return request.getfixturevalue(request.param)


@pytest.mark.parametrize("require_fc", [True, False])
def test_labels_are_antipodal_and_fit(mesh, require_fc):
    # Without the force-closure filter the antipodal test alone must hold the cone bounds.
    cfg = dataclasses.replace(CFG, require_force_closure=require_fc)
    g = sample_antipodal_grasps(mesh, SPEC, np.random.default_rng(0), cfg, object_id=3)
    assert len(g) > 30 and g.frame == "object"
    assert np.all(g.object_ids == 3)
    c = find_contacts(g, mesh)
    assert c.ok.all()
    axis = c.points[:, 1] - c.points[:, 0]
    dist = np.linalg.norm(axis, axis=1)
    axis /= dist[:, None]
    cos_cone = math.cos(math.atan(CFG.friction))
    # Inward normal at the -y contact and the axis towards the other contact ...
    assert np.all(np.einsum("ij,ij->i", c.normals[:, 0], axis) >= cos_cone - 1e-9)
    # ... and at the +y contact, the axis pointing back.
    assert np.all(np.einsum("ij,ij->i", c.normals[:, 1], -axis) >= cos_cone - 1e-9)
    assert np.all(g.widths <= SPEC.max_opening)
    np.testing.assert_allclose(g.widths, dist + CFG.width_margin, atol=1e-9)
    # The closing axis is the contact axis; the closing line's centre, t + depth x, is the
    # contacts' midpoint.
    np.testing.assert_allclose(np.abs(np.einsum("ij,ij->i", g.closing_axes, axis)), 1.0)
    centre = g.translations + g.depths[:, None] * g.approaches
    np.testing.assert_allclose(centre, c.points.mean(axis=1), atol=1e-9)


def test_scores_are_positive_epsilon_and_sorted(mesh):
    g = sample_antipodal_grasps(mesh, SPEC, np.random.default_rng(1), CFG)
    assert np.all(g.scores > 0) and np.all(np.diff(g.scores) <= 0)
    q = evaluate_grasps(g, mesh, GraspQualityConfig(friction=CFG.friction))
    np.testing.assert_allclose(q.epsilon, g.scores, rtol=1e-9)


def test_same_seed_same_labels_other_seed_differs(box_mesh):
    a = sample_antipodal_grasps(box_mesh, SPEC, np.random.default_rng(7), CFG)
    b = sample_antipodal_grasps(box_mesh, SPEC, np.random.default_rng(7), CFG)
    c = sample_antipodal_grasps(box_mesh, SPEC, np.random.default_rng(8), CFG)
    np.testing.assert_array_equal(a.to_graspnet_array(), b.to_graspnet_array())
    assert a.to_graspnet_array().shape != c.to_graspnet_array().shape or not np.array_equal(
        a.to_graspnet_array(), c.to_graspnet_array()
    )


def test_labels_are_collision_free_and_deduplicated(mesh):
    g = sample_antipodal_grasps(mesh, SPEC, np.random.default_rng(2), CFG)
    # An independent, denser surface sample finds at most grazing contact: sampling at
    # 2 mm can miss slivers of the surface, never more than a fraction of a millimetre deep.
    assert_at_most_grazing(g, mesh, CFG.box_model)
    assert not support_plane_collision(g, CFG.box_model).any()
    assert len(nms(g, CFG.nms_translation, CFG.nms_rotation_rad)) == len(g)


def test_support_plane_option_matters(box_mesh):
    free = dataclasses.replace(CFG, check_support_plane=False)
    g = sample_antipodal_grasps(box_mesh, SPEC, np.random.default_rng(3), free)
    assert support_plane_collision(g, free.box_model).any()


def test_friction_widens_the_cone(box_mesh):
    def max_angle(mu):
        cfg = dataclasses.replace(CFG, friction=mu)
        g = sample_antipodal_grasps(box_mesh, SPEC, np.random.default_rng(4), cfg)
        c = find_contacts(g, box_mesh)
        axis = c.points[:, 1] - c.points[:, 0]
        axis /= np.linalg.norm(axis, axis=1, keepdims=True)
        return np.degrees(np.arccos(np.einsum("ij,ij->i", c.normals[:, 0], axis).min()))

    narrow, wide = max_angle(0.1), max_angle(0.6)
    assert narrow <= math.degrees(math.atan(0.1)) + 1e-6
    assert wide > math.degrees(math.atan(0.1)) + 2.0


def test_object_too_wide_gives_empty_set():
    big = trimesh.creation.box((0.2, 0.2, 0.2))
    big.apply_translation([0, 0, 0.1])
    g = sample_antipodal_grasps(big, SPEC, np.random.default_rng(0), CFG)
    assert len(g) == 0 and g.frame == "object"


def test_config_validation():
    with pytest.raises(InvalidParameterError, match="friction"):
        AntipodalSamplerConfig(friction=0.0)
    with pytest.raises(InvalidParameterError, match="num_rotations"):
        AntipodalSamplerConfig(num_rotations=0)
    with pytest.raises(InvalidParameterError, match="depths"):
        AntipodalSamplerConfig(depths=())


def test_spec_box_model_labels_avoid_the_real_housing(box_mesh):
    from perception.grasps.gripper_geometry import GripperBoxModel

    model = GripperBoxModel.from_spec(SPEC)
    cfg = dataclasses.replace(CFG, box_model=model)
    g = sample_antipodal_grasps(box_mesh, SPEC, np.random.default_rng(5), cfg)
    assert len(g) > 10
    assert_at_most_grazing(g, box_mesh, model)
    # The graspnetAPI model is smaller, so it accepts grasps the real housing would not.
    loose = sample_antipodal_grasps(box_mesh, SPEC, np.random.default_rng(5), CFG)
    assert MeshCollisionChecker(box_mesh).check(loose, model).collision.mean() > 0.3


def test_for_gripper_labels_clear_the_real_gripper_over_its_approach(box_mesh):
    from perception.grasps.gripper_geometry import GripperBoxModel

    cfg = AntipodalSamplerConfig.for_gripper(
        SPEC, approach_clearance=0.05, friction=0.4, num_contact_samples=300, num_rotations=6
    )
    swept = GripperBoxModel.from_spec(SPEC, approach_clearance=0.05)
    assert cfg.box_model == swept and cfg.friction == 0.4 and cfg.check_support_plane
    g = sample_antipodal_grasps(box_mesh, SPEC, np.random.default_rng(6), cfg)
    assert len(g) > 10
    assert not support_plane_collision(g, swept).any()
    assert_at_most_grazing(g, box_mesh, swept)
    # Without the sweep (the real gripper at the grasp pose only) some of the labels would
    # start their approach inside the table: the sweep is what drops them.
    at_grasp = dataclasses.replace(cfg, box_model=GripperBoxModel.from_spec(SPEC))
    loose = sample_antipodal_grasps(box_mesh, SPEC, np.random.default_rng(6), at_grasp)
    assert not support_plane_collision(loose, at_grasp.box_model).any()
    assert support_plane_collision(loose, swept).any()
    assert len(g) < len(loose)


def test_for_gripper_validation():
    with pytest.raises(InvalidParameterError, match="approach_clearance"):
        AntipodalSamplerConfig.for_gripper(SPEC, approach_clearance=-0.05)
    with pytest.raises(InvalidParameterError, match="sets box_model from the spec"):
        AntipodalSamplerConfig.for_gripper(SPEC, box_model=None)
    with pytest.raises(InvalidParameterError, match="no field frictoin; valid: .*friction"):
        AntipodalSamplerConfig.for_gripper(SPEC, frictoin=0.3)
    with pytest.raises(InvalidParameterError, match="box_model must be a GripperBoxModel"):
        AntipodalSamplerConfig(box_model="spec")
    assert AntipodalSamplerConfig.for_gripper(SPEC).box_model.approach_clearance == 0.0


def test_scene_filter_drops_before_nms_and_scoring(box_mesh):
    rng_seed = 4
    full = sample_antipodal_grasps(box_mesh, SPEC, np.random.default_rng(rng_seed), CFG)
    seen: list[int] = []

    def upper_half(candidates):
        seen.append(len(candidates))
        return (
            candidates.translations[:, 2] + candidates.depths * candidates.approaches[:, 2] > 0.04
        )

    kept = sample_antipodal_grasps(
        box_mesh, SPEC, np.random.default_rng(rng_seed), CFG, scene_filter=upper_half
    )
    centres = kept.translations + kept.depths[:, None] * kept.approaches
    assert len(kept) > 5 and np.all(centres[:, 2] > 0.04)
    assert seen[0] >= len(full) > len(kept), "the filter saw the candidates before NMS"
    assert np.all(np.diff(kept.scores) <= 0) and np.all(kept.scores > 0)

    none = sample_antipodal_grasps(
        box_mesh,
        SPEC,
        np.random.default_rng(0),
        CFG,
        scene_filter=lambda c: np.zeros(len(c), dtype=bool),
        frame="object",
    )
    assert len(none) == 0 and none.frame == "object"

    with pytest.raises(InvalidParameterError, match="bool mask"):
        sample_antipodal_grasps(
            box_mesh,
            SPEC,
            np.random.default_rng(0),
            CFG,
            scene_filter=lambda c: np.ones(len(c) + 1, dtype=bool),
        )
