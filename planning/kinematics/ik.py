"""Closed-form UR5e inverse kinematics: all 8 analytic branches and their +-2 pi twins, vectorised.

Branch indexing and frames: see :mod:`planning.kinematics.dh`.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planning.errors import InvalidInputError
from planning.kinematics.dh import N_BRANCHES, TWO_PI, UR5E, UR5eDH, X_DHBase_BaseLink
from planning.kinematics.inputs import limits_array, pose_array, tool_matrix, validated_poses

_NEAR_WRIST = 1e-6  # |sin q5| below which q6 may be nudged into the elbow's reach
_WRIST_NUDGE_TOL = 1e-12  # largest pose change [rad, ~m] such a nudge may cause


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
    q = q.reshape(n, N_BRANCHES, 6)
    reachable = np.empty((n, 2, 2, 2), dtype=bool)
    reachable[...] = (reach1[:, None, None] & reach3)[..., None]
    flags = np.empty((n, 2, 2, 2), dtype=np.uint8)
    flags[...] = (
        (wrist_sing[:, :, None, None] * _WRIST)
        | (shoulder_sing[:, None, None, None] * _SHOULDER)
        | (elbow_sing[..., None] * _ELBOW)
    )
    return _wrap(q), reachable.reshape(n, N_BRANCHES), flags.reshape(n, N_BRANCHES)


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
    X, single, input_ok = validated_poses(X_DT, _pose_name, ortho_tol, on_invalid)
    X_6T = tool_matrix(tool, ortho_tol)
    lim = limits_array(q_limits, dh)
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
    nb = n * N_BRANCHES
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
    pose = src // N_BRANCHES
    counts = np.bincount(pose, minlength=n)
    k_max = int(counts.max()) if n > 0 else 0
    valid = np.arange(k_max)[None, :] < counts[:, None]
    q_out = np.full((n, k_max, 6), np.nan)
    q_out[valid] = q_flat
    branch = np.full((n, k_max), -1, dtype=np.int8)
    branch[valid] = src % N_BRANCHES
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


def ik_base_link(X_BT: Any, tool: ArrayLike | None = None, **kwargs: Any) -> IKResult:
    """``ik`` for poses X_BT of the tool frame in the UR ``base_link`` frame B.

    Args:
      X_BT: a 4x4 array, an (N, 4, 4) array, a RigidTransform or a sequence of them [m].
      tool: optional X_6T (4x4).
      kwargs: the other keyword arguments of ``ik`` (q_limits, include_twins, dh, ...).
    """
    X, single = pose_array(X_BT, "X_BT")
    with np.errstate(invalid="ignore", over="ignore"):  # ik reports non-finite poses by name
        X_DT = X_DHBase_BaseLink @ X
    return ik(X_DT[0] if single else X_DT, tool, _pose_name="X_BT", **kwargs)
