"""Data-generation throughput: ``scenes_per_min`` of finished scenes (settled clutter,
filtered labels, every view rendered and written) on a small config.

(``labels_per_s`` of the antipodal sampler alone is measured in perception's benchmark.)
"""

from __future__ import annotations

import os
import platform
import tempfile
import time

from station.datagen import DatagenConfig, DatagenError, generate_dataset, load_datagen_config

BENCH_CONFIG = """
num_scenes: 4
objects_per_scene: 4
settle_time: 2.0
image_size: [320, 240]
views: {count: 2}
labels: {per_object: 32, num_contact_samples: 150, num_rotations: 6, depths: [0.01, 0.02]}
seed: 0
"""
"""The benchmark's default config: 4 scenes of 4 objects, 1 + 2 views at 320x240."""


def bench_datagen(
    config: DatagenConfig | None = None,
    scenes: int | None = None,
    workers: int = 1,
    backend: str = "local",
) -> dict:
    """Generate a fresh dataset in a temporary folder and time it.

    Returns ``scenes_per_min`` (finished scenes per wall minute, worker start-up included),
    ``s_per_scene``, ``labels_per_scene``, ``views_per_scene``, ``scenes``, ``workers``,
    ``backend``, ``wall_s``, ``failed`` and the machine's ``cpus``/``platform``.
    """
    config = load_datagen_config(text=BENCH_CONFIG) if config is None else config
    if scenes is not None:
        config.num_scenes = int(scenes)
    with tempfile.TemporaryDirectory(prefix="bench_datagen_") as out:
        t0 = time.perf_counter()
        summary = generate_dataset(config, out, backend=backend, workers=workers, progress=False)
        wall = time.perf_counter() - t0
    if summary.failed:
        index, error, _ = summary.failed[0]
        raise DatagenError(
            f"benchmark dataset: {len(summary.failed)} of {config.num_scenes} scenes failed; "
            f"scene {index}: {error}"
        )
    n = max(summary.written, 1)
    return {
        "scenes_per_min": 60.0 * summary.written / wall,
        "s_per_scene": wall / n,
        "labels_per_scene": summary.labels / n,
        "views_per_scene": summary.views / n,
        "scenes": summary.written,
        "failed": len(summary.failed),
        "workers": summary.workers,
        "backend": summary.backend,
        "wall_s": wall,
        "cpus": os.cpu_count(),
        "platform": platform.platform(),
    }
