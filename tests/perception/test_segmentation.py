"""Object segmentation by convex joins: touching objects apart, single objects whole, on exact
synthetic frames (estimated normals, as the pipeline sees them) and on analytic surfaces."""

import numpy as np
import pytest
from synthetic_scenes import box_on_table, render

from perception.cloud import CloudConfig, prepare_cloud, project_points
from perception.errors import InvalidParameterError
from perception.segmentation import SegmentationConfig, segment_convex


def _clouds(boxes, **kw):
    frame = render(boxes, width=480, height=360, **kw)
    base = dict(voxel_size=0.004, cluster=True, normals=True)
    convex = prepare_cloud(frame, CloudConfig(cluster_method="convex", **base))
    dbscan = prepare_cloud(frame, CloudConfig(cluster_method="dbscan", **base))
    px = project_points(convex.points, frame.K)
    truth = frame.labels[px[:, 0], px[:, 1]]
    return convex, dbscan, truth


def _best_segment(labels, truth, obj):
    """(share of the object in its main segment, share of that segment that is the object)."""
    mine = truth == obj
    seg = np.bincount(labels[mine & (labels >= 0)]).argmax()
    both = np.sum(mine & (labels == seg))
    return both / mine.sum(), both / np.sum(labels == seg)


#: A box against a taller, wider one (touching along x = 0), seen from the front left: the
#: taller box's side shows above the lower one's top (a crease) and beside its front (a step).
TOUCHING = [box_on_table(-0.03, 0.0, 0.06, 0.06, 0.04), box_on_table(0.035, 0.0, 0.07, 0.09, 0.09)]
FRONT_LEFT = (-0.25, -0.3, 0.5)


def test_a_box_beside_a_taller_touching_box_is_its_own_segment_where_dbscan_joins_them():
    convex, dbscan, truth = _clouds(TOUCHING, eye=FRONT_LEFT)
    assert set(np.unique(truth)) == {0, 1}
    for obj in (0, 1):
        whole, clean = _best_segment(convex.clusters, truth, obj)
        assert whole > 0.9 and clean > 0.95, (obj, whole, clean)
    # the distance rule sees one object: what this module is for
    assert len(np.unique(dbscan.clusters[dbscan.clusters >= 0])) == 1


def test_a_box_seen_obliquely_is_one_segment_faces_and_edges_together():
    convex, _, truth = _clouds([box_on_table(0.0, 0.0, 0.08, 0.05, 0.06)], eye=(0.2, -0.3, 0.4))
    whole, clean = _best_segment(convex.clusters, truth, 0)
    assert whole > 0.97 and clean == 1.0


def _grid(x0, x1, y0, y1, z, step=0.004):
    x, y = np.meshgrid(np.arange(x0, x1, step), np.arange(y0, y1, step))
    return np.c_[x.ravel(), y.ravel(), np.full(x.size, z)]


def test_a_step_between_parallel_tops_is_cut_and_only_the_step_rule_cuts_it():
    lo, hi = _grid(0.0, 0.05, 0.0, 0.05, 0.04), _grid(0.05, 0.10, 0.0, 0.05, 0.047)
    pts = np.r_[lo, hi]
    up = np.tile([0.0, 0.0, 1.0], (len(pts), 1))
    cfg = SegmentationConfig(radius=0.009)
    labels = segment_convex(pts, up, cfg)
    assert len(np.unique(labels[: len(lo)])) == 1 and len(np.unique(labels[len(lo) :])) == 1
    assert labels[0] != labels[-1]
    off = SegmentationConfig(radius=0.009, step_height=1.0)
    assert len(np.unique(segment_convex(pts, up, off))) == 1


def _sphere_cap(radius, z_max, inside, n=1500):
    """About ``n`` evenly spread points of a sphere of ``radius`` centred at the origin,
    below ``z_max`` (a bowl's inside, normals to the centre) or above it (a dome, normals
    outwards)."""
    k = np.arange(4 * n) + 0.5
    z = 1 - 2 * k / (4 * n)
    r = np.sqrt(1 - z**2)
    phi = np.pi * (1 + 5**0.5) * k
    u = np.c_[r * np.cos(phi), r * np.sin(phi), z]  # a Fibonacci sphere
    p = radius * u
    keep = p[:, 2] < z_max if inside else p[:, 2] > z_max
    return p[keep], (-u if inside else u)[keep]


@pytest.mark.parametrize("inside", [True, False], ids=["bowl inside", "dome"])
def test_a_smoothly_curved_surface_concave_or_convex_is_one_segment(inside):
    p, n = _sphere_cap(0.06, -0.01 if inside else 0.01, inside)
    assert len(p) > 500
    labels = segment_convex(p, n)
    assert np.all(labels == 0)


def test_a_sharp_concave_crease_is_cut_a_convex_edge_kept():
    floor = _grid(0.0, 0.06, 0.0, 0.06, 0.0)
    wall_x = np.arange(0.004, 0.05, 0.004)
    y, z = np.meshgrid(np.arange(0.0, 0.06, 0.004), wall_x)
    wall = np.c_[np.zeros(y.size), y.ravel(), z.ravel()]  # a wall at x = 0 facing +x
    pts = np.r_[floor, wall]
    n = np.r_[np.tile([0, 0, 1.0], (len(floor), 1)), np.tile([1.0, 0, 0], (len(wall), 1))]
    concave = segment_convex(pts, n)
    far_floor = concave[: len(floor)][floor[:, 0] > 0.015]
    high_wall = concave[len(floor) :][wall[:, 2] > 0.015]
    assert len(set(far_floor)) == 1 and len(set(high_wall)) == 1
    assert far_floor[0] != high_wall[0] and far_floor[0] >= 0 and high_wall[0] >= 0
    # the same two faces as a box's outer edge: a wall facing -x below the floor's rim
    n_convex = np.r_[n[: len(floor)], np.tile([-1.0, 0, 0], (len(wall), 1))]
    pts_convex = np.r_[floor, wall * [1, 1, -1]]
    convex = segment_convex(pts_convex, n_convex)
    assert len(np.unique(convex)) == 1


def test_labels_do_not_depend_on_the_point_order():
    convex, _, _ = _clouds(TOUCHING, eye=FRONT_LEFT)
    p, n = convex.points, convex.normals
    perm = np.random.default_rng(3).permutation(len(p))
    a = segment_convex(p, n)
    b = np.empty_like(a)
    b[perm] = segment_convex(p[perm], n[perm])
    assert len(np.unique(a)) >= 2
    assert np.array_equal(a, b)  # the same segments, label for label


def test_small_segments_are_noise_and_an_empty_cloud_has_no_labels():
    lone = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0]])
    up = np.tile([0.0, 0.0, 1.0], (2, 1))
    assert segment_convex(lone, up).tolist() == [-1, -1]
    assert segment_convex(np.zeros((0, 3)), np.zeros((0, 3))).shape == (0,)


@pytest.mark.parametrize(
    "field, value, fragment",
    [
        ("radius", 0.0, "radius must be a positive length"),
        ("join_reach", float("nan"), "join_reach must be a positive length"),
        ("smooth_deg", -1.0, "smooth_deg must be in [0, 180]"),
        ("step_height", -0.01, "step_height must be a positive length"),
        ("step_parallel_deg", 95.0, "step_parallel_deg must be in [0, 90]"),
        ("max_variation", 0.5, "max_variation must be in [0, 1/3]"),
        ("min_points", 0, "min_points must be an integer >= 1"),
    ],
)
def test_bad_segmentation_config_is_refused(field, value, fragment):
    with pytest.raises(InvalidParameterError) as e:
        SegmentationConfig(**{field: value})
    assert fragment in str(e.value)


def test_points_and_normals_of_different_lengths_are_refused():
    with pytest.raises(InvalidParameterError, match="same length"):
        segment_convex(np.zeros((3, 3)), np.zeros((2, 3)))


def test_the_pipelines_scene_reuses_a_convex_clouds_segments(monkeypatch):
    """``station.pipeline.perceive`` with a CloudConfig that already segments ("convex")
    takes the cloud's clusters as its segments instead of segmenting the cloud again."""
    import perception.cloud as cloud_module
    import station.pipeline.selection as selection

    calls = []

    def counted(points, normals, config):
        calls.append(len(points))
        return segment_convex(points, normals, config)

    monkeypatch.setattr(cloud_module, "segment_convex", counted)
    monkeypatch.setattr(selection, "segment_convex", counted)
    frame = render(TOUCHING, width=480, height=360, eye=FRONT_LEFT)
    base = dict(voxel_size=0.004, cluster=True, normals=True)
    scene = selection.perceive(frame, CloudConfig(cluster_method="convex", **base))
    assert len(calls) == 1
    np.testing.assert_array_equal(scene.segments, scene.clusters)
    assert len(np.unique(scene.segments[scene.segments >= 0])) >= 2
    calls.clear()
    scene = selection.perceive(frame, CloudConfig(cluster_method="dbscan", **base))
    assert len(calls) == 1 and scene.segments is not None  # dbscan clusters, then segments
