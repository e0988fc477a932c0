"""Grasp depth in the station gripper's box model, depths fitted to the support plane, and
level closing axes for low contacts."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from perception.grasps.antipodal import (
    AntipodalSamplerConfig,
    fit_depths_to_plane,
    sample_antipodal_grasps,
)
from perception.grasps.grasp_set import GraspSet
from perception.grasps.gripper import robotiq_2f85
from perception.grasps.gripper_geometry import (
    GRASPNET_BOX_MODEL,
    GripperBoxModel,
    gripper_boxes,
    support_plane_collision,
    tcp_poses,
)

SPEC = robotiq_2f85()
DOWN = np.stack([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]], axis=1)  # x down


def _on_line(centre, depths, R=DOWN, width=0.06) -> GraspSet:
    """Grasps on one closing line through ``centre`` at ``depths`` (t = centre - depth x)."""
    d = np.asarray(depths, dtype=float)
    n = len(d)
    Rs = np.repeat(R[None], n, axis=0)
    return GraspSet(
        rotations=Rs,
        translations=np.asarray(centre) - d[:, None] * R[:, 0],
        widths=np.full(n, width),
        heights=np.full(n, 0.02),
        depths=d,
        scores=np.zeros(n),
        object_ids=np.zeros(n, dtype=np.int64),
        frame="world",
    )


def test_depth_moves_the_spec_fingers_past_the_closing_line():
    g = _on_line([0.0, 0.0, 0.05], [0.01, 0.02, 0.03])
    model = GripperBoxModel.from_spec(SPEC)
    corners = gripper_boxes(g, model).corners()
    tips_z = corners[:, :2, :, 2].min(axis=(1, 2))  # lowest finger corner: the tips
    np.testing.assert_allclose(tips_z, 0.05 - np.array([0.01, 0.02, 0.03]), atol=1e-12)
    # Different physical grasps: every box moved by the depth difference.
    assert np.abs(corners[1] - corners[0]).max() > 0.009
    # The trial's TCP (pad centre) is half a pad length back from the tips.
    X = tcp_poses(g, SPEC)
    np.testing.assert_allclose(X[:, 2, 3], tips_z + 0.5 * SPEC.pad_length, atol=1e-12)
    # graspnetAPI's boxes keep their tips on the closing line (unchanged meaning).
    gn = gripper_boxes(g, GRASPNET_BOX_MODEL).corners()[:, :2, :, 2].min(axis=(1, 2))
    np.testing.assert_allclose(gn, 0.05, atol=1e-12)


def test_padding_and_opening_of_the_box_model():
    g = _on_line([0.0, 0.0, 0.05], [0.01], width=0.04)
    plain = GripperBoxModel.from_spec(SPEC)
    padded = GripperBoxModel.from_spec(SPEC, padding=0.002)
    opened = GripperBoxModel.from_spec(SPEC, open_width=0.085)
    b0, _ = plain.local_boxes(g)
    b1, _ = padded.local_boxes(g)
    np.testing.assert_allclose(b1[:, :, 0] - b0[:, :, 0], -0.002)
    np.testing.assert_allclose(b1[:, :, 1] - b0[:, :, 1], 0.002)
    b2, _ = opened.local_boxes(g)
    assert b2[0, 1, 0, 1] == pytest.approx(0.0425) and b0[0, 1, 0, 1] == pytest.approx(0.02)
    wide = GripperBoxModel.from_spec(SPEC, open_width_margin=0.1)
    assert wide.opening(np.array([0.04]))[0] == pytest.approx(SPEC.max_opening)


def test_fitted_depths_keep_every_box_above_the_plane():
    model = GripperBoxModel.from_spec(SPEC, approach_clearance=0.05, padding=0.002)
    rng = np.random.default_rng(0)
    m = 300
    # Closing axes near level, approaches within 40 degrees of straight down.
    y = rng.normal(size=(m, 3)) * [1, 1, 0.05]
    y /= np.linalg.norm(y, axis=1, keepdims=True)
    down = np.array([0.0, 0.0, -1.0]) + rng.normal(size=(m, 3)) * 0.4
    x = down - np.einsum("kj,kj->k", down, y)[:, None] * y
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    R = np.stack([x, y, np.cross(x, y)], axis=-1)
    centres = np.c_[np.zeros((m, 2)), rng.uniform(0.004, 0.04, m)]
    depths = np.array([0.01, 0.02, 0.03])
    D = fit_depths_to_plane(R, centres, np.full(m, 0.05), 0.02, depths, model, 0.0, 0.004)
    assert D.shape == (m, 3)
    ok = np.isfinite(D)
    assert ok.any() and (~ok).any()
    assert np.all(D[ok] >= 0.004) and np.all(D[ok] <= 0.03)
    rows, cols = np.nonzero(ok)
    g = GraspSet(
        rotations=R[rows],
        translations=centres[rows] - D[ok][:, None] * R[rows, :, 0],
        widths=np.full(len(rows), 0.05),
        heights=np.full(len(rows), 0.02),
        depths=D[ok],
        scores=np.zeros(len(rows)),
        object_ids=np.zeros(len(rows), dtype=np.int64),
        frame="world",
    )
    assert not support_plane_collision(g, model, 0.0).any()
    # Clipped depths are the deepest allowed: 0.1 mm deeper goes through the plane.
    clipped = D[ok] < depths[cols] - 1e-9
    assert clipped.any()
    deeper = g[np.flatnonzero(clipped)]
    deeper = GraspSet(
        rotations=deeper.rotations,
        translations=deeper.translations - 1e-4 * deeper.approaches,
        widths=deeper.widths,
        heights=deeper.heights,
        depths=deeper.depths + 1e-4,
        scores=deeper.scores,
        object_ids=deeper.object_ids,
        frame="world",
    )
    assert support_plane_collision(deeper, model, 0.0).all()
    # No repeats in a row: a depth clipped onto an earlier one is dropped.
    for r in range(m):
        row = D[r][np.isfinite(D[r])]
        assert len(np.unique(row)) == len(row)


@pytest.mark.parametrize("height", [0.015, 0.02])
def test_a_low_box_gets_labels_whose_fingertips_clear_the_plane(height):
    box = trimesh.creation.box((0.08, 0.05, height))
    box.apply_translation((0, 0, height / 2))
    model = GripperBoxModel.from_spec(SPEC, approach_clearance=0.05, padding=0.002)
    base = dict(box_model=model, depths=(0.01, 0.02, 0.03), num_contact_samples=200)
    fitted = AntipodalSamplerConfig(
        **base, fit_depths_to_support=True, min_depth=0.004, level_pairs_below=0.04
    )
    got = sample_antipodal_grasps(box, SPEC, np.random.default_rng(1), fitted)
    assert len(got) >= 5
    assert not support_plane_collision(got, model, 0.0).any()
    # The padding is the clearance: the real boxes stay 2 mm above the table, tips too.
    unpadded = gripper_boxes(got, GripperBoxModel.from_spec(SPEC)).corners()
    assert unpadded[..., 2].min() >= 0.002 - 1e-5
    tips = unpadded[:, :2, :, 2].min(axis=(1, 2))
    assert np.all(tips > 0.0)
    # The same sampling without fitting finds far fewer that clear the table.
    plain = AntipodalSamplerConfig(**base)
    n_plain = len(sample_antipodal_grasps(box, SPEC, np.random.default_rng(1), plain))
    assert 3 * n_plain < len(got)


def test_labels_differing_only_in_depth_are_distinct_and_survive_nms():
    cyl = trimesh.creation.cylinder(radius=0.03, height=0.1, sections=48)
    cyl.apply_translation((0, 0, 0.05))
    model = GripperBoxModel.from_spec(SPEC, approach_clearance=0.05)
    cfg = AntipodalSamplerConfig(
        box_model=model, depths=(0.01, 0.02, 0.03), num_contact_samples=150, plane_z=0.0
    )
    got = sample_antipodal_grasps(cyl, SPEC, np.random.default_rng(2), cfg)
    centre = got.translations + got.depths[:, None] * got.approaches
    key = np.round(np.c_[centre, got.rotations.reshape(-1, 9)], 6)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    shared = np.flatnonzero(counts[inverse.ravel()] > 1)
    assert len(shared) > 0  # some closing lines kept several depths
    tips = gripper_boxes(got[shared], model).corners()[:, 0].mean(axis=1)
    tips_key = np.round(tips, 6)
    assert len(np.unique(tips_key, axis=0)) == len(shared)  # all physically different


def test_nms_compares_fingertips_when_given():
    from perception.grasps.nms import nms_indices

    model = GripperBoxModel.from_spec(SPEC)
    # Same grasp point t, depths 10 mm apart: the tips are 20 mm apart.
    g = _on_line([0.0, 0.0, 0.05], [0.01, 0.02])
    g = GraspSet(
        rotations=g.rotations,
        translations=np.zeros((2, 3)),
        widths=g.widths,
        heights=g.heights,
        depths=g.depths,
        scores=np.array([1.0, 0.5]),
        object_ids=g.object_ids,
        frame="world",
    )
    tips = model.tip_points(g)
    assert np.linalg.norm(tips[1] - tips[0]) == pytest.approx(0.02)
    assert len(nms_indices(g, 0.005)) == 1  # the grasp points coincide
    assert len(nms_indices(g, 0.005, points=tips)) == 2  # the fingers do not
    with pytest.raises(Exception, match="points must have shape"):
        nms_indices(g, 0.005, points=tips[:1])
