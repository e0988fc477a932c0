"""Point-cloud preparation: plane removal, normals, clusters, crops and invalid depth, on exact
synthetic frames."""

import numpy as np
import pytest
from synthetic_scenes import box_on_table, render

from perception.cloud import CloudConfig, prepare_cloud, project_points, valid_depth_mask
from perception.errors import InvalidParameterError
from perception.frames import RgbdFrame


def _to_W(cloud, p_C):
    return p_C @ cloud.X_WC[:3, :3].T + cloud.X_WC[:3, 3]


@pytest.fixture(scope="module")
def two_boxes():
    return render(
        [box_on_table(-0.06, 0.0, 0.04, 0.04, 0.05), box_on_table(0.07, 0.02, 0.03, 0.05, 0.08)]
    )


def test_table_is_removed_and_foreground_is_the_boxes(two_boxes):
    cloud = prepare_cloud(two_boxes, CloudConfig(voxel_size=0.003))
    assert cloud.plane is not None
    up_C = cloud.X_WC[:3, :3].T @ np.array([0, 0, 1.0])
    assert abs(cloud.plane[:3] @ up_C) > 0.999  # the plane's normal is the world's up
    assert cloud.plane[3] > 0  # the camera on its positive side
    p_W = _to_W(cloud, cloud.points)
    assert p_W[:, 2].min() > 0.005  # nothing of the table is foreground
    assert p_W[:, 2].max() <= 0.08 + 1e-6
    assert len(cloud.scene_points) > 5 * len(cloud.points)  # the table is still in the scene
    # The two boxes are two clusters, and each point's cluster matches the box it lies on.
    labels = set(cloud.clusters.tolist()) - {-1}
    assert len(labels) == 2
    on_right = p_W[:, 0] > 0.0
    for lab in labels:
        members = on_right[cloud.clusters == lab]
        assert members.all() or not members.any()


def test_normals_are_unit_face_the_camera_and_follow_the_faces(two_boxes):
    cloud = prepare_cloud(two_boxes, CloudConfig(voxel_size=0.003))
    n = cloud.normals
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-6)
    assert np.all(np.einsum("ij,ij->i", n, -cloud.points) > 0)  # towards the camera
    # On the boxes' top faces (away from their edges) the normal is the world's up.
    p_W = _to_W(cloud, cloud.points)
    n_W = n @ cloud.X_WC[:3, :3].T
    top = (np.abs(p_W[:, 2] - 0.05) < 1e-3) & (np.abs(p_W[:, 0] + 0.06) < 0.01)
    top &= np.abs(p_W[:, 1]) < 0.01
    assert top.sum() > 5
    assert np.all(n_W[top, 2] > 0.98)


def test_a_pixel_stride_back_projects_every_strideth_pixel(two_boxes):
    cfg = CloudConfig(voxel_size=0.0, remove_plane=False, flying_pixel_threshold=0.0)
    full = prepare_cloud(two_boxes, cfg)
    sub = prepare_cloud(two_boxes, CloudConfig(**{**cfg.__dict__, "pixel_stride": 3}))
    grid = np.zeros(two_boxes.depth.shape, bool)
    grid[::3, ::3] = True
    expect, _ = two_boxes.points_C(two_boxes.valid_depth() & grid)
    np.testing.assert_array_equal(sub.scene_points, expect)
    assert 8 * len(sub.scene_points) < len(full.scene_points) < 10 * len(sub.scene_points)


def test_without_normals_each_point_gets_the_ray_to_the_camera(two_boxes):
    cloud = prepare_cloud(two_boxes, CloudConfig(voxel_size=0.003, normals=False))
    ray = -cloud.points / np.linalg.norm(cloud.points, axis=1, keepdims=True)
    np.testing.assert_allclose(cloud.normals, ray, atol=1e-12)


def test_workspace_crop_and_depth_range(two_boxes):
    cfg = CloudConfig(workspace=[0.0, 0.2, -0.2, 0.2, -0.05, 0.3])
    cloud = prepare_cloud(two_boxes, cfg)
    assert np.all(_to_W(cloud, cloud.scene_points)[:, 0] >= -1e-9)
    assert len(set(cloud.clusters.tolist()) - {-1}) == 1  # only the right box is left
    near = prepare_cloud(two_boxes, CloudConfig(max_depth=0.3))
    assert len(near.scene_points) == 0  # everything is farther than 0.3 m


@pytest.mark.parametrize(
    "depth",
    [np.zeros((40, 50), np.float32), np.full((40, 50), np.nan, np.float32)],
    ids=["all zero", "all NaN"],
)
def test_invalid_frames_give_empty_clouds(depth):
    frame = RgbdFrame(np.zeros((40, 50, 3), np.uint8), depth, np.diag([50.0, 50, 1]), np.eye(4))
    cloud = prepare_cloud(frame)
    assert cloud.points.shape == (0, 3) and cloud.normals.shape == (0, 3)
    assert cloud.scene_points.shape == (0, 3) and cloud.plane is None


def test_flying_pixels_are_dropped_and_edges_of_holes_kept():
    d = np.full((9, 9), 1.0, np.float32)
    d[4, 4] = 1.3  # a lone mixed depth
    d[:, 7:] = 0.0  # a hole
    ok = valid_depth_mask(d, 0.02)
    assert not ok[4, 4]
    assert ok[4, 3] and ok[4, 5]  # its neighbours stay
    assert not ok[:, 7:].any()
    assert valid_depth_mask(d, 0.0)[4, 4]  # 0 turns the filter off


def test_project_points_inverts_back_projection(two_boxes):
    p, px = two_boxes.points_C()
    assert np.array_equal(project_points(p, two_boxes.K), px)
    assert np.array_equal(project_points(np.array([[0, 0, -1.0]]), two_boxes.K), [[-1, -1]])


@pytest.mark.parametrize(
    ("field", "value", "fragment"),
    [
        ("voxel_size", -0.001, "voxel_size must be a finite length >= 0"),
        ("max_depth", 0.05, "max_depth (0.05) must exceed min_depth"),
        ("workspace", [0, 1, 0], "workspace must be [x_min, x_max"),
        ("workspace", [1, 0, 0, 1, 0, 1], "each max > min"),
        ("plane_max_tilt_deg", 120.0, "(0, 90]"),
        ("cluster_min_points", 0, "integer >= 1"),
        ("remove_plane", "yes", "true or false"),
        ("pixel_stride", 0, "pixel_stride must be an integer >= 1"),
        ("normals", 1, "normals must be true or false"),
        ("cluster_method", "kmeans", "one of ['dbscan', 'convex']"),
    ],
)
def test_bad_cloud_config_is_refused(field, value, fragment):
    with pytest.raises(InvalidParameterError) as e:
        CloudConfig(**{field: value})
    assert fragment in str(e.value)


def test_convex_clusters_need_normals():
    with pytest.raises(InvalidParameterError, match='"convex" needs normals'):
        CloudConfig(cluster_method="convex", normals=False)
