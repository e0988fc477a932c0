"""GPNet's grasp parameterization and training targets: round trips from label grasps to
(contact, anchor, offset, pitch) and back, pruning of anchors outside the object, and the
confidence labels."""

import math

import numpy as np
import pytest
import torch

from perception.detectors.gpnet.anchors import anchor_reach, grid_anchors
from perception.detectors.gpnet.config import GPNetConfig
from perception.detectors.gpnet.encoding import grasps_from, pitch_of, rotations_from
from perception.detectors.gpnet.network import GPNet
from perception.detectors.gpnet.targets import (
    Labels,
    confidence_labels,
    label_contacts,
    nearest_anchor,
    proposal_targets,
)
from perception.errors import InvalidParameterError

HALF = np.array([0.03, 0.05, 0.04])  # a box's half extents [m], centred at the origin


def _random_rotations(rng, n):
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=1,
    )


def test_a_grasp_goes_to_contact_centre_pitch_and_back():
    rng = np.random.default_rng(0)
    R = _random_rotations(rng, 200)
    R[:5, :, 1] = [0, 0, 1.0]  # vertical closing axes: the reference falls back to x
    R[:5, :, 0] = [[np.cos(a), np.sin(a), 0] for a in rng.uniform(0, 2 * np.pi, 5)]
    R[:5, :, 2] = np.cross(R[:5, :, 0], R[:5, :, 1])
    x = rng.uniform(-0.1, 0.1, size=(200, 3))
    half = rng.uniform(0.005, 0.04, size=200)
    c1 = x - half[:, None] * R[:, :, 1]  # the jaw on -y
    phi = pitch_of(R)
    assert np.all(np.abs(phi) <= np.pi)
    np.testing.assert_allclose(rotations_from(c1, x, phi), R, atol=1e-9)
    Rg, t, w = grasps_from(c1, x, phi, depth=0.02, clearance=0.01, max_width=0.085)
    np.testing.assert_allclose(t + 0.02 * Rg[:, :, 0], x, atol=1e-12)  # closing centre
    np.testing.assert_allclose(w, np.minimum(2 * half + 0.01, 0.085))
    with pytest.raises(InvalidParameterError, match="centre away"):
        rotations_from(x[:1], x[:1], phi[:1])


def _box_cloud(rng, n_face=300):
    """Points on the box's visible faces (+x, +y, +z), as one view sees them."""
    pts = []
    for axis in range(3):
        p = rng.uniform(-HALF, HALF, size=(n_face, 3))
        p[:, axis] = HALF[axis]
        pts.append(p)
    return np.concatenate(pts)


def _labels_across_x(rng, n=40):
    """Grasps closing along W's x through the box, centres inside it, random pitch."""
    centres = np.c_[np.zeros(n), rng.uniform(-0.04, 0.04, n), rng.uniform(-0.03, 0.03, n)]
    y = np.tile([1.0, 0, 0], (n, 1))
    contacts = centres - 0.03 * y  # on the hidden -x face; rotations_from needs any contact
    R = rotations_from(contacts, centres, rng.uniform(-np.pi, np.pi, n))
    success = np.arange(n) % 2 == 0
    return Labels(centres, R, np.full(n, 0.07), success)


def test_label_contacts_are_the_visible_points_on_each_closing_line():
    rng = np.random.default_rng(1)
    labels = _labels_across_x(rng)
    exact = labels.centres + [0.03, 0, 0]  # where each line leaves the +x face
    pts = np.concatenate([_box_cloud(rng), exact])
    pairs = label_contacts(pts, labels, tol=0.003)
    n0 = len(pts) - len(labels)
    for k in range(len(labels)):
        mine = pairs.point[pairs.label == k]
        assert n0 + k in mine  # its exact contact
        v = pts[mine] - labels.centres[k]
        assert np.all(np.linalg.norm(v[:, 1:], axis=1) <= 0.003 + 1e-12)
    # the contact is on +x: its rotation is the label's turned half a turn about approach
    sel = pairs.point == n0
    np.testing.assert_allclose(pairs.rotations[sel][0][:, 1], [-1.0, 0, 0], atol=1e-12)


def test_proposal_targets_recover_each_label_and_prune_outside_anchors():
    rng = np.random.default_rng(2)
    labels = _labels_across_x(rng)
    exact = labels.centres + [0.03, 0, 0]
    pts = np.concatenate([_box_cloud(rng), exact])
    n0 = len(pts) - len(labels)
    r, b = 10, 0.22
    anchors = grid_anchors(r, b).double().numpy()
    inside = np.all(np.abs(anchors) < HALF, axis=1)
    reach = anchor_reach(0.0425, r, b)
    t = proposal_targets(
        pts, labels, anchors, inside, resolution=r, side=b, reach=reach, tol=0.003,
        negatives=200, rng=rng,
    )  # fmt: skip
    pos = t.positive
    assert pos.sum() > 0 and (~pos).sum() == 200
    assert inside[t.anchor].all()  # no proposal at an anchor outside the object
    assert np.all(np.linalg.norm(anchors[t.anchor] - pts[t.contact], axis=1) <= reach)
    keys = set(zip(t.contact[pos].tolist(), t.anchor[pos].tolist(), strict=True))
    assert not keys & set(zip(t.contact[~pos].tolist(), t.anchor[~pos].tolist(), strict=True))
    # each exact contact's proposal decodes to the centre and (jaw-swapped) rotation of the
    # label it was made from, and holds the pitch of every label sharing it (equation 5's K)
    flip = np.diag([1.0, -1, -1])
    for k in range(len(labels)):
        aj = nearest_anchor(labels.centres[k : k + 1], r, b)[0]
        rows = np.flatnonzero(pos & (t.contact == n0 + k) & (t.anchor == aj))
        assert len(rows) == 1
        i = rows[0]
        j = t.label[i]
        centre = anchors[aj] + t.offset[i]
        np.testing.assert_allclose(centre, labels.centres[j], atol=1e-12)
        R = rotations_from(pts[n0 + k][None], centre[None], t.phis[i, :1])[0]
        if j == k:
            np.testing.assert_allclose(R, labels.rotations[k] @ flip, atol=1e-9)
        phi_k = pitch_of((labels.rotations[k] @ flip)[None])[0]
        assert np.any(np.isclose(t.phis[i][t.phi_mask[i]], phi_k, atol=1e-9))
    # with every anchor outside the object there is nothing to learn
    none = proposal_targets(
        pts, labels, anchors, np.zeros(len(anchors), bool), resolution=r, side=b,
        reach=reach, tol=0.003, negatives=50, rng=rng,
    )  # fmt: skip
    assert len(none) == 0


def test_confidence_labels_follow_the_nearest_label_and_its_trial():
    rng = np.random.default_rng(3)
    labels = _labels_across_x(rng, 4)  # labels 0 and 2 succeeded
    flip = np.diag([1.0, -1, -1])
    c = labels.centres[[0, 1, 2, 0]].copy()
    R = labels.rotations[[0, 1, 2, 0]].copy()
    R[2] = R[2] @ flip  # the jaw swap is the same grasp
    c[3] += [0.0, 0.0, 0.5]  # far from every label
    got = confidence_labels(c, R, labels)
    assert got.tolist() == [True, False, True, False]
    turned = R[:1] @ np.array(
        [[1, 0, 0], [0, math.cos(0.7), -math.sin(0.7)], [0, math.sin(0.7), math.cos(0.7)]]
    )
    assert confidence_labels(c[:1], turned, labels).tolist() == [False]  # 40 deg off


def test_the_network_gives_one_output_per_proposal_whatever_the_chunking(monkeypatch):
    import perception.detectors.gpnet.network as network

    torch.manual_seed(0)
    net = GPNet(GPNetConfig(resolution=5)).eval()
    xyz = torch.tensor(_box_cloud(np.random.default_rng(4), 120)[None], dtype=torch.float32)
    with torch.no_grad():
        cf = net.cloud_features(xyz)
        assert cf.f.shape == (1, 360, 64) and cf.near.shape == (1, 360, 128)
        ci, ai = torch.tensor([0, 5, 9, 200]), torch.tensor([62, 3, 124, 0])
        b = torch.zeros_like(ci)
        v, centre, cs = net.proposal_heads(cf, b, ci, ai)
        assert v.shape == (4,) and centre.shape == (4, 3) and cs.shape == (4, 2)
        np.testing.assert_allclose(cs.norm(dim=1).numpy(), 1.0, atol=1e-6)
        step = net.config.cell
        assert torch.all((centre - net.anchors[ai]).abs() <= step + 1e-6)
        monkeypatch.setattr(network, "CHUNK", 1)
        v1, c1, s1 = net.proposal_heads(cf, b, ci, ai)
        conf = net.confidence_logits(cf, b, ci, centre, cs)
    torch.testing.assert_close(v1, v)
    torch.testing.assert_close(c1, centre)
    assert conf.shape == (4,)
    with pytest.raises(InvalidParameterError, match=r"\(B, N, 3\)"):
        net.cloud_features(torch.zeros(5, 3))


def _pooled_reference(net, xyz, b, c, x):
    """Equation 3's neighbourhood and the max-pool, one proposal at a time, from scratch:
    the points within epsilon of the contact (lowest index first, at most ``candidates``),
    the members of the neighbourhood, resampled evenly to ``neighbourhood_points``."""
    cfg = net.config
    pts = xyz[b]
    p = pts[c]
    d = (pts - p).norm(dim=1)
    cand = torch.nonzero(d <= cfg.epsilon)[:, 0][: cfg.candidates]
    u = (p - x) / (p - x).norm().clamp_min(1e-9)
    v = pts[cand] - p
    dv = v.norm(dim=1)
    cos = (v @ u) / dv.clamp_min(1e-12)
    members = cand[dv * (cos.abs() + 1.0) <= cfg.epsilon]
    n = len(members)
    frac = torch.arange(cfg.neighbourhood_points, dtype=torch.float32) + 0.5
    pick = members[(frac / cfg.neighbourhood_points * n).long().clamp_max(n - 1)]
    wf = net.project(net.backbone(xyz))[b]
    h = torch.relu(net.geometry((pts[pick] - p) / cfg.epsilon) + wf[pick])
    return h.amax(dim=0)


def test_pooled_features_match_a_per_proposal_reference_and_contacts_only_features():
    torch.manual_seed(1)
    net = GPNet(GPNetConfig(resolution=5)).eval()
    rng = np.random.default_rng(5)
    xyz = torch.tensor(np.stack([_box_cloud(rng, 120), _box_cloud(rng, 120)]), dtype=torch.float32)
    contacts = torch.tensor([[0, 7, 50, 200], [3, 9, 100, 359]])
    b = torch.tensor([0, 0, 0, 1, 1, 1, 1, 0])
    c = torch.tensor([0, 0, 50, 3, 9, 359, 100, 200])
    a = torch.tensor([62, 3, 124, 0, 10, 77, 31, 62])
    with torch.no_grad():
        cf = net.cloud_features(xyz)
        got = net.pooled(cf, b, c, net.anchors[a])
        for k in range(len(b)):
            ref = _pooled_reference(net, xyz, int(b[k]), int(c[k]), net.anchors[a[k]])
            torch.testing.assert_close(got[k], ref, atol=1e-5, rtol=1e-5)
        # the detector's features, neighbourhoods of the contacts only: the same heads
        part = net.cloud_features(xyz, contacts)
        heads = zip(net.proposal_heads(cf, b, c, a), net.proposal_heads(part, b, c, a), strict=True)
        for x, y in heads:
            torch.testing.assert_close(x, y, atol=0.0, rtol=0.0)
