"""Closed-form kinematics of the UR5e: forward kinematics, geometric Jacobian, analytic IK.

Everything here is numpy only and vectorised over a leading batch axis of N configurations or
N poses. Units are SI (metres, radians).

Frames (monogram notation, ``X_AB`` is frame B measured and expressed in frame A):
  * ``D``: the DH base frame, frame 0 of the standard Denavit-Hartenberg parameters (UR's own
    convention), z along the shoulder-pan axis.
  * ``6``: DH frame 6, the flange. It coincides with the UR description's ``tool0``.
  * ``T``: a tool frame rigidly attached to the flange, ``X_6T`` (for example the gripper TCP);
    without a tool offset ``T`` is the flange.
  * ``B``: the UR description's ``base_link``, the DH base rotated by pi about z:
    ``X_BD = X_BaseLink_DHBase = Rz(pi)``. The rest of the stack works in ``B``; use the
    ``*_base_link`` functions there.

IK branches. Every pose has up to 8 analytic solutions, indexed ``branch = 4*s + 2*w + e``:
  * ``s`` (shoulder, bit 2): with ``p_D5`` the wrist point (DH frame 5 origin) and
    ``phi = atan2(p_D5.y, p_D5.x)``, ``s = 0`` has ``cos(q1 - phi) >= 0``, ``s = 1`` has it < 0.
  * ``w`` (wrist, bit 1): ``w = 0`` has ``sin q5 >= 0``, ``w = 1`` has ``sin q5 <= 0``.
  * ``e`` (elbow, bit 0): ``e = 0`` has ``sin q3 >= 0``, ``e = 1`` has ``sin q3 <= 0``.
Analytic solutions have every joint in [-pi, pi); the IK also returns the +-2 pi twins of each
joint that lie inside the joint limits (``include_twins=True``).

Jacobian rows are angular first: ``[w; v]`` (Drake's SpatialVelocity order), the spatial
velocity of frame T (its origin's translational velocity) expressed in the base frame.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planning.errors import InvalidInputError

TWO_PI = 2.0 * math.pi
UR_ALPHA = (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)
_ALPHA_TOL = 1e-12
_N_BRANCHES = 8
_NEAR_WRIST = 1e-6  # |sin q5| below which q6 may be nudged into the elbow's reach
_WRIST_NUDGE_TOL = 1e-12  # largest pose change [rad, ~m] such a nudge may cause


def _readonly(a: NDArray) -> NDArray:
    a.setflags(write=False)
    return a


X_BaseLink_DHBase: NDArray[np.float64] = _readonly(np.diag([-1.0, -1.0, 1.0, 1.0]))
"""``X_BD``: the DH base frame D in the UR ``base_link`` frame B, a rotation by pi about z."""

X_DHBase_BaseLink: NDArray[np.float64] = _readonly(np.diag([-1.0, -1.0, 1.0, 1.0]))
"""``X_DB``, the inverse of ``X_BaseLink_DHBase`` (Rz(pi) is its own inverse)."""


@dataclasses.dataclass(frozen=True)
class UR5eDH:
    """Standard DH parameters (UR convention) and joint limits of a UR arm; UR5e by default.

    Lengths in metres, angles in radians, velocities in rad/s. The closed-form IK assumes the
    UR structure: ``a1 = a4 = a5 = a6 = 0``, ``d2 = d3 = 0`` and ``alpha = UR_ALPHA``; other
    UR arms (UR3e, UR10e, ...) only differ in the six lengths.

    Attributes:
      d1, a2, a3, d4, d5, d6: the non-zero DH lengths [m].
      alpha: DH twist angles alpha_1..alpha_6 [rad]; must equal ``UR_ALPHA``.
      q_lower, q_upper: joint position limits [rad], six each.
      v_max: joint velocity limits [rad/s], six.
    """

    d1: float = 0.1625
    a2: float = -0.425
    a3: float = -0.3922
    d4: float = 0.1333
    d5: float = 0.0997
    d6: float = 0.0996
    alpha: tuple[float, ...] = UR_ALPHA
    q_lower: tuple[float, ...] = (-TWO_PI, -TWO_PI, -math.pi, -TWO_PI, -TWO_PI, -TWO_PI)
    q_upper: tuple[float, ...] = (TWO_PI, TWO_PI, math.pi, TWO_PI, TWO_PI, TWO_PI)
    v_max: tuple[float, ...] = (math.pi,) * 6

    def __post_init__(self) -> None:
        for name in ("d1", "a2", "a3", "d4", "d5", "d6"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise InvalidInputError(f"UR5eDH.{name} must be a finite number, got {value!r}")
        for name in ("a2", "a3", "d4", "d6"):
            if getattr(self, name) == 0.0:
                raise InvalidInputError(
                    f"UR5eDH.{name} must be non-zero for the closed-form IK, got 0"
                )
        if abs(abs(self.a2) - abs(self.a3)) < 1e-9:
            raise InvalidInputError(
                f"UR5eDH needs |a2| != |a3| for the closed-form IK, got a2={self.a2}, a3={self.a3}"
            )
        for name in ("alpha", "q_lower", "q_upper", "v_max"):
            value = getattr(self, name)
            arr = np.asarray(value, dtype=float)
            if arr.shape != (6,) or not np.all(np.isfinite(arr)):
                raise InvalidInputError(f"UR5eDH.{name} must be six finite numbers, got {value!r}")
        if np.max(np.abs(np.asarray(self.alpha) - np.asarray(UR_ALPHA))) > _ALPHA_TOL:
            raise InvalidInputError(
                f"UR5eDH.alpha must be the UR twist angles {UR_ALPHA} (the closed-form IK "
                f"relies on them), got {self.alpha!r}"
            )
        if not np.all(np.asarray(self.q_lower) < np.asarray(self.q_upper)):
            raise InvalidInputError(
                f"UR5eDH.q_lower must be below q_upper joint by joint, got "
                f"q_lower={self.q_lower!r}, q_upper={self.q_upper!r}"
            )
        if not np.all(np.asarray(self.v_max) > 0):
            raise InvalidInputError(f"UR5eDH.v_max must be positive, got {self.v_max!r}")

    @property
    def d(self) -> NDArray[np.float64]:
        """DH offsets d_1..d_6 [m], shape (6,)."""
        return np.array([self.d1, 0.0, 0.0, self.d4, self.d5, self.d6])

    @property
    def a(self) -> NDArray[np.float64]:
        """DH lengths a_1..a_6 [m], shape (6,)."""
        return np.array([0.0, self.a2, self.a3, 0.0, 0.0, 0.0])

    @property
    def q_limits(self) -> NDArray[np.float64]:
        """Joint position limits [rad], shape (6, 2): column 0 lower, column 1 upper."""
        return np.column_stack([self.q_lower, self.q_upper]).astype(float)


UR5E = UR5eDH()
"""The UR5e's parameters."""


# ---------------------------------------------------------------------------------------------
# Input validation
# ---------------------------------------------------------------------------------------------


def _as_q(q: ArrayLike, name: str = "q") -> tuple[NDArray[np.float64], bool]:
    """Return q as (N, 6) float and whether the input was a single (6,) configuration."""
    try:
        arr = np.asarray(q, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(
            f"{name} must be an array of joint angles [rad] of shape (6,) or (N, 6); "
            f"got an object of type {type(q).__name__}"
        ) from exc
    if arr.shape == (6,):
        single = True
        arr = arr[None, :]
    elif arr.ndim == 2 and arr.shape[1] == 6:
        single = False
    else:
        raise InvalidInputError(
            f"{name} must have shape (6,) or (N, 6) (joint angles in rad); got shape {arr.shape}"
        )
    bad = ~np.all(np.isfinite(arr), axis=1)
    if np.any(bad):
        idx = np.flatnonzero(bad)
        raise InvalidInputError(
            f"{name} must be finite; rows {idx[:5].tolist()}{' ...' if idx.size > 5 else ''} "
            f"hold NaN or inf"
        )
    return arr, single


def _pose_array(X: Any, name: str) -> tuple[NDArray[np.float64], bool]:
    """Return X as (N, 4, 4) float and whether it was one pose; checks shape only.

    Accepts 4x4 arrays, (N, 4, 4) arrays, and objects with ``GetAsMatrix4()`` (pydrake's
    RigidTransform) or a sequence of them.
    """
    if hasattr(X, "GetAsMatrix4"):
        X = X.GetAsMatrix4()
    elif isinstance(X, Sequence) and len(X) > 0 and hasattr(X[0], "GetAsMatrix4"):
        X = np.stack([np.asarray(x.GetAsMatrix4()) for x in X])
    try:
        arr = np.asarray(X, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(
            f"{name} must be a 4x4 homogeneous transform, an (N, 4, 4) stack of them or a "
            f"RigidTransform; got an object of type {type(X).__name__}"
        ) from exc
    if arr.shape == (4, 4):
        return arr[None], True
    if arr.ndim == 3 and arr.shape[1:] == (4, 4):
        return arr, False
    raise InvalidInputError(
        f"{name} must have shape (4, 4) or (N, 4, 4) (homogeneous transforms); "
        f"got shape {arr.shape}"
    )


def _pose_ok(X: NDArray[np.float64], ortho_tol: float) -> NDArray[np.bool_]:
    """Per pose (N,), whether X[i] is a finite rigid transform with a proper rotation."""
    finite = np.isfinite(X).all(axis=(1, 2))
    Xf = X if finite.all() else np.where(finite[:, None, None], X, np.eye(4))
    R = Xf[:, :3, :3]
    ortho_err = np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max(axis=(1, 2))
    bottom_err = np.abs(Xf[:, 3, :] - np.array([0.0, 0.0, 0.0, 1.0])).max(axis=1)
    det = np.linalg.det(R)
    return finite & (ortho_err <= ortho_tol) & (bottom_err <= ortho_tol) & (det > 0)


def _pose_problem(X: NDArray[np.float64], ortho_tol: float) -> str:
    """What is wrong with one 4x4 pose X that failed ``_pose_ok``."""
    if not np.all(np.isfinite(X)):
        return "has NaN or inf entries"
    if np.max(np.abs(X[3] - np.array([0.0, 0.0, 0.0, 1.0]))) > ortho_tol:
        return "has a last row other than [0, 0, 0, 1]"
    R = X[:3, :3]
    ortho_err = float(np.max(np.abs(R.T @ R - np.eye(3))))
    det = float(np.linalg.det(R))
    return (
        f"has a rotation block that is not a proper rotation "
        f"(max |R^T R - I| = {ortho_err:.2e}, det = {det:.3f}; need "
        f"|R^T R - I| <= {ortho_tol:g} and det = +1)"
    )


def _validated_poses(
    X: Any, name: str, ortho_tol: float, on_invalid: str
) -> tuple[NDArray[np.float64], bool, NDArray[np.bool_]]:
    """Shape-check and content-check poses. Returns (X (N,4,4), single, ok mask (N,))."""
    if on_invalid not in ("raise", "flag"):
        raise InvalidInputError(f"on_invalid must be 'raise' or 'flag', got {on_invalid!r}")
    arr, single = _pose_array(X, name)
    ok = _pose_ok(arr, ortho_tol)
    if on_invalid == "raise" and not np.all(ok):
        idx = np.flatnonzero(~ok)
        shown = "; ".join(f"{name}[{i}] {_pose_problem(arr[i], ortho_tol)}" for i in idx[:3])
        more = f" (and {idx.size - 3} more)" if idx.size > 3 else ""
        raise InvalidInputError(
            f"{shown}{more}. Poses must be finite rigid transforms with an orthonormal, "
            f"right-handed rotation block; pass on_invalid='flag' to get INVALID_INPUT "
            f"per pose instead"
        )
    return arr, single, ok


def _tool_matrix(tool: Any, ortho_tol: float = 1e-6) -> NDArray[np.float64] | None:
    if tool is None:
        return None
    arr, single = _pose_array(tool, "tool")
    if not single:
        raise InvalidInputError(
            f"tool (X_6T) must be one 4x4 transform shared by all poses; got shape {arr.shape}"
        )
    if not _pose_ok(arr, ortho_tol)[0]:
        raise InvalidInputError(
            f"tool (X_6T) {_pose_problem(arr[0], ortho_tol)}; it must be a finite rigid transform"
        )
    return arr[0]


def _limits_array(q_limits: ArrayLike | None, dh: UR5eDH) -> NDArray[np.float64]:
    if q_limits is None:
        return dh.q_limits
    try:
        lim = np.asarray(q_limits, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(
            f"q_limits must be a (6, 2) array of [lower, upper] per joint [rad]; "
            f"got an object of type {type(q_limits).__name__}"
        ) from exc
    if lim.shape != (6, 2):
        raise InvalidInputError(
            f"q_limits must have shape (6, 2), [lower, upper] per joint in rad; "
            f"got shape {lim.shape}"
        )
    if not np.all(np.isfinite(lim)) or not np.all(lim[:, 0] < lim[:, 1]):
        raise InvalidInputError(
            f"q_limits must be finite with lower < upper for every joint; got {lim.tolist()}"
        )
    return lim


# ---------------------------------------------------------------------------------------------
# Forward kinematics and Jacobian
# ---------------------------------------------------------------------------------------------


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
    qa, single = _as_q(q)
    X_6T = _tool_matrix(tool)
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
    qa, single = _as_q(q)
    X_6T = _tool_matrix(tool)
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


# ---------------------------------------------------------------------------------------------
# Inverse kinematics
# ---------------------------------------------------------------------------------------------


class IKStatus(enum.IntEnum):
    """Per-pose outcome of ``ik``.

    OK, WRIST_SINGULAR, SHOULDER_SINGULAR and ELBOW_SINGULAR poses have solutions; the
    singular ones have at least one returned solution at that singularity (priority wrist,
    shoulder, elbow when several apply). The others have none.
    """

    OK = 0
    WRIST_SINGULAR = (
        1  # sin q5 ~ 0: joints 2, 3, 4 and 6 turn about parallel axes; q6 by convention
    )
    SHOULDER_SINGULAR = 2  # wrist point on the shoulder-branch boundary; the q1 branches merge
    ELBOW_SINGULAR = 3  # arm stretched or folded (sin q3 ~ 0); the elbow branches merge
    OUT_OF_REACH = 4  # no analytic solution: the position is too far or too close
    OUTSIDE_JOINT_LIMITS = 5  # analytic solutions exist but none (no twin) fits the limits
    INVALID_INPUT = 6  # the pose is not a finite rigid transform (only with on_invalid="flag")

    @property
    def has_solutions(self) -> bool:
        return self <= IKStatus.ELBOW_SINGULAR


class Singularity(enum.IntFlag):
    """Per-solution singularity flags (bit set) in ``IKResult.singularity``."""

    NONE = 0
    WRIST = 1
    SHOULDER = 2
    ELBOW = 4


@dataclasses.dataclass(frozen=True, eq=False)
class IKResult:
    """All IK solutions of N poses, padded to K solutions per pose.

    Solutions of pose i are ``q[i, :n_solutions[i]]`` (also ``valid[i]`` marks them); they are
    ordered by analytic branch, then by twin: the cartesian product of each joint's in-limit
    values, joint 1 slowest, each joint's 2 pi offset ascending. K is the largest count in the
    batch (up to 8 * 2**5 = 256 with the default +-2 pi limits), so memory grows as N * K * 48
    bytes; solve very large batches in chunks or without twins.

    At a singularity two analytic branches coincide (wrist: w = 0 and 1; elbow: e = 0 and 1;
    shoulder: s = 0 and 1), so the result holds (near-)duplicate rows, each flagged in
    ``singularity``.

    Attributes:
      q: joint solutions [rad], shape (N, K, 6); padding rows are NaN.
      valid: shape (N, K), True for real solutions (they form a prefix of each row).
      branch: shape (N, K), the analytic branch 0..7 of each solution (see the module
        docstring), -1 for padding.
      singularity: shape (N, K), ``Singularity`` flags of each solution, 0 for padding.
      status_code: shape (N,), ``IKStatus`` values as ints.
      q_branches: the 8 analytic solutions in [-pi, pi) before limits and twins,
        shape (N, 8, 6); NaN where a branch has no solution.
      branch_reachable: shape (N, 8), whether each analytic branch exists.
      single: whether ``ik`` was given one 4x4 pose (N is then 1).
    """

    q: NDArray[np.float64]
    valid: NDArray[np.bool_]
    branch: NDArray[np.int8]
    singularity: NDArray[np.uint8]
    status_code: NDArray[np.int8]
    q_branches: NDArray[np.float64]
    branch_reachable: NDArray[np.bool_]
    single: bool

    def __len__(self) -> int:
        return int(self.q.shape[0])

    @property
    def n_solutions(self) -> NDArray[np.int64]:
        """Number of solutions per pose, shape (N,)."""
        return np.count_nonzero(self.valid, axis=1)

    @property
    def success(self) -> NDArray[np.bool_]:
        """Whether each pose has at least one solution, shape (N,)."""
        return self.n_solutions > 0

    @property
    def status(self) -> tuple[IKStatus, ...]:
        """Per-pose reasons, length N."""
        return tuple(IKStatus(int(c)) for c in self.status_code)

    def solutions(self, i: int = 0) -> NDArray[np.float64]:
        """Solutions of pose i [rad], shape (n_solutions[i], 6)."""
        return self.q[i, self.valid[i]]


# Plain-int copies of the enum values for array arithmetic (enum objects are slow there).
_WRIST = np.uint8(Singularity.WRIST)
_SHOULDER = np.uint8(Singularity.SHOULDER)
_ELBOW = np.uint8(Singularity.ELBOW)
_ST_WRIST = int(IKStatus.WRIST_SINGULAR)
_ST_SHOULDER = int(IKStatus.SHOULDER_SINGULAR)
_ST_ELBOW = int(IKStatus.ELBOW_SINGULAR)
_ST_LIMITS = int(IKStatus.OUTSIDE_JOINT_LIMITS)
_ST_REACH = int(IKStatus.OUT_OF_REACH)
_ST_INVALID = int(IKStatus.INVALID_INPUT)


def _wrap(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Wrap angles to [-pi, pi)."""
    return np.remainder(x + math.pi, TWO_PI) - math.pi


def _wrist_circle_q6(
    x6: NDArray[np.float64],
    y6: NDArray[np.float64],
    p5: NDArray[np.float64],
    c1: NDArray[np.float64],
    s1: NDArray[np.float64],
    dh: UR5eDH,
    target: NDArray[np.float64],
) -> NDArray[np.float64]:
    """The q6 nearest to ``target`` (N, 2, 2) that the elbow can reach, at or near the wrist
    singularity; shape (N, 2, 2).

    With z6 (nearly) parallel to the joint-2..4 axis, q6 moves frame 4's origin on a circle of
    radius d5 about the wrist point in the arm plane:
    |p_14|^2 = |P5|^2 + d5^2 + 2 d5 rho cos(q6 - psi) (exact at the singularity, to
    O(d5^2 sin^2 q5) near it). The elbow reaches |p_14| in [|a2 - a3|, |a2 + a3|], an interval
    of |q6 - psi|; the target is clamped into it.
    """
    d5 = dh.d5
    c1 = c1[:, :, None]
    s1 = s1[:, :, None]
    px = c1 * p5[:, None, None, 0] + s1 * p5[:, None, None, 1]  # wrist point, frame 1, planar
    py = p5[:, None, None, 2] - dh.d1
    xx = c1 * x6[:, None, None, 0] + s1 * x6[:, None, None, 1]
    xy = x6[:, None, None, 2]
    yx = c1 * y6[:, None, None, 0] + s1 * y6[:, None, None, 1]
    yy = y6[:, None, None, 2]
    A = px * xx + py * xy  # P5 . x6
    B = px * yx + py * yy  # P5 . y6
    rho = np.maximum(np.hypot(A, B), 1e-300)
    psi = np.arctan2(A, B)
    e = px * px + py * py + d5 * d5
    lo_c = ((dh.a2 - dh.a3) ** 2 - e) / (2.0 * abs(d5) * rho)
    hi_c = ((dh.a2 + dh.a3) ** 2 - e) / (2.0 * abs(d5) * rho)
    if d5 < 0:
        psi = psi + math.pi
    delta_min = np.arccos(np.clip(hi_c, -1.0, 1.0))
    delta_max = np.arccos(np.clip(lo_c, -1.0, 1.0))
    delta = _wrap(target - psi)
    sign = np.where(delta >= 0.0, 1.0, -1.0)
    mag = np.minimum(np.maximum(np.abs(delta), delta_min), delta_max)
    return psi + sign * mag


def _analytic_branches(
    R: NDArray[np.float64],
    p: NDArray[np.float64],
    dh: UR5eDH,
    reach_tol: float,
    wrist_singular_tol: float,
    merge_tol: float,
    q6_singular: float,
) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.uint8]]:
    """The 8 closed-form solutions of X_D6 = (R, p).

    Returns q (N, 8, 6) wrapped to [-pi, pi) (garbage where unreachable), reachable (N, 8)
    and singularity flags (N, 8).
    """
    n = R.shape[0]
    d1, a2, a3, d4, d5, d6 = dh.d1, dh.a2, dh.a3, dh.d4, dh.d5, dh.d6
    sgn = np.array([1.0, -1.0])
    x6 = R[:, :, 0]
    y6 = R[:, :, 1]
    z6 = R[:, :, 2]

    # q1 from the wrist point p_D5: its component along the joint-2..4 axis n1 = (s1, -c1, 0)
    # is d4, i.e. r sin(q1 - phi) = d4.
    p5 = p - d6 * z6
    r = np.hypot(p5[:, 0], p5[:, 1])
    reach1 = r >= abs(d4) - reach_tol
    h1 = np.sqrt(np.maximum(r * r - d4 * d4, 0.0))  # r cos(q1 - phi) for the s = 0 branch
    phi = np.arctan2(p5[:, 1], p5[:, 0])
    q1 = phi[:, None] + np.arctan2(d4, sgn[None, :] * h1[:, None])  # (N, 2)
    shoulder_sing = h1 < merge_tol * np.maximum(r, abs(d4))  # |cos(q1 - phi)| ~ 0
    s1 = np.sin(q1)
    c1 = np.cos(q1)

    # q5, q6 from n1 expressed in frame 6: n1_6 = (c6 s5, -s6 s5, c5).
    ax = s1 * R[:, None, 0, 0] - c1 * R[:, None, 1, 0]
    bx = s1 * R[:, None, 0, 1] - c1 * R[:, None, 1, 1]
    cx = s1 * R[:, None, 0, 2] - c1 * R[:, None, 1, 2]
    hw = np.hypot(ax, bx)  # |sin q5|
    q5_pos = np.arctan2(hw, cx)  # (N, 2)
    q5 = q5_pos[:, :, None] * sgn  # (N, 2, 2)
    wrist_sing = hw < wrist_singular_tol  # (N, 2)
    q6 = np.empty((n, 2, 2))
    q6[:, :, 0] = np.arctan2(-bx, ax)
    q6[:, :, 1] = np.arctan2(bx, -ax)
    near = hw < _NEAR_WRIST
    if np.any(near):
        # At the singularity q6 is free: take the convention, clamped to what the elbow can
        # reach. Near it, q6 = atan2(...) carries an error ~eps/|sin q5| that hardly changes
        # the pose but moves frame 4 by d5 times that error, which can put a stretched or
        # folded elbow just out of reach; nudge q6 back into reach when the nudge changes the
        # pose by no more than _WRIST_NUDGE_TOL.
        target = np.where(wrist_sing[:, :, None], q6_singular, q6)
        q6_reach = _wrist_circle_q6(x6, y6, p5, c1, s1, dh, target)
        nudge = hw[:, :, None] * np.abs(_wrap(q6_reach - target))
        use = wrist_sing[:, :, None] | (near[:, :, None] & (nudge <= _WRIST_NUDGE_TOL))
        q6 = np.where(use, q6_reach, q6)
    s5 = np.sin(q5)
    c5 = np.cos(q5)
    s6 = np.sin(q6)
    c6 = np.cos(q6)

    # Frame 4's origin and x axis in D: p4 = p5 + d5 (s6 x6 + c6 y6),
    # x4 = c5 (c6 x6 - s6 y6) - s5 z6.
    s6e = s6[..., None]
    c6e = c6[..., None]
    x6e = x6[:, None, None, :]
    y6e = y6[:, None, None, :]
    p4 = p5[:, None, None, :] + d5 * (s6e * x6e + c6e * y6e)  # (N, 2, 2, 3)
    x4 = c5[..., None] * (c6e * x6e - s6e * y6e) - s5[..., None] * z6[:, None, None, :]
    c1e = c1[:, :, None]
    s1e = s1[:, :, None]
    px = c1e * p4[..., 0] + s1e * p4[..., 1]  # p_14 in frame 1 (planar part), (N, 2, 2)
    py = p4[..., 2] - d1
    q234 = np.arctan2(x4[..., 2], c1e * x4[..., 0] + s1e * x4[..., 1])

    # Planar two-link elbow: (px, py) = Rot(q2) (a2 + a3 c3, a3 s3).
    dist2 = px * px + py * py
    dist = np.sqrt(dist2)
    reach3 = (dist <= abs(a2 + a3) + reach_tol) & (dist >= abs(a2 - a3) - reach_tol)
    denom = 2.0 * a2 * a3
    c3 = np.clip((dist2 - a2 * a2 - a3 * a3) / denom, -1.0, 1.0)
    # 1 - c3^2 factored for accuracy near the stretched / folded configurations.
    s3sq = ((a2 + a3) ** 2 - dist2) * (dist2 - (a2 - a3) ** 2) / (denom * denom)
    s3abs = np.sqrt(np.clip(s3sq, 0.0, 1.0))
    elbow_sing = s3abs < merge_tol
    s3 = s3abs[..., None] * sgn  # (N, 2, 2, 2)
    q3 = np.arctan2(s3, c3[..., None])
    q2 = np.arctan2(py, px)[..., None] - np.arctan2(a3 * s3, a2 + a3 * c3[..., None])
    q4 = q234[..., None] - q2 - q3

    q = np.empty((n, 2, 2, 2, 6))
    q[..., 0] = q1[:, :, None, None]
    q[..., 1] = q2
    q[..., 2] = q3
    q[..., 3] = q4
    q[..., 4] = q5[..., None]
    q[..., 5] = q6[..., None]
    q = q.reshape(n, _N_BRANCHES, 6)
    reachable = np.empty((n, 2, 2, 2), dtype=bool)
    reachable[...] = (reach1[:, None, None] & reach3)[..., None]
    flags = np.empty((n, 2, 2, 2), dtype=np.uint8)
    flags[...] = (
        (wrist_sing[:, :, None, None] * _WRIST)
        | (shoulder_sing[:, None, None, None] * _SHOULDER)
        | (elbow_sing[..., None] * _ELBOW)
    )
    return _wrap(q), reachable.reshape(n, _N_BRANCHES), flags.reshape(n, _N_BRANCHES)


def ik(
    X_DT: Any,
    tool: ArrayLike | None = None,
    q_limits: ArrayLike | None = None,
    include_twins: bool = True,
    dh: UR5eDH = UR5E,
    *,
    on_invalid: str = "raise",
    q6_singular: float = 0.0,
    wrist_singular_tol: float = 1e-10,
    merge_tol: float = 1e-7,
    reach_tol: float = 1e-10,
    limit_tol: float = 1e-10,
    ortho_tol: float = 1e-6,
    _pose_name: str = "X_DT",
) -> IKResult:
    """Closed-form IK of the UR5e for one or N poses of T in the DH base frame D.

    Computes all 8 analytic branches (vectorised over poses and branches), keeps those inside
    ``q_limits`` and, with ``include_twins``, adds every +-2 pi twin of every joint that fits
    the limits (up to 2**5 per branch for +-2 pi limits). Without twins each branch gives one
    solution: per joint the in-limits representative with the smallest 2 pi offset.

    Args:
      X_DT: pose(s) of the tool frame T (the flange without ``tool``) in D [m]: a 4x4 array,
        an (N, 4, 4) array, a RigidTransform or a sequence of them.
      tool: optional X_6T (4x4), the tool frame on the flange; IK solves for X_D6 = X_DT X_6T^-1.
      q_limits: (6, 2) [lower, upper] per joint [rad]; defaults to ``dh.q_limits``.
      include_twins: whether to add the +-2 pi twins.
      dh: the arm's parameters.
      on_invalid: "raise" (InvalidInputError for a non-finite or non-rigid pose) or "flag"
        (such poses get ``IKStatus.INVALID_INPUT`` and no solutions). Wrong shapes always raise.
      q6_singular: q6 [rad] chosen at a wrist singularity (|sin q5| < wrist_singular_tol),
        where joints 2, 3, 4 and 6 turn about parallel axes and only q2 + q3 + q4 +- q6 is
        determined. Where the elbow cannot reach with q6 = q6_singular, the nearest q6 it can
        reach is used (the elbow is then at its reach boundary). The pose is reached exactly.
      wrist_singular_tol: |sin q5| below which a solution is wrist singular.
      merge_tol: |cos(q1 - phi)| or |sin q3| below which a solution is shoulder or elbow
        singular (two analytic branches coincide).
      reach_tol: slack [m] on the reach boundaries: a pose up to reach_tol beyond reach gets
        the boundary solution, which misses it by up to reach_tol.
      limit_tol: slack [rad] on the joint limits; values within it are clipped into the limits.
      ortho_tol: tolerance on |R^T R - I| and on the last row of each pose.

    Returns:
      An IKResult with N = 1 for a single pose.
    """
    X, single, input_ok = _validated_poses(X_DT, _pose_name, ortho_tol, on_invalid)
    X_6T = _tool_matrix(tool, ortho_tol)
    lim = _limits_array(q_limits, dh)
    for name, value in (
        ("q6_singular", q6_singular),
        ("wrist_singular_tol", wrist_singular_tol),
        ("merge_tol", merge_tol),
        ("reach_tol", reach_tol),
        ("limit_tol", limit_tol),
    ):
        if not math.isfinite(value) or (name != "q6_singular" and value < 0):
            raise InvalidInputError(
                f"{name} must be a finite{' non-negative' if name != 'q6_singular' else ''} "
                f"number, got {value!r}"
            )
    n = X.shape[0]
    X = np.where(input_ok[:, None, None], X, np.eye(4))
    if X_6T is not None:
        R_6T = X_6T[:3, :3]
        p_6T = X_6T[:3, 3]
        X_D6 = np.empty_like(X)
        X_D6[:] = np.eye(4)
        X_D6[:, :3, :3] = X[:, :3, :3] @ R_6T.T
        X_D6[:, :3, 3] = X[:, :3, 3] - X_D6[:, :3, :3] @ p_6T
        X = X_D6
    q_base, reachable, flags = _analytic_branches(
        X[:, :3, :3], X[:, :3, 3], dh, reach_tol, wrist_singular_tol, merge_tol, q6_singular
    )
    reachable = reachable & input_ok[:, None]

    # Twins: every joint value q + 2 pi k inside the limits, for k over the range any joint
    # value in [-pi, pi) could need.
    lo = lim[:, 0] - limit_tol
    hi = lim[:, 1] + limit_tol
    k_all = np.arange(
        math.ceil((lo.min() - math.pi) / TWO_PI), math.floor((hi.max() + math.pi) / TWO_PI) + 1
    )
    values = q_base[..., None] + TWO_PI * k_all  # (N, 8, 6, m)
    in_lim = (values >= lo[:, None]) & (values <= hi[:, None])
    in_lim &= reachable[:, :, None, None]
    nb = n * _N_BRANCHES
    m = k_all.size
    flat_in = in_lim.reshape(nb, 6, m)
    c = np.count_nonzero(flat_in, axis=2)  # options per (pose-branch, joint)
    # Compact per (pose-branch, joint) the in-limit values first, ascending in k, clipped.
    order = np.argsort(~flat_in, axis=2, kind="stable")
    cv = q_base.reshape(nb, 6, 1) + TWO_PI * k_all[order]
    cv = np.clip(cv, lim[:, 0, None], lim[:, 1, None])
    cv_flat = cv.reshape(-1)
    if include_twins:
        # Cartesian product of the per-joint options, joint 0 slowest, built level by level:
        # level j holds the distinct prefixes (q1..q_{j+1}); each prefix value is repeated for
        # the remaining joints' option count.
        src = np.arange(nb)
        cols = []
        for j in range(6):
            cj = c[src, j]
            src = np.repeat(src, cj)
            starts_j = np.cumsum(cj) - cj
            digit = np.arange(src.size) - np.repeat(starts_j, cj)
            value = cv_flat[src * (6 * m) + j * m + digit]
            if j < 5:
                rest = np.prod(c[src, j + 1 :], axis=1)
                cols.append((value, rest))
            else:
                cols.append((value, None))
        total = src.size
        q_flat = np.empty((total, 6))
        for j, (value, rest) in enumerate(cols):
            q_flat[:, j] = value if rest is None else np.repeat(value, rest)
    else:
        n_per = np.all(c > 0, axis=1).astype(np.int64)
        # Per joint the in-limit k with the smallest |k| (order 0, -1, 1, -2, 2, ...), located
        # in the compact order by counting the in-limit k below it.
        pref = np.argsort(np.abs(k_all) * 2 + (k_all > 0), kind="stable")
        k_pick = pref[np.argmax(flat_in[:, :, pref], axis=2)]  # (nb, 6)
        below = np.cumsum(flat_in, axis=2) - flat_in
        pick = np.take_along_axis(below, k_pick[:, :, None], axis=2)[:, :, 0]
        src = np.flatnonzero(n_per)
        total = src.size
        q_flat = np.take_along_axis(cv[src], pick[src][:, :, None], axis=2)[:, :, 0]
    pose = src // _N_BRANCHES
    counts = np.bincount(pose, minlength=n)
    k_max = int(counts.max()) if n > 0 else 0
    valid = np.arange(k_max)[None, :] < counts[:, None]
    q_out = np.full((n, k_max, 6), np.nan)
    q_out[valid] = q_flat
    branch = np.full((n, k_max), -1, dtype=np.int8)
    branch[valid] = src % _N_BRANCHES
    sing = np.zeros((n, k_max), dtype=np.uint8)
    sing[valid] = flags.reshape(nb)[src]

    status = np.zeros(n, dtype=np.int8)  # IKStatus.OK
    if k_max > 0:
        any_flags = np.bitwise_or.reduce(sing, axis=1)
        status[(any_flags & _ELBOW) != 0] = _ST_ELBOW
        status[(any_flags & _SHOULDER) != 0] = _ST_SHOULDER
        status[(any_flags & _WRIST) != 0] = _ST_WRIST
    status[counts == 0] = _ST_LIMITS
    status[~np.any(reachable, axis=1)] = _ST_REACH
    status[~input_ok] = _ST_INVALID

    q_branches = np.where(reachable[..., None], q_base, np.nan)
    return IKResult(
        q=q_out,
        valid=valid,
        branch=branch,
        singularity=sing,
        status_code=status,
        q_branches=q_branches,
        branch_reachable=reachable,
        single=single,
    )


# ---------------------------------------------------------------------------------------------
# Branch selection
# ---------------------------------------------------------------------------------------------


class SelectionReason(enum.IntEnum):
    """Outcome of ``select_nearest``."""

    OK = 0
    NO_SOLUTIONS = 1  # no candidates at all
    NEAR_WRIST_SINGULARITY = 2  # every candidate has |sin q5| < singularity_margin
    NEAR_JOINT_LIMITS = 3  # every candidate is within limit_margin of a joint limit
    NEAR_SINGULARITY_OR_LIMITS = 4  # every candidate was rejected, for either reason


@dataclasses.dataclass(frozen=True, eq=False)
class BranchSelection:
    """The chosen IK solution of one pose.

    Attributes:
      index: row of the chosen solution among the candidates, -1 when none qualifies.
      q: the chosen joint angles [rad], shape (6,); NaN when none qualifies.
      cost: weighted joint-space distance to q_current [rad]; inf when none qualifies.
      reason: why, as a SelectionReason.
      n_candidates: number of candidates considered.
      n_near_singularity: candidates rejected for |sin q5| < singularity_margin.
      n_near_limits: candidates rejected for being within limit_margin of a limit.
    """

    index: int
    q: NDArray[np.float64]
    cost: float
    reason: SelectionReason
    n_candidates: int
    n_near_singularity: int
    n_near_limits: int

    @property
    def ok(self) -> bool:
        return self.reason == SelectionReason.OK


@dataclasses.dataclass(frozen=True, eq=False)
class BatchBranchSelection:
    """The chosen IK solution of each of N poses; fields as in BranchSelection, per pose.

    Attributes:
      index: (N,) int, -1 where none qualifies.
      q: (N, 6) [rad], NaN rows where none qualifies.
      cost: (N,) [rad], inf where none qualifies.
      reason_code: (N,) SelectionReason values as ints.
    """

    index: NDArray[np.int64]
    q: NDArray[np.float64]
    cost: NDArray[np.float64]
    reason_code: NDArray[np.int8]

    @property
    def reason(self) -> tuple[SelectionReason, ...]:
        return tuple(SelectionReason(int(c)) for c in self.reason_code)

    @property
    def ok(self) -> NDArray[np.bool_]:
        return self.reason_code == SelectionReason.OK


def _selection_args(
    q_limits: ArrayLike | None,
    weights: ArrayLike | None,
    singularity_margin: float,
    limit_margin: float,
    dh: UR5eDH,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    lim = _limits_array(q_limits, dh)
    if weights is None:
        w = np.ones(6)
    else:
        w = np.asarray(weights, dtype=float)
        if w.shape != (6,) or not np.all(np.isfinite(w)) or not np.all(w > 0):
            raise InvalidInputError(
                f"weights must be six positive finite numbers (one per joint); got {weights!r}"
            )
    if not (math.isfinite(singularity_margin) and 0.0 <= singularity_margin < 1.0):
        raise InvalidInputError(
            f"singularity_margin bounds |sin q5| and must lie in [0, 1); got {singularity_margin!r}"
        )
    if not (math.isfinite(limit_margin) and limit_margin >= 0.0):
        raise InvalidInputError(
            f"limit_margin must be a non-negative finite angle [rad]; got {limit_margin!r}"
        )
    return lim, w


def _select_core(
    q: NDArray[np.float64],
    valid: NDArray[np.bool_],
    q_current: NDArray[np.float64],
    lim: NDArray[np.float64],
    w: NDArray[np.float64],
    singularity_margin: float,
    limit_margin: float,
) -> tuple[NDArray[Any], ...]:
    """q (N, K, 6), valid (N, K), q_current (N, 6). Vectorised over N.

    Returns (index, q, cost, reason, n_valid, n_near_singularity, n_near_limits), each per pose.
    """
    n, k = valid.shape
    qz = np.where(valid[..., None], q, 0.0)
    near_sing = valid & (np.abs(np.sin(qz[..., 4])) < singularity_margin)
    near_lim = valid & np.any(
        (qz < lim[:, 0] + limit_margin) | (qz > lim[:, 1] - limit_margin), axis=2
    )
    ok = valid & ~near_sing & ~near_lim
    cost = np.sqrt(np.sum(w * (qz - q_current[:, None, :]) ** 2, axis=2))
    cost = np.where(ok, cost, np.inf)
    if k > 0:
        idx = np.argmin(cost, axis=1)
        best = cost[np.arange(n), idx]
    else:
        idx = np.zeros(n, dtype=np.int64)
        best = np.full(n, np.inf)
    found = np.isfinite(best)
    q_sel = np.full((n, 6), np.nan)
    if k > 0:
        q_sel[found] = q[np.flatnonzero(found), idx[found]]
    idx = np.where(found, idx, -1)
    n_valid = np.count_nonzero(valid, axis=1)
    n_sing = np.count_nonzero(near_sing, axis=1)
    n_lim = np.count_nonzero(near_lim, axis=1)
    reason = np.full(n, SelectionReason.OK, dtype=np.int8)
    none = ~found
    reason[none] = SelectionReason.NEAR_SINGULARITY_OR_LIMITS
    reason[none & (n_sing == n_valid)] = SelectionReason.NEAR_WRIST_SINGULARITY
    reason[none & (n_lim == n_valid) & (n_sing < n_valid)] = SelectionReason.NEAR_JOINT_LIMITS
    reason[n_valid == 0] = SelectionReason.NO_SOLUTIONS
    return idx, q_sel, best, reason, n_valid, n_sing, n_lim


def select_nearest(
    solutions: IKResult | ArrayLike,
    q_current: ArrayLike,
    q_limits: ArrayLike | None = None,
    weights: ArrayLike | None = None,
    singularity_margin: float = 0.05,
    limit_margin: float = 0.02,
    *,
    pose_index: int = 0,
    dh: UR5eDH = UR5E,
) -> BranchSelection:
    """Pick the IK solution nearest to q_current in a weighted joint-space metric.

    The cost is ``sqrt(sum_j weights_j (q_j - q_current_j)^2)`` [rad], without wrapping: a
    2 pi twin is a different configuration. Candidates with ``|sin q5| < singularity_margin``
    or within ``limit_margin`` [rad] of a joint limit are rejected. Ties go to the lower index.

    Args:
      solutions: candidate joint vectors, shape (K, 6) [rad] (K may be 0), or an IKResult
        (then its pose ``pose_index`` is used).
      q_current: the current joint angles [rad], shape (6,).
      q_limits: (6, 2) [lower, upper] [rad]; defaults to ``dh.q_limits``.
      weights: six positive per-joint weights; defaults to ones.
      singularity_margin: rejection threshold on |sin q5|, in [0, 1).
      limit_margin: rejection distance to the joint limits [rad], >= 0.

    Returns:
      A BranchSelection; ``reason`` says why nothing qualified when ``index == -1``.
    """
    if isinstance(solutions, IKResult):
        if not 0 <= pose_index < len(solutions):
            raise InvalidInputError(
                f"pose_index must be in [0, {len(solutions)}) for this IKResult; got {pose_index}"
            )
        cand = solutions.solutions(pose_index)
    else:
        try:
            cand = np.asarray(solutions, dtype=float)
        except (TypeError, ValueError) as exc:
            raise InvalidInputError(
                f"solutions must be a (K, 6) array of joint angles [rad] or an IKResult; got "
                f"an object of type {type(solutions).__name__}"
            ) from exc
        if cand.size == 0:
            cand = cand.reshape(0, 6)
        if cand.ndim != 2 or cand.shape[1] != 6:
            raise InvalidInputError(
                f"solutions must have shape (K, 6) (K >= 0 joint vectors in rad) or be an "
                f"IKResult; got shape {cand.shape}"
            )
        if not np.all(np.isfinite(cand)):
            raise InvalidInputError("solutions must be finite; drop NaN/inf rows first")
    qc, single = _as_q(q_current, "q_current")
    if not single:
        raise InvalidInputError(
            f"q_current must have shape (6,) for one pose (use select_nearest_batch for N "
            f"poses); got shape {qc.shape}"
        )
    lim, w = _selection_args(q_limits, weights, singularity_margin, limit_margin, dh)
    idx, q_sel, best, reason, n_valid, n_sing, n_lim = _select_core(
        cand[None], np.ones((1, cand.shape[0]), dtype=bool), qc, lim, w,
        singularity_margin, limit_margin,
    )  # fmt: skip
    return BranchSelection(
        index=int(idx[0]),
        q=q_sel[0],
        cost=float(best[0]),
        reason=SelectionReason(int(reason[0])),
        n_candidates=int(n_valid[0]),
        n_near_singularity=int(n_sing[0]),
        n_near_limits=int(n_lim[0]),
    )


def select_nearest_batch(
    result: IKResult,
    q_current: ArrayLike,
    q_limits: ArrayLike | None = None,
    weights: ArrayLike | None = None,
    singularity_margin: float = 0.05,
    limit_margin: float = 0.02,
    dh: UR5eDH = UR5E,
) -> BatchBranchSelection:
    """``select_nearest`` for every pose of an IKResult at once (vectorised over poses).

    Args:
      result: IK solutions of N poses.
      q_current: (6,) shared by all poses or (N, 6) per pose [rad].
      Other arguments as in ``select_nearest``.

    Returns:
      A BatchBranchSelection with index into ``result.q[i]`` per pose.
    """
    if not isinstance(result, IKResult):
        raise InvalidInputError(
            f"result must be an IKResult; got an object of type {type(result).__name__}"
        )
    n = len(result)
    qc, single = _as_q(q_current, "q_current")
    if single:
        qc = np.broadcast_to(qc, (n, 6))
    elif qc.shape[0] != n:
        raise InvalidInputError(
            f"q_current must have shape (6,) or ({n}, 6) for {n} poses; got shape {qc.shape}"
        )
    lim, w = _selection_args(q_limits, weights, singularity_margin, limit_margin, dh)
    idx, q_sel, best, reason, *_ = _select_core(
        result.q, result.valid, qc, lim, w, singularity_margin, limit_margin
    )
    return BatchBranchSelection(index=idx, q=q_sel, cost=best, reason_code=reason)


# ---------------------------------------------------------------------------------------------
# base_link frame
# ---------------------------------------------------------------------------------------------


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


def ik_base_link(X_BT: Any, tool: ArrayLike | None = None, **kwargs: Any) -> IKResult:
    """``ik`` for poses X_BT of the tool frame in the UR ``base_link`` frame B.

    Args:
      X_BT: a 4x4 array, an (N, 4, 4) array, a RigidTransform or a sequence of them [m].
      tool: optional X_6T (4x4).
      kwargs: the other keyword arguments of ``ik`` (q_limits, include_twins, dh, ...).
    """
    X, single = _pose_array(X_BT, "X_BT")
    with np.errstate(invalid="ignore", over="ignore"):  # ik reports non-finite poses by name
        X_DT = X_DHBase_BaseLink @ X
    return ik(X_DT[0] if single else X_DT, tool, _pose_name="X_BT", **kwargs)


# ---------------------------------------------------------------------------------------------
# Timing
# ---------------------------------------------------------------------------------------------


def benchmark_ik(
    n_poses: int = 1000,
    seed: int = 0,
    *,
    repeats: int = 7,
    n_single: int = 200,
    dh: UR5eDH = UR5E,
) -> dict[str, float | int]:
    """Time ``ik`` (all 8 branches and their 2 pi twins) on poses FK gives for random q.

    Joint angles are drawn uniformly inside the joint limits with ``numpy.random.default_rng``
    (``seed``), so every pose is reachable.

    Args:
      n_poses: number of poses in the batch (>= 1).
      seed: random seed.
      repeats: batch calls timed; the median is reported.
      n_single: poses also solved one call at a time (<= n_poses).
      dh: the arm's parameters.

    Returns:
      A dict: ``batch_us_per_pose_median`` (median over repeats of batch time / n_poses [us]),
      ``batch_no_twins_us_per_pose_median`` (the same with ``include_twins=False``),
      ``single_call_us_median`` (median of one-pose calls, twins included [us]),
      ``success_rate`` (poses with at least one solution), ``recovered_rate`` (poses whose
      sampled q is among the solutions up to 2 pi), ``max_fk_error`` (max |FK(IK(X)) - X|
      entry over all solutions), ``mean_solutions_per_pose``, ``n_poses``, ``seed``.
    """
    if n_poses < 1 or repeats < 1 or not 0 <= n_single <= n_poses:
        raise InvalidInputError(
            f"need n_poses >= 1, repeats >= 1 and 0 <= n_single <= n_poses; got "
            f"n_poses={n_poses}, repeats={repeats}, n_single={n_single}"
        )
    rng = np.random.default_rng(seed)
    lim = dh.q_limits
    q = rng.uniform(lim[:, 0], lim[:, 1], size=(n_poses, 6))
    X = fk(q, dh=dh)

    result = ik(X, dh=dh)  # warm-up, and the result checked below
    batch = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        ik(X, dh=dh)
        batch.append(time.perf_counter() - t0)
    batch_no_twins = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        ik(X, include_twins=False, dh=dh)
        batch_no_twins.append(time.perf_counter() - t0)
    single = []
    for i in range(n_single):
        t0 = time.perf_counter()
        ik(X[i], dh=dh)
        single.append(time.perf_counter() - t0)

    pose_of = np.nonzero(result.valid)[0]
    fk_err = float(np.max(np.abs(fk(result.q[result.valid], dh=dh) - X[pose_of])))
    diff = np.remainder(result.q - q[:, None, :] + np.pi, 2 * np.pi) - np.pi
    match = np.all(np.abs(diff) < 1e-7, axis=2) & result.valid
    return {
        "n_poses": int(n_poses),
        "seed": int(seed),
        "batch_us_per_pose_median": float(np.median(batch) / n_poses * 1e6),
        "batch_no_twins_us_per_pose_median": float(np.median(batch_no_twins) / n_poses * 1e6),
        "single_call_us_median": float(np.median(single) * 1e6) if single else float("nan"),
        "success_rate": float(np.mean(result.success)),
        "recovered_rate": float(np.mean(np.any(match, axis=1))),
        "max_fk_error": fk_err,
        "mean_solutions_per_pose": float(np.mean(result.n_solutions)),
    }
