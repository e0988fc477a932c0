from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import trimesh
from grasp_test_helpers import random_grasps
from scipy.spatial.transform import Rotation

from perception.errors import FrameMismatchError, InvalidParameterError
from perception.grasp_set import GraspSet
from perception.gripper import robotiq_2f85
from perception.gripper_geometry import (
    GRASPNET_BOX_MODEL,
    GripperBoxModel,
    MeshCollisionChecker,
    check_mesh,
    check_point_cloud,
    gripper_boxes,
    support_plane_collision,
)


def one_grasp(R=None, t=(0.0, 0.0, 0.0), width=0.04, depth=0.02, frame="object") -> GraspSet:
    R = np.eye(3) if R is None else R
    return GraspSet(
        np.asarray(R)[None], np.asarray(t, float)[None], [width], [0.02], [depth], [1.0], [0], frame
    )


def test_graspnet_boxes_in_grasp_frame():
    boxes, closing = GRASPNET_BOX_MODEL.local_boxes(one_grasp(width=0.04, depth=0.03))
    np.testing.assert_allclose(boxes[0, 0], [[-0.02, -0.03, -0.01], [0.03, -0.02, 0.01]])
    np.testing.assert_allclose(boxes[0, 1], [[-0.02, 0.02, -0.01], [0.03, 0.03, 0.01]])
    np.testing.assert_allclose(boxes[0, 2], [[-0.03, -0.03, -0.01], [-0.02, 0.03, 0.01]])
    np.testing.assert_allclose(closing[0], [[-0.02, -0.02, -0.01], [0.03, 0.02, 0.01]])


def test_spec_model_uses_pad_and_finger_sizes():
    spec = robotiq_2f85()
    m = GripperBoxModel.from_spec(spec)
    boxes, _ = m.local_boxes(one_grasp(width=0.05, depth=0.02))
    size = boxes[0, :, 1] - boxes[0, :, 0]
    np.testing.assert_allclose(
        size[0], [spec.finger_length, spec.finger_thickness + spec.pad_thickness, spec.pad_width]
    )
    np.testing.assert_allclose(size[2], [spec.body_length, spec.body_width, spec.body_depth])
    # The pad centre is on the closing line x = depth: the tips reach half a pad further.
    np.testing.assert_allclose(boxes[0, 0, 1, 0], 0.02 + 0.5 * spec.pad_length)
    np.testing.assert_allclose(boxes[0, 0, 0, 0], 0.02 + 0.5 * spec.pad_length - spec.finger_length)
    with pytest.raises(InvalidParameterError, match="exactly one"):
        GripperBoxModel(depth_base=0.02, finger_length=0.05)
    with pytest.raises(InvalidParameterError, match="positive"):
        GripperBoxModel(finger_width=-1.0)


def test_point_cloud_classification_and_rigid_invariance():
    g = one_grasp(width=0.04, depth=0.02)
    pts = np.array(
        [
            [0.0, -0.025, 0.0],  # left finger
            [0.01, 0.028, 0.005],  # right finger
            [-0.025, 0.0, 0.0],  # palm
            [0.0, 0.0, 0.0],  # between the fingers
            [0.015, 0.01, -0.009],  # between the fingers
            [0.03, 0.0, 0.0],  # beyond the fingertips
            [0.0, 0.0, 0.02],  # above the fingers (z > h/2)
            [np.nan, 0.0, 0.0],  # invalid depth
        ]
    )
    res = check_point_cloud(g, pts)
    assert res.collision.tolist() == [True]
    assert res.points_in_collision.tolist() == [3]
    assert res.points_in_closing_region.tolist() == [2]
    assert not check_point_cloud(g, pts[3:]).collision[0]
    # Moving the grasp and the points together changes nothing.
    R = Rotation.from_euler("zyx", [0.4, -1.1, 2.0]).as_matrix()
    p = np.array([0.3, -0.1, 0.7])
    moved = check_point_cloud(one_grasp(R=R, t=p), pts @ R.T + p)
    assert moved.points_in_collision.tolist() == [3]
    assert moved.points_in_closing_region.tolist() == [2]
    with pytest.raises(FrameMismatchError):
        check_point_cloud(g, pts, points_frame="camera")
    assert check_point_cloud(g, pts, min_collision_points=4).collision.tolist() == [False]


def test_point_cloud_matches_per_grasp_loop():
    g = random_grasps(40, seed=7)
    g = dataclasses.replace(g, translations=g.translations * 0.1)
    rng = np.random.default_rng(0)
    pts = rng.uniform(-0.06, 0.06, (2000, 3))
    res = check_point_cloud(g, pts)
    boxes, closing = GRASPNET_BOX_MODEL.local_boxes(g)
    for i in range(len(g)):
        local = (pts - g.translations[i]) @ g.rotations[i]
        inside = [np.all((local > b[0]) & (local < b[1]), axis=1) for b in boxes[i]]
        assert res.points_in_collision[i] == np.sum(np.any(inside, axis=0))
        assert res.points_in_closing_region[i] == np.sum(
            np.all((local > closing[i, 0]) & (local < closing[i, 1]), axis=1)
        )
    assert res.collision.any()
    strict = check_point_cloud(g, pts, min_collision_points=20).collision
    assert strict.any() and not strict.all()
    assert res.points_in_closing_region.max() > 0


def test_boxes_corners_in_frame():
    R = Rotation.from_euler("xyz", [0.2, 0.3, 0.4]).as_matrix()
    g = one_grasp(R=R, t=(0.1, 0.2, 0.3), width=0.05, depth=0.03)
    boxes = gripper_boxes(g)
    corners = boxes.corners()
    assert corners.shape == (1, 3, 8, 3)
    # Corners mapped back to the grasp frame are the local box corners.
    local = (corners[0, 0] - g.translations[0]) @ R
    lo, hi = GRASPNET_BOX_MODEL.local_boxes(g)[0][0, 0]
    np.testing.assert_allclose(local.min(axis=0), lo, atol=1e-12)
    np.testing.assert_allclose(local.max(axis=0), hi, atol=1e-12)


def _top_down_grasp(x, y, z, width, depth=0.02):
    # Approach -z (from above), closing along world x.
    R = np.column_stack([[0, 0, -1.0], [1.0, 0, 0], np.cross([0, 0, -1.0], [1.0, 0, 0])])
    return one_grasp(R=R, t=(x, y, z), width=width, depth=depth)


def test_mesh_collision(box_mesh):
    checker = MeshCollisionChecker(box_mesh, spacing=0.002)
    # Box is 4 cm along x; top face at z = 0.08. Grasp point 1 cm below the top.
    ok = checker.check(_top_down_grasp(0, 0, 0.07, width=0.06))
    assert not ok.collision[0] and ok.points_in_closing_region[0] > 0
    narrow = checker.check(_top_down_grasp(0, 0, 0.07, width=0.03))
    assert narrow.collision[0] and narrow.points_in_collision[0] > 0
    # Palm pushed into the top face.
    deep = checker.check(_top_down_grasp(0, 0, 0.07, width=0.06, depth=0.04))
    assert not deep.collision[0]
    too_deep = checker.check(_top_down_grasp(0, 0, 0.05, width=0.06, depth=0.01))
    assert too_deep.collision[0]
    # Same answers via the one-shot helper.
    assert check_mesh(_top_down_grasp(0, 0, 0.07, width=0.03), box_mesh).collision[0]


def test_gripper_buried_in_mesh_collides():
    big = trimesh.creation.box((0.3, 0.3, 0.3))
    g = one_grasp(width=0.02)
    checker = MeshCollisionChecker(big)
    res = checker.check(g)
    assert res.points_in_collision[0] == 0  # no surface sample inside the small boxes...
    assert res.collision[0]  # ...but the boxes are inside the object
    assert checker.collides(g).tolist() == [True]


def test_fast_collides_matches_full_check(box_mesh):
    g = random_grasps(400, seed=11)
    g = dataclasses.replace(g, translations=g.translations * 0.3 + [0.0, 0.0, 0.04])
    checker = MeshCollisionChecker(box_mesh)
    full = checker.check(g).collision
    np.testing.assert_array_equal(checker.collides(g), full)
    assert full.any() and not full.all()


def test_support_plane():
    above = _top_down_grasp(0, 0, 0.05, width=0.06)
    low = _top_down_grasp(0, 0, 0.005, width=0.06)  # fingertips 1.5 cm below z = 0
    side = one_grasp(t=(0.0, 0.0, 0.011))  # horizontal approach, finger height 2 cm
    res = support_plane_collision(GraspSet.concatenate([above, low, side]))
    assert res.tolist() == [False, True, False]
    assert support_plane_collision(side, plane_z=0.02).tolist() == [True]
