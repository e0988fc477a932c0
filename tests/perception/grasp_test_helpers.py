"""Helpers shared by the perception tests (a unique module name, importable from tests)."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from perception.grasps.grasp_set import GraspSet


def random_grasps(n: int, seed: int = 0, frame: str = "camera") -> GraspSet:
    rng = np.random.default_rng(seed)
    return GraspSet(
        rotations=Rotation.random(n, random_state=seed).as_matrix().reshape(n, 3, 3),
        translations=rng.uniform(-0.2, 0.2, (n, 3)),
        widths=rng.uniform(0.0, 0.1, n),
        heights=np.full(n, 0.02),
        depths=rng.choice([0.01, 0.02, 0.03, 0.04], n),
        scores=rng.uniform(0, 1, n),
        object_ids=rng.integers(-1, 10, n),
        frame=frame,
    )
