"""The one interface between grasp trials and their users (datagen outcomes, evaluation).

A trial function takes a :class:`TrialTarget` (the object the grasps close on, its pose, the
scene's other objects, the gripper) and grasps in the world frame, and returns whether each
grasp succeeded. :class:`SimulatedTrials` is the default, the physics trials of
:func:`station.trials.run.run_grasp_trials`; tests and users inject any callable of the same
shape (a stand-in, another simulator, a real robot's log).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Protocol

import numpy as np

from perception.grasps.grasp_set import GraspSet
from perception.grasps.gripper import GripperSpec
from station.errors import StationError
from station.objects.geometry import ObjectGeometry
from station.poses import rigid_transform_of


class TrialsUnavailable(StationError):
    """The trials cannot run for this target (no geometry to simulate); the message says why."""


class TrialOutputError(StationError):
    """A trial function returned something else than one bool per grasp."""


@dataclasses.dataclass(frozen=True, eq=False)
class TrialTarget:
    """What a trial needs to know about the grasped object, in the world frame W.

    Attributes:
      name: the object's name (for messages).
      geometry: its station geometry; None for a dataset mesh (physics trials need one).
      X_WO: (4, 4) pose of the object frame O in W [m].
      gripper: the gripper that grasps.
      seed: recorded for reproducibility (the physics trial itself is deterministic).
      obstacles: the scene's other objects as (geometry, X_WO) pairs, fixed in place; empty
        for the singulated protocol (the object alone on the table).
    """

    name: str
    geometry: ObjectGeometry | None
    X_WO: np.ndarray
    gripper: GripperSpec
    seed: int = 0
    obstacles: tuple[tuple[ObjectGeometry, np.ndarray], ...] = ()


class TrialFn(Protocol):
    """``trial_fn(target, grasps) -> (N,) bool``: success of each grasp (frame ``world``)."""

    def __call__(self, target: TrialTarget, grasps: GraspSet) -> np.ndarray: ...


@dataclasses.dataclass(frozen=True)
class SimulatedTrials:
    """The physics trials (``run_grasp_trials``) as a trial function; picklable, so batch
    workers can carry it. ``config``: a ``TrialConfig`` (default: ``TrialConfig()``)."""

    config: object | None = None

    def __call__(self, target: TrialTarget, grasps: GraspSet) -> np.ndarray:
        from station.trials.run import run_grasp_trials

        if target.geometry is None:
            raise TrialsUnavailable(
                f"object {target.name!r} has no ObjectGeometry (a dataset mesh); trials need one"
            )
        result = run_grasp_trials(
            target.geometry,
            rigid_transform_of(target.X_WO, f"{target.name} X_WO"),
            grasps,
            spec=target.gripper,
            config=self.config,
            seed=target.seed,
            obstacles=[(g, rigid_transform_of(X, "obstacle X_WO")) for g, X in target.obstacles],
        )
        return np.asarray(result.success, dtype=bool)


def run_trials(trial_fn: TrialFn, target: TrialTarget, grasps: GraspSet) -> np.ndarray:
    """``trial_fn(target, grasps)`` checked: (N,) bool, one per grasp; no call for N = 0."""
    if len(grasps) == 0:
        return np.zeros(0, dtype=bool)
    out = np.asarray(trial_fn(target, grasps))
    if out.shape != (len(grasps),) or out.dtype.kind not in "biu":
        raise TrialOutputError(
            f"the trial function returned {out.shape} {out.dtype} for {target.name}'s "
            f"{len(grasps)} grasps; it must return ({len(grasps)},) bool"
        )
    return out.astype(bool)


def targets_of(
    names: Sequence[str],
    geometries: Sequence[ObjectGeometry | None],
    poses: Sequence[np.ndarray],
    gripper: GripperSpec,
    seed: int,
) -> list[TrialTarget]:
    """One target per object of a scene, each with every other (simulatable) object as an
    obstacle; target k gets seed ``seed * 1000 + k``."""
    out = []
    for k, (name, g, X) in enumerate(zip(names, geometries, poses, strict=True)):
        obstacles = tuple(
            (gj, np.asarray(Xj, dtype=float))
            for j, (gj, Xj) in enumerate(zip(geometries, poses, strict=True))
            if j != k and gj is not None
        )
        out.append(
            TrialTarget(name, g, np.asarray(X, dtype=float), gripper, seed * 1000 + k, obstacles)
        )
    return out
