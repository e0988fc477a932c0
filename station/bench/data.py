"""``pickstation bench data``: how fast the grasp data engine makes labels, trials and scenes.

Keys: ``labels_per_s`` (antipodal labels sampled, filtered and scored per second of process
CPU time on one core, over the procedural categories), ``trials_per_s`` and
``label_trial_agreement`` (simulated trials, see ``station.trials.run``), ``scenes_per_min``
(rendered views with filtered labels, ``station.bench.datagen``).
"""

from __future__ import annotations

import dataclasses
import os
import platform
import time
from collections.abc import Callable

import numpy as np
from threadpoolctl import threadpool_limits

from perception.grasps.gripper import robotiq_2f85
from station.datagen.labels import LabelConfig, label_object
from station.objects.library import CATEGORIES, make_object


def labels_per_s(objects_per_category: int = 2, seed: int = 0) -> dict:
    """Antipodal labels per CPU second on one core (this process), every library category.

    The labels are the data generator's (``station.datagen.labels.label_object`` with the
    default ``LabelConfig``: the station gripper's fingers and housing swept over the
    trial's approach, force closure at mu 0.5), each object upright on the table with no
    neighbours and no per-object cap; a label counts once it is sampled, filtered and
    scored. numpy's BLAS is limited to one thread while measuring (with two threads the
    same run took 1.7x the CPU time for 6% less wall time on the 2-core machine)."""
    spec = robotiq_2f85()
    cfg = dataclasses.replace(LabelConfig(), per_object=1 << 30)
    rng = np.random.default_rng(seed)
    meshes = [
        make_object(c, f"{c}_{k}", rng).collision_surface_mesh()
        for c in sorted(CATEGORIES)
        for k in range(objects_per_category)
    ]
    label_object(meshes[0], np.eye(4), 0, [], spec, cfg, np.random.default_rng(0))  # warm up
    labels, cpu, wall = 0, 0.0, 0.0
    with threadpool_limits(limits=1):  # per core: numpy's BLAS on one thread
        for i, mesh in enumerate(meshes):
            c0, t0 = time.process_time(), time.perf_counter()
            rng_i = np.random.default_rng([seed, i])
            got = label_object(mesh, np.eye(4), i, [], spec, cfg, rng_i)
            cpu += time.process_time() - c0
            wall += time.perf_counter() - t0
            labels += len(got.grasps)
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
    from station.bench.datagen import bench_datagen
    from station.bench.trials import benchmark_trials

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
