"""Run one clutter-clearance episode: build the pipeline, drop and settle the scenario's
clutter (the arm held at home), start the supervisor, simulate until it is done."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator

from perception.detectors import Detector
from planning import ExecutorError, TimeParameterizer, TransitPlanner
from station.clutter import place_clutter, settle
from station.errors import SimulationError
from station.pipeline.config import PipelineConfig
from station.pipeline.diagram import make_pick_diagram
from station.pipeline.records import EpisodeResult
from station.pipeline.selection import GraspSelector
from station.pipeline.sources import GraspSource
from station.pipeline.supervisor import SupervisorState
from station.scenario import Scenario

#: Simulated seconds per AdvanceTo between checks of the supervisor.
CHUNK = 0.25


def run_episode(
    scenario: Scenario,
    config: PipelineConfig | None = None,
    *,
    source: GraspSource | None = None,
    detector: Detector | None = None,
    selector: GraspSelector | None = None,
    transit: TransitPlanner | None = None,
    parameterizer: TimeParameterizer | None = None,
    replay: str | Path | None = None,
    base_dir: Path | None = None,
    progress: Callable[[SupervisorState, float], None] | None = None,
) -> EpisodeResult:
    """One episode on ``scenario`` (its seed drops the clutter); see ``make_pick_diagram``
    for the replaceable parts. ``replay``: write a Meshcat HTML replay there. ``progress``:
    called with the supervisor's state and the simulated seconds after every chunk. A Drake
    simulation error ends the episode with that reason (never raised)."""
    cfg = config or PipelineConfig()
    t_wall = time.perf_counter()
    meshcat = None
    if replay is not None:
        from station.replay import frame_cell, make_meshcat

        meshcat = make_meshcat()
        frame_cell(meshcat)
    pd = make_pick_diagram(
        scenario, cfg, source=source, detector=detector, selector=selector, transit=transit,
        parameterizer=parameterizer, meshcat=meshcat, base_dir=base_dir,
    )  # fmt: skip
    sim = Simulator(pd.diagram)
    root = sim.get_mutable_context()
    place_clutter(pd.station, root, np.random.default_rng(scenario.random_seed))
    sim.Initialize()
    if meshcat is not None:
        from station.replay import start_recording

        start_recording(meshcat)
    sup = pd.supervisor
    ctx = sup.GetMyMutableContextFromRoot(root)
    ended = ""
    try:
        settle(pd.station, sim)
    except SimulationError as e:
        ended = f"simulation error while settling: {e}"
    if not ended:
        sup.start(ctx)
        t0 = root.get_time()
        while not sup.finished(ctx):
            if root.get_time() - t0 >= cfg.max_episode_time:
                sup.stop(ctx, f"the episode ran {cfg.max_episode_time:.0f} s of simulated time")
                break
            try:
                sim.AdvanceTo(root.get_time() + CHUNK)
            except (RuntimeError, ExecutorError) as e:  # the episode ends, the run goes on
                sup.stop(ctx, f"simulation error: {' '.join(str(e).split())[:300]}")
                break
            if progress is not None:
                progress(sup.state(ctx), root.get_time() - t0)
    s = sup.state(ctx)
    initial = list(s.initial_on_table)
    in_bin = [n for n in sup.in_bin(ctx) if n in initial]
    result = EpisodeResult(
        seed=scenario.random_seed,
        attempts=list(s.records),
        ended=ended or s.ended,
        cleared=bool(initial) and len(in_bin) == len(initial),
        objects=len(initial),
        in_bin=in_bin,
        on_table=[n for n in sup.on_table(ctx) if n in initial],
        wall_s=time.perf_counter() - t_wall,
        sim_time=root.get_time(),
        detector=pd.source.name,
    )
    if meshcat is not None:
        from station.replay import write_html_replay

        write_html_replay(meshcat, replay)
    return result
