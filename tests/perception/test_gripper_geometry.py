from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import trimesh
from grasp_test_helpers import random_grasps
from scipy.spatial.transform import Rotation

from perception.errors import FrameMismatchError, InvalidParameterError
from perception.grasps.grasp_set import GraspSet
from perception.grasps.gripper import robotiq_2f85
from perception.grasps.gripper_geometry import (
    GRASPNET_BOX_MODEL,
    GripperBoxModel,
    MeshCollisionChecker,
    check_mesh,
    check_point_cloud,
    gripper_boxes,
    support_plane_collision,
    tcp_poses,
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
    # The closing line is x = depth; the tips reach ``depth`` further (the grasp's depth is
    # how far the contacts sit in from the fingertips).
    np.testing.assert_allclose(boxes[0, 0, 1, 0], 0.02 + 0.02)
    np.testing.assert_allclose(boxes[0, 0, 0, 0], 0.02 + 0.02 - spec.finger_length)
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


# --------------------------------------------------------------------------- real gripper


def _horizontal_grasp(z: float, width: float = 0.04, depth: float = 0.02) -> GraspSet:
    """Approach along +x of the frame, closing along y, grasp z up: the TCP (t + depth x)
    at height z."""
    return one_grasp(t=(-depth, 0.0, z), width=width, depth=depth)


def _lowest_z(g: GraspSet, model: GripperBoxModel) -> np.ndarray:
    """(N, 3) lowest corner height of each box, from the local bounds (no library code)."""
    boxes, _ = model.local_boxes(g)
    signs = np.array(np.meshgrid([0, 1], [0, 1], [0, 1], indexing="ij")).reshape(3, 8).T
    corners = np.where(signs[None, None] == 0, boxes[:, :, :1], boxes[:, :, 1:])
    world = np.einsum("nij,nbkj->nbki", g.rotations, corners) + g.translations[:, None, None]
    return world[..., 2].min(axis=2)


def test_spec_housing_matches_the_drake_model():
    """The palm is the housing box of station.gripper_model (B z in (0, body_length)),
    seen from the TCP at X_BT: x in (-tcp_offset, -tcp_offset + body_length)."""
    spec = robotiq_2f85()
    g = one_grasp(width=0.05, depth=0.01)
    boxes, closing = GripperBoxModel.from_spec(spec).local_boxes(g)
    # Box bounds relative to the TCP where the trial places it (tcp_poses; g's frame is G).
    boxes = boxes - tcp_poses(g, spec)[0, :3, 3]
    closing = closing - tcp_poses(g, spec)[0, :3, 3]
    X_TB = np.linalg.inv(spec.X_BT())
    # Housing corners in B (SDF: size D W L, centred at z = L / 2) mapped into the TCP frame.
    D, W, L = spec.body_depth, spec.body_width, spec.body_length
    c_B = np.array(
        [[sx * D / 2, sy * W / 2, z] for sx in (-1, 1) for sy in (-1, 1) for z in (0, L)]
    )
    c_T = c_B @ X_TB[:3, :3].T + X_TB[:3, 3]
    np.testing.assert_allclose(boxes[0, 2, 0], c_T.min(axis=0), atol=1e-12)
    np.testing.assert_allclose(boxes[0, 2, 1], c_T.max(axis=0), atol=1e-12)
    # Fingers end at the flange offset + finger length (the tips) and start at the housing.
    np.testing.assert_allclose(boxes[0, 0, 1, 0], spec.fingertip_offset - spec.tcp_offset)
    np.testing.assert_allclose(boxes[0, 0, 0, 0], boxes[0, 2, 1, 0])
    np.testing.assert_allclose(closing[0, :, 0], boxes[0, 0, :, 0])


def test_housing_through_the_table_rejected_by_spec_model_only():
    spec = robotiq_2f85()
    real = GripperBoxModel.from_spec(spec)
    # TCP 2 cm above the table, approach horizontal: the pads (2.2 cm high) clear the table,
    # the 6 cm deep housing behind them reaches 1 cm below it.
    g = _horizontal_grasp(0.02)
    low = _lowest_z(g, real)[0]
    assert low[0] > 0 and low[1] > 0 and low[2] < 0  # fingers above, housing below
    assert support_plane_collision(g, real).tolist() == [True]
    assert support_plane_collision(g, GRASPNET_BOX_MODEL).tolist() == [False]
    assert support_plane_collision(_horizontal_grasp(0.031), real).tolist() == [False]
    # The same with the table as a point cloud (a dense patch of z = 0 points).
    xy = np.stack(np.meshgrid(np.linspace(-0.3, 0.1, 161), np.linspace(-0.1, 0.1, 81)), -1)
    table = np.column_stack([xy.reshape(-1, 2), np.zeros(xy.size // 2)])
    assert check_point_cloud(g, table, real).collision.tolist() == [True]
    assert check_point_cloud(g, table, GRASPNET_BOX_MODEL).collision.tolist() == [False]


def _tilted_up_grasp(height: float, angle: float) -> GraspSet:
    """Approach x tilted up by ``angle`` (from below the horizontal, coming upwards), closing
    along y; the TCP at (0, 0, height)."""
    x = np.array([np.cos(angle), 0.0, np.sin(angle)])
    y = np.array([0.0, 1.0, 0.0])
    R = np.column_stack([x, y, np.cross(x, y)])
    depth = 0.02
    # The TCP (pad centre) sits 2 depth - pad_length / 2 past t (tcp_poses).
    reach = 2 * depth - 0.5 * robotiq_2f85().pad_length
    return one_grasp(R=R, t=np.array([0.0, 0.0, height]) - reach * x, width=0.04, depth=depth)


def test_approach_clearance_catches_a_pre_grasp_pose_in_the_table():
    spec = robotiq_2f85()
    a, clearance = np.radians(30.0), 0.05
    # Lowest point of the housing at the grasp: its back (x = -tcp_offset) bottom edge.
    at_grasp = spec.tcp_offset * np.sin(a) + 0.5 * spec.body_depth * np.cos(a)
    g = _tilted_up_grasp(at_grasp + 0.01, a)  # 1 cm clear at the grasp ...
    # ... but 5 cm back along -x, where the trial starts, 1.5 cm into the table.
    assert clearance * np.sin(a) > 0.01
    at_grasp_model = GripperBoxModel.from_spec(spec)
    swept = GripperBoxModel.from_spec(spec, approach_clearance=clearance)
    assert support_plane_collision(g, at_grasp_model).tolist() == [False]
    assert support_plane_collision(g, swept).tolist() == [True]
    np.testing.assert_allclose(_lowest_z(g, swept)[0, 2], 0.01 - clearance * np.sin(a))
    # Only the approach matters: lower the swept path to just above the table and it passes.
    lifted = _tilted_up_grasp(at_grasp + clearance * np.sin(a) + 1e-4, a)
    assert support_plane_collision(lifted, swept).tolist() == [False]
    assert swept == at_grasp_model.with_approach_clearance(clearance)


def test_approach_clearance_catches_an_object_over_the_approach():
    """A slab hangs 1-3 cm above the housing of a top-down grasp: clear at the grasp, hit
    on the way down from 5 cm above."""
    spec = robotiq_2f85()
    R = np.column_stack([[0, 0, -1.0], [1.0, 0, 0], np.cross([0, 0, -1.0], [1.0, 0, 0])])
    depth = 0.02
    tcp = np.array([0.0, 0.0, 0.05])
    g = one_grasp(R=R, t=tcp + depth * np.array([0, 0, 1.0]), width=0.05, depth=depth)
    top = tcp[2] + spec.tcp_offset  # the housing's flange end
    slab = trimesh.creation.box((0.2, 0.2, 0.02))
    slab.apply_translation([0.0, 0.0, top + 0.02])
    checker = MeshCollisionChecker(slab)
    model0 = GripperBoxModel.from_spec(spec)
    swept = GripperBoxModel.from_spec(spec, approach_clearance=0.05)
    assert checker.collides(g, model0).tolist() == [False]
    assert checker.check(g, model0).collision.tolist() == [False]
    assert checker.collides(g, swept).tolist() == [True]
    res = checker.check(g, swept)
    assert res.collision.tolist() == [True] and res.points_in_collision[0] > 0
    assert not checker.collides(g, GripperBoxModel.from_spec(spec, approach_clearance=0.009))[0]
    # A slab the whole swept palm fits inside is still caught (the buried-box test).
    big = trimesh.creation.box((0.5, 0.5, 0.3))
    big.apply_translation([0.0, 0.0, top + 0.01 + 0.15])
    assert MeshCollisionChecker(big).collides(g, swept).tolist() == [True]


@pytest.mark.parametrize("model", [GRASPNET_BOX_MODEL, GripperBoxModel.from_spec(robotiq_2f85())])
def test_swept_boxes_are_the_union_of_translated_boxes(model):
    """Slow reference: points inside any of many copies of the unswept boxes translated
    back along -x are exactly the points inside the swept boxes; the closing region is the
    grasp pose's; the support-plane test equals 'any copy below the plane'."""
    clearance = 0.05
    swept = model.with_approach_clearance(clearance)
    g = random_grasps(6, seed=3, frame="object")
    g = dataclasses.replace(g, translations=g.translations * 0.1, widths=np.full(6, 0.05))
    steps = np.linspace(0.0, clearance, 201)  # copies 0.25 mm apart, all boxes overlap
    rng = np.random.default_rng(1)
    boxes0, closing0 = model.local_boxes(g)
    for i in range(len(g)):
        # Points around this grasp's swept gripper, in its frame, mapped to the object frame.
        lo = boxes0[i, :, 0].min(axis=0) - [clearance + 0.01, 0.01, 0.01]
        hi = boxes0[i, :, 1].max(axis=0) + 0.01
        local = rng.uniform(lo, hi, (20000, 3))
        pts = local @ g.rotations[i].T + g.translations[i]
        inside_any = np.zeros(len(local), dtype=bool)
        for s in steps:
            shifted = local + [s, 0.0, 0.0]  # a point seen from the copy moved s back
            for b in boxes0[i]:
                inside_any |= np.all((shifted > b[0]) & (shifted < b[1]), axis=1)
        one = g[np.array([i])]
        res = check_point_cloud(one, pts, swept)
        assert 0 < inside_any.sum() < len(local)
        assert res.points_in_collision[0] == inside_any.sum()
        in_closing = np.all((local > closing0[i, 0]) & (local < closing0[i, 1]), axis=1)
        assert res.points_in_closing_region[0] == in_closing.sum()
        # Support plane: the swept gripper reaches below z iff some copy does.
        copies = [
            dataclasses.replace(one, translations=one.translations - s * one.approaches)
            for s in steps
        ]
        lowest = min(_lowest_z(c, model).min() for c in copies)
        for plane_z in (lowest - 1e-4, lowest + 1e-4):
            assert support_plane_collision(one, swept, plane_z)[0] == (lowest < plane_z)


def test_approach_clearance_validation():
    with pytest.raises(InvalidParameterError, match="approach_clearance must be a finite length"):
        GripperBoxModel(approach_clearance=-0.01)
    with pytest.raises(InvalidParameterError, match="approach_clearance"):
        GripperBoxModel.from_spec(robotiq_2f85(), approach_clearance=float("nan"))
    with pytest.raises(InvalidParameterError, match="needs a GripperSpec"):
        GripperBoxModel.from_spec("robotiq_2f85")
    # graspnetAPI's numbers are untouched.
    assert GripperBoxModel.graspnet().approach_clearance == 0.0
    assert GripperBoxModel.graspnet() == GRASPNET_BOX_MODEL
