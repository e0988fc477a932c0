"""GPNet's grasp parameterization (c1, x, phi) and graspnetAPI grasps, both ways.

A grasp is a contact ``c1`` (a surface point one jaw touches), the grasp centre ``x`` (the
middle of the closing line) and the pitch ``phi``: the closing axis is y = (x - c1) / |x - c1|
and the approach direction is a reference direction ``a0`` turned about y by phi, where a0 is
"down" (W's -z, given in the frame of the points) with its component along y removed; when
the closing axis is nearly vertical a0 is W's x (then y) axis instead. graspnetAPI's
rotation is then [a, y, a x y]; the grasp point is t = x - depth a (so the closing line's
centre t + depth a is x) and the width is 2 |x - c1| plus a clearance, clipped to the
gripper's opening.

All arrays are in one frame (the network's: W's axes, the object's centre at the origin).
"""

from __future__ import annotations

import numpy as np

from perception.errors import InvalidParameterError

#: |a0 . y| above this: the closing axis counts as parallel to "down" (use the next reference).
PARALLEL = 0.99


def reference_approach(y: np.ndarray, down: np.ndarray | None = None) -> np.ndarray:
    """(N, 3) unit a0 perpendicular to each closing axis ``y`` (N, 3): ``down`` (3,) (default
    -z) projected off y, or x, then y, when y is within arccos(PARALLEL) of it."""
    y = np.asarray(y, float).reshape(-1, 3)
    refs = [np.array([0.0, 0.0, -1.0]) if down is None else np.asarray(down, float)]
    refs += [np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])]
    out = np.zeros_like(y)
    todo = np.ones(len(y), bool)
    for r in refs:
        r = r / np.linalg.norm(r)
        use = todo & (np.abs(y @ r) < PARALLEL)
        v = r[None, :] - (y[use] @ r)[:, None] * y[use]
        out[use] = v / np.linalg.norm(v, axis=1, keepdims=True)
        todo &= ~use
    return out


def rotations_from(
    contacts: np.ndarray, centres: np.ndarray, phi: np.ndarray, down: np.ndarray | None = None
) -> np.ndarray:
    """(N, 3, 3) graspnetAPI rotations [a, y, a x y] from contacts and centres (N, 3) [m]
    and pitch ``phi`` (N,) [rad]. Raises when a contact coincides with its centre."""
    c = np.asarray(contacts, float).reshape(-1, 3)
    x = np.asarray(centres, float).reshape(-1, 3)
    d = x - c
    n = np.linalg.norm(d, axis=1)
    if np.any(~(n > 1e-9)):
        raise InvalidParameterError("a GPNet grasp needs its centre away from its contact")
    y = d / n[:, None]
    a0 = reference_approach(y, down)
    b = np.cross(y, a0)
    p = np.asarray(phi, float).reshape(-1)
    a = np.cos(p)[:, None] * a0 + np.sin(p)[:, None] * b
    return np.stack([a, y, np.cross(a, y)], axis=2)


def pitch_of(rotations: np.ndarray, down: np.ndarray | None = None) -> np.ndarray:
    """(N,) phi [rad, in (-pi, pi]] of graspnetAPI rotations (N, 3, 3), their y the closing
    axis: the inverse of :func:`rotations_from`."""
    R = np.asarray(rotations, float).reshape(-1, 3, 3)
    a, y = R[:, :, 0], R[:, :, 1]
    a0 = reference_approach(y, down)
    b = np.cross(y, a0)
    return np.arctan2(np.sum(a * b, axis=1), np.sum(a * a0, axis=1))


def grasps_from(
    contacts: np.ndarray,
    centres: np.ndarray,
    phi: np.ndarray,
    *,
    depth: float,
    clearance: float,
    max_width: float,
    down: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """graspnetAPI (rotations (N, 3, 3), translations t (N, 3), widths (N,)) of (c1, x, phi):
    t = x - depth a, width = min(2 |x - c1| + clearance, max_width)."""
    R = rotations_from(contacts, centres, phi, down)
    x = np.asarray(centres, float).reshape(-1, 3)
    t = x - depth * R[:, :, 0]
    w = 2.0 * np.linalg.norm(x - np.asarray(contacts, float).reshape(-1, 3), axis=1)
    return R, t, np.minimum(w + clearance, max_width)
