"""NGS rotations: Euler round trips, the grasp symmetry, theta's equivariance under a turn of
the camera scene, theta bins and Anchor Shifting."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from perception.detectors.ngs.rotations import (
    GAMMA_BETA_ANCHORS,
    THETA_BINS,
    anchor_index,
    euler_to_matrix,
    initial_anchors,
    matrix_to_euler,
    r0,
    shift_anchors,
    theta_bin,
    theta_from_bin,
    wrap_theta,
)
from perception.grasps.nms import symmetric_rotation_distance

HALF = np.pi / 2 - 1e-3
angles = st.floats(-HALF, HALF)


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def test_r0_is_a_rotation_with_the_approach_along_the_camera_axis():
    R = r0(np.linspace(-3, 3, 13))
    assert np.allclose(R @ np.swapaxes(R, -1, -2), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(R), 1.0)
    assert np.allclose(R[:, :, 0], [0, 0, 1.0])  # approach = camera +z
    assert np.allclose(R[:, 2, 1:], 0.0)  # the jaws close in the image plane


@settings(max_examples=200, deadline=None)
@given(t=st.floats(-np.pi / 2, np.pi / 2 - 1e-6), g=angles, b=angles)
def test_euler_round_trip(t, g, b):
    R = euler_to_matrix(t, g, b)
    assert R[2, 0] > 0  # the approach points away from the camera
    t2, g2, b2 = matrix_to_euler(R)
    assert np.allclose(euler_to_matrix(t2, g2, b2), R, atol=1e-9)
    assert np.allclose([t2, g2, b2], [t, g, b], atol=1e-7)


@settings(max_examples=100, deadline=None)
@given(t=st.floats(-3.0, 3.0), g=angles, b=angles)
def test_the_symmetric_grasp_has_theta_plus_pi_and_negated_gamma_beta(t, g, b):
    R = euler_to_matrix(t, g, b)
    R_sym = euler_to_matrix(t + np.pi, -g, -b)
    assert np.allclose(R_sym, R @ np.diag([1.0, -1.0, -1.0]), atol=1e-12)
    t2, g2, b2 = wrap_theta(t, g, b)
    assert -np.pi / 2 <= t2 < np.pi / 2
    assert symmetric_rotation_distance(euler_to_matrix(t2, g2, b2)[None], R[None])[0] < 1e-6


@settings(max_examples=100, deadline=None)
@given(t=st.floats(-1.2, 1.2), g=angles, b=angles, d=st.floats(-0.3, 0.3))
def test_turning_the_scene_about_the_camera_axis_turns_theta_only(t, g, b, d):
    R = _rz(d) @ euler_to_matrix(t, g, b)
    t2, g2, b2 = matrix_to_euler(R)
    assert np.allclose([g2, b2], [g, b], atol=1e-7)
    assert np.isclose(np.mod(t2 - (t - d) + np.pi / 2, np.pi) - np.pi / 2, 0.0, atol=1e-7)


def test_theta_bins_cover_the_range_and_invert():
    t = np.linspace(-np.pi / 2, np.pi / 2 - 1e-9, 1001)
    k, off = theta_bin(t)
    assert k.min() == 0 and k.max() == THETA_BINS - 1
    assert np.all((off >= -0.5) & (off < 0.5))
    assert np.allclose(theta_from_bin(k, off), t)


def test_anchors_and_anchor_shifting():
    a = initial_anchors()
    assert len(a) == GAMMA_BETA_ANCHORS and np.allclose(a, -a[::-1])
    assert np.allclose(np.diff(a), np.pi / GAMMA_BETA_ANCHORS)
    assert anchor_index(np.array([-1.5, 0.0, 1.5]), a).tolist() == [0, 3, 6]
    # Labels crowded near 0.3 rad pull the anchors of their bins towards them.
    rng = np.random.default_rng(0)
    v = rng.normal(0.3, 0.05, 10000)
    shifted = a
    for _ in range(20):
        shifted = shift_anchors(shifted, v)
    near = np.argmin(np.abs(shifted - 0.3))
    assert abs(shifted[near] - 0.3) < 0.05
    assert np.all(np.diff(shifted) > 0)
    # Empty bins keep their anchors on the first step.
    once = shift_anchors(a, np.full(100, 0.0))
    assert np.allclose(once[[0, 1, 5, 6]], a[[0, 1, 5, 6]])
