"""Physics a grasping study can trust: a grasped box stays in the gripper while the arm lifts."""

import numpy as np
import pytest
from pydrake.math import RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.solvers import Solve
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from station.arm_control import ARM_JOINTS
from station.clutter import object_poses
from station.scenario import load_scenario
from station.station_builder import gripper_speed_of, make_station


def _ik(plant, p_WT, R_WT, q_seed):
    """Arm joints placing the gripper TCP at p_WT with orientation R_WT (Drake numeric IK)."""
    ik = InverseKinematics(plant)
    tcp = plant.GetFrameByName("tcp")
    ik.AddPositionConstraint(tcp, [0, 0, 0], plant.world_frame(), p_WT - 1e-4, p_WT + 1e-4)
    ik.AddOrientationConstraint(
        plant.world_frame(), RotationMatrix(R_WT), tcp, RotationMatrix(), 1e-3
    )
    prog, q = ik.get_mutable_prog(), ik.q()
    full = plant.GetPositions(plant.CreateDefaultContext())
    idx = [plant.GetJointByName(n).position_start() for n in ARM_JOINTS]
    full[idx] = q_seed
    prog.AddQuadraticErrorCost(np.eye(len(full)), full, q)
    for i in set(range(len(full))) - set(idx):
        prog.AddBoundingBoxConstraint(full[i], full[i], q[i])
    result = Solve(prog, full)
    assert result.is_success()
    return result.GetSolution(q)[idx]


@pytest.mark.slow
def test_grasped_box_is_lifted_and_does_not_slip():
    scenario = load_scenario(
        scenario_name="single_box",
        scenario_text="{cameras: [], gripper: {open_from_fingers: true}}",
    )
    station = make_station(scenario, cameras=False)
    plant = station.plant
    box = station.objects[0]
    dims = box.geometry.dimensions
    close = np.array([1.0, 0, 0]) if dims["x"] < dims["y"] else np.array([0, 1.0, 0])
    approach = np.array([0, 0, -1.0])
    R = np.c_[approach, close, np.cross(approach, close)]
    c = np.array([0.5, 0.0, dims["z"] / 2])
    q_home = np.asarray(scenario.arm.initial_q)
    q_pre = _ik(plant, c + [0, 0, 0.12], R, q_home)
    q_grasp = _ik(plant, c, R, q_pre)
    q_lift = _ik(plant, c + [0, 0, 0.15], R, q_grasp)
    # Lift 15 cm in 1.5 s: a moderate 0.1 m/s average.
    times = [0.0, 3.0, 5.0, 5.8, 7.3, 10.0]
    Q = np.c_[q_home, q_pre, q_grasp, q_grasp, q_lift, q_lift]
    arm = PiecewisePolynomial.CubicShapePreserving(times, Q, zero_end_point_derivatives=True)
    width = PiecewisePolynomial.ZeroOrderHold([0.0, 5.0, 10.0, 20.0], [[0.085, 0.0, 0.085, 0.085]])
    builder = DiagramBuilder()
    st = builder.AddSystem(station.diagram)
    src = builder.AddSystem(TrajectorySource(arm, output_derivative_order=1))
    grip = builder.AddSystem(TrajectorySource(width))
    builder.Connect(src.get_output_port(), st.GetInputPort("arm.desired_state"))
    builder.Connect(grip.get_output_port(), st.GetInputPort("gripper.command"))
    sim = Simulator(builder.Build())
    root = sim.get_mutable_context()
    st_ctx = st.GetMyContextFromRoot(root)

    sim.AdvanceTo(7.5)
    lifted = object_poses(station, root)[box.name].translation()
    assert lifted[2] > 0.14, "the box was lifted with the gripper"
    w = st.GetOutputPort("gripper.measured_width").Eval(st_ctx)[0]
    f = st.GetOutputPort("gripper.measured_force").Eval(st_ctx)[0]
    assert min(dims["x"], dims["y"]) - 0.006 < w < min(dims["x"], dims["y"])
    assert f == pytest.approx(station.gripper_spec.force_limit, rel=0.02)
    sim.AdvanceTo(10.0)
    held = object_poses(station, root)[box.name].translation()
    tcp = plant.CalcRelativeTransform(
        plant.GetMyContextFromRoot(root), plant.world_frame(), plant.GetFrameByName("tcp")
    ).translation()
    assert np.linalg.norm(held[:2] - tcp[:2]) < 0.005
    assert abs((tcp[2] - held[2]) - dims["z"] / 2) < 0.003, "the box slipped in the fingers"
    assert np.linalg.norm(held - lifted) < 0.003
    # With open_from_fingers the opening starts from where the fingers are (the set point
    # had run on to zero inside the box): within 20 ms the squeeze is gone, and the pads
    # are 5 mm clear of the box after the 5 mm travel at the gripper's speed and 20 ms.
    sim.AdvanceTo(10.02)
    assert st.GetOutputPort("gripper.measured_force").Eval(st_ctx)[0] < 1.0
    speed = gripper_speed_of(scenario, station.gripper_spec)
    sim.AdvanceTo(10.0 + 0.005 / speed + 0.02)
    assert st.GetOutputPort("gripper.measured_width").Eval(st_ctx)[0] > w + 0.004
