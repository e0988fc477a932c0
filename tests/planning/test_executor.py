"""Tests of planning.executor.TrajectoryExecutor, alone (fixed inputs, its own Simulator)."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from planning.executor import (
    CommandKind,
    ExecutorCommand,
    GripperCommand,
    TrajectoryExecutor,
)
from planning.timing import JointTrajectory, parameterize
from planning.timing.errors import ExecutorError, TimingError

Q0 = np.zeros(6)
Q1 = np.array([0.5, -0.4, 0.3, 0.2, -0.1, 0.6])
Q2 = np.array([1.0, 0.2, -0.3, 0.0, 0.4, 0.1])


def _seg(a, b):
    return parameterize(np.array([a, b])).trajectory


@pytest.fixture(scope="module")
def segs():
    return {"01": _seg(Q0, Q1), "12": _seg(Q1, Q2), "10": _seg(Q1, Q0), "02": _seg(Q0, Q2)}


def _make(**kwargs):
    ex = TrajectoryExecutor(6, initial_q=Q0, initial_width=0.08, **kwargs)
    ctx = ex.CreateDefaultContext()
    sim = Simulator(ex, ctx)
    return ex, ctx, sim


def _out(ex, ctx, name):
    return ex.GetOutputPort(name).Eval(ctx)


def test_ports_and_no_feedthrough():
    ex = TrajectoryExecutor()
    assert ex.GetInputPort("arm_measured_state").size() == 12
    assert ex.GetInputPort("command") is not None
    sizes = {
        "arm_desired_state": 12,
        "arm_desired_acceleration": 6,
        "gripper_command": 1,
        "progress": 2,
        "done": 1,
    }
    for name, size in sizes.items():
        assert ex.GetOutputPort(name).size() == size
    # The measured state is for monitoring only: no output depends on it (no algebraic loop).
    for i in range(ex.num_input_ports()):
        for o in range(ex.num_output_ports()):
            assert not ex.HasDirectFeedthrough(i, o)


def test_idle_holds_initial_position():
    ex, ctx, sim = _make()
    sim.AdvanceTo(1.0)
    np.testing.assert_array_equal(_out(ex, ctx, "arm_desired_state"), np.zeros(12))
    assert _out(ex, ctx, "gripper_command")[0] == 0.08
    assert _out(ex, ctx, "done")[0] == 1.0
    np.testing.assert_array_equal(_out(ex, ctx, "progress"), [0.0, 1.0])


def test_follows_queued_trajectories_back_to_back(segs):
    ex, ctx, sim = _make()
    a, b = segs["01"], segs["12"]
    ex.append(ctx, a)
    ex.append(ctx, b)  # queued while the first is running: starts when it ends
    for t in [0.1, 0.5 * a.duration, a.duration + 0.2, a.duration + 0.9 * b.duration]:
        sim.AdvanceTo(t)
        traj, tau, idx = (a, t, 0) if t < a.duration else (b, t - a.duration, 1)
        x = _out(ex, ctx, "arm_desired_state")
        np.testing.assert_allclose(x[:6], traj.value(tau), atol=1e-12)
        np.testing.assert_allclose(x[6:], traj.velocity(tau), atol=1e-12)
        assert np.linalg.norm(x[6:]) > 0  # really moving
        np.testing.assert_allclose(_out(ex, ctx, "progress"), [idx, tau / traj.duration])
        assert _out(ex, ctx, "done")[0] == 0.0
    sim.AdvanceTo(a.duration + b.duration + 0.5)
    x = _out(ex, ctx, "arm_desired_state")
    np.testing.assert_allclose(x[:6], Q2, atol=1e-12)
    np.testing.assert_array_equal(x[6:], 0.0)
    assert _out(ex, ctx, "done")[0] == 1.0
    np.testing.assert_array_equal(_out(ex, ctx, "progress"), [2.0, 1.0])


def test_append_while_idle_starts_at_append_time(segs):
    ex, ctx, sim = _make()
    sim.AdvanceTo(3.0)
    a = segs["01"]
    ex.append(ctx, [a])
    assert _out(ex, ctx, "done")[0] == 0.0
    sim.AdvanceTo(3.0 + 0.4 * a.duration)
    np.testing.assert_allclose(
        _out(ex, ctx, "arm_desired_state")[:6], a.value(0.4 * a.duration), atol=1e-12
    )
    sim.AdvanceTo(10.0)
    ex.append(ctx, segs["10"])  # idle again at 10 s: the next one starts at 10 s
    sim.AdvanceTo(10.0 + 0.5 * segs["10"].duration)
    np.testing.assert_allclose(
        _out(ex, ctx, "arm_desired_state")[:6],
        segs["10"].value(0.5 * segs["10"].duration),
        atol=1e-12,
    )


def test_gripper_commands_happen_at_the_right_times(segs):
    ex, ctx, sim = _make()
    a, b = segs["01"], segs["12"]
    ex.append(ctx, [a, GripperCommand(0.02, dwell=0.5), b, GripperCommand(0.085)])
    ta = a.duration
    sim.AdvanceTo(ta - 1e-3)
    assert _out(ex, ctx, "gripper_command")[0] == 0.08
    sim.AdvanceTo(ta + 0.25)  # dwelling: width commanded, arm still at Q1
    assert _out(ex, ctx, "gripper_command")[0] == 0.02
    x = _out(ex, ctx, "arm_desired_state")
    np.testing.assert_allclose(x[:6], Q1, atol=1e-12)
    np.testing.assert_array_equal(x[6:], 0.0)
    np.testing.assert_allclose(_out(ex, ctx, "progress"), [1.0, 0.5])
    sim.AdvanceTo(ta + 0.5 + 0.3 * b.duration)  # b started after the dwell
    np.testing.assert_allclose(
        _out(ex, ctx, "arm_desired_state")[:6], b.value(0.3 * b.duration), atol=1e-12
    )
    assert _out(ex, ctx, "gripper_command")[0] == 0.02
    sim.AdvanceTo(ta + 0.5 + b.duration + 1e-6)  # zero-dwell command: at once, then done
    assert _out(ex, ctx, "gripper_command")[0] == 0.085
    assert _out(ex, ctx, "done")[0] == 1.0


def _blend_time(ex, dv):
    return 4.0 * float(np.max(np.abs(dv))) / ex._blend_acc


def _check_continuous_through(ex, ctx, sim, t0, t1, dt=1e-4):
    """Sample the command on [t0, t1]: v is the derivative of q and a that of v (central
    differences), with no jump anywhere."""
    ts = np.arange(t0, t1, dt)
    xs, acc = [], []
    for t in ts:
        sim.AdvanceTo(t)
        xs.append(ex.desired_state(ctx))
        acc.append(_out(ex, ctx, "arm_desired_acceleration").copy())
    xs, acc = np.array(xs), np.array(acc)
    q, v = xs[:, :6], xs[:, 6:]
    np.testing.assert_allclose((q[2:] - q[:-2]) / (2 * dt), v[1:-1], atol=2e-3)
    # Accelerations jump where segments and the blend end (piecewise-constant path
    # acceleration): compare away from those instants.
    smooth = np.abs(acc[2:] - acc[:-2]).max(axis=1) < 0.1
    assert smooth.mean() > 0.95
    np.testing.assert_allclose(((v[2:] - v[:-2]) / (2 * dt))[smooth], acc[1:-1][smooth], atol=1e-2)
    assert np.abs(np.diff(v, axis=0)).max() < 0.05 * dt * 1e3  # no velocity jump
    return q, v, acc


def test_cancel_blends_to_rest_and_holds(segs):
    ex, ctx, sim = _make()
    a = segs["01"]
    ex.append(ctx, [a, segs["10"]])
    tc = 0.5 * a.duration
    sim.AdvanceTo(tc)
    before = ex.desired_state(ctx)
    assert np.abs(before[6:]).max() > 0.1, "the arm must be moving for this test"
    ex.cancel(ctx)
    after = ex.desired_state(ctx)
    np.testing.assert_allclose(after, before, atol=1e-12)  # position and velocity continuous
    T = _blend_time(ex, before[6:])
    status = ex.status(ctx)
    assert status.blend_deviation == pytest.approx(4 * np.abs(before[6:]).max() * T / 27)
    q, _, acc = _check_continuous_through(ex, ctx, sim, tc, tc + T + 0.01)
    assert np.abs(q - before[:6]).max() <= status.blend_deviation + 1e-9
    assert np.abs(acc).max() <= ex._blend_acc + 1e-9
    for t in [tc + T + 0.02, tc + 5.0]:
        sim.AdvanceTo(t)
        x = _out(ex, ctx, "arm_desired_state")
        np.testing.assert_allclose(x[:6], before[:6], atol=1e-12)
        np.testing.assert_array_equal(x[6:], 0.0)
        np.testing.assert_array_equal(_out(ex, ctx, "arm_desired_acceleration"), 0.0)
        assert _out(ex, ctx, "done")[0] == 1.0
        assert ex.status(ctx).blend_deviation == 0.0


def test_cancel_at_rest_needs_no_blend(segs):
    ex, ctx, sim = _make()
    ex.append(ctx, segs["01"])
    sim.AdvanceTo(segs["01"].duration + 0.1)
    ex.cancel(ctx)
    assert ex.status(ctx).blend_deviation == 0.0
    np.testing.assert_allclose(ex.desired_state(ctx)[:6], Q1, atol=1e-12)


def test_replace_switches_plans_continuously(segs):
    ex, ctx, sim = _make(blend_acceleration=20.0)
    a = segs["01"]
    ex.append(ctx, [a, GripperCommand(0.0)])
    tr = 0.6 * a.duration
    sim.AdvanceTo(tr)
    before = ex.desired_state(ctx)
    q_r = before[:6]
    new = _seg(q_r, Q2)
    ex.replace(ctx, new)
    after = ex.desired_state(ctx)
    np.testing.assert_allclose(after, before, atol=1e-12)  # position and velocity continuous
    T = _blend_time(ex, before[6:] - new.velocity(0.0))
    assert T < 0.5 * new.duration
    _check_continuous_through(ex, ctx, sim, tr, tr + T + 0.01)
    # After the blend the command is the new plan.
    sim.AdvanceTo(tr + 0.5 * new.duration)
    np.testing.assert_allclose(
        _out(ex, ctx, "arm_desired_state")[:6], new.value(0.5 * new.duration), atol=1e-12
    )
    np.testing.assert_allclose(
        _out(ex, ctx, "arm_desired_acceleration"), new.acceleration(0.5 * new.duration)
    )
    np.testing.assert_array_equal(_out(ex, ctx, "progress"), [0.0, 0.5])
    sim.AdvanceTo(tr + new.duration + 1.0)
    np.testing.assert_allclose(_out(ex, ctx, "arm_desired_state")[:6], Q2, atol=1e-12)
    # The replaced plan's gripper command never ran.
    assert _out(ex, ctx, "gripper_command")[0] == 0.08
    # A plan that does not start at the current desired position is refused.
    with pytest.raises(ExecutorError, match="starts .* rad away"):
        ex.replace(ctx, segs["01"])


def test_acceleration_output_is_the_segment_acceleration(segs):
    ex, ctx, sim = _make()
    a = segs["01"]
    ex.append(ctx, a)
    for f in (0.1, 0.5, 0.9):
        sim.AdvanceTo(f * a.duration)
        np.testing.assert_allclose(
            _out(ex, ctx, "arm_desired_acceleration"), a.acceleration(f * a.duration)
        )
    with pytest.raises(ExecutorError, match="blend_acceleration"):
        TrajectoryExecutor(blend_acceleration=0.0)


def test_append_checks_continuity_and_item_types(segs):
    ex, ctx, _ = _make(max_width=0.085)
    ex.append(ctx, segs["01"])
    with pytest.raises(ExecutorError, match="item 0: arm segment starts"):
        ex.append(ctx, segs["02"])  # plan ends at Q1, this starts at Q0
    ex.append(ctx, [GripperCommand(0.01), segs["12"]])
    with pytest.raises(ExecutorError, match="6 joints"):
        TrajectoryExecutor(3).append(
            TrajectoryExecutor(3).CreateDefaultContext(), segs["01"]
        )  # wrong joint count
    with pytest.raises(ExecutorError, match="wider than max_width"):
        ex.append(ctx, GripperCommand(0.2))
    with pytest.raises(ExecutorError, match="expected JointTrajectory"):
        ex.append(ctx, [np.zeros(6)])
    with pytest.raises(ExecutorError, match="width must be finite and >= 0"):
        GripperCommand(-0.01)
    with pytest.raises(ExecutorError, match="dwell"):
        GripperCommand(0.01, dwell=-1.0)
    with pytest.raises(ExecutorError, match="initial_q"):
        TrajectoryExecutor(6, initial_q=np.zeros(5))
    assert issubclass(ExecutorError, TimingError)


def test_wrong_context_is_rejected(segs):
    ex = TrajectoryExecutor()
    other = TrajectoryExecutor().CreateDefaultContext()
    with pytest.raises(ExecutorError, match="own context"):
        ex.append(other, segs["01"])


def test_command_port_applies_each_command_once(segs):
    ex, ctx, sim = _make()
    a = segs["01"]
    port = ex.GetInputPort("command")
    port.FixValue(ctx, ExecutorCommand(CommandKind.APPEND, (a,), seq=0))
    sim.AdvanceTo(0.5 * a.duration)
    np.testing.assert_allclose(
        _out(ex, ctx, "arm_desired_state")[:6], a.value(0.5 * a.duration), atol=1e-12
    )
    sim.AdvanceTo(a.duration + 1.0)  # still the same command (seq 0): not appended again
    assert _out(ex, ctx, "done")[0] == 1.0
    np.testing.assert_array_equal(_out(ex, ctx, "progress"), [1.0, 1.0])
    t1 = sim.get_context().get_time()
    port.FixValue(ctx, ExecutorCommand(CommandKind.APPEND, (segs["10"],), seq=1))
    sim.AdvanceTo(t1 + 0.1)
    sim.AdvanceTo(t1 + 0.2)
    port.FixValue(ctx, ExecutorCommand(CommandKind.CANCEL, seq=2))
    sim.AdvanceTo(t1 + 1.0)  # past the blend to rest
    held = _out(ex, ctx, "arm_desired_state")
    sim.AdvanceTo(t1 + 2.0)
    np.testing.assert_allclose(_out(ex, ctx, "arm_desired_state"), held)
    np.testing.assert_array_equal(held[6:], 0.0)
    assert not np.allclose(held[:6], Q0)  # cancelled mid-way, before reaching Q0


def test_command_port_with_period_applies_at_period_boundaries(segs):
    ex, ctx, sim = _make(command_period=0.25)
    a = segs["01"]
    ex.GetInputPort("command").FixValue(ctx, ExecutorCommand(CommandKind.APPEND, (a,), 0))
    sim.AdvanceTo(0.1)  # applied by the event at t = 0
    np.testing.assert_allclose(ex.desired_state(ctx)[:6], a.value(0.1), atol=1e-12)


def test_tracking_error_uses_measured_state(segs):
    ex, ctx, sim = _make()
    with pytest.raises(ExecutorError, match="arm_measured_state"):
        ex.tracking_error(ctx)
    measured = np.concatenate([Q0 + 0.01, np.zeros(6)])
    ex.GetInputPort("arm_measured_state").FixValue(ctx, measured)
    np.testing.assert_allclose(ex.tracking_error(ctx), measured)


def test_context_clones_are_independent(segs):
    ex, ctx, _ = _make()
    clone = ctx.Clone()
    ex.append(clone, segs["01"])
    assert ex.is_done(ctx)
    assert not ex.is_done(clone)


def test_stationary_trajectory_and_reset():
    ex, ctx, sim = _make()
    ex.append(ctx, [JointTrajectory.stationary(Q0, 0.5), GripperCommand(0.03)])
    sim.AdvanceTo(0.25)
    assert _out(ex, ctx, "gripper_command")[0] == 0.08
    sim.AdvanceTo(0.5)
    assert _out(ex, ctx, "gripper_command")[0] == 0.03
    ex.reset(ctx, Q1, width=0.05)
    np.testing.assert_allclose(ex.desired_state(ctx), np.concatenate([Q1, np.zeros(6)]))
    assert _out(ex, ctx, "gripper_command")[0] == 0.05
    np.testing.assert_allclose(ex.plan_end_position(ctx), Q1)


def test_runs_in_feedback_with_a_plant_stand_in(segs):
    """Wired in a loop (desired -> 'robot' -> measured), the diagram builds and simulates:
    the measured-state input has no direct feedthrough, so there is no algebraic loop."""
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import FirstOrderLowPassFilter

    builder = DiagramBuilder()
    ex = builder.AddSystem(TrajectoryExecutor(6, initial_q=Q0))
    robot = builder.AddSystem(FirstOrderLowPassFilter(0.01, 12))  # a lagging "arm"
    builder.Connect(ex.GetOutputPort("arm_desired_state"), robot.get_input_port())
    builder.Connect(robot.get_output_port(), ex.GetInputPort("arm_measured_state"))
    diagram = builder.Build()
    sim = Simulator(diagram)
    root = sim.get_mutable_context()
    ex_ctx = ex.GetMyMutableContextFromRoot(root)
    a = segs["01"]
    ex.append(ex_ctx, a)
    sim.AdvanceTo(a.duration + 0.2)
    assert ex.is_done(ex_ctx)
    np.testing.assert_allclose(ex.tracking_error(ex_ctx)[:6], 0.0, atol=1e-2)
    assert np.linalg.norm(ex.tracking_error(ex_ctx)[:6]) > 0.0  # the input is really read


def test_rejected_port_command_stops_the_simulation_with_the_reason(segs):
    ex, ctx, sim = _make()
    bad = ExecutorCommand(CommandKind.APPEND, (segs["12"],), seq=0)  # starts at Q1, arm at Q0
    ex.GetInputPort("command").FixValue(ctx, bad)
    with pytest.raises(ExecutorError, match="command seq 0 rejected: item 0: arm segment"):
        sim.AdvanceTo(0.1)
