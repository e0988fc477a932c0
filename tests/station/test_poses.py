"""Pose inputs: arrays and RigidTransforms in, a checked 4x4 out, one-line errors."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from station.errors import ScenarioError
from station.poses import pose_matrix_of, rigid_transform_of


def test_arrays_and_rigid_transforms_give_the_same_matrix():
    X = RigidTransform(RollPitchYaw(0.1, -0.4, 2.0), [0.3, -0.2, 0.5])
    np.testing.assert_array_equal(pose_matrix_of(X), X.GetAsMatrix4())
    np.testing.assert_array_equal(pose_matrix_of(X.GetAsMatrix4().tolist()), X.GetAsMatrix4())
    assert rigid_transform_of(X) is X
    np.testing.assert_allclose(
        rigid_transform_of(X.GetAsMatrix4()).GetAsMatrix4(), X.GetAsMatrix4()
    )


@pytest.mark.parametrize(
    "X, fragment",
    [
        (np.eye(3), "finite 4x4"),
        (np.full((4, 4), np.nan), "finite 4x4"),
        ("abc", "4x4 pose"),
        (np.diag([1.0, 1.0, -1.0, 1.0]), "det \\+1"),
        (np.diag([2.0, 1.0, 1.0, 1.0]), "orthonormal"),
        (np.r_[np.eye(4)[:3], [[0, 0, 1, 1]]], "last row"),
    ],
)
def test_bad_poses_name_the_input(X, fragment):
    with pytest.raises(ScenarioError, match=fragment) as info:
        pose_matrix_of(X, "X_WO")
    assert str(info.value).startswith("X_WO must")
