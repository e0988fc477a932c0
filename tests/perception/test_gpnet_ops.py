"""GPNet's PointNet++ ops and anchor neighbourhoods against slow loop references."""

import math

import numpy as np
import pytest
import torch

from perception.detectors.gpnet.anchors import (
    anchor_reach,
    grid_anchors,
    neighbourhood_mask,
    proposals,
    resample_neighbourhood,
)
from perception.detectors.gpnet.ops import (
    ball_query,
    farthest_point_sample,
    gather,
    three_interpolate,
)
from perception.detectors.gpnet.targets import nearest_anchor
from perception.errors import InvalidParameterError


def _fps_reference(xyz: np.ndarray, m: int, start: int) -> list[int]:
    picked = [start]
    for _ in range(m - 1):
        best, best_d = -1, -1.0
        for i in range(len(xyz)):
            d = min(float(np.sum((xyz[i] - xyz[j]) ** 2)) for j in picked)
            if d > best_d:
                best, best_d = i, d
        picked.append(best)
    return picked


def test_farthest_point_sampling_picks_the_farthest_point_each_time():
    rng = np.random.default_rng(0)
    xyz = rng.normal(size=(2, 60, 3))
    idx = farthest_point_sample(torch.tensor(xyz), 12, torch.tensor([0, 7]))
    assert idx.shape == (2, 12)
    assert idx[0].tolist() == _fps_reference(xyz[0], 12, 0)
    assert idx[1].tolist() == _fps_reference(xyz[1], 12, 7)
    # more picks than points: every point once, then repeats of already picked points
    small = farthest_point_sample(torch.tensor(xyz[:, :5]), 8)
    assert sorted(small[0, :5].tolist()) == [0, 1, 2, 3, 4]


def test_ball_query_returns_exactly_the_points_within_the_radius_padded_as_documented():
    rng = np.random.default_rng(1)
    xyz = rng.uniform(-1, 1, size=(2, 200, 3))
    centres = np.concatenate([xyz[:, :6], [[[5.0, 5, 5]], [[5.0, 5, 5]]]], axis=1)  # + a far one
    r, k = 0.45, 16
    idx, count = ball_query(torch.tensor(xyz), torch.tensor(centres), r, k)
    assert idx.shape == (2, 7, k) and count.shape == (2, 7)
    for b in range(2):
        for m in range(7):
            d = np.linalg.norm(xyz[b] - centres[b, m], axis=1)
            within = np.flatnonzero(d <= r)[:k].tolist()
            got = idx[b, m].tolist()
            assert count[b, m] == len(within)
            if within:
                assert got[: len(within)] == within
                assert all(g == within[0] for g in got[len(within) :])
            else:  # none within: the nearest point everywhere
                assert got == [int(np.argmin(d))] * k
    with pytest.raises(InvalidParameterError, match="radius > 0"):
        ball_query(torch.tensor(xyz), torch.tensor(centres), 0.0, k)


def test_gather_and_three_nearest_interpolation_match_loops():
    rng = np.random.default_rng(2)
    known = rng.normal(size=(1, 20, 3))
    feats = rng.normal(size=(1, 20, 4))
    query = np.concatenate([rng.normal(size=(1, 9, 3)), known[:, 3:4]], axis=1)
    out = three_interpolate(torch.tensor(query), torch.tensor(known), torch.tensor(feats))[0]
    for i, q in enumerate(query[0]):
        d = np.linalg.norm(known[0] - q, axis=1)
        nn = np.argsort(d)[:3]
        if d[nn[0]] < 1e-12:
            ref = feats[0, nn[0]]
        else:
            w = 1 / d[nn]
            ref = (feats[0, nn] * w[:, None]).sum(0) / w.sum()
        np.testing.assert_allclose(out[i].numpy(), ref, rtol=1e-6, atol=1e-9)
    idx = torch.tensor([[[3, 1], [0, 19]]])
    g = gather(torch.tensor(feats), idx)
    assert g.shape == (1, 2, 2, 4)
    np.testing.assert_array_equal(g[0, 1, 1].numpy(), feats[0, 19])


def test_grid_anchors_fill_the_cube_and_the_nearest_anchor_is_the_nearest():
    a = grid_anchors(10, 0.22).numpy()
    assert a.shape == (1000, 3)
    np.testing.assert_allclose(a.min(0), -0.11, atol=1e-7)
    np.testing.assert_allclose(a.max(0), 0.11, atol=1e-7)
    np.testing.assert_allclose(np.unique(np.round(a[:, 0], 6)).size, 10)
    assert grid_anchors(1, 0.22).shape == (1, 3)
    rng = np.random.default_rng(3)
    x = rng.uniform(-0.13, 0.13, size=(300, 3))
    brute = np.argmin(np.linalg.norm(x[:, None] - a[None], axis=-1), axis=1)
    np.testing.assert_array_equal(nearest_anchor(x, 10, 0.22), brute)
    with pytest.raises(InvalidParameterError, match="resolution"):
        grid_anchors(0, 0.22)


def test_proposals_keep_exactly_the_anchors_within_reach():
    a = grid_anchors(7, 0.22)
    contacts = torch.tensor([[0.0, 0.0, 0.0], [0.05, -0.02, 0.03]])
    reach = anchor_reach(0.0425, 7, 0.22)
    ci, ai = proposals(contacts, a, reach)
    for c in range(2):
        d = torch.linalg.norm(a - contacts[c], dim=1)
        assert sorted(ai[ci == c].tolist()) == torch.nonzero(d <= reach)[:, 0].tolist()


def test_the_neighbourhood_is_equation_3_evaluated_directly():
    rng = np.random.default_rng(4)
    p = rng.uniform(-0.05, 0.05, size=(40, 3))
    anchor = rng.uniform(-0.1, 0.1, size=(40, 3))
    cand = p[:, None, :] + rng.uniform(-0.04, 0.04, size=(40, 30, 3))
    cand[:, 0] = p  # the contact itself
    eps = 0.022 * math.sqrt(3)
    got = neighbourhood_mask(torch.tensor(p), torch.tensor(anchor), torch.tensor(cand), eps).numpy()
    for m in range(40):
        u = p[m] - anchor[m]
        for k in range(30):
            v = cand[m, k] - p[m]
            d = np.linalg.norm(v)
            cos = 0.0 if d == 0 else v @ u / (d * np.linalg.norm(u))
            assert got[m, k] == (d * (abs(cos) + 1) <= eps), (m, k)
    assert got[:, 0].all()
    # across the closing direction reaches twice as far as along it
    u = np.array([[1.0, 0, 0]])
    q = np.array([[[0.03, 0, 0], [0, 0.03, 0]]])
    m = neighbourhood_mask(torch.zeros(1, 3), -torch.tensor(u), torch.tensor(q), 0.04).numpy()
    assert m.tolist() == [[False, True]]


def test_resampling_stays_inside_the_neighbourhood():
    mask = torch.tensor(
        [[True, False, True, True, False], [False, False, False, True, False], [False] * 5]
    )
    even = resample_neighbourhood(mask, 6)
    assert even.shape == (3, 6)
    assert set(even[0].tolist()) == {0, 2, 3} and sorted(even[0].tolist()) == even[0].tolist()
    assert even[1].tolist() == [3] * 6
    g = torch.Generator().manual_seed(0)
    drawn = resample_neighbourhood(mask, 50, g)
    assert set(drawn[0].tolist()) <= {0, 2, 3} and set(drawn[1].tolist()) == {3}
