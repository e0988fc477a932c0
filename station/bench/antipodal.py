"""Throughput of antipodal label sampling + scoring on one core (not a test).

Run pinned to one core with single-threaded BLAS:

  OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1 taskset -c 1 \\
    env PYTHONPATH=. /work/venv/bin/python station/bench/antipodal.py

Prints, per mesh, labels kept after collision filtering, scoring and NMS, per second of
wall time and of process CPU time (the latter is robust to other load on the machine).
"""

from __future__ import annotations

import sys
import time

import numpy as np
import trimesh

from perception.grasps.antipodal import AntipodalSamplerConfig, sample_antipodal_grasps
from perception.grasps.gripper import robotiq_2f85


def meshes() -> dict[str, trimesh.Trimesh]:
    box = trimesh.creation.box((0.04, 0.06, 0.08))
    box.apply_translation([0.0, 0.0, 0.04])
    cyl = trimesh.creation.cylinder(radius=0.025, height=0.10, sections=32)
    cyl.apply_translation([0.0, 0.0, 0.05])
    return {"box 4x6x8 cm (12 faces)": box, "cylinder r2.5 h10 cm (128 faces)": cyl}


def main(argv: list[str]) -> None:
    reps = int(argv[1]) if len(argv) > 1 else 5
    cfg = AntipodalSamplerConfig(num_contact_samples=1000)
    spec = robotiq_2f85()
    for name, mesh in meshes().items():
        sample_antipodal_grasps(mesh, spec, np.random.default_rng(123), cfg)  # warm-up
        labels, wall, cpu = 0, 0.0, 0.0
        for seed in range(reps):
            t0, c0 = time.perf_counter(), time.process_time()
            g = sample_antipodal_grasps(mesh, spec, np.random.default_rng(seed), cfg)
            wall += time.perf_counter() - t0
            cpu += time.process_time() - c0
            labels += len(g)
        print(
            f"{name}: {labels} labels in {reps} calls ({labels / reps:.0f}/call); "
            f"{labels / wall:.0f} labels/s wall, {labels / cpu:.0f} labels/s CPU"
        )


if __name__ == "__main__":
    main(sys.argv)
