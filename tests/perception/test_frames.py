"""RgbdFrame: checks where it is built, back-projection against a direct projection."""

import numpy as np
import pytest

from perception import InvalidFrameError, RgbdFrame
from perception.frames import depth_to_points

K = np.array([[100.0, 0.0, 31.5], [0.0, 110.0, 23.5], [0.0, 0.0, 1.0]])


def _pose(rng: np.random.Generator) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    X = np.eye(4)
    X[:3, :3] = Rotation.random(random_state=int(rng.integers(2**31))).as_matrix()
    X[:3, 3] = rng.uniform(-1, 1, 3)
    return X


def _frame(rng, depth=None, **kw) -> RgbdFrame:
    h, w = 48, 64
    d = rng.uniform(0.3, 2.0, (h, w)).astype(np.float32) if depth is None else depth
    rgb = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    return RgbdFrame(rgb, d, K, kw.pop("X_WC", _pose(rng)), **kw)


def test_points_project_back_to_their_pixels_and_depths():
    rng = np.random.default_rng(0)
    f = _frame(rng)
    p_W, px = f.points_W()
    assert len(p_W) == f.height * f.width
    X_CW = np.linalg.inv(f.X_WC)
    p_C = p_W @ X_CW[:3, :3].T + X_CW[:3, 3]
    uv = p_C @ K.T
    np.testing.assert_allclose(uv[:, 0] / uv[:, 2], px[:, 1], atol=1e-6)
    np.testing.assert_allclose(uv[:, 1] / uv[:, 2], px[:, 0], atol=1e-6)
    np.testing.assert_allclose(p_C[:, 2], f.depth[px[:, 0], px[:, 1]], rtol=1e-6)


def test_zero_and_nan_depth_are_both_invalid():
    rng = np.random.default_rng(1)
    d = rng.uniform(0.3, 2.0, (48, 64)).astype(np.float32)
    d[0, :10] = 0.0
    d[1, :7] = np.nan
    d[2, :3] = np.inf
    f = _frame(rng, depth=d)
    assert f.valid_depth().sum() == 48 * 64 - 20
    p, px = f.points_C()
    assert len(p) == 48 * 64 - 20 and np.all(np.isfinite(p))
    mask = np.zeros((48, 64), bool)
    mask[0] = True
    assert len(f.points_C(mask)[0]) == 64 - 10


def test_depth_to_points_matches_a_per_pixel_loop():
    rng = np.random.default_rng(2)
    d = rng.uniform(0.0, 1.0, (5, 6)).astype(np.float32)
    d[d < 0.3] = 0.0
    pts, px = depth_to_points(d, K)
    expected = [
        [(c - K[0, 2]) * d[r, c] / K[0, 0], (r - K[1, 2]) * d[r, c] / K[1, 1], d[r, c]]
        for r in range(5)
        for c in range(6)
        if d[r, c] > 0
    ]
    np.testing.assert_allclose(pts, expected, rtol=1e-6)


def test_frames_are_read_only_copies():
    rng = np.random.default_rng(3)
    depth = rng.uniform(0.3, 2.0, (48, 64)).astype(np.float32)
    f = _frame(rng, depth=depth)
    depth[0, 0] = 99.0
    assert f.depth[0, 0] != 99.0
    with pytest.raises(ValueError):
        f.depth[0, 0] = 1.0
    g = f.replace(depth=np.zeros((48, 64), np.float32))
    assert g.valid_depth().sum() == 0 and f.valid_depth().sum() > 0


@pytest.mark.parametrize(
    "change, fragment",
    [
        ({"rgb": np.zeros((48, 64), np.uint8)}, "rgb must be an \\(H, W, 3\\) uint8"),
        ({"rgb": np.zeros((48, 64, 3), np.float32)}, "uint8"),
        ({"depth": np.zeros((10, 10), np.float32)}, "depth must be \\(H, W\\)"),
        ({"K": np.eye(2)}, "K must be finite 3x3"),
        ({"K": np.diag([0.0, 1.0, 1.0])}, "fx, fy > 0"),
        ({"X_WC": np.full((4, 4), np.nan)}, "finite 4x4"),
        ({"X_WC": np.diag([1.0, 1.0, -1.0, 1.0])}, "orthonormal, det \\+1"),
        ({"camera": ""}, "non-empty name"),
        ({"labels": np.zeros((48, 64), np.float32)}, "integer image"),
    ],
)
def test_bad_frames_say_what_is_valid(change, fragment):
    f = _frame(np.random.default_rng(4))
    with pytest.raises(InvalidFrameError, match=fragment):
        f.replace(**change)
