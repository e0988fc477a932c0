"""The station diagram: ports, cameras against known geometry, clutter that settles and stays."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from station.clutter import object_poses, place_clutter, sample_drop_poses, settle
from station.errors import SimulationError
from station.images import depth_array, label_array
from station.scenario import ClutterConfig, load_scenario
from station.station_builder import make_station


@pytest.fixture(scope="module")
def empty_station():
    station = make_station(load_scenario(scenario_name="empty"))
    ctx = station.diagram.CreateDefaultContext()
    station.hold_inputs(ctx)
    return station, ctx


def test_exported_ports(empty_station):
    station, _ = empty_station
    d = station.diagram
    for name in ("arm.desired_state", "gripper.command"):
        assert d.HasInputPort(name)
    for name in (
        "arm.measured_state",
        "gripper.measured_width",
        "gripper.measured_force",
        "scene_camera.rgb_image",
        "scene_camera.depth_image",
        "scene_camera.label_image",
        "scene_camera.X_WC",
        "body_poses",
        "query_object",
    ):
        assert d.HasOutputPort(name)
    assert d.GetInputPort("arm.desired_state").size() == 12
    assert d.GetInputPort("arm.desired_acceleration").size() == 6


def _scene_camera(station, ctx):
    """(depth (H,W) m, labels (H,W), X_WC (4,4), camera spec, table label) of the empty cell."""
    d = station.diagram
    depth = depth_array(d.GetOutputPort("scene_camera.depth_image").Eval(ctx))
    labels = label_array(d.GetOutputPort("scene_camera.label_image").Eval(ctx))
    X_WC = d.GetOutputPort("scene_camera.X_WC").Eval(ctx).GetAsMatrix4()
    table = int(station.plant.GetBodyByName("table_top").index())
    return depth, labels, X_WC, station.cameras[0], table


def test_table_pixels_back_project_onto_the_table(empty_station):
    """Every table pixel, back-projected with the camera's K (OpenCV pixel centres), lands on
    z = 0 to float precision: the rendered image and its K agree to far below a pixel."""
    depth, labels, X_WC, cam, table = _scene_camera(*empty_station)
    v, u = np.nonzero((labels == table) & (depth > 0))
    assert len(u) > 10000
    z = depth[v, u]
    p_C = np.c_[(u - cam.cx) / cam.fx * z, (v - cam.cy) / cam.fy * z, z]
    p_W = p_C @ X_WC[:3, :3].T + X_WC[:3, 3]
    assert np.abs(p_W[:, 2]).max() < 5e-5  # a half-pixel shift puts them 0.39 mm off


def test_reference_acceleration_is_the_controllers_feed_forward():
    """At the desired state, a reference acceleration a adds M(q) a to the arm torques (the
    controller plant's mass matrix); left unconnected it adds nothing."""
    from station.arm_control import make_controller_plant

    station = make_station(load_scenario(scenario_name="empty"))
    d = station.diagram
    ctx = d.CreateDefaultContext()
    station.hold_inputs(ctx)  # desired state = the initial state
    controller = d.GetSubsystemByName("arm_controller")
    cctx = controller.GetMyContextFromRoot(ctx)
    tau0 = controller.GetOutputPort("generalized_force").Eval(cctx).copy()
    a = np.array([0.5, -1.0, 2.0, 0.3, -0.7, 1.1])
    d.GetInputPort("arm.desired_acceleration").FixValue(ctx, a)
    tau1 = controller.GetOutputPort("generalized_force").Eval(cctx)
    cplant = make_controller_plant(station.gripper_spec)
    pctx = cplant.CreateDefaultContext()
    q = station.plant.GetPositions(station.plant.GetMyContextFromRoot(ctx), station.arm)
    cplant.SetPositions(pctx, q)
    M = cplant.CalcMassMatrix(pctx)
    np.testing.assert_allclose(tau1 - tau0, M @ a, rtol=1e-9, atol=1e-9)
    assert np.abs(M @ a).max() > 0.1
    d.GetInputPort("arm.desired_acceleration").FixValue(ctx, np.full(6, np.nan))
    with pytest.raises(SimulationError, match="arm.desired_acceleration must be finite"):
        controller.GetOutputPort("generalized_force").Eval(cctx)


def test_table_depth_matches_the_plane(empty_station):
    """Depth at table pixels equals the ray-plane distance from the known camera pose."""
    depth, labels, X_WC, cam, table_label = _scene_camera(*empty_station)
    assert depth.shape == (cam.height, cam.width)
    checked = 0
    for u, v in [(320, 400), (100, 440), (540, 440), (320, 300), (200, 250), (450, 200)]:
        assert labels[v, u] == table_label, f"pixel {(u, v)} should see the table"
        ray_C = np.array([(u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, 1.0])
        ray_W = X_WC[:3, :3] @ ray_C
        z = -X_WC[2, 3] / ray_W[2]  # depth along the optical axis where the ray meets z = 0
        assert depth[v, u] == pytest.approx(z, abs=1e-3)
        checked += 1
    assert checked == 6


def test_drop_poses_do_not_overlap():
    rng = np.random.default_rng(0)
    radii = [0.06] * 12
    poses = sample_drop_poses(radii, ClutterConfig(), rng)
    p = np.array([X.translation() for X in poses])
    dist = np.linalg.norm(p[:, None] - p[None], axis=-1) + np.eye(len(p))
    assert dist.min() >= 2 * 0.06
    assert np.all(p[:, 2] >= ClutterConfig().drop_height + 0.06 - 1e-12)


def test_clutter_settles_and_stays_at_rest():
    scenario = load_scenario()
    station = make_station(scenario, cameras=False)
    sim = Simulator(station.diagram)
    root = sim.get_mutable_context()
    station.hold_inputs(root)
    dropped = place_clutter(station, root, np.random.default_rng(1))
    assert len(dropped) == len(station.objects) >= 6
    start = object_poses(station, root)
    report = settle(station, sim)
    assert report.settled and not report.lost
    for name, X in report.poses.items():
        assert X.translation()[2] < start[name].translation()[2], f"{name} did not fall"
        assert X.translation()[2] > -0.001, f"{name} is in the table"
    sim.AdvanceTo(root.get_time() + 2.0)
    later = object_poses(station, root)
    drift = max(
        np.linalg.norm(later[n].translation() - X.translation()) for n, X in report.poses.items()
    )
    assert drift < 1e-3


def test_same_seed_same_scene():
    a = make_station(load_scenario(scenario_text="{random_seed: 5}"), cameras=False)
    b = make_station(load_scenario(scenario_text="{random_seed: 5}"), cameras=False)
    c = make_station(load_scenario(scenario_text="{random_seed: 6}"), cameras=False)
    dims = lambda s: [o.geometry.dimensions for o in s.objects]  # noqa: E731
    assert dims(a) == dims(b) and dims(a) != dims(c)


def test_arm_holds_its_initial_pose_and_gripper_closes():
    scenario = load_scenario(scenario_name="empty", scenario_text="{cameras: []}")
    station = make_station(scenario, cameras=False)
    sim = Simulator(station.diagram)
    root = sim.get_mutable_context()
    station.hold_inputs(root, width=0.0)
    sim.AdvanceTo(1.0)
    q = station.diagram.GetOutputPort("arm.measured_state").Eval(root)[:6]
    np.testing.assert_allclose(q, scenario.arm.initial_q, atol=5e-3)
    w = station.diagram.GetOutputPort("gripper.measured_width").Eval(root)[0]
    assert w < 1e-3  # 0.1 m/s closes 85 mm in 0.85 s


def test_random_objects_add_n_objects_of_the_chosen_categories():
    text = "{objects: [], clutter: {random_objects: 9, categories: [mug, soda_can]}}"
    station = make_station(load_scenario(scenario_text=text), cameras=False)
    cats = [o.geometry.category for o in station.objects]
    assert len(cats) == 9 and set(cats) <= {"mug", "soda_can"} and len(set(cats)) == 2


def test_unknown_clutter_category_is_refused():
    from station.errors import ScenarioError

    with pytest.raises(ScenarioError, match="valid: bottle"):
        load_scenario(scenario_text="{clutter: {random_objects: 2, categories: [lamp]}}")


def test_an_object_shot_off_is_reported_not_hidden():
    from pydrake.multibody.math import SpatialVelocity

    from station.errors import SimulationError

    station = make_station(
        load_scenario(scenario_text="{objects: [{category: cuboid}]}"), cameras=False
    )
    sim = Simulator(station.diagram)
    root = sim.get_mutable_context()
    station.hold_inputs(root)
    place_clutter(station, root, np.random.default_rng(0))
    body = station.objects[0].body
    # What an unstable contact does to an object: 40 m/s out of nowhere.
    station.plant.SetFreeBodySpatialVelocity(
        body, SpatialVelocity(np.zeros(3), [0.0, 0.0, 40.0]), station.plant_context(root)
    )
    with pytest.raises(SimulationError, match="cuboid_0 moves at .* unstable"):
        settle(station, sim)


def _one_cuboid_settle(text: str, x: float):
    """Settle a one-cuboid scene after moving the dropped cuboid to (x, 0) on the table."""
    from pydrake.math import RigidTransform

    from station.clutter import workspace_box

    scenario = load_scenario(scenario_text=text)
    station = make_station(scenario, cameras=False)
    sim = Simulator(station.diagram)
    root = sim.get_mutable_context()
    station.hold_inputs(root)
    place_clutter(station, root, np.random.default_rng(0))
    pc = station.plant_context(root)
    o = station.objects[0]
    X = station.plant.EvalBodyPoseInWorld(pc, o.body)
    station.plant.SetFreeBodyPose(pc, o.body, RigidTransform(X.rotation(), [x, 0.0, 0.1]))
    return settle(station, sim), workspace_box(scenario.clutter), o.name


def test_an_object_that_comes_to_rest_outside_the_workspace_is_dropped_again():
    # the default region is x in [0.40, 0.66], the workspace 10 cm more: 0.9 is outside
    report, (x0, x1, y0, y1), name = _one_cuboid_settle("{objects: [{category: cuboid}]}", 0.9)
    p = report.poses[name].translation()
    assert report.redropped == 1 and report.strays == [] and report.settled
    assert x0 <= p[0] <= x1 and y0 <= p[1] <= y1 and p[2] > -0.001
    # without re-drops it stays where it fell and is reported
    text = "{objects: [{category: cuboid}], clutter: {redrops: 0}}"
    report, _, name = _one_cuboid_settle(text, 0.9)
    assert report.redropped == 0 and report.strays == [name]
    assert report.poses[name].translation()[0] > 0.85
    assert report.to_json()["strays"] == [name]


def test_a_placed_object_outside_the_workspace_stays_where_the_scenario_put_it():
    text = "{objects: [{category: cuboid, X_WO: {translation: [0.9, 0.0, 0.0]}}]}"
    station = make_station(load_scenario(scenario_text=text), cameras=False)
    sim = Simulator(station.diagram)
    station.hold_inputs(sim.get_mutable_context())
    report = settle(station, sim)
    assert report.redropped == 0 and report.strays == []
    assert abs(report.poses["cuboid_0"].translation()[0] - 0.9) < 0.01


@pytest.mark.parametrize(
    "text, match",
    [
        ("{clutter: {redrops: -1}}", "clutter.redrops"),
        ("{clutter: {workspace_margin: -0.1}}", "clutter.workspace_margin"),
        ("{clutter: {workspace_margin: .nan}}", "clutter.workspace_margin"),
    ],
)
def test_bad_redrop_settings_are_refused(text, match):
    from station.errors import ScenarioError

    with pytest.raises(ScenarioError, match=match):
        load_scenario(scenario_text=text)
