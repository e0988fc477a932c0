"""Optional station parts: a wrist camera, depth noise, user SDF models, the 140 mm gripper."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from station.errors import ScenarioError
from station.images import depth_array
from station.scenario import load_scenario
from station.station_builder import make_station

WRIST = (
    "{cameras: [{name: wrist, width: 320, height: 240, fx: 300, fy: 300, cx: 159.5, cy: 119.5,"
    " X_PC: {base_frame: tool0, translation: [-0.07, 0, 0.05], rotation: !Rpy {deg: [0, 15, 0]}},"
    " depth_noise: {enabled: true}}]}"
)


def test_wrist_camera_moves_with_the_arm_and_sees_noisy_depth():
    station = make_station(load_scenario(scenario_name="empty", scenario_text=WRIST))
    d = station.diagram
    ctx = d.CreateDefaultContext()
    station.hold_inputs(ctx)
    X0 = d.GetOutputPort("wrist.X_WC").Eval(ctx).GetAsMatrix4()
    pc = station.plant_context(ctx)
    q = np.array(station.scenario.arm.initial_q)
    q[0] += 0.5
    station.plant.SetPositions(pc, station.arm, q)
    X1 = d.GetOutputPort("wrist.X_WC").Eval(ctx).GetAsMatrix4()
    assert np.linalg.norm(X1[:3, 3] - X0[:3, 3]) > 0.1
    # tool0 points down at home: so does the camera, give or take its 15 degree tilt.
    assert X0[2, 2] < -0.9
    ideal = depth_array(d.GetOutputPort("wrist.depth_image_ideal").Eval(ctx))
    noisy = depth_array(d.GetOutputPort("wrist.depth_image").Eval(ctx))
    assert ideal.shape == (240, 320)
    both = (ideal > 0) & np.isfinite(ideal) & (noisy > 0)
    assert both.mean() > 0.5
    diff = noisy[both] - ideal[both]
    assert 1e-4 < np.std(diff) < 5e-3


def test_user_sdf_object(tmp_path):
    sdf = tmp_path / "puck.sdf"
    sdf.write_text(
        """<?xml version="1.0"?>
<sdf version="1.9"><model name="puck"><link name="puck">
  <inertial><mass>0.2</mass><inertia><ixx>1e-4</ixx><iyy>1e-4</iyy><izz>1e-4</izz></inertia></inertial>
  <collision name="c"><geometry><box><size>0.05 0.05 0.03</size></box></geometry></collision>
  <visual name="v"><geometry><box><size>0.05 0.05 0.03</size></box></geometry></visual>
</link></model></sdf>"""
    )
    text = f"{{cameras: [], objects: [!ModelFileObject {{file: {sdf}}}]}}"
    station = make_station(load_scenario(scenario_name="empty", scenario_text=text), cameras=False)
    assert station.object_names() == ["puck"]
    sim = Simulator(station.diagram)
    ctx = sim.get_mutable_context()
    station.hold_inputs(ctx)
    from station.clutter import place_clutter, settle

    place_clutter(station, ctx, np.random.default_rng(0))
    report = settle(station, sim)
    assert report.settled and report.poses["puck"].translation()[2] < 0.05


def test_user_model_with_two_bodies_is_refused(tmp_path):
    sdf = tmp_path / "two.sdf"
    link = '<link name="{n}"><inertial><mass>0.1</mass></inertial></link>'
    body = link.format(n="a") + link.format(n="b")
    sdf.write_text(f'<sdf version="1.9"><model name="two">{body}</model></sdf>')
    text = f"{{objects: [!ModelFileObject {{file: {sdf}}}]}}"
    with pytest.raises(ScenarioError, match="exactly one body"):
        make_station(load_scenario(scenario_name="empty", scenario_text=text), cameras=False)


def test_larger_gripper_is_a_parameter_set():
    station = make_station(
        load_scenario(scenario_name="empty", scenario_text="{gripper: {preset: robotiq_2f140}}"),
        cameras=False,
    )
    ctx = station.diagram.CreateDefaultContext()
    station.hold_inputs(ctx)
    assert station.diagram.GetOutputPort("gripper.measured_width").Eval(ctx)[0] == pytest.approx(
        0.140
    )
    tcp = station.plant.GetFrameByName("tcp").GetFixedPoseInBodyFrame().translation()
    assert tcp[2] == pytest.approx(station.gripper_spec.tcp_offset)


def test_camera_on_an_unknown_frame_is_refused():
    text = "{cameras: [{name: c, X_PC: {base_frame: elbow}}]}"
    with pytest.raises(ScenarioError, match="not a frame of the plant"):
        make_station(load_scenario(scenario_name="empty", scenario_text=text))
