"""Timing of the closed-form UR5e IK (``pickstation bench planning`` reports it too).

Run ``python -m station.bench.kinematics`` to print ``benchmark_ik()`` (defaults: 1000 poses,
seed 0) as JSON.
"""

from __future__ import annotations

import json
import time

import numpy as np

from planning.errors import InvalidInputError
from planning.kinematics.dh import UR5E, UR5eDH
from planning.kinematics.fk import fk
from planning.kinematics.ik import ik

__all__ = ["benchmark_ik", "main"]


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


def main() -> None:
    """Print ``benchmark_ik()`` with its defaults as JSON."""
    print(json.dumps(benchmark_ik(), indent=2))


if __name__ == "__main__":
    main()
