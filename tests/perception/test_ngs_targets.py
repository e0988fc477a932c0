"""NGS training targets, losses and decoding: a label on an anchor becomes one positive theta
bin and one positive anchor, and outputs equal to the targets decode back to the label."""

import numpy as np
import torch

from perception.detectors.ngs.network import ANCHORS, NGSNet, NGSNetConfig, NGSOutput
from perception.detectors.ngs.patches import denormalize_grasps, normalize_grasps
from perception.detectors.ngs.rotations import euler_to_matrix, initial_anchors, theta_bin
from perception.detectors.ngs.targets import (
    LABEL_RADIUS,
    decode,
    focal_loss,
    ngs_loss,
    patch_targets,
)
from perception.grasps import GraspSet

GAMMAS = initial_anchors()
BETAS = initial_anchors()


def _label(theta, ia, ib, t, width=0.05, depth=0.018):
    X = np.eye(4)
    X[:3, :3] = euler_to_matrix(theta, GAMMAS[ia], BETAS[ib])
    X[:3, 3] = t
    return GraspSet.from_matrices(X[None], width, frame="camera", depths=depth)


def _outputs_from(tg):
    big = 12.0
    anchor = torch.where(tg.anchor_pos > 0, big, -big)
    theta = torch.where(tg.theta_pos > 0, big, -big)
    return NGSOutput(theta, tg.theta_offset, tg.width, tg.depth, anchor, tg.center_offset)


def test_a_label_on_an_anchor_gives_one_positive_and_decodes_back():
    centre, w_ref = np.array([0.02, -0.01, 0.6]), 0.17
    label = _label(0.4, 2, 5, centre + [0.004, -0.003, 0.002])
    tg = patch_targets([normalize_grasps(label, centre, w_ref)], GAMMAS, BETAS)
    k, _ = theta_bin(np.array([0.4]))
    assert tg.theta_pos[0].nonzero().flatten().tolist() == [int(k[0])]
    assert tg.anchor_pos[0].nonzero().flatten().tolist() == [2 + 7 * 5]
    got = decode(_outputs_from(tg), centre[None], np.array([w_ref]), GAMMAS, BETAS, per_patch=1)
    assert got.allclose(
        denormalize_grasps(
            normalize_grasps(label, centre, w_ref), centre, w_ref, scores=got.scores
        ),
        atol=1e-6,
    )
    assert got.scores[0] > 0.99


def test_labels_far_from_the_centre_or_facing_the_camera_are_not_the_patchs():
    centre, w_ref = np.array([0.0, 0.0, 0.6]), 0.17
    far = _label(0.0, 3, 3, centre + [LABEL_RADIUS * w_ref * 1.2, 0, 0])
    X = far.as_matrices()[0].copy()
    X[:3, 3] = centre
    X[:3, :3] = X[:3, :3] @ np.diag([-1.0, 1.0, -1.0])  # approach towards the camera
    facing = GraspSet.from_matrices(X[None], 0.05, frame="camera")
    tg = patch_targets(
        [normalize_grasps(far, centre, w_ref), normalize_grasps(facing, centre, w_ref)],
        GAMMAS,
        BETAS,
    )
    assert not tg.has_label.any()
    assert tg.anchor_pos.sum() == 0 and tg.theta_pos.sum() == 0


def test_symmetric_label_gives_the_same_targets():
    centre, w_ref = np.array([0.0, 0.0, 0.6]), 0.17
    a = _label(0.3, 1, 4, centre)
    R = a.rotations[0] @ np.diag([1.0, -1.0, -1.0])  # the same grasp turned by pi
    b = GraspSet(
        R[None], a.translations, a.widths, a.heights, a.depths, a.scores, a.object_ids, "camera"
    )
    ta = patch_targets([normalize_grasps(a, centre, w_ref)], GAMMAS, BETAS)
    tb = patch_targets([normalize_grasps(b, centre, w_ref)], GAMMAS, BETAS)
    assert torch.equal(ta.anchor_pos, tb.anchor_pos) and torch.equal(ta.theta_pos, tb.theta_pos)


def test_focal_loss_is_small_when_right_and_large_when_wrong():
    t = torch.tensor([[1.0, 0.0, 0.0]])
    right = focal_loss(torch.tensor([[8.0, -8.0, -8.0]]), t, 0.5)
    wrong = focal_loss(torch.tensor([[-8.0, 8.0, 8.0]]), t, 0.5)
    assert right < 1e-3 < 1.0 < wrong


def test_loss_backpropagates_through_the_network():
    torch.manual_seed(0)
    net = NGSNet(NGSNetConfig(stem=8, widths=[8, 16, 16, 32], head=32)).train()
    centre, w_ref = np.array([0.0, 0.0, 0.6]), 0.17
    labels = [
        normalize_grasps(_label(0.1 * i, i % 7, (2 * i) % 7, centre), centre, w_ref)
        for i in range(4)
    ]
    tg = patch_targets(labels, GAMMAS, BETAS)
    out = net(torch.randn(4, 6, 64, 64), theta_bin=tg.theta_bin)
    terms = ngs_loss(out, tg)
    assert set(terms) == {
        "theta_cls",
        "theta_reg",
        "width",
        "depth",
        "anchor_cls",
        "offset",
        "total",
    }
    terms["total"].backward()
    assert all(torch.isfinite(v) for v in terms.values())
    assert out.anchor_logits.shape == (4, ANCHORS)
