"""Dense trajectory checks: sample spacing, and edges between samples that cross an obstacle."""

import numpy as np
import pytest

from planning import GraspedObject, InvalidInputError, check_trajectory, dense_samples, parameterize


class SlabWorld:
    """Joint 0 forbidden in a thin slab; edges checked finely (1e-5 rad), states exactly."""

    def __init__(self, lo: float, hi: float):
        self.lo, self.hi = lo, hi
        self.lower, self.upper = np.full(6, -np.pi), np.full(6, np.pi)

    def _blocked(self, Q):
        Q = np.atleast_2d(Q)
        return (Q[:, 0] > self.lo) & (Q[:, 0] < self.hi)

    def configs_free(self, Q):
        return ~self._blocked(Q)

    def edges_free(self, pairs):
        out = []
        for a, b in pairs:
            n = max(2, int(np.ceil(np.linalg.norm(b - a) / 1e-5)) + 1)
            s = np.linspace(0, 1, n)[:, None]
            out.append(not self._blocked(a + s * (b - a)).any())
        return np.array(out)


def _timed(path):
    return parameterize(np.asarray(path, dtype=float), np.pi, 5.0).trajectory


def test_dense_samples_are_within_the_step_everywhere():
    traj = _timed([[0, 0, 0, 0, 0, 0], [1.0, -0.5, 0.3, 0, 0.2, 0], [1.5, 0.5, 0.0, 0.4, 0, 1]])
    for step in (0.01, 0.003):
        t, Q = dense_samples(traj, step)
        assert t[0] == 0.0 and t[-1] == pytest.approx(traj.duration)
        assert np.all(np.diff(t) > 0)
        assert np.linalg.norm(np.diff(Q, axis=0), axis=1).max() <= step
        np.testing.assert_allclose(Q, traj.value(t))
    with pytest.raises(InvalidInputError):
        dense_samples(traj, 0.0)


def test_an_obstacle_between_two_samples_is_caught_by_the_edges():
    traj = _timed([np.zeros(6), np.r_[1.0, np.zeros(5)]])
    t, Q = dense_samples(traj, 0.01)
    # A slab thinner than the spacing, strictly between two consecutive samples.
    k = int(np.argmin(np.abs(Q[:, 0] - 0.5)))
    lo = Q[k, 0] + 0.2 * (Q[k + 1, 0] - Q[k, 0])
    hi = Q[k, 0] + 0.4 * (Q[k + 1, 0] - Q[k, 0])
    world = SlabWorld(lo, hi)
    assert world.configs_free(Q).all(), "no sample lies in the slab"
    check = check_trajectory(traj, world, 0.01)
    assert not check.free
    assert check.t_collision == pytest.approx(t[k])
    assert check_trajectory(traj, SlabWorld(2.0, 2.1), 0.01).free


def test_grasped_object_box_width_and_frame():
    X_WO = np.eye(4)
    X_WO[:3, 3] = [0.5, 0.1, 0.03]
    box = GraspedObject.box(X_WO, [0.04, 0.06, 0.06])
    X_WG = np.eye(4)
    X_WG[:3, :3] = np.c_[[0, 0, -1.0], [0, 1.0, 0], [1.0, 0, 0]]  # down, closing along y
    X_WG[:3, 3] = [0.5, 0.1, 0.03]
    assert box.width(X_WG) == pytest.approx(0.06)
    yawed = X_WG.copy()
    yawed[:3, :3] = np.c_[[0, 0, -1.0], [1.0, 0, 0], [0, -1.0, 0]]  # closing along x
    assert box.width(yawed) == pytest.approx(0.04)
    P_G = box.in_grasp_frame(X_WG)
    np.testing.assert_allclose(P_G.min(axis=0), [-0.03, -0.03, -0.02])
    with pytest.raises(InvalidInputError):
        GraspedObject(np.zeros((4, 3)))
    with pytest.raises(InvalidInputError):
        GraspedObject.box(X_WO, [0.04, 0.0, 0.06])
