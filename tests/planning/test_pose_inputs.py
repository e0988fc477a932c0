"""Planning's one pose coercion (planning.kinematics.inputs.pose_matrix) at each entry point."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from planning.cartesian import straight_line
from planning.errors import InvalidInputError
from planning.grasped import GraspedObject
from planning.kinematics.arm_model import UR5eArm
from planning.kinematics.inputs import pose_matrix, poses_as_given

GOOD = RigidTransform(RollPitchYaw(0.3, -0.2, 1.0), [0.4, 0.1, 0.3])
SHEARED = np.eye(4)
SHEARED[0, 1] = 0.2
BAD = {
    "nan": np.full((4, 4), np.nan),
    "sheared": SHEARED,
    "mirrored": np.diag([1.0, 1.0, -1.0, 1.0]),
    "last row": np.vstack([np.eye(4)[:3], [0.0, 0.0, 1.0, 1.0]]),
    "shape": np.eye(3),
    "text": "identity",
}


def test_pose_matrix_takes_arrays_and_rigid_transforms_alike():
    M = pose_matrix(GOOD, "X")
    np.testing.assert_array_equal(M, GOOD.GetAsMatrix4())
    np.testing.assert_array_equal(pose_matrix(GOOD.GetAsMatrix4().tolist(), "X"), M)
    M[0, 3] = 9.0  # a copy: the caller's pose is untouched
    assert GOOD.translation()[0] == pytest.approx(0.4)
    assert poses_as_given([GOOD, GOOD], "X").shape == (2, 4, 4)


@pytest.mark.parametrize("kind", sorted(BAD))
def test_every_entry_point_refuses_a_bad_pose_by_name(kind):
    X = BAD[kind]
    with pytest.raises(InvalidInputError, match="X_probe"):
        pose_matrix(X, "X_probe")
    with pytest.raises(InvalidInputError, match="X_WB"):
        UR5eArm(X_WB=X)
    with pytest.raises(InvalidInputError, match="X_WO"):
        GraspedObject.box(X, [0.05, 0.05, 0.05])
    with pytest.raises(InvalidInputError, match="X_WT_end"):
        straight_line(UR5eArm(), None, np.zeros(6), X)
