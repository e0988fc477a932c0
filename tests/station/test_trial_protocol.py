"""The trial-function interface: targets, the output check, dataset meshes refused by name."""

import pickle

import numpy as np
import pytest

from perception.grasps.grasp_set import GraspSet
from perception.grasps.gripper import robotiq_2f85
from station.objects.library import make_object
from station.trials import (
    SimulatedTrials,
    TrialOutputError,
    TrialsUnavailable,
    TrialTarget,
    run_trials,
    targets_of,
)


def _grasps(n: int) -> GraspSet:
    X = np.tile(np.eye(4), (n, 1, 1))
    return GraspSet.from_matrices(X, np.full(n, 0.05), frame="world")


def test_targets_have_every_other_simulatable_object_as_obstacle():
    rng = np.random.default_rng(0)
    a, b = make_object("cuboid", "a", rng), make_object("mug", "b", rng)
    poses = [np.eye(4) * 1.0 for _ in range(3)]
    targets = targets_of(["a", "b", "mesh"], [a, b, None], poses, robotiq_2f85(), seed=4)
    assert [len(t.obstacles) for t in targets] == [1, 1, 2]
    assert targets[0].obstacles[0][0] is b and targets[2].geometry is None
    assert [t.seed for t in targets] == [4000, 4001, 4002]


def test_run_trials_checks_the_output_and_skips_empty_sets():
    target = TrialTarget("a", None, np.eye(4), robotiq_2f85())
    assert run_trials(lambda t, g: 1 / 0, target, _grasps(0)).shape == (0,)
    np.testing.assert_array_equal(
        run_trials(lambda t, g: np.arange(len(g)) % 2, target, _grasps(4)), [0, 1, 0, 1]
    )
    with pytest.raises(TrialOutputError, match=r"must return \(3,\) bool"):
        run_trials(lambda t, g: np.zeros(2, bool), target, _grasps(3))
    with pytest.raises(TrialOutputError, match="must return"):
        run_trials(lambda t, g: np.zeros(3, float), target, _grasps(3))


def test_simulated_trials_refuse_a_target_without_geometry_and_pickle():
    with pytest.raises(TrialsUnavailable, match="'bowl.obj' has no ObjectGeometry"):
        SimulatedTrials()(TrialTarget("bowl.obj", None, np.eye(4), robotiq_2f85()), _grasps(1))
    assert pickle.loads(pickle.dumps(SimulatedTrials())) == SimulatedTrials()
