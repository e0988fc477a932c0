"""Each small Drake system alone, with fixed inputs."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.sensors import ImageDepth32F

from perception.grasps.gripper import robotiq_2f85
from station.depth_noise import DepthNoiseSystem, apply_depth_noise
from station.errors import ScenarioError
from station.gripper_model import GripperCommandInterpolator, GripperSensor
from station.scenario import DepthNoise


def test_gripper_command_is_rate_limited_and_clipped():
    spec = robotiq_2f85()
    sys = GripperCommandInterpolator(spec, speed=0.05, period=0.002, initial_width=0.085)
    ctx = sys.CreateDefaultContext()
    sys.get_input_port(0).FixValue(ctx, [-1.0])  # below zero: clipped to closed
    sim = Simulator(sys, ctx)
    sim.AdvanceTo(0.5)
    w = sys.GetOutputPort("width_setpoint").Eval(ctx)[0]
    assert w == pytest.approx(0.085 - 0.05 * 0.5, abs=0.05 * 0.002 + 1e-9)
    x = sys.GetOutputPort("desired_state").Eval(ctx)
    np.testing.assert_allclose(x[:2], [w / 2, w / 2])
    np.testing.assert_allclose(x[2:], [-0.025, -0.025], atol=1e-9)
    sim.AdvanceTo(3.0)
    assert sys.GetOutputPort("width_setpoint").Eval(ctx)[0] == pytest.approx(0.0)
    assert np.allclose(sys.GetOutputPort("desired_state").Eval(ctx)[2:], 0.0)
    sys.get_input_port(0).FixValue(ctx, [0.5])  # above max: clipped to 85 mm
    sim.AdvanceTo(6.0)
    assert sys.GetOutputPort("width_setpoint").Eval(ctx)[0] == pytest.approx(0.085)


def test_an_opening_starts_from_where_the_squeezed_fingers_are():
    """With open_from_fingers: the set point ran on to zero inside a squeezed object
    (50 mm): the open command brings it to the measured width at once and opens from there
    at the speed; a close command, or fingers narrower than the set point, change nothing.
    Without it (the default) the set point opens from zero."""
    spec, speed, period = robotiq_2f85(), 0.1, 0.002
    sys = GripperCommandInterpolator(
        spec, speed=speed, period=period, initial_width=0.0, open_from_fingers=True
    )
    ctx = sys.CreateDefaultContext()
    sys.GetInputPort("measured_width").FixValue(ctx, [0.05])
    sys.get_input_port(0).FixValue(ctx, [0.0])  # still closing: stays at zero
    sim = Simulator(sys, ctx)
    sim.AdvanceTo(0.1)
    assert sys.GetOutputPort("width_setpoint").Eval(ctx)[0] == pytest.approx(0.0)
    sys.get_input_port(0).FixValue(ctx, [0.085])
    sim.AdvanceTo(0.2)
    w = sys.GetOutputPort("width_setpoint").Eval(ctx)[0]
    assert w == pytest.approx(0.05 + speed * 0.1, abs=speed * period + 1e-9)
    assert sys.GetOutputPort("desired_state").Eval(ctx)[2] == pytest.approx(speed / 2)
    # Fingers narrower than the set point: the opening goes on at the speed, no jump back.
    sys.GetInputPort("measured_width").FixValue(ctx, [0.01])
    sim.AdvanceTo(0.3)
    assert sys.GetOutputPort("width_setpoint").Eval(ctx)[0] == pytest.approx(
        w + speed * 0.1, abs=speed * period + 1e-9
    )
    # Never past the command.
    sys.GetInputPort("measured_width").FixValue(ctx, [0.2])
    sim.AdvanceTo(0.31)
    assert sys.GetOutputPort("width_setpoint").Eval(ctx)[0] == pytest.approx(0.085)
    plain = GripperCommandInterpolator(spec, speed=speed, period=period, initial_width=0.0)
    ctx = plain.CreateDefaultContext()
    plain.GetInputPort("measured_width").FixValue(ctx, [0.05])
    plain.get_input_port(0).FixValue(ctx, [0.085])
    Simulator(plain, ctx).AdvanceTo(0.1)
    w = plain.GetOutputPort("width_setpoint").Eval(ctx)[0]
    assert w == pytest.approx(speed * 0.1, abs=speed * period + 1e-9)


def test_gripper_speed_outside_the_class_range_is_rejected():
    with pytest.raises(ScenarioError, match=r"\[0.02, 0.15\]"):
        GripperCommandInterpolator(robotiq_2f85(), speed=0.5, period=0.002, initial_width=0.0)


def test_gripper_sensor_width_and_squeeze():
    sys = GripperSensor()
    ctx = sys.CreateDefaultContext()
    sys.GetInputPort("state").FixValue(ctx, [0.01, 0.015, 0.0, 0.0])
    sys.GetInputPort("net_actuation").FixValue(ctx, [-80.0, -80.0])
    assert sys.GetOutputPort("measured_width").Eval(ctx)[0] == pytest.approx(0.025)
    assert sys.GetOutputPort("measured_force").Eval(ctx)[0] == pytest.approx(80.0)
    sys.GetInputPort("net_actuation").FixValue(ctx, [30.0, 30.0])  # opening: no squeeze
    assert sys.GetOutputPort("measured_force").Eval(ctx)[0] == 0.0


def test_depth_noise_statistics_and_invalid_pixels():
    rng = np.random.default_rng(0)
    depth = np.full((200, 300), 1.0, np.float32)
    depth[:, :10] = 0.0
    depth[:, 10:20] = np.nan
    cfg = DepthNoise(
        enabled=True, sigma_base=0.001, sigma_per_m2=0.002, dropout=0.05, edge_dropout=0.0
    )
    noisy = apply_depth_noise(depth, cfg, rng)
    assert noisy.dtype == np.float32
    assert np.all(noisy[:, :20] == 0.0), "invalid in, 0 out (NaN handled)"
    body = noisy[:, 20:]
    valid = body > 0
    assert 1 - valid.mean() == pytest.approx(0.05, abs=0.01)
    assert np.std(body[valid] - 1.0) == pytest.approx(0.003, rel=0.05)


def test_depth_noise_system_is_deterministic_per_time():
    cfg = DepthNoise(enabled=True)
    sys = DepthNoiseSystem(64, 48, cfg, seed=3)
    ctx = sys.CreateDefaultContext()
    img = ImageDepth32F(64, 48)
    img.mutable_data[:] = 0.8
    sys.get_input_port(0).FixValue(ctx, img)
    a = np.array(sys.get_output_port(0).Eval(ctx).data, copy=True)
    ctx2 = sys.CreateDefaultContext()
    sys.get_input_port(0).FixValue(ctx2, img)
    b = np.array(sys.get_output_port(0).Eval(ctx2).data, copy=True)
    np.testing.assert_array_equal(a, b)
    ctx2.SetTime(0.1)
    c = np.array(sys.get_output_port(0).Eval(ctx2).data, copy=True)
    assert not np.array_equal(a, c)
    assert np.abs(a[a > 0] - 0.8).max() < 0.02
