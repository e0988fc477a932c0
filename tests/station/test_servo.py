"""The closed loop's differential-IK servo, alone with fixed inputs: the maths (rotation
error, the damped least-squares step against finite differences of the FK), limits sampled
at every update, continuity of the command, convergence to a fixed and a moving target,
the collision check holding it back, and letting an arm in collision back out (not in)."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from scipy.spatial.transform import Rotation

from station.errors import StationError
from station.pipeline.servo import GraspServo, ServoLimits, ServoTarget, rotation_error
from station.planning_model import make_planning_model
from station.scenario import load_scenario


@pytest.fixture(scope="module")
def cell():
    model = make_planning_model(load_scenario(scenario_name="empty"))
    q0 = np.asarray(load_scenario(scenario_name="empty").arm.initial_q, float)
    return model.ur5e_arm(), model.collision_checker(padding=0.005), q0


def _run(servo, target, T, every=None):
    """Simulate the servo alone with a fixed target; the state after every update."""
    sim = Simulator(servo)
    ctx = sim.get_mutable_context()
    servo.GetInputPort("target").FixValue(ctx, target)
    sim.Initialize()
    dt = servo.limits.period
    out = []
    for k in range(1, int(round(T / dt)) + 1):
        sim.AdvanceTo(k * dt + 1e-9)
        out.append(servo.command(ctx))
    return ctx, out


def test_rotation_error_is_the_log_map():
    rng = np.random.default_rng(0)
    for _ in range(50):
        A, B = Rotation.random(2, random_state=rng).as_matrix()
        w = rotation_error(A, B)
        expect = Rotation.from_matrix(A @ B.T).as_rotvec()
        assert np.allclose(w, expect, atol=1e-7)
    R = Rotation.from_rotvec([0.0, 0.0, np.pi - 1e-10]).as_matrix()
    assert np.isclose(np.linalg.norm(rotation_error(R, np.eye(3))), np.pi, atol=1e-6)
    assert np.allclose(rotation_error(np.eye(3), np.eye(3)), 0.0)


def test_the_ik_step_moves_the_tcp_by_the_asked_twist(cell):
    arm, _, q0 = cell
    servo = GraspServo(arm, q0, ServoLimits(damping=0.0))
    q = q0 + np.array([0.2, -0.3, 0.4, 0.1, 0.3, -0.2])
    V = np.array([0.1, -0.2, 0.05, 0.03, -0.02, 0.04])  # [w; v] in W
    qd = servo.joint_velocity(q, V)
    eps = 1e-6
    X0, X1 = arm.fk(q), arm.fk(q + eps * qd)
    v_fd = (X1[:3, 3] - X0[:3, 3]) / eps
    w_fd = rotation_error(X1[:3, :3], X0[:3, :3]) / eps
    assert np.allclose(v_fd, V[3:], atol=1e-5) and np.allclose(w_fd, V[:3], atol=1e-5)


def test_the_servo_reaches_a_fixed_target_within_its_limits_and_continuously(cell):
    arm, checker, q0 = cell
    lim = ServoLimits()
    servo = GraspServo(arm, q0, lim, checker)
    X = arm.fk(q0)
    goal = X.copy()
    goal[:3, 3] += [0.25, 0.15, -0.12]
    goal[:3, :3] = Rotation.from_rotvec([0.0, 0.0, 0.6]).as_matrix() @ X[:3, :3]
    ctx, out = _run(servo, ServoTarget(goal), 4.0)
    dt = lim.period
    q = np.array([o[0] for o in out])
    v = np.array([o[1] for o in out])
    a = np.array([o[2] for o in out])
    assert np.all(np.abs(v) <= np.asarray(lim.v_max) + 1e-9)
    assert np.all(np.abs(a) <= np.asarray(lim.a_max) + 1e-9)
    assert np.allclose(np.diff(v, axis=0), a[1:] * dt, atol=1e-12)  # v continuous
    assert np.allclose(np.diff(q, axis=0), v[:-1] * dt + 0.5 * a[1:] * dt * dt, atol=1e-12)
    assert np.max(np.abs(a)) > 0.5 * np.max(lim.a_max)  # the limit was reached, not idle
    X_end = servo.tool_pose(ctx)
    assert np.linalg.norm(X_end[:3, 3] - goal[:3, 3]) < 1e-3
    assert np.linalg.norm(rotation_error(goal[:3, :3], X_end[:3, :3])) < 2e-3
    err = servo.GetOutputPort("tool_error").Eval(ctx)
    assert err[0] < 1e-3


def test_a_moving_target_is_followed_with_its_feed_forward(cell):
    arm, _, q0 = cell
    servo = GraspServo(arm, q0)
    X = arm.fk(q0)
    X[:3, 3] = [0.5, -0.2, 0.2]
    v = np.array([0.0, 0.05, 0.0])
    ctx, _ = _run(servo, ServoTarget(X, v, 0.0), 5.0)
    t = ctx.get_time()
    lag = np.linalg.norm(servo.tool_pose(ctx)[:3, 3] - X[:3, 3] - v * t)
    assert lag < 2e-3  # with the feed-forward the servo follows without a steady lag


def test_the_collision_check_stops_the_arm_before_the_table(cell):
    arm, checker, q0 = cell
    servo = GraspServo(arm, q0, ServoLimits(), checker)
    X = arm.fk(q0)
    X[:3, 3] = [0.5, 0.0, -0.15]  # 15 cm under the table top
    ctx, out = _run(servo, ServoTarget(X), 4.0)
    assert servo.GetOutputPort("blocked").Eval(ctx)[0] == 1.0 or np.allclose(out[-1][1], 0)
    Q = np.array([o[0] for o in out])
    assert np.all(checker.configs_free(Q))  # every commanded configuration is free
    assert servo.tool_pose(ctx)[2, 3] > 0.0


def test_an_arm_something_came_into_backs_out_but_goes_no_deeper(cell):
    arm, checker, q0 = cell
    X0 = arm.fk(q0)
    tips = X0[:3, 3] + 0.019 * X0[:3, 0]  # the fingertips, along the approach from the TCP
    # a box the fingertips have gone 1 cm into (as if an object came up into them)
    checker.set_perceived_boxes((tips + 0.09 * X0[:3, 0])[None], np.full((1, 3), 0.2))
    try:
        assert not checker.config_free(q0)
        c0 = checker.clearance(q0)
        for back, out_of_it in ((0.1, True), (-0.1, False)):
            servo = GraspServo(arm, q0, ServoLimits(), checker)
            X = X0.copy()
            X[:3, 3] -= back * X0[:3, 0]  # back along the approach, or on into the box
            ctx, out = _run(servo, ServoTarget(X), 1.0)
            assert min(checker.clearance(o[0]) for o in out) >= c0 - 1e-9  # never deeper
            if out_of_it:  # backed out: let through
                assert checker.config_free(out[-1][0])
            else:  # further in: refused, the arm stays where it was touched
                assert np.linalg.norm(out[-1][0] - q0) < 0.02
    finally:
        checker.clear_perceived()


def test_no_target_brakes_to_rest(cell):
    arm, _, q0 = cell
    servo = GraspServo(arm, q0)
    sim = Simulator(servo)
    ctx = sim.get_mutable_context()
    X = arm.fk(q0)
    X[:3, 3] += [0.2, 0.0, 0.0]
    servo.GetInputPort("target").FixValue(ctx, ServoTarget(X))
    sim.AdvanceTo(0.3)
    assert np.max(np.abs(servo.command(ctx)[1])) > 0.1
    servo.GetInputPort("target").FixValue(ctx, ServoTarget())
    sim.AdvanceTo(1.5)
    assert np.allclose(servo.command(ctx)[1], 0.0)


@pytest.mark.parametrize(
    "kw, fragment",
    [({"period": 0.0}, "period"), ({"v_max": (1.0,) * 5}, "v_max"), ({"damping": -1}, "damping")],
)
def test_bad_limits_are_refused(kw, fragment):
    with pytest.raises(StationError, match=fragment):
        ServoLimits(**kw)
