"""Memory held per station: build, drop and settle stations in one process, free each, and
measure how the resident set grows (``rss_growth_mb_per_100_stations`` of ``bench station``).

Datagen, evaluation and the pick pipeline build thousands of stations in one process, so a
station must give back what it took once it is deleted. The figure is the slope of a least
squares line through the RSS after each freed station (after ``warmup`` stations, which fill
allocator pools and caches), times 100 [MB per 100 stations].
"""

from __future__ import annotations

import dataclasses
import gc
import os
from collections.abc import Callable

import numpy as np
from pydrake.systems.analysis import Simulator

from station.clutter import place_clutter, settle
from station.errors import SimulationError, StationError
from station.scenario import Scenario
from station.station_builder import make_station


def rss_mb() -> float:
    """This process's resident set size [MB] (Linux ``/proc``, else psutil)."""
    try:
        with open(f"/proc/{os.getpid()}/statm") as f:
            pages = int(f.read().split()[1])
        return pages * os.sysconf("SC_PAGE_SIZE") / 1e6
    except (OSError, ValueError, IndexError):
        try:
            import psutil
        except ImportError as e:
            raise StationError("measuring RSS needs Linux /proc or the psutil package") from e
        return psutil.Process().memory_info().rss / 1e6


@dataclasses.dataclass
class MemoryGrowth:
    """RSS after each freed station [MB] and the growth per 100 stations fitted to them."""

    rss_mb: list[float]
    warmup: int
    growth_mb_per_100_stations: float
    failed_settles: int = 0

    def to_json(self) -> dict:
        return {
            "rss_mb_first": self.rss_mb[0],
            "rss_mb_last": self.rss_mb[-1],
            "stations": len(self.rss_mb),
            "warmup": self.warmup,
            "rss_growth_mb_per_100_stations": self.growth_mb_per_100_stations,
            "failed_settles": self.failed_settles,
        }


def build_settle_free(scenario: Scenario, seed: int, cameras: bool = True) -> bool:
    """One station's life as datagen lives it: build, drop the clutter (drop poses from
    ``seed``), settle, render one frame of each camera, then drop every reference. Returns
    False if the settle failed (a :class:`SimulationError`; the station is freed all the
    same)."""
    station = make_station(scenario, cameras=cameras)
    simulator = Simulator(station.diagram)
    root = simulator.get_mutable_context()
    station.hold_inputs(root)
    place_clutter(station, root, np.random.default_rng(seed))
    simulator.Initialize()
    try:
        settle(station, simulator)
    except SimulationError:
        return False
    for c in station.cameras:
        station.diagram.GetOutputPort(f"{c.name}.rgb_image").Eval(root)
        station.diagram.GetOutputPort(f"{c.name}.depth_image").Eval(root)
    return True


def rss_growth(
    scenario: Scenario,
    stations: int = 40,
    warmup: int = 5,
    cameras: bool = True,
    log: Callable[[str], None] | None = None,
) -> MemoryGrowth:
    """Build, settle and free ``stations`` stations (seeds 0, 1, ...) and fit the RSS growth.

    ``stations`` must exceed ``warmup`` by at least 2 (a line needs two points).
    """
    if stations < warmup + 2:
        raise StationError(f"stations must be at least warmup + 2 = {warmup + 2}, got {stations}")
    rss = []
    failed = 0
    for i in range(stations):
        failed += not build_settle_free(scenario, seed=i, cameras=cameras)
        gc.collect()
        rss.append(rss_mb())
        if log is not None and (i + 1) % 10 == 0:
            log(f"  {i + 1} stations: RSS {rss[-1]:.0f} MB")
    x = np.arange(warmup, stations)
    slope = float(np.polyfit(x, np.asarray(rss[warmup:]), 1)[0])
    return MemoryGrowth(rss, warmup, 100.0 * slope, failed)
