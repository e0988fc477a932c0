"""``pickstation bench data``: how fast the grasp data engine makes labels, trials and scenes.

Keys: ``labels_per_s`` (antipodal labels sampled, filtered and scored per second of process
CPU time on one core, over the procedural categories), ``trials_per_s`` and
``label_trial_agreement`` (simulated trials, see ``station.grasp_trial``), ``scenes_per_min``
(rendered views with filtered labels, ``station.bench_datagen``).
"""

from __future__ import annotations

import os
import platform
import time
from collections.abc import Callable

import numpy as np

from perception.antipodal import sample_antipodal_grasps
from perception.gripper import robotiq_2f85
from station.object_library import CATEGORIES, make_object


def labels_per_s(objects_per_category: int = 2, seed: int = 0) -> dict:
    """Antipodal labels per CPU second on one core (this process), every library category."""
    spec = robotiq_2f85()
    rng = np.random.default_rng(seed)
    meshes = [
        make_object(c, f"{c}_{k}", rng).surface_mesh()
        for c in sorted(CATEGORIES)
        for k in range(objects_per_category)
    ]
    sample_antipodal_grasps(meshes[0], spec, np.random.default_rng(0))  # warm up
    labels, cpu, wall = 0, 0.0, 0.0
    for i, mesh in enumerate(meshes):
        c0, t0 = time.process_time(), time.perf_counter()
        g = sample_antipodal_grasps(mesh, spec, np.random.default_rng([seed, i]))
        cpu += time.process_time() - c0
        wall += time.perf_counter() - t0
        labels += len(g)
    return {
        "labels_per_s": labels / max(cpu, 1e-9),
        "labels_per_wall_s": labels / max(wall, 1e-9),
        "labels": labels,
        "objects": len(meshes),
    }


def bench_data(quick: bool = False, log: Callable[[str], None] = print) -> dict:
    """Every data-engine figure; ``quick`` shortens the runs (smoke tests)."""
    out: dict = {"machine": {"cpus": os.cpu_count(), "platform": platform.platform()}}
    log("labels: antipodal sampling and scoring ...")
    out.update(labels_per_s(1 if quick else 3))
    from station.bench_datagen import bench_datagen
    from station.grasp_trial_bench import benchmark_trials

    log("trials: simulated grasp trials of force-closure labels ...")
    out.update(benchmark_trials(n=9 if quick else 90, log=log))

    log("scenes: generating a small dataset ...")
    out.update(
        {
            f"datagen_{k}" if k != "scenes_per_min" else k: v
            for k, v in bench_datagen(scenes=1 if quick else 4).items()
        }
    )
    return out
