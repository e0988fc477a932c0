"""Goal sets from IK branches and straight-line tool motions (no station: a free space)."""

import numpy as np
import pytest

from planning import (
    CartesianStatus,
    UR5eArm,
    goal_set,
    interpolate_poses,
    nearest_twin,
    straight_line,
)


class FreeSpace:
    lower = np.r_[np.full(2, -2 * np.pi), -np.pi, np.full(3, -2 * np.pi)]
    upper = -lower

    def config_free(self, q):
        return True

    def configs_free(self, Q):
        return np.ones(len(np.atleast_2d(Q)), bool)

    def edges_free(self, pairs):
        return np.ones(len(pairs), bool)


class Ceiling(FreeSpace):
    """Everything with the tool above z_max collides."""

    def __init__(self, arm, z_max):
        self.arm, self.z_max = arm, z_max

    def config_free(self, q):
        return self.arm.fk(q)[2, 3] < self.z_max

    def configs_free(self, Q):
        return self.arm.fk(np.atleast_2d(Q))[:, 2, 3] < self.z_max

    def edges_free(self, pairs):
        return np.array([self.config_free(a) and self.config_free(b) for a, b in pairs])


ARM = UR5eArm(
    X_WB=np.eye(4), X_6T=np.array([[0, 0, -1, 0], [0, 1, 0, 0], [1, 0, 0, 0.14], [0, 0, 0, 1.0]])
)


def test_nearest_twin_moves_each_joint_within_pi_of_the_reference():
    rng = np.random.default_rng(0)
    for _ in range(100):
        q = rng.uniform(-np.pi, np.pi, 6)
        ref = rng.uniform(-5, 5, 6)
        t = nearest_twin(q, ref, ARM.q_lower, ARM.q_upper)
        np.testing.assert_allclose(np.cos(t), np.cos(q), atol=1e-12)  # same angles
        assert np.all(t >= ARM.q_lower) and np.all(t <= ARM.q_upper)
        # Where the limits hold both neighbouring twins, the nearest is within pi.
        inside = (ref > ARM.q_lower + np.pi) & (ref < ARM.q_upper - np.pi)
        assert np.all(np.abs(t - ref)[inside] <= np.pi + 1e-9)


def test_goal_set_holds_every_branch_and_the_true_configuration():
    rng = np.random.default_rng(1)
    q_true = rng.uniform(-2.5, 2.5, 6)
    X = ARM.fk(q_true)
    goals = goal_set(ARM, np.stack([X, X]), q_true, FreeSpace())
    assert goals.n_poses == 2
    assert len(goals) <= 16 and np.min(np.abs(goals.q - q_true).max(axis=1)) < 1e-9
    np.testing.assert_allclose(ARM.fk(goals.q), np.broadcast_to(X, (len(goals), 4, 4)), atol=1e-9)
    # Duplicates across the two identical poses are removed.
    assert len(goals) == len(np.unique(np.round(goals.q, 6), axis=0))


def test_goal_set_drops_configurations_in_collision():
    q = np.array([0.3, -1.2, 1.5, -1.9, -1.57, 0.2])
    X = ARM.fk(q)
    assert len(goal_set(ARM, X, q, Ceiling(ARM, X[2, 3] - 0.01))) == 0
    assert len(goal_set(ARM, X, q, Ceiling(ARM, X[2, 3] + 0.01))) > 0


def test_unreachable_pose_gives_an_empty_goal_set():
    X = np.eye(4)
    X[:3, 3] = [3.0, 0, 0]
    g = goal_set(ARM, X, np.zeros(6), FreeSpace())
    assert len(g) == 0 and g.n_ik_solutions == 0


def test_straight_line_stays_on_the_line_and_on_one_branch():
    q0 = np.array([0.3, -1.2, 1.5, -1.9, -1.57, 0.2])
    X0 = ARM.fk(q0)
    X1 = X0.copy()
    X1[:3, 3] += [0.05, -0.1, -0.15]
    r = straight_line(ARM, FreeSpace(), q0, X1, step=0.005)
    assert r.success
    P = ARM.fk(r.path)
    a, b = X0[:3, 3], X1[:3, 3]
    d = np.cross(P[:, :3, 3] - a, (b - a) / np.linalg.norm(b - a))
    assert np.abs(d).max() < 1e-9, "every waypoint is on the line"
    np.testing.assert_allclose(
        P[:, :3, :3], np.broadcast_to(X0[:3, :3], P[:, :3, :3].shape), atol=1e-9
    )
    assert np.abs(np.diff(r.path, axis=0)).max() < 0.05
    np.testing.assert_allclose(P[-1], X1, atol=1e-9)


def test_straight_line_failures_have_reasons():
    q0 = np.array([0.3, -1.2, 1.5, -1.9, -1.57, 0.2])
    X0 = ARM.fk(q0)
    far = X0.copy()
    far[:3, 3] += [1.5, 0, 0]
    assert straight_line(ARM, FreeSpace(), q0, far).status is CartesianStatus.UNREACHABLE
    up = X0.copy()
    up[2, 3] += 0.1
    r = straight_line(ARM, Ceiling(ARM, X0[2, 3] + 0.05), q0, up)
    assert r.status is CartesianStatus.IN_COLLISION and 0.3 < r.failed_at < 0.7
    assert (
        straight_line(ARM, Ceiling(ARM, X0[2, 3] - 0.01), q0, up).status
        is CartesianStatus.START_IN_COLLISION
    )


def test_interpolated_poses_are_rigid_and_end_where_asked():
    q = np.array([0.3, -1.2, 1.5, -1.9, -1.57, 0.2])
    A, B = ARM.fk(q), ARM.fk(q + 0.4)
    P = interpolate_poses(A, B, 11)
    np.testing.assert_allclose(P[0], A, atol=1e-12)
    np.testing.assert_allclose(P[-1], B, atol=1e-12)
    R = P[:, :3, :3]
    np.testing.assert_allclose(
        R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12
    )


@pytest.mark.parametrize("bad", [np.zeros(5), np.r_[np.nan, np.zeros(5)]])
def test_bad_start_raises(bad):
    with pytest.raises(ValueError, match="6 finite"):
        straight_line(ARM, FreeSpace(), bad, np.eye(4))
