"""The trial benchmark's labels are executable by the trial's gripper."""

import numpy as np

from perception.grasps.antipodal import AntipodalSamplerConfig, sample_antipodal_grasps
from perception.grasps.gripper import GripperSpec
from station.bench.trials import bench_objects, label_sampler
from station.trials import TrialConfig
from station.trials.rig import start_collisions
from station.trials.timeline import trial_plans

SPEC = GripperSpec()


def _start_collisions(sampler: AntipodalSamplerConfig, config: TrialConfig) -> tuple[int, int]:
    """(labels, labels whose open gripper at the trial's pre-grasp pose penetrates the object
    or the table), over the benchmark objects; the trial's own start check, no simulation."""
    rng = np.random.default_rng(1)
    labels = hits = 0
    for geometry in bench_objects(0):
        g = sample_antipodal_grasps(geometry.surface_mesh(), SPEC, rng, sampler)
        g = g[: min(len(g), 40)].transformed(np.eye(4), "world")
        plans = trial_plans(g, SPEC, config)
        hits += int(start_collisions(geometry, np.eye(4), [], SPEC, plans, config).sum())
        labels += len(g)
    return labels, hits


def test_bench_labels_start_clear_of_object_and_table():
    config = TrialConfig()
    sampler = label_sampler(SPEC, config)
    assert sampler.box_model.approach_clearance == config.protocol.approach_distance
    labels, hits = _start_collisions(sampler, config)
    assert labels > 60 and hits == 0
    # graspnetAPI's small boxes (the sampler's default) let the housing start in the table.
    labels, hits = _start_collisions(AntipodalSamplerConfig(), config)
    assert labels > 60 and hits > 5
