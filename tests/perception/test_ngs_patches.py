"""The Normalized Grasp Space: depth-adaptive patches against a slow per-sample reference, the
translation and scale invariances as properties, and the exact inverse of the grasp
normalisation."""

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from synthetic_scenes import box_on_table, render

from perception.detectors.ngs.patches import (
    denormalize_grasps,
    extract_patches,
    normalize_grasps,
    patch_sides,
    xyz_map,
)
from perception.errors import InvalidParameterError
from perception.grasps import GraspSet


@pytest.fixture(scope="module")
def frame():
    f = render(
        [box_on_table(0.0, 0.0, 0.04, 0.05, 0.06), box_on_table(0.07, 0.03, 0.03, 0.03, 0.1)]
    )
    d = f.depth.copy()
    d[::7, ::5] = 0.0  # some invalid pixels
    return f.replace(depth=d)


def _centres(frame, n, seed=0):
    p, _ = frame.points_C(frame.labels >= 0)
    return p[np.random.default_rng(seed).choice(len(p), n, replace=False)]


def _slow(frame, centre, w_ref, S):
    """Patch by loops: each sample reads the nearest pixel of its grid position."""
    K = frame.K
    row_c = K[1, 1] * centre[1] / centre[2] + K[1, 2]
    col_c = K[0, 0] * centre[0] / centre[2] + K[0, 2]
    side = w_ref * 0.5 * (K[0, 0] + K[1, 1]) / centre[2]
    out = np.zeros((6, S, S), np.float32)
    for a in range(S):
        for b in range(S):
            r = int(np.rint(row_c + ((a + 0.5) / S - 0.5) * side))
            c = int(np.rint(col_c + ((b + 0.5) / S - 0.5) * side))
            if not (0 <= r < frame.height and 0 <= c < frame.width):
                continue
            z = float(frame.depth[r, c])
            if not z > 0:
                continue
            P = np.array([(c - K[0, 2]) * z / K[0, 0], (r - K[1, 2]) * z / K[1, 1], z])
            out[:3, a, b] = frame.rgb[r, c] / 255.0
            out[3:, a, b] = (P - centre) / w_ref
    return out


def test_patches_match_the_slow_reference(frame):
    centres = _centres(frame, 4)
    w_ref = np.array([0.17, 0.05, 0.34, 0.1])
    patches = extract_patches(frame, centres, w_ref, size=16)
    assert patches.data.shape == (4, 6, 16, 16)
    for i in range(4):
        ref = _slow(frame, centres[i], w_ref[i], 16)
        assert np.allclose(patches.data[i].numpy(), ref, atol=1e-6)
        assert np.array_equal(patches.valid[i].numpy(), np.any(ref != 0, axis=0))


def test_side_follows_equation_1(frame):
    c = _centres(frame, 3)
    p = extract_patches(frame, c, 0.17, size=8)
    F = 0.5 * (frame.K[0, 0] + frame.K[1, 1])
    assert np.allclose(p.sides, 0.17 * F / c[:, 2])
    assert np.allclose(patch_sides(np.array([0.5]), np.array([0.1]), 600.0), [120.0])
    # Twice as far: half the pixels for the same metres.
    assert patch_sides(np.array([1.0]), np.array([0.1]), 600.0)[0] == pytest.approx(60.0)


@settings(max_examples=25, deadline=None)
@given(
    dx=st.floats(-0.3, 0.3),
    dy=st.floats(-0.3, 0.3),
    dz=st.floats(-0.2, 0.5),
    k=st.integers(0, 9),
)
def test_translating_points_and_centre_leaves_the_patch_unchanged(frame, dx, dy, dz, k):
    centre = _centres(frame, 10)[k : k + 1]
    xyz = xyz_map(frame.depth, frame.K)
    base = extract_patches(frame, centre, 0.17, size=32, xyz=xyz)
    delta = np.array([dx, dy, dz], np.float32)
    moved = extract_patches(
        frame,
        centre + delta,
        0.17,
        size=32,
        xyz=xyz + delta,
        pixels=base.pixels,
        sides=base.sides,
    )
    assert np.allclose(moved.data.numpy(), base.data.numpy(), atol=2e-5)


@settings(max_examples=25, deadline=None)
@given(a=st.floats(0.2, 5.0), k=st.integers(0, 9), w=st.floats(0.03, 0.4))
def test_scaling_points_and_w_ref_together_leaves_the_patch_unchanged(frame, a, k, w):
    """Scaling the scene about the camera keeps every pixel's ray: the same pixels, sides,
    and normalised points."""
    centre = _centres(frame, 10)[k : k + 1]
    base = extract_patches(frame, centre, w, size=32)
    scaled_frame = frame.replace(depth=(frame.depth * a).astype(np.float32))
    scaled = extract_patches(scaled_frame, centre * a, w * a, size=32)
    assert np.allclose(scaled.sides, base.sides)
    assert np.array_equal(scaled.valid.numpy(), base.valid.numpy())
    assert np.allclose(scaled.data.numpy(), base.data.numpy(), atol=1e-4)


def test_normalising_grasps_inverts_exactly():
    rng = np.random.default_rng(0)
    n = 20
    X = np.tile(np.eye(4), (n, 1, 1))
    for i in range(n):
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        X[i, :3, :3] = q * np.sign(np.linalg.det(q))
    X[:, :3, 3] = rng.normal(size=(n, 3)) * 0.1 + [0, 0, 0.6]
    g = GraspSet.from_matrices(
        X,
        rng.uniform(0, 0.08, n),
        frame="camera",
        depths=rng.uniform(0.005, 0.03, n),
        heights=0.022,
        scores=rng.random(n),
    )
    centre = np.array([0.01, -0.02, 0.58])
    norm = normalize_grasps(g, centre, 0.17)
    assert np.allclose(norm.translations, (g.translations - centre) / 0.17)
    back = denormalize_grasps(norm, centre, 0.17, heights=g.heights, scores=g.scores)
    assert back.allclose(g, atol=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "fragment"),
    [
        ({"centers": np.array([[0, 0, -1.0]])}, "in front of the camera"),
        ({"centers": np.array([[0, np.nan, 1.0]])}, "finite points"),
        ({"w_ref": 0.0}, "w_ref must be positive"),
        ({"size": 1}, "integer >= 2"),
    ],
)
def test_bad_patch_arguments(frame, kwargs, fragment):
    args = {"centers": _centres(frame, 1), "w_ref": 0.17, "size": 8, **kwargs}
    with pytest.raises(InvalidParameterError, match=fragment):
        extract_patches(frame, args["centers"], args["w_ref"], args["size"])


def test_no_centres_no_patches(frame):
    p = extract_patches(frame, np.zeros((0, 3)), 0.17, size=8)
    assert p.data.shape == (0, 6, 8, 8) and len(p) == 0


def test_given_points_give_the_same_patches_as_the_depth(frame):
    """The two paths of extract_patches (the frame's depth, or a given per-pixel point map)
    agree exactly when the map is the frame's own."""
    centres = _centres(frame, 3)
    a = extract_patches(frame, centres, 0.17, size=16)
    b = extract_patches(frame, centres, 0.17, size=16, xyz=xyz_map(frame.depth, frame.K))
    assert torch.equal(a.data, b.data) and torch.equal(a.valid, b.valid)
