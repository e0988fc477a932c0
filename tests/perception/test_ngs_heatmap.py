"""The grasp heatmap model's pieces: targets, peaks, the input's invariance to the camera's
distance, shapes, the loss, and checkpoints that are refused."""

import math

import numpy as np
import pytest
import torch

from perception.detectors.checkpoints import jsonable, load_checkpoint, save_checkpoint
from perception.detectors.ngs.heatmap import (
    GHMNet,
    GHMNetConfig,
    GraspHeatmap,
    ghm_input,
    heatmap_loss,
    heatmap_peaks,
    heatmap_target,
)
from perception.errors import InvalidParameterError
from perception.frames import RgbdFrame
from perception.grasps.grasp_set import GraspSet
from perception.training.ngs_data import visible_label_pixels

K = np.array([[100.0, 0, 40], [0, 100.0, 30], [0, 0, 1]])


def _frame(depth):
    h, w = depth.shape
    rgb = (np.arange(h * w * 3) % 251).astype(np.uint8).reshape(h, w, 3)
    return RgbdFrame(rgb=rgb, depth=depth.astype(np.float32), K=K, X_WC=np.eye(4))


def test_targets_are_one_at_the_labels_and_gaussian_around():
    t = heatmap_target(np.array([[40, 80], [41, 81]]), (120, 160), 4, 1.5)
    assert t.shape == (30, 40) and t[10, 20] == 1.0
    assert t[10, 21] == pytest.approx(math.exp(-1 / (2 * 1.5**2)), rel=1e-6)
    assert t[0, 0] == 0.0 and np.count_nonzero(t == 1.0) == 1  # both fall on one pixel
    assert not heatmap_target(np.zeros((0, 2)), (120, 160), 4, 1.5).any()


def test_peaks_are_best_first_and_apart():
    prob = np.zeros((30, 40), np.float32)
    prob[5, 5], prob[20, 30], prob[20, 32], prob[10, 10] = 0.5, 0.9, 0.8, 0.01
    px, p = heatmap_peaks(prob, 4, 10, min_prob=0.05, min_distance_px=12.0)
    np.testing.assert_array_equal(px, [[82, 122], [22, 22]])  # (20, 32) is 8 px from (20, 30)
    np.testing.assert_allclose(p, [0.9, 0.5])
    px, _ = heatmap_peaks(prob, 4, 10, min_prob=0.05, min_distance_px=4.0)
    assert len(px) == 3
    assert len(heatmap_peaks(prob, 4, 1)[0]) == 1
    # A broad blob gives several centres, each at least the distance from the others.
    yy, xx = np.mgrid[:30, :40]
    blob = np.exp(-((yy - 15.0) ** 2 + (xx - 20.0) ** 2) / (2 * 6.0**2)).astype(np.float32)
    px, p = heatmap_peaks(blob, 4, 50, min_prob=0.3, min_distance_px=12.0)
    assert len(px) > 5 and np.all(np.diff(p) <= 0) and tuple(px[0]) == (62, 82)
    d = np.linalg.norm(px[:, None] - px[None], axis=2) + 1e9 * np.eye(len(px))
    assert d.min() >= 12.0
    # The slow reference: every pixel above min_prob in order, kept when far from all kept.
    ref = []
    rows, cols = np.nonzero(blob >= 0.3)
    for i in np.argsort(-blob[rows, cols], kind="stable"):
        q = np.array([rows[i], cols[i]]) * 4 + 2
        if all(np.linalg.norm(q - r) >= 12.0 for r in ref):
            ref.append(q)
    np.testing.assert_array_equal(px, np.array(ref[:50]))


def test_the_input_ignores_the_cameras_distance_and_marks_invalid_depth():
    rng = np.random.default_rng(0)
    depth = 0.6 + 0.05 * rng.random((60, 80))
    depth[:10, :10] = 0.0
    a = ghm_input(_frame(depth), 2)
    b = ghm_input(_frame(np.where(depth > 0, depth + 0.3, 0.0)), 2)
    assert a.shape == (5, 30, 40)
    torch.testing.assert_close(a, b, rtol=0, atol=1e-5)
    assert not a[4, :5, :5].any() and not a[3, :5, :5].any() and a[4, 10:, 10:].all()


@pytest.mark.parametrize("size", [(30, 41), (64, 64)])
def test_the_network_keeps_the_input_size(size):
    net = GHMNet(GHMNetConfig(widths=[4, 8, 8], downsample=4))
    assert net(torch.zeros(2, 5, *size)).shape == (2, 1, *size)


def test_the_loss_prefers_the_target():
    t = torch.from_numpy(heatmap_target(np.array([[40, 80]]), (120, 160), 4, 1.5))[None, None]
    good = torch.logit(t.clamp(0.01, 0.99))
    flat = torch.full_like(t, -2.0)
    assert heatmap_loss(good, t) < 0.2 * heatmap_loss(flat, t)


def test_visible_label_pixels_skip_hidden_and_reversed_grasps():
    depth = np.full((60, 80), 0.48)
    R_away = np.array([[0, 0, -1.0], [0, 1.0, 0], [1.0, 0, 0]])  # approach x = +z of C
    R_toward = R_away @ np.diag([-1.0, 1.0, -1.0])
    t = np.array([[0.0, 0.0, 0.5], [0.05, 0.0, 0.5], [0.0, 0.0, 0.7]])
    g = GraspSet(
        np.stack([R_away, R_toward, R_away]),
        t,
        np.full(3, 0.04),
        np.full(3, 0.02),
        np.full(3, 0.02),
        np.ones(3),
        np.zeros(3, int),
        "camera",
    )
    # the first: seen; the second approaches the camera; the third lies 22 cm behind the surface
    np.testing.assert_array_equal(visible_label_pixels(g, depth, K), [[30, 40]])


def test_checkpoints_of_another_kind_or_shape_are_refused(tmp_path, tiny_ghm_checkpoint):
    GraspHeatmap.load(str(tiny_ghm_checkpoint))
    tensors, card = load_checkpoint(tiny_ghm_checkpoint, "ghm")
    card = {k: v for k, v in card.items() if k != "format"}
    wide = GHMNet(GHMNetConfig(widths=[4, 16], downsample=4))
    bad = save_checkpoint(tmp_path / "bad.safetensors", wide.state_dict(), card)
    with pytest.raises(InvalidParameterError, match="has shape"):
        GraspHeatmap.load(str(bad))
    ngs = save_checkpoint(tmp_path / "n.safetensors", tensors, {**card, "detector": "ngs"})
    with pytest.raises(InvalidParameterError, match="is for detector 'ngs', not 'ghm'"):
        GraspHeatmap.load(str(ngs))
    with pytest.raises(InvalidParameterError, match="widths must be"):
        GHMNetConfig(widths=[4])
    assert jsonable(GHMNetConfig()) == {"widths": [16, 32, 64, 96], "downsample": 4}
