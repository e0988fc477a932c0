"""A deleted station is freed: datagen and evaluation build thousands in one process."""

import gc
import weakref

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from perception.grasps.gripper import GripperSpec
from planning.system_lifetime import weak_callback
from station import load_scenario, make_station, place_clutter, settle
from station.bench.memory import rss_growth
from station.depth_noise import DepthNoiseSystem
from station.gripper_model import GripperCommandInterpolator, GripperSensor
from station.scenario import DepthNoise


def _freed(make) -> bool:
    """Whether what ``make()`` returns (weak references) is dead after a collection."""
    refs = make()
    gc.collect()
    return all(r() is None for r in refs)


@pytest.mark.parametrize(
    "make_system",
    [
        lambda: GripperCommandInterpolator(GripperSpec(), 0.1, 0.002, 0.05),
        GripperSensor,
        lambda: DepthNoiseSystem(8, 6, DepthNoise(enabled=True), 0),
    ],
    ids=["interpolator", "sensor", "depth_noise"],
)
def test_a_diagram_with_our_leaf_system_is_freed(make_system):
    def build():
        builder = DiagramBuilder()
        system = builder.AddSystem(make_system())
        builder.ExportOutput(system.get_output_port(0), "y")
        diagram = builder.Build()
        diagram.GetOutputPort("y").Allocate()
        return [weakref.ref(diagram), weakref.ref(system), weakref.ref(builder)]

    assert _freed(build)


def test_a_settled_station_with_cameras_is_freed():
    def build():
        scenario = load_scenario(scenario_text="{clutter: {settle_time: 0.1}}")
        station = make_station(scenario)
        sim = Simulator(station.diagram)
        root = sim.get_mutable_context()
        station.hold_inputs(root)
        place_clutter(station, root, np.random.default_rng(0))
        sim.Initialize()
        settle(station, sim)
        station.diagram.GetOutputPort("scene_camera.rgb_image").Eval(root)
        return [weakref.ref(station.diagram), weakref.ref(station.plant)]

    assert _freed(build)


def test_weak_callback_calls_the_method_and_holds_no_reference():
    class Counter:
        def __init__(self):
            self.n = 0

        def bump(self, k):
            self.n += k
            return self.n

    c = Counter()
    f = weak_callback(c.bump)
    assert f(2) == 2 and c.n == 2
    ref = weakref.ref(c)
    del c
    gc.collect()
    assert ref() is None
    with pytest.raises(RuntimeError, match="after its system was freed"):
        f(1)


def test_rss_growth_fits_a_line_through_freed_stations():
    scenario = load_scenario(scenario_text="{objects: [{category: cuboid}], cameras: []}")
    scenario.clutter.settle_time = 0.05
    g = rss_growth(scenario, stations=5, warmup=2, cameras=False)
    assert len(g.rss_mb) == 5 and all(r > 0 for r in g.rss_mb)
    assert np.isfinite(g.growth_mb_per_100_stations)
    assert g.to_json()["stations"] == 5
