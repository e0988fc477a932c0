"""Choosing among IK solutions: the nearest branch/twin to a reference configuration."""

from __future__ import annotations

import dataclasses
import enum
import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planning.errors import InvalidInputError
from planning.kinematics.dh import UR5E, UR5eDH
from planning.kinematics.ik import IKResult
from planning.kinematics.inputs import as_q, limits_array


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
    lim = limits_array(q_limits, dh)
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
    qc, single = as_q(q_current, "q_current")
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
    qc, single = as_q(q_current, "q_current")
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
