"""Systems test of the chain without perception: planner, TOPP-RA and the executor pick a box
at its known pose from the scenario (approach, close, lift 10 cm) in the station."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from planning import (
    GraspedObject,
    GripperCommand,
    PickConfig,
    TrajectoryExecutor,
    plan_pick,
)
from station.clutter import object_poses
from station.planning_model import make_planning_model
from station.scenario import load_scenario
from station.station_builder import make_station


def box_grasps(X_WO: np.ndarray, dims: dict, pad_length: float, n_yaw: int = 4) -> np.ndarray:
    """Top-down TCP poses at the box's centre, closing across its narrower side first; high
    enough that the fingertips stay 4 mm above the table."""
    centre = X_WO @ np.array([0.0, 0.0, dims["z"] / 2, 1.0])
    centre[2] = max(centre[2], X_WO[2, 3] + pad_length / 2 + 0.004)
    narrow_x = dims["x"] < dims["y"]
    out = []
    for k in range(n_yaw):
        yaw = (0.0 if narrow_x else np.pi / 2) + k * np.pi / 2
        x = np.array([0.0, 0.0, -1.0])
        y = X_WO[:3, :3] @ np.array([np.cos(yaw), np.sin(yaw), 0.0])
        X = np.eye(4)
        X[:3, :3] = np.c_[x, y, np.cross(x, y)]
        X[:3, 3] = centre[:3]
        out.append(X)
    return np.asarray(out)


@pytest.mark.slow
def test_pick_a_known_box_and_lift_it():
    scenario = load_scenario(scenario_name="single_box", scenario_text="{cameras: []}")
    station = make_station(scenario, cameras=False)
    box = station.objects[0]
    X_WO = box.X_WO.GetAsMatrix4()
    # The planner knows the cell (table, bin) but not the box it is about to grasp.
    model = make_planning_model(scenario)
    checker = model.collision_checker()
    arm = model.ur5e_arm()
    q_home = np.asarray(scenario.arm.initial_q)
    dims = box.geometry.dimensions
    grasps = box_grasps(X_WO, dims, station.gripper_spec.pad_length)
    # The lift is checked with the box held (a box on the box's own centre in O).
    centre_O = np.mean(box.geometry.aabb(), axis=0)
    held = GraspedObject.box(X_WO, [dims["x"], dims["y"], dims["z"]], centre_O)
    plan = plan_pick(arm, checker, q_home, grasps, PickConfig(lift_height=0.10), grasped=held)
    assert plan.success, plan.message
    # The side the fingers close across: the box's extent along the grasp's closing axis.
    closing_O = X_WO[:3, :3].T @ grasps[plan.grasp_index][:3, 1]
    grasped_side = float(np.abs(closing_O) @ [dims["x"], dims["y"], dims["z"]])
    assert grasped_side == pytest.approx(min(dims["x"], dims["y"]), abs=1e-9)
    plan_grasp_height = arm.fk(plan.paths["approach"][-1])[2, 3]

    builder = DiagramBuilder()
    st = builder.AddSystem(station.diagram)
    ex = builder.AddSystem(
        TrajectoryExecutor(6, q_home, initial_width=station.gripper_spec.max_opening)
    )
    builder.Connect(ex.GetOutputPort("arm_desired_state"), st.GetInputPort("arm.desired_state"))
    builder.Connect(
        ex.GetOutputPort("arm_desired_acceleration"), st.GetInputPort("arm.desired_acceleration")
    )
    builder.Connect(ex.GetOutputPort("gripper_command"), st.GetInputPort("gripper.command"))
    builder.Connect(st.GetOutputPort("arm.measured_state"), ex.GetInputPort("arm_measured_state"))
    sim = Simulator(builder.Build())
    root = sim.get_mutable_context()
    ex_ctx = ex.GetMyMutableContextFromRoot(root)
    ex.append(ex_ctx, plan.items)
    worst = 0.0
    dwell = sum(i.dwell for i in plan.items if isinstance(i, GripperCommand))
    t_end = plan.duration + dwell + 0.5
    dt = station.plant.time_step()  # the control rate: the arm's PD runs in the plant's step
    n = int(np.ceil(t_end / dt))
    for k in range(1, n + 1):
        sim.AdvanceTo(k * dt)
        worst = max(worst, float(np.abs(ex.tracking_error(ex_ctx)[:6]).max()))
    assert ex.is_done(ex_ctx)
    # With the executor's acceleration as feed-forward the worst error was 0.0060 rad
    # (0.0123 rad without it, 2026-12-17).
    assert worst < 0.01, f"joint position tracking error {worst} rad"
    z0 = X_WO[2, 3]
    p = object_poses(station, root)[box.name].translation()
    assert p[2] > z0 + 0.09, "the box is off the table by about the 10 cm lift"
    sc = st.GetMyContextFromRoot(root)
    width = st.GetOutputPort("gripper.measured_width").Eval(sc)[0]
    assert 0.0 < width < grasped_side, "box in the gripper, squeezed across the grasped side"
    pc = station.plant.GetMyContextFromRoot(root)
    tcp = station.plant.CalcRelativeTransform(
        pc, station.plant.world_frame(), station.plant.GetFrameByName("tcp")
    )
    grasp_offset = plan_grasp_height - z0
    assert np.linalg.norm(tcp.translation() - (p + [0, 0, grasp_offset])) < 0.01, "no slip"
