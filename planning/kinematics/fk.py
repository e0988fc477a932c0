"""UR5e forward kinematics and geometric Jacobian (DH base D and UR base_link B), vectorised.

Jacobian rows are angular first, [w; v] (Drake's SpatialVelocity order): the spatial velocity of
frame T (its origin's translational velocity) expressed in the base frame.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planning.kinematics.dh import UR5E, UR5eDH, X_BaseLink_DHBase
from planning.kinematics.inputs import as_q, tool_matrix


def _dh_link_transforms(q: NDArray[np.float64], dh: UR5eDH) -> NDArray[np.float64]:
    """Per-link DH transforms X_{i-1,i}(q_i), shape (N, 6, 4, 4)."""
    alpha = np.asarray(dh.alpha, dtype=float)
    ca = np.cos(alpha)
    sa = np.sin(alpha)
    ca[np.abs(ca) < 1e-15] = 0.0  # exact zeros for the right angles
    sa[np.abs(sa) < 1e-15] = 0.0
    a = dh.a
    d = dh.d
    ct = np.cos(q)
    st = np.sin(q)
    A = np.zeros(q.shape + (4, 4))
    A[..., 0, 0] = ct
    A[..., 0, 1] = -st * ca
    A[..., 0, 2] = st * sa
    A[..., 0, 3] = a * ct
    A[..., 1, 0] = st
    A[..., 1, 1] = ct * ca
    A[..., 1, 2] = -ct * sa
    A[..., 1, 3] = a * st
    A[..., 2, 1] = sa
    A[..., 2, 2] = ca
    A[..., 2, 3] = d
    A[..., 3, 3] = 1.0
    return A


def _fk_chain(q: NDArray[np.float64], dh: UR5eDH) -> list[NDArray[np.float64]]:
    """[X_D1, X_D2, ..., X_D6], each (N, 4, 4)."""
    A = _dh_link_transforms(q, dh)
    chain = [A[:, 0]]
    for i in range(1, 6):
        chain.append(chain[-1] @ A[:, i])
    return chain


def fk(q: ArrayLike, tool: ArrayLike | None = None, dh: UR5eDH = UR5E) -> NDArray[np.float64]:
    """Forward kinematics in the DH base frame D.

    Args:
      q: joint angles [rad], shape (6,) or (N, 6).
      tool: optional X_6T, a 4x4 tool offset applied on the right (e.g. the gripper TCP).
      dh: the arm's parameters.

    Returns:
      X_D6 (or X_DT with a tool) [m], shape (4, 4) for a single q, else (N, 4, 4).
    """
    qa, single = as_q(q)
    X_6T = tool_matrix(tool)
    X = _fk_chain(qa, dh)[-1]
    if X_6T is not None:
        X = X @ X_6T
    return X[0] if single else X


def jacobian(q: ArrayLike, tool: ArrayLike | None = None, dh: UR5eDH = UR5E) -> NDArray[np.float64]:
    """Geometric Jacobian of the flange (or tool frame T), expressed in the DH base frame D.

    Rows are angular first: ``V_DT = J @ qdot`` with ``V = [w_x, w_y, w_z, v_x, v_y, v_z]``,
    ``w`` the angular velocity of T in D [rad/s] and ``v`` the velocity of T's origin in D
    [m/s], both expressed in D.

    Args:
      q: joint angles [rad], shape (6,) or (N, 6).
      tool: optional X_6T (4x4); the Jacobian is then the one of T's origin.

    Returns:
      J, shape (6, 6) for a single q, else (N, 6, 6).
    """
    qa, single = as_q(q)
    X_6T = tool_matrix(tool)
    chain = _fk_chain(qa, dh)
    X_DT = chain[-1] if X_6T is None else chain[-1] @ X_6T
    p_e = X_DT[:, :3, 3]
    n = qa.shape[0]
    z = np.empty((n, 6, 3))
    o = np.empty((n, 6, 3))
    z[:, 0] = (0.0, 0.0, 1.0)
    o[:, 0] = 0.0
    for i in range(1, 6):
        z[:, i] = chain[i - 1][:, :3, 2]
        o[:, i] = chain[i - 1][:, :3, 3]
    J = np.empty((n, 6, 6))
    J[:, :3, :] = np.swapaxes(z, 1, 2)
    J[:, 3:, :] = np.swapaxes(np.cross(z, p_e[:, None, :] - o), 1, 2)
    return J[0] if single else J


def fk_base_link(
    q: ArrayLike, tool: ArrayLike | None = None, dh: UR5eDH = UR5E
) -> NDArray[np.float64]:
    """Forward kinematics in the UR ``base_link`` frame B: X_BT = X_BD fk(q, tool).

    Args:
      q: joint angles [rad], shape (6,) or (N, 6).
      tool: optional X_6T (4x4); without it T is the flange ``tool0``.

    Returns:
      X_BT [m], shape (4, 4) or (N, 4, 4).
    """
    return X_BaseLink_DHBase @ fk(q, tool, dh)


def jacobian_base_link(
    q: ArrayLike, tool: ArrayLike | None = None, dh: UR5eDH = UR5E
) -> NDArray[np.float64]:
    """Geometric Jacobian expressed in ``base_link`` B, rows [w; v], shape (6, 6) or (N, 6, 6)."""
    J = jacobian(q, tool, dh)
    R = X_BaseLink_DHBase[:3, :3]
    out = np.empty_like(J)
    out[..., :3, :] = R @ J[..., :3, :]
    out[..., 3:, :] = R @ J[..., 3:, :]
    return out
