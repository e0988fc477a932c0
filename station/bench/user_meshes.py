"""The user-mesh figure of ``bench station``: six decomposed concave user meshes (the samples
of :mod:`station.objects.sample_meshes`: a mug, a bowl, a ring, a blob, an L-bracket and a mug with
converter defects) dropped on the table and settled, no cameras.

``user_mesh_realtime_factor`` is simulated seconds per wall second of the settle
(``user_mesh_cpu_realtime_factor`` per CPU second of this process);
``user_mesh_pieces`` the convex pieces per object; a failed settle is reported as its
one-line reason (``user_mesh_error``), not raised.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator

from station.clutter import place_clutter, settle
from station.errors import SimulationError
from station.objects.sample_meshes import mug, with_defects, write_samples
from station.scenario import MeshObject, Scenario
from station.station_builder import make_station

DENSITY = 800.0  # kg/m^3, a plastic


ALL = ["mug", "bowl", "torus", "blob", "l_bracket", "mug_defects"]


def user_mesh_scenario(
    base: Scenario, mesh_dir: Path, settle_time: float, names: list[str] | None = None
) -> Scenario:
    """``base``'s cell with its objects and cameras replaced by the named sample meshes
    (default: all six; written into ``mesh_dir``), each decomposed."""
    import copy

    names = names or ALL
    paths = write_samples(mesh_dir, [n for n in names if n != "mug_defects"])
    if "mug_defects" in names:
        paths["mug_defects"] = mesh_dir / "mug_defects.obj"
        with_defects(mug()).export(paths["mug_defects"])
    files = [paths[n] for n in names]
    scenario = copy.deepcopy(base)
    scenario.objects = [
        MeshObject(file=str(f), density=DENSITY, collision="decomposition") for f in files
    ]
    scenario.cameras = []
    scenario.clutter.random_objects = 0
    scenario.clutter.settle_time = settle_time
    return scenario


def user_mesh_figures(
    base: Scenario, settle_time: float = 4.0, seed: int = 0, names: list[str] | None = None
) -> dict:
    """Build, drop and settle the user-mesh scene (``names``, default all six); the figures."""
    with tempfile.TemporaryDirectory() as tmp:
        scenario = user_mesh_scenario(base, Path(tmp), settle_time, names)
        t0 = time.perf_counter()
        station = make_station(scenario, cameras=False)
        build_s = time.perf_counter() - t0
    sim = Simulator(station.diagram)
    root = sim.get_mutable_context()
    station.hold_inputs(root)
    place_clutter(station, root, np.random.default_rng(seed))
    sim.Initialize()
    out: dict = {
        "user_mesh_objects": len(station.objects),
        "user_mesh_pieces": {o.name: len(o.geometry.pieces) for o in station.objects},
        "user_mesh_build_s": build_s,
    }
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        report = settle(station, sim)
        out["user_mesh_settled"] = report.settled
        out["user_mesh_lost"] = report.lost
    except SimulationError as e:
        out["user_mesh_error"] = str(e)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    out["user_mesh_sim_s"] = root.get_time()
    out["user_mesh_realtime_factor"] = root.get_time() / wall if wall > 0 else float("nan")
    # Per CPU second of this process: the figure on a shared machine.
    out["user_mesh_cpu_realtime_factor"] = root.get_time() / cpu if cpu > 0 else float("nan")
    return out
