from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from grasp_test_helpers import random_grasps
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from perception.errors import InvalidParameterError
from perception.grasps.grasp_set import GraspSet
from perception.grasps.nms import nms, nms_indices, symmetric_rotation_distance

FLIP = np.diag([1.0, -1.0, -1.0])


def _angle(Ra, Rb) -> float:
    """Pure-Python geodesic angle between two 3x3 nested lists."""
    tr = sum(Ra[k][i] * Rb[k][i] for i in range(3) for k in range(3))
    return math.acos(max(-1.0, min(1.0, 0.5 * (tr - 1.0))))


def reference_nms(grasps: GraspSet, t_thr: float, r_thr: float) -> list[int]:
    """Slow, obvious greedy NMS used as the oracle."""
    R = grasps.rotations.tolist()
    t = grasps.translations.tolist()
    s = grasps.scores.tolist()
    order = sorted(range(len(s)), key=lambda i: (-s[i], i))
    kept: list[int] = []
    for i in order:
        dup = False
        for j in kept:
            dist = math.dist(t[i], t[j])
            Rf = [[R[i][r][c] * (1.0 if c == 0 else -1.0) for c in range(3)] for r in range(3)]
            ang = min(_angle(R[j], R[i]), _angle(R[j], Rf))
            if dist < t_thr and ang < r_thr:
                dup = True
                break
        if not dup:
            kept.append(i)
    return kept


def clustered_grasps(n_clusters: int, per: int, seed: int) -> GraspSet:
    """Clusters of perturbed grasps, half of them jaw-flipped, to exercise suppression."""
    rng = np.random.default_rng(seed)
    centres = random_grasps(n_clusters, seed=seed)
    n = n_clusters * per
    k = np.repeat(np.arange(n_clusters), per)
    noise = Rotation.from_rotvec(rng.normal(0, 0.35, (n, 3))).as_matrix()
    R = centres.rotations[k] @ noise
    flip = rng.random(n) < 0.5
    R[flip] = R[flip] @ FLIP
    t = centres.translations[k] + rng.normal(0, 0.02, (n, 3))
    return GraspSet(
        R, t, np.full(n, 0.05), np.full(n, 0.02), np.full(n, 0.02), rng.random(n), k, "camera"
    )


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_matches_reference_on_clusters(seed):
    g = clustered_grasps(12, 25, seed)
    for t_thr, r_thr in [(0.03, math.radians(30)), (0.05, math.radians(60)), (0.02, 0.5)]:
        got = nms_indices(g, t_thr, r_thr).tolist()
        want = reference_nms(g, t_thr, r_thr)
        assert got == want
        assert 0 < len(got) < len(g)  # suppression did happen


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 60))
def test_matches_reference_property(seed, n):
    g = clustered_grasps(max(1, n // 6), 6, seed)
    assert nms_indices(g).tolist() == reference_nms(g, 0.03, math.radians(30))


def test_jaw_flip_is_the_same_grasp():
    g = random_grasps(1, seed=4)
    flipped = dataclasses.replace(g, rotations=g.rotations @ FLIP, scores=g.scores - 0.1)
    # A half turn about the closing axis y is a different grasp (approach reversed).
    other = dataclasses.replace(
        g, rotations=g.rotations @ np.diag([-1.0, 1.0, -1.0]), scores=g.scores - 0.2
    )
    both = GraspSet.concatenate([flipped, g, other])
    kept = nms(both)
    assert len(kept) == 2
    assert kept.scores[0] == g.scores[0]  # the best of the duplicates survives
    np.testing.assert_allclose(symmetric_rotation_distance(g.rotations, flipped.rotations), 0)
    np.testing.assert_allclose(
        symmetric_rotation_distance(g.rotations, other.rotations), math.pi, atol=1e-6
    )


def test_far_apart_grasps_all_kept_and_sorted():
    g = random_grasps(5, seed=5)
    g = dataclasses.replace(g, translations=np.arange(15.0).reshape(5, 3))
    kept = nms(g)
    assert len(kept) == 5 and np.all(np.diff(kept.scores) <= 0)


def test_empty_and_bad_thresholds():
    assert len(nms(GraspSet.empty("camera"))) == 0
    with pytest.raises(InvalidParameterError, match=r"\[0, pi\]"):
        nms(random_grasps(3), rotation_threshold_rad=4.0)
    with pytest.raises(InvalidParameterError, match=">= 0"):
        nms(random_grasps(3), translation_threshold=-1.0)
