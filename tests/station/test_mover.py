"""Movers for closed-loop grasping: the conveyor carries its object at the belt speed without
slip or drift, the handover hand wanders within its bounds and lets go on release; the
driver is deterministic and its position is the integral of its velocity; bad configs are
refused with the field named."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from station.errors import ScenarioError
from station.mover import BELT_RAMP, MoverDriver, grip_released, place_carried, release
from station.mover_config import MoverConfig
from station.scenario import load_scenario
from station.station_builder import make_station


def _cell(name, text="{}"):
    st = make_station(load_scenario(scenario_name=name, scenario_text=text), cameras=False)
    sim = Simulator(st.diagram)
    root = sim.get_mutable_context()
    st.hold_inputs(root)
    pc = st.plant_context(root)
    place_carried(st, root, 0.4)
    sim.Initialize()
    return st, sim, root, pc


def test_the_conveyor_carries_its_object_at_the_belt_speed():
    st, sim, root, pc = _cell("conveyor", "{objects: [{category: soda_can}]}")
    body, cfg = st.mover.carried, st.mover.config
    p0 = st.plant.EvalBodyPoseInWorld(pc, body).translation()
    sim.AdvanceTo(6.0)
    X = st.plant.EvalBodyPoseInWorld(pc, body)
    t_ramp = cfg.speed / BELT_RAMP
    travel = 0.5 * BELT_RAMP * t_ramp**2 + cfg.speed * (6.0 - cfg.start_time - t_ramp)
    assert np.isclose(X.translation()[1] - p0[1], travel, atol=2e-3)  # no slip
    assert abs(X.translation()[0] - p0[0]) < 1e-3  # no drift across the belt
    assert abs(X.translation()[2] - p0[2]) < 1e-3  # resting, not sinking or hopping
    V = st.plant.EvalBodySpatialVelocityInWorld(pc, body)
    assert np.allclose(V.translational(), [0.0, cfg.speed, 0.0], atol=2e-3)
    assert np.linalg.norm(V.rotational()) < 1e-2  # not tumbling


def test_the_hand_wanders_within_its_radius_and_lets_go_on_release():
    st, sim, root, pc = _cell("handover", "{objects: [{category: cuboid}]}")
    cfg, body = st.mover.config, st.mover.carried
    hand = st.mover.body
    dists, speeds = [], []
    for t in np.arange(0.5, 8.0, 0.25):
        sim.AdvanceTo(t)
        p_hand = st.plant.EvalBodyPoseInWorld(pc, hand).translation()
        dists.append(np.linalg.norm(p_hand - cfg.start))
        speeds.append(
            np.linalg.norm(st.plant.EvalBodySpatialVelocityInWorld(pc, hand).translational())
        )
        grip = st.plant.EvalBodyPoseInWorld(pc, body).multiply(st.mover.X_OG).translation()
        assert np.linalg.norm(grip - p_hand) < 0.01  # held: sag g / w^2 = 4 mm
    assert max(dists) < cfg.walk_radius + 0.02 and max(dists) > 0.01  # it moved, within bounds
    assert max(speeds) <= cfg.speed * 1.2
    assert not grip_released(st, root)
    z0 = st.plant.EvalBodyPoseInWorld(pc, body).translation()[2]
    release(st, root)
    assert grip_released(st, root)
    sim.AdvanceTo(8.2)
    assert st.plant.EvalBodyPoseInWorld(pc, body).translation()[2] < z0 - 0.1  # falls


def test_the_driver_is_deterministic_and_integrates_its_velocity():
    cfg = MoverConfig(kind="handover", speed=0.1, start=[0.5, 0.0, 0.25])
    a, b = MoverDriver(cfg, 3), MoverDriver(cfg, 3)
    ts = np.arange(0.0, 20.0, 0.001)
    P = np.array([a.state_at(t, 0.5)[0] for t in ts])
    V = np.array([a.state_at(t, 0.5)[1] for t in ts])
    assert np.allclose(P, [b.state_at(t, 0.5)[0] for t in ts])
    integ = np.cumsum(0.5 * (V[1:] + V[:-1]) * 0.001, axis=0)
    assert np.allclose(P[1:] - P[0], integ, atol=1e-6)
    assert np.max(np.linalg.norm(V, axis=1)) <= cfg.speed + 1e-12
    other = MoverDriver(cfg, 4)
    assert not np.allclose(P[-1], other.state_at(ts[-1], 0.5)[0])


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("{mover: {kind: belt}}", "mover.kind"),
        ("{mover: {kind: conveyor}, objects: []}", "first object"),
        ("{mover: {kind: conveyor, direction: [0, 0]}}", "direction"),
        ("{mover: {kind: handover, start: [0.5, 0.0]}}", "mover.start"),
        ("{mover: {kind: handover, start: [0.5, 0.0, 0.25], walk_radius: 0}}", "walk_radius"),
        ("{mover: {kind: conveyor, speed: -1}}", "mover.speed"),
    ],
)
def test_bad_movers_are_refused(text, fragment):
    with pytest.raises(ScenarioError, match=fragment):
        load_scenario(scenario_name="conveyor", scenario_text=text)
