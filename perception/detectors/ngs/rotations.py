"""Grasp rotations as the NGS network predicts them: Euler angles (theta, gamma, beta), the theta
bins and the (gamma, beta) anchors, and Anchor Shifting.

Convention (camera frame C; grasp columns x = approach, y = closing, z = x cross y, as
graspnetAPI): ``R = R0(theta) Rz(gamma) Ry(beta)`` with

    R0(theta) = [[0, -cos theta, -sin theta],
                 [0,  sin theta, -cos theta],
                 [1,  0,          0        ]],

so at gamma = beta = 0 the approach is C's +z (straight away from the camera) and the
closing axis (-cos theta, sin theta, 0) lies in the image plane: theta is the in-image
angle of the jaws, gamma tilts the approach about the grasp's z axis, beta about its closing
axis. The inverse: gamma = asin(-R[2, 1]), beta = atan2(R[2, 2], R[2, 0]),
theta = atan2(R[1, 1], -R[0, 1]). Approaches pointing away from the camera (R[2, 0] > 0)
are representable with |gamma|, |beta| < pi/2.

A parallel-jaw grasp turned by pi about its approach is the same grasp:
(theta + pi, -gamma, -beta) gives R diag(1, -1, -1). Canonical angles have theta in
[-pi/2, pi/2). Turning the camera scene by delta about C's z axis maps theta to
theta - delta and leaves gamma and beta unchanged (the SE(2) equivariance of the paper's
eq. 5).

Theta is classified into ``THETA_BINS`` equal bins over [-pi/2, pi/2) with an offset in
[-0.5, 0.5) of a bin; gamma and beta take ``GAMMA_BETA_ANCHORS`` anchors each (a 7 x 7
rotation heatmap), initially the centres of 7 equal bins over (-pi/2, pi/2), moved towards the
training labels by :func:`shift_anchors`.
"""

from __future__ import annotations

import numpy as np

THETA_BINS = 6
GAMMA_BETA_ANCHORS = 7
THETA_STEP = np.pi / THETA_BINS


def r0(theta: np.ndarray) -> np.ndarray:
    """(..., 3, 3) R0(theta) (module docstring)."""
    t = np.asarray(theta, dtype=np.float64)
    c, s = np.cos(t), np.sin(t)
    z, o = np.zeros_like(t), np.ones_like(t)
    return np.stack(
        [np.stack([z, -c, -s], -1), np.stack([z, s, -c], -1), np.stack([o, z, z], -1)], -2
    )


def _rz(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    z, o = np.zeros_like(a), np.ones_like(a)
    return np.stack(
        [np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2
    )


def _ry(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    z, o = np.zeros_like(a), np.ones_like(a)
    return np.stack(
        [np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2
    )


def euler_to_matrix(theta: np.ndarray, gamma: np.ndarray, beta: np.ndarray) -> np.ndarray:
    """(..., 3, 3) R = R0(theta) Rz(gamma) Ry(beta) [rad]."""
    t, g, b = np.broadcast_arrays(
        np.asarray(theta, float), np.asarray(gamma, float), np.asarray(beta, float)
    )
    return r0(t) @ _rz(g) @ _ry(b)


def wrap_theta(
    theta: np.ndarray, gamma: np.ndarray, beta: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The same grasps with theta in [-pi/2, pi/2) (gamma and beta negated where theta moved
    by pi)."""
    t = np.asarray(theta, dtype=np.float64)
    w = np.mod(t + np.pi / 2, 2 * np.pi)  # [0, 2 pi)
    flip = w >= np.pi
    t2 = np.where(flip, w - np.pi, w) - np.pi / 2
    sign = np.where(flip, -1.0, 1.0)
    return t2, sign * np.asarray(gamma, float), sign * np.asarray(beta, float)


def matrix_to_euler(R: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Canonical (theta, gamma, beta) [rad] of rotations (..., 3, 3) whose approach points
    away from the camera (R[2, 0] > 0; others get the angles of the nearest such)."""
    R = np.asarray(R, dtype=np.float64)
    gamma = np.arcsin(np.clip(-R[..., 2, 1], -1.0, 1.0))
    beta = np.arctan2(R[..., 2, 2], R[..., 2, 0])
    theta = np.arctan2(R[..., 1, 1], -R[..., 0, 1])
    return wrap_theta(theta, gamma, beta)


def theta_bin(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bin index (int) and offset in [-0.5, 0.5) of canonical theta [rad]."""
    x = (np.asarray(theta, dtype=np.float64) + np.pi / 2) / THETA_STEP
    k = np.clip(np.floor(x), 0, THETA_BINS - 1).astype(np.int64)
    return k, x - k - 0.5


def theta_from_bin(k: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """Theta [rad] of bin ``k`` with ``offset`` (clipped to [-0.5, 0.5])."""
    return THETA_STEP * (np.asarray(k) + np.clip(offset, -0.5, 0.5) + 0.5) - np.pi / 2


def initial_anchors(n: int = GAMMA_BETA_ANCHORS) -> np.ndarray:
    """(n,) anchors [rad]: the centres of n equal bins over (-pi/2, pi/2)."""
    edges = np.linspace(-1.0, 1.0, n + 1)
    return 0.5 * (edges[:-1] + edges[1:]) * (np.pi / 2)


def anchor_index(values: np.ndarray, anchors: np.ndarray) -> np.ndarray:
    """Index of the nearest anchor (bins bounded by the midpoints between anchors)."""
    a = np.asarray(anchors, dtype=np.float64)
    mids = 0.5 * (a[:-1] + a[1:])
    return np.searchsorted(mids, np.asarray(values, dtype=np.float64))


def shift_anchors(anchors: np.ndarray, values: np.ndarray) -> np.ndarray:
    """One step of Anchor Shifting: each anchor moves halfway towards the mean of the label
    values in its bin, shrunk towards 0 by one phantom label (sum / (count + 1)); an empty bin
    keeps its anchor. Values and anchors in radians; the result stays sorted."""
    a = np.asarray(anchors, dtype=np.float64)
    v = np.clip(np.asarray(values, dtype=np.float64).ravel(), -np.pi / 2 + 1e-6, np.pi / 2 - 1e-6)
    idx = anchor_index(v, a)
    sums = np.bincount(idx, weights=v, minlength=len(a))
    counts = np.bincount(idx, minlength=len(a))
    new = np.where(counts > 0, sums / (counts + 1), a)
    return np.sort(0.5 * (new + a))
