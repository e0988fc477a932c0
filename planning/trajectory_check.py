"""Dense collision check of a timed joint trajectory: samples no farther apart than a step,
and the straight edges between consecutive samples."""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from planning.collision import describe_contacts
from planning.errors import InvalidInputError


@dataclasses.dataclass
class TrajectoryCheck:
    """free: every sample and every edge between consecutive samples is collision-free;
    times (M,) [s] and samples (M,6) [rad] that were checked; t_collision: the start time of
    the first colliding edge [s] (NaN if free); detail: the colliding pairs there."""

    free: bool
    times: NDArray[np.float64]
    samples: NDArray[np.float64]
    t_collision: float = float("nan")
    detail: str = ""


def dense_samples(
    trajectory, step: float, max_samples: int = 200_000
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Times (M,) [s] and configurations (M,6) [rad] of ``trajectory`` (``duration`` and a
    vectorised ``value(t)``), start and end included, with every pair of consecutive samples
    at most ``step`` apart (Euclidean norm in joint space, as the edge checks measure).

    Intervals that are too long are halved until they are not; raises InvalidInputError
    when that would take more than ``max_samples`` samples.
    """
    if not step > 0:
        raise InvalidInputError(f"step must be > 0 rad, got {step}")
    T = float(trajectory.duration)
    if T <= 0:
        t = np.zeros(1)
        return t, np.atleast_2d(trajectory.value(t))
    t = np.linspace(0.0, T, 17)
    Q = np.atleast_2d(trajectory.value(t))
    while True:
        gaps = np.linalg.norm(np.diff(Q, axis=0), axis=1)
        long = np.flatnonzero(gaps > step)
        if len(long) == 0:
            return t, Q
        if len(t) + len(long) > max_samples:
            raise InvalidInputError(
                f"sampling the trajectory at {step} rad needs more than {max_samples} samples"
            )
        t_mid = 0.5 * (t[long] + t[long + 1])
        Q_mid = np.atleast_2d(trajectory.value(t_mid))
        t = np.insert(t, long + 1, t_mid)
        Q = np.insert(Q, long + 1, Q_mid, axis=0)


def check_trajectory(trajectory, checker, step: float) -> TrajectoryCheck:
    """Check ``trajectory`` densely with ``checker`` (an ``ArmCollisionChecker``): samples at
    most ``step`` [rad] apart (``dense_samples``) and the edges between them (each checked by
    the checker at its own ``edge_step``)."""
    t, Q = dense_samples(trajectory, step)
    if len(Q) == 1:
        free = bool(checker.configs_free(Q)[0])
        return TrajectoryCheck(free, t, Q, float("nan") if free else 0.0)
    ok = np.asarray(checker.edges_free(list(zip(Q[:-1], Q[1:], strict=True))), dtype=bool)
    if ok.all():
        return TrajectoryCheck(True, t, Q)
    k = int(np.argmin(ok))
    detail = ""
    if hasattr(checker, "first_collision_on_edge"):
        _, contacts = checker.first_collision_on_edge(Q[k], Q[k + 1])
        detail = describe_contacts(contacts)
    return TrajectoryCheck(False, t, Q, float(t[k]), detail)
