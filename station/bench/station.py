"""``pickstation bench station``: the station's accuracy and speed figures, as JSON.

Keys: ``fk_max_error_m`` and ``fk_max_rotation_error_rad`` (plant FK of tool0 against the
UR5e DH forward kinematics over random joint angles), ``settle_drift_m`` (largest object
displacement in 5 s at rest after the default clutter settles), ``realtime_factor``
(simulated / wall seconds of the default clutter scene with the arm tracking a motion, no
rendering), ``realtime_factor_by_objects`` (the same with only the first n settled objects
taking part, keyed by n: none, one, half, all; none and all with ``quick``), ``render_ms``
(median time of one 640x480 RGB + depth frame), ``objects``
(count); ``drop_max_energy_gain``, ``drop_max_rebound_ratio``, ``drop_max_rest_penetration_m``
and ``bin_rest_penetration_m`` (the drop-test matrix, ``station.drop_test``);
``clutter_seeds_unstable`` and ``clutter_seeds_unsettled`` (of ``clutter_seeds``
default-clutter seeds, 0-199; 0-9 with ``quick``; ``station.bench.clutter_seeds``).
``rss_growth_mb_per_100_stations`` (resident memory kept per 100 stations built, settled
and freed in one process; ``station.bench.memory``) and ``user_mesh_realtime_factor`` with
``user_mesh_pieces`` (six decomposed concave user meshes settling;
``station.bench.user_meshes``).
"""

from __future__ import annotations

import copy
import os
import platform
import time
from collections.abc import Callable

import numpy as np
from pydrake.systems.analysis import Simulator

from station.arm_control import model_fk_errors
from station.bench.memory import rss_growth
from station.bench.user_meshes import user_mesh_figures
from station.clutter import drop_and_settle, object_poses
from station.scenario import Scenario, load_scenario
from station.station_builder import make_station


def settled_clutter(scenario: Scenario, cameras: bool):
    """A station with its clutter dropped and settled: (station, simulator, root, report)."""
    scene = drop_and_settle(scenario, cameras=cameras)
    return scene.station, scene.simulator, scene.root, scene.report


def settle_drift(scenario: Scenario, hold_s: float = 5.0) -> tuple[float, int, bool]:
    """(largest displacement [m] over ``hold_s`` at rest, object count, settled?)."""
    station, sim, root, report = settled_clutter(scenario, cameras=False)
    P0 = object_poses(station, root)
    sim.AdvanceTo(root.get_time() + hold_s)
    P1 = object_poses(station, root)
    drift = max(
        (float(np.linalg.norm(P1[n].translation() - P0[n].translation())) for n in P0),
        default=0.0,
    )
    return drift, len(P0), report.settled


def realtime_factor(scenario: Scenario, sim_s: float = 5.0) -> float:
    """Simulated seconds per wall second with the arm tracking a joint-space motion."""
    _, _, _, report = settled_clutter(scenario, cameras=False)
    return _tracking_motion_rate(scenario, report, sim_s)


def realtime_by_objects(
    scenario: Scenario, counts: list[int] | None = None, sim_s: float = 5.0
) -> dict[str, float]:
    """:func:`realtime_factor` with only the first n of the settled objects taking part, for
    each n in ``counts`` (default: none, one, half, all), keyed by n: what the settled
    clutter's contacts cost the simulation. The other objects are moved under the cell and
    locked (no contact, no dynamics)."""
    _, _, _, report = settled_clutter(scenario, cameras=False)
    n_all = len(report.poses)
    if counts is None:
        counts = sorted({0, min(1, n_all), n_all // 2, n_all})
    bad = [n for n in counts if not (isinstance(n, int) and 0 <= n <= n_all)]
    if bad:
        raise ValueError(f"object counts must be integers in [0, {n_all}], got {bad}")
    return {str(n): _tracking_motion_rate(scenario, report, sim_s, active=n) for n in counts}


def _tracking_motion_rate(scenario: Scenario, report, sim_s: float, active: int | None = None):
    """Simulated per wall second of the arm swinging every joint (up to 0.3-0.5 rad) with
    the objects at their settled poses; objects from index ``active`` on are locked 10 m
    under the cell, 1 m apart."""
    from pydrake.math import RigidTransform
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    q0 = np.asarray(scenario.arm.initial_q)
    t = np.linspace(0.0, sim_s + 1.0, 41)
    # A smooth swing of every joint by up to 0.3 rad around the initial pose.
    amp = np.array([0.3, 0.2, 0.3, 0.3, 0.3, 0.5])
    Q = q0[:, None] + amp[:, None] * np.sin(2 * np.pi * t[None, :] / 4.0)
    traj = PiecewisePolynomial.CubicShapePreserving(t, Q, zero_end_point_derivatives=True)
    station = make_station(scenario, cameras=False)
    builder = DiagramBuilder()
    st = builder.AddSystem(station.diagram)
    src = builder.AddSystem(TrajectorySource(traj, output_derivative_order=1))
    builder.Connect(src.get_output_port(), st.GetInputPort("arm.desired_state"))
    diagram = builder.Build()
    sim = Simulator(diagram)
    root = sim.get_mutable_context()
    st_ctx = st.GetMyMutableContextFromRoot(root)
    st.GetInputPort("gripper.command").FixValue(st_ctx, [station.gripper_spec.max_opening])
    plant_ctx = station.plant.GetMyMutableContextFromRoot(root)
    for k, o in enumerate(station.objects):
        if active is None or k < active:
            station.plant.SetFreeBodyPose(plant_ctx, o.body, report.poses[o.name])
        else:
            station.plant.SetFreeBodyPose(plant_ctx, o.body, RigidTransform([k, 0.0, -10.0]))
            o.body.Lock(plant_ctx)
    sim.Initialize()
    t0 = time.perf_counter()
    sim.AdvanceTo(sim_s)
    return sim_s / (time.perf_counter() - t0)


def render_ms(scenario: Scenario, frames: int = 20) -> float:
    """Median wall time [ms] of rendering one RGB + depth frame of the first camera."""
    station, sim, root, _ = settled_clutter(scenario, cameras=True)
    name = station.cameras[0].name
    rgb = station.diagram.GetOutputPort(f"{name}.rgb_image")
    depth = station.diagram.GetOutputPort(f"{name}.depth_image")
    rgb.Eval(root)  # warm up the renderer
    times = []
    for _ in range(frames):
        sim.AdvanceTo(root.get_time() + 0.01)  # new state: the cached images are stale
        t0 = time.perf_counter()
        rgb.Eval(root)
        depth.Eval(root)
        times.append(time.perf_counter() - t0)
    return 1000.0 * float(np.median(times))


def bench_station(
    scenario: Scenario | None = None, log: Callable[[str], None] = print, quick: bool = False
) -> dict:
    """Run every station figure; ``quick`` shortens the runs (for smoke tests)."""
    scenario = scenario or load_scenario()
    out: dict = {
        "machine": {
            "cpus": os.cpu_count(),
            "platform": platform.platform(),
            "python": platform.python_version(),
        },
        "time_step_s": scenario.plant_config.time_step,
        "contact_model": scenario.plant_config.contact_model,
        "discrete_contact_approximation": scenario.plant_config.discrete_contact_approximation,
    }
    log("fk: model vs DH ...")
    out["fk_max_error_m"], out["fk_max_rotation_error_rad"] = model_fk_errors(50 if quick else 1000)
    log("settle drift: 5 s at rest ...")
    drift, count, settled = settle_drift(scenario, hold_s=0.5 if quick else 5.0)
    out["settle_drift_m"] = drift
    out["settled"] = settled
    out["objects"] = count
    from station.bench.clutter_seeds import survey_seeds
    from station.drop_test import drop_figures

    log("drop tests: every category and two meshes onto the table and into the bin ...")
    out.update(drop_figures(scenario, quick=quick, log=log))
    n_seeds = 10 if quick else 200
    log(f"clutter: drop and settle {n_seeds} seeds ...")
    out.update(survey_seeds(scenario, range(n_seeds), log=log).to_json())
    log("realtime factor: arm tracking a motion, no rendering, with fewer objects too ...")
    by_objects = realtime_by_objects(
        scenario, [0, count] if quick else None, sim_s=0.5 if quick else 5.0
    )
    out["realtime_factor"] = by_objects[max(by_objects, key=int)]  # every object
    out["realtime_factor_by_objects"] = by_objects
    if scenario.cameras:
        log("render: 640x480 RGB + depth ...")
        out["render_ms"] = render_ms(scenario, frames=3 if quick else 20)
        out["render_resolution"] = [scenario.cameras[0].width, scenario.cameras[0].height]
    log("memory: stations built, settled and freed in one process ...")
    mem_scenario = scenario
    if quick:
        mem_scenario = copy.deepcopy(scenario)
        mem_scenario.clutter.settle_time = 0.2
    growth = rss_growth(mem_scenario, stations=8 if quick else 40, warmup=3 if quick else 5)
    out["rss_growth_mb_per_100_stations"] = growth.growth_mb_per_100_stations
    out["rss_growth"] = growth.to_json()
    log("user meshes: six decomposed concave meshes settling ...")
    quick_meshes = ["l_bracket", "torus"]  # two of the six: decomposition takes seconds each
    out.update(
        user_mesh_figures(
            scenario, settle_time=0.5 if quick else 4.0, names=quick_meshes if quick else None
        )
    )
    return out
