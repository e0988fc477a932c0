"""The pick pipeline's parts alone: config checks, the bin's drop point, grasp sources, the
selector's grouping and order, the robot self-filter, the records' totals."""

import re

import numpy as np
import pytest

from perception.frames import RgbdFrame
from perception.grasps.grasp_set import GraspSet
from perception.grasps.gripper import robotiq_2f85
from station.errors import StationError
from station.pipeline import (
    AttemptRecord,
    CallableSource,
    EpisodeResult,
    FileSource,
    Outcome,
    PerceivedScene,
    PipelineConfig,
    PipelineConfigError,
    ScoreSelector,
    bin_drop_position,
    grasps_in_world,
    summarize,
)
from station.pipeline.capture import filtered
from station.scenario import load_scenario


def _grasps(t, approach=(0.0, 0.0, -1.0), scores=None, frame="world"):
    """Grasps at points t (N, 3), approaching along ``approach``, closing along W's y."""
    t = np.asarray(t, float).reshape(-1, 3)
    x = np.asarray(approach, float) / np.linalg.norm(approach)
    y = np.array([0.0, 1.0, 0.0])
    y = y - (y @ x) * x
    y /= np.linalg.norm(y)
    R = np.c_[x, y, np.cross(x, y)]
    n = len(t)
    return GraspSet(
        np.repeat(R[None], n, axis=0), t, np.full(n, 0.04), np.full(n, 0.02),
        np.full(n, 0.02), np.linspace(1.0, 0.5, n) if scores is None else np.asarray(scores),
        np.full(n, -1), frame,
    )  # fmt: skip


@pytest.mark.parametrize(
    ("field", "value", "fragment"),
    [
        ("max_attempts", 0, "max_attempts must be an integer >= 1"),
        ("lift_height", -0.1, "lift_height must be a finite number > 0"),
        ("drop_position", [0.0, 1.0], "drop_position must be [x, y, z]"),
        ("hold_min_force", float("nan"), "hold_min_force must be a finite number >= 0"),
        ("seed", -1, "seed must be an integer >= 0"),
        ("lift_allowance", -0.001, "lift_allowance must be a finite number >= 0"),
        ("max_failures_per_object", 0, "max_failures_per_object must be an integer >= 1"),
        ("squeeze_time", -0.1, "squeeze_time must be a finite number >= 0"),
        ("lift_factor", 1.5, "lift_factor must be in (0, 1]"),
        ("lift_factor", 0, "lift_factor must be in (0, 1]"),
        ("squeeze_share", 1.5, "squeeze_share must be in [0, 1]"),
        ("squeeze_share", -0.1, "squeeze_share must be in [0, 1]"),
        ("squeeze_share", True, "squeeze_share must be in [0, 1]"),
    ],
)
def test_bad_pipeline_config_is_refused(field, value, fragment):
    with pytest.raises(PipelineConfigError, match=re.escape(fragment)):
        PipelineConfig(**{field: value})


def test_the_drop_point_is_over_the_scenarios_bin():
    np.testing.assert_allclose(bin_drop_position(load_scenario(), 0.3), [0.05, -0.52, 0.3])
    bare = load_scenario(scenario_text="{directives: []}")
    with pytest.raises(StationError, match="no welded 'bin'"):
        bin_drop_position(bare, 0.3)


def test_an_object_held_off_centre_is_dropped_with_its_centre_over_the_bin():
    from station.pipeline.planner import PipelinePlanner

    planner = PipelinePlanner(load_scenario(), PipelineConfig())
    rng = np.random.default_rng(0)
    # held near one end: its points 6 cm along the TCP's z and 2 cm along its x, in G
    carried = rng.uniform(-0.02, 0.02, size=(50, 3)) + [0.02, 0.0, 0.06]
    q = planner.centred_drop(carried)
    X = planner.arm.fk(q)
    centre = X[:3, :3] @ carried.mean(axis=0) + X[:3, 3]
    np.testing.assert_allclose(centre[:2], planner.drop_W[:2], atol=1e-6)
    np.testing.assert_allclose(X[2, 3], planner.drop_W[2], atol=1e-6)  # the TCP's height kept
    assert planner.checker.config_free(q)
    centred = planner.centred_drop(rng.uniform(-0.02, 0.02, size=(50, 3)))
    X0 = planner.arm.fk(planner.q_drop)
    assert np.linalg.norm(planner.arm.fk(centred)[:2, 3] - X0[:2, 3]) < 0.01


def test_the_planned_close_lasts_the_fingers_travel_to_the_grasp_then_the_squeeze():
    from planning import GripperCommand, PickPlan, PickStatus
    from station.pipeline.planner import CLOSE_SLACK, FINGER_SETTLE, PipelinePlanner

    planner = PipelinePlanner(load_scenario(), PipelineConfig(squeeze_time=0.3, squeeze_share=0))
    v = planner.gripper.default_speed  # the scenario leaves the gripper's speed unset
    t = planner.close_time(0.065, 0.085)
    # the set point stops squeeze_time of closing past the narrowed width; then the settle
    stop = 0.065 - CLOSE_SLACK - 0.3 * v
    assert t == pytest.approx((0.085 - stop) / v + FINGER_SETTLE)
    # a narrow grasp: the set point goes to zero, then the settle, at most 1 s in all
    assert planner.close_time(0.03, 0.085) == pytest.approx(min(1.0, 0.085 / v + FINGER_SETTLE))
    assert planner.close_time(0.005, 0.085) == 1.0
    fast = PipelinePlanner(
        load_scenario(scenario_text="{gripper: {speed: 0.15}}"), PipelineConfig()
    )
    stop = 0.065 - CLOSE_SLACK - 0.3 * 0.15
    assert fast.close_time(0.065, 0.085) == pytest.approx((0.085 - stop) / 0.15 + FINGER_SETTLE)
    items = ["transit", GripperCommand(0.0, 1.0), "lift"]
    plan = PickPlan(PickStatus.SUCCESS, items=[GripperCommand(0.085, 0.0), *items])
    timed = planner._timed_close(plan, 0.065)
    assert timed.items[2] == GripperCommand(0.0, t) and timed.items[0] == plan.items[0]
    assert plan.items[2].dwell == 1.0  # the given plan is not changed
    # with the squeeze watched, the plan allows the whole close_dwell
    watched = PipelinePlanner(load_scenario(), PipelineConfig(squeeze_share=0.9))
    assert watched._timed_close(plan, 0.065).items[2] == GripperCommand(0.0, 1.0)


def test_the_open_over_the_bin_lasts_until_the_pads_have_left_the_held_width():
    """The width set point opens from the squeeze's zero at the gripper's speed: the arm
    may go home only after it has passed the held width by RELEASE_GAP, then
    settle_after_drop (a 73 mm mug held at 100 N went home pinched after a fixed 0.6 s and
    was thrown off the bin). With gripper.open_from_fingers it opens from the held width."""
    from planning import GripperCommand
    from station.pipeline.planner import RELEASE_GAP, PipelinePlanner

    planner = PipelinePlanner(load_scenario(), PipelineConfig(settle_after_drop=0.6))
    v = planner.gripper.default_speed
    assert planner.open_time(0.073) == pytest.approx((0.073 + RELEASE_GAP) / v + 0.6)
    assert planner.open_time(0.027) == pytest.approx((0.027 + RELEASE_GAP) / v + 0.6)
    full = planner.gripper.max_opening / v + 0.6
    assert planner.open_time(None) == pytest.approx(full)
    assert planner.open_time(0.084) == pytest.approx(full)  # never past the full opening
    assert planner.open_time(float("nan")) == pytest.approx(full)
    items, why = planner.transport(planner.q_home, 0, held_width=0.073)
    assert why == "" and len(items) == 3
    assert items[1] == GripperCommand(planner.gripper.max_opening, planner.open_time(0.073))
    fingers = PipelinePlanner(
        load_scenario(scenario_text="{gripper: {open_from_fingers: true}}"),
        PipelineConfig(settle_after_drop=0.6),
    )
    assert fingers.open_time(0.073) == pytest.approx(RELEASE_GAP / v + 0.6)
    assert fingers.open_time(0.084) == pytest.approx(0.001 / v + 0.6)
    assert fingers.open_time(None) == pytest.approx(full)


def test_file_sources_give_one_file_per_attempt_or_one_for_all(tmp_path):
    frame = RgbdFrame(
        rgb=np.zeros((4, 4, 3), np.uint8), depth=np.ones((4, 4), np.float32),
        K=np.eye(3), X_WC=np.eye(4),
    )  # fmt: skip
    g = _grasps([[0.5, 0, 0.1], [0.6, 0, 0.1]], frame="camera")
    (tmp_path / "per").mkdir()
    g.save_npy(tmp_path / "per" / "attempt_001.npy")
    src = FileSource(tmp_path / "per")
    rng = np.random.default_rng(0)
    assert len(src.grasps(frame, 0, rng)) == 0  # no file for attempt 0: no grasps
    assert src.grasps(frame, 1, rng).allclose(g)
    g.save_npy(tmp_path / "all.npy")
    assert len(FileSource(tmp_path / "all.npy").grasps(frame, 7, rng)) == 2
    with pytest.raises(StationError, match="does not exist"):
        FileSource(tmp_path / "none")
    with pytest.raises(StationError, match="frame must be camera or world"):
        FileSource(tmp_path / "all.npy", frame="base")
    arr = CallableSource(lambda f, k: g.to_graspnet_array()).grasps(frame, 0, rng)
    assert arr.allclose(g)


def test_camera_grasps_go_to_the_world_through_x_wc():
    X = np.eye(4)
    X[:3, 3] = [1.0, 2.0, 3.0]
    frame = RgbdFrame(
        rgb=np.zeros((4, 4, 3), np.uint8), depth=np.ones((4, 4), np.float32), K=np.eye(3), X_WC=X
    )
    g = grasps_in_world(_grasps([[0.1, 0.0, 0.5]], frame="camera"), frame)
    assert g.frame == "world"
    np.testing.assert_allclose(g.translations, [[1.1, 2.0, 3.5]])
    with pytest.raises(StationError, match="valid: camera, world"):
        grasps_in_world(_grasps([[0, 0, 0]], frame="object"), frame)


def test_the_selector_groups_by_object_best_first_and_drops_grasps_from_below():
    a = np.array([0.5, 0.0, 0.05])
    b = np.array([0.5, 0.2, 0.05])
    pts = np.r_[a + 0.01 * np.random.default_rng(0).normal(size=(50, 3)),
                b + 0.01 * np.random.default_rng(1).normal(size=(50, 3))]  # fmt: skip
    scene = PerceivedScene(pts, np.r_[np.zeros(50, int), np.ones(50, int)], None)
    # scores: b's best (0.9) beats a's (0.8); one grasp on b comes from below
    t = np.array([a, b, a, b]) - [0, 0, 0.02]  # closing centres t + depth x at the objects
    g = GraspSet.concatenate([
        _grasps(t[:3], scores=[0.8, 0.9, 0.7]), _grasps(t[3:], approach=(0, 0, 1), scores=[0.95])
    ])  # fmt: skip
    groups = ScoreSelector(max_objects=3, per_object=10).select(g, scene, robotiq_2f85())
    assert [gr.key for gr in groups] == [1, 0]
    assert groups[0].indices.tolist() == [1] and groups[1].indices.tolist() == [0, 2]
    X = groups[1].X_WT
    np.testing.assert_allclose(X[:, :3, 0], [[0, 0, -1.0]] * 2, atol=1e-12)  # TCP poses
    assert ScoreSelector(max_objects=1).select(g, scene, robotiq_2f85())[0].key == 1
    assert ScoreSelector().select(g[:0], scene, robotiq_2f85()) == []


def test_the_robot_filter_blanks_the_robots_pixels_and_maps_objects():
    labels = np.array([[1, 1, 5], [7, 5, 0]], np.int16)
    frame = RgbdFrame(
        rgb=np.zeros((2, 3, 3), np.uint8), depth=np.full((2, 3), 0.7, np.float32),
        K=np.eye(3), X_WC=np.eye(4), labels=labels,
    )  # fmt: skip
    cap = filtered(frame, {1}, [{5}, {7}], margin_px=0)
    np.testing.assert_array_equal(cap.robot_mask, labels == 1)
    np.testing.assert_array_equal(cap.frame.depth, np.where(labels == 1, 0.0, frame.depth))
    np.testing.assert_array_equal(cap.object_ids, [[-1, -1, 0], [1, 0, -1]])
    assert cap.frame.labels is None
    with pytest.raises(StationError, match="no label image"):
        filtered(frame.replace(labels=None), {1}, [])
    # the default margin grows the mask: a 3 px ring around a robot pixel goes too
    big = np.zeros((12, 12), np.int16)
    big[6, 6] = 1
    f2 = RgbdFrame(
        rgb=np.zeros((12, 12, 3), np.uint8), depth=np.full((12, 12), 0.7, np.float32),
        K=np.eye(3), X_WC=np.eye(4), labels=big,
    )  # fmt: skip
    m = filtered(f2, {1}, []).robot_mask
    assert m[3:10, 3:10].all() and m.sum() == 49


def test_totals_count_attempts_scenes_and_reasons():
    def ep(outcomes, cleared):
        recs = [
            AttemptRecord(k, o, stage_ms={"plan": 10.0 * (k + 1)}, grasps_from="ab"[k % 2])
            for k, o in enumerate(outcomes)
        ]
        return EpisodeResult(0, recs, "x", cleared, 2, [], [], 4.0, 10.0)

    t = summarize([ep([Outcome.SUCCESS, Outcome.MISSED], True), ep([Outcome.NO_PATH], False)])
    assert t["attempts"] == 3 and t["scenes"] == 2
    assert t["attempt_success_rate"] == pytest.approx(1 / 3)
    assert t["completion_rate"] == 0.5
    assert t["failures"] == {"missed": 1, "no path": 1}
    assert t["stage_ms"]["plan"] == 10.0 and t["stage_ms"]["detect"] is None
    assert t["wall_s_per_attempt"] == pytest.approx(8.0 / 3)
    assert t["sim_s_per_attempt"] == pytest.approx(20.0 / 3)
    assert t["wall_s_per_sim_s"] == pytest.approx(8.0 / 20.0)
    assert t["grasps_from"] == {
        "a": {"attempts": 2, "successes": 1},
        "b": {"attempts": 1, "successes": 0},
    }


def test_perceived_hulls_block_the_arm_where_the_points_are():
    from station.planning_model import make_planning_model

    sc = load_scenario()
    model = make_planning_model(sc)
    checker, arm = model.collision_checker(), model.ur5e_arm()
    q = np.asarray(sc.arm.initial_q)
    assert checker.config_free(q)
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
    cube = arm.fk(q)[:3, 3] + 0.03 * corners  # around the TCP, between the fingers
    assert checker.set_perceived_hulls([cube]) == 1
    assert not checker.config_free(q)
    flat = cube[corners[:, 2] < 0]  # coplanar: no hull, voxels instead
    assert checker.set_perceived_hulls([flat], voxel=0.02, min_points=1) >= 1
    checker.clear_perceived()
    assert checker.config_free(q)


def test_points_inside_the_held_objects_hull_are_not_obstacles():
    from station.pipeline.planner import inside_hull

    rng = np.random.default_rng(0)
    a = rng.uniform([-0.03, -0.03, 0.0], [0.03, 0.03, 0.06], size=(300, 3))
    # points of another cluster: two inside the object's hull, one outside
    others = np.array([[0.0, 0.0, 0.03], [0.01, -0.01, 0.02], [0.0, 0.0, 0.2]])
    allp = np.concatenate([a, others])
    mask = np.r_[np.ones(300, bool), np.zeros(3, bool)]
    np.testing.assert_array_equal(inside_hull(allp, mask)[300:], [True, True, False])
    assert not inside_hull(allp, mask)[:300].any()  # the object's own points are not "others"
    flat = np.c_[rng.uniform(size=(20, 2)), np.zeros(20)]  # coplanar: no volume
    assert not inside_hull(np.concatenate([flat, others]), np.r_[np.ones(20, bool),
                                                              np.zeros(3, bool)]).any()  # fmt: skip


def test_the_fallback_source_answers_only_when_the_primary_finds_nothing():
    from station.pipeline import FallbackSource
    from station.pipeline.sources import used_source

    frame = RgbdFrame(
        rgb=np.zeros((4, 4, 3), np.uint8), depth=np.ones((4, 4), np.float32),
        K=np.eye(3), X_WC=np.eye(4),
    )  # fmt: skip
    mine = _grasps([[0.5, 0, 0.1]], frame="camera")
    theirs = _grasps([[0.6, 0, 0.1], [0.7, 0, 0.1]], frame="camera")
    empty = CallableSource(lambda f, k: np.zeros((0, 17)))
    src = FallbackSource(empty, CallableSource(lambda f, k: theirs))
    rng = np.random.default_rng(0)
    assert src.grasps(frame, 0, rng).allclose(theirs)
    assert used_source(src) == src.fallback.name
    src = FallbackSource(CallableSource(lambda f, k: mine), CallableSource(lambda f, k: theirs))
    assert src.grasps(frame, 0, rng).allclose(mine) and used_source(src) == src.primary.name
    assert used_source(empty) == empty.name


def test_grasps_where_attempts_failed_are_fresh_only_when_others_are_left():
    from station.pipeline.failure_memory import FAILED_RADIUS, fresh_grasps

    g = _grasps([[0.5, 0.0, 0.1], [0.6, 0.0, 0.1]])
    c = g.translations + g.depths[:, None] * g.approaches  # closing centres
    fresh = fresh_grasps(g, (tuple(c[0]),))
    assert len(fresh) == 1 and fresh.allclose(g[1:])
    near = tuple(c[1] + [0.5 * FAILED_RADIUS, 0.0, 0.0])
    assert fresh_grasps(g, (tuple(c[0]), near)) is None
    assert fresh_grasps(g, ()).allclose(g)


def test_an_object_is_retried_only_while_fewer_attempts_than_the_limit_failed_on_it():
    from station.pipeline.failure_memory import FAILED_RADIUS, retryable_grasps

    g = _grasps([[0.5, 0.0, 0.1], [0.6, 0.0, 0.1], [0.8, 0.3, 0.1]])
    c = g.translations + g.depths[:, None] * g.approaches  # closing centres
    rng = np.random.default_rng(0)
    # object 0 a 12 cm wide disc of points around the first grasp, object 1 a small one
    # around the second; the third grasp is on no object
    a = c[0] + np.c_[rng.uniform(-0.06, 0.06, (200, 2)), np.zeros(200)]
    b = c[1] + np.c_[rng.uniform(-0.01, 0.01, (50, 2)), np.zeros(50)]
    scene = PerceivedScene(np.r_[a, b], np.r_[np.zeros(200, int), np.ones(50, int)], None)
    # two failures on object 0 (one at its far rim, 5.5 cm from the grasp: the same object),
    # one on object 1, one by the third grasp, one on nothing
    failed = (
        tuple(c[0] + [0.055, 0.0, 0.0]), tuple(c[0]), tuple(c[1]),
        tuple(c[2] + [0.5 * FAILED_RADIUS, 0.0, 0.0]), (0.0, 0.9, 0.9),
    )  # fmt: skip
    assert retryable_grasps(g, failed, scene, 3).allclose(g)
    assert retryable_grasps(g, failed, scene, 2).allclose(g[1:])
    assert len(retryable_grasps(g, failed, scene, 1)) == 0
    # a failure beyond the radius of the object's points does not count for it
    far = (tuple(c[0] - [0.06 + 1.01 * FAILED_RADIUS, 0.0, 0.0]),)
    assert retryable_grasps(g, far, scene, 1).allclose(g)
    empty = PerceivedScene(np.zeros((0, 3)), np.zeros(0, int), None)
    # with no clusters, by place alone: one failure within the radius of each grasp
    assert retryable_grasps(g, failed, empty, 2).allclose(g)
    assert len(retryable_grasps(g, failed, empty, 1)) == 0
    assert len(retryable_grasps(g[:0], (), scene, 3)) == 0


def test_the_pipeline_falls_back_only_behind_a_detector_it_builds():
    from station.pipeline import DetectorSource, FallbackSource, make_pick_diagram

    scenario = load_scenario(scenario_text="{objects: [{category: cuboid}]}")
    pd = make_pick_diagram(scenario, PipelineConfig(detector="ngs"))
    src = pd.supervisor.source
    assert isinstance(src, FallbackSource) and src.fallback.name == "antipodal"
    pd = make_pick_diagram(scenario, PipelineConfig(detector="ngs", fallback_detector=""))
    assert isinstance(pd.supervisor.source, DetectorSource)
    own = pd.supervisor.source.detector  # a user's detector object: used alone
    pd = make_pick_diagram(scenario, PipelineConfig(detector="ngs"), detector=own)
    assert isinstance(pd.supervisor.source, DetectorSource)


def test_the_failure_memory_keeps_the_latest_places_and_a_grasps_closing_centre():
    from station.pipeline.failure_memory import grasp_place, remembered

    g = _grasps([[0.5, 0.0, 0.1]])
    c = g.translations + g.depths[:, None] * g.approaches
    (place,) = grasp_place(g.to_graspnet_array()[0])
    assert np.allclose(place, c[0])
    assert grasp_place(None) == ()
    places = ((0.0, 0.0, 0.0), (1.0, 0.0, 0.0))
    assert remembered(places, ((2.0, 0.0, 0.0),), 2) == ((1.0, 0.0, 0.0), (2.0, 0.0, 0.0))
    assert remembered(places, (), 5) == places


def _two_touching_boxes():
    """Top faces of two boxes side by side along W's x (4 and 6 cm wide, touching at
    x = 0.54), one DBSCAN cluster, two segments; the grasp frame closes along W's y."""
    g = np.arange(-0.025, 0.025, 0.004)
    a = np.array([[x, y, 0.05] for x in np.arange(0.50, 0.54, 0.004) for y in g])
    b = np.array([[x, y, 0.08] for x in np.arange(0.54, 0.60, 0.004) for y in g])
    points = np.r_[a, b]
    clusters = np.zeros(len(points), int)
    segments = np.r_[np.zeros(len(a), int), np.ones(len(b), int)]
    return PerceivedScene(points, clusters, None, segments), len(a)


def _tcp_at(p):
    X = np.eye(4)
    X[:3, :3] = np.c_[[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]  # down, close y
    X[:3, 3] = p
    return X


def test_the_held_object_is_the_segments_between_the_pads_not_the_whole_cluster():
    scene, n_a = _two_touching_boxes()
    spec = robotiq_2f85()
    cluster = scene.object_mask(0, np.array([0.52, 0.0, 0.05]))
    assert cluster.all()  # DBSCAN's object: both boxes
    # pads straddling box a's 5 cm across y, at its top
    held = scene.held_mask(_tcp_at([0.52, 0.0, 0.05]), 0.055, spec)
    assert held[:n_a].all() and not held[n_a:].any()
    # pads over the join, between the two tops (1.5 cm from each), reach both
    both = scene.held_mask(_tcp_at([0.54, 0.0, 0.065]), 0.055, spec)
    assert both.all()
    # nothing between the pads (5 cm above box b): the segment of the nearest point
    above = scene.held_mask(_tcp_at([0.57, 0.0, 0.13]), 0.055, spec)
    assert above[n_a:].all() and not above[:n_a].any()
    # far from everything: nothing
    assert not scene.held_mask(_tcp_at([2.0, 0.0, 0.05]), 0.055, spec).any()
    # without segments a scene's segments are its clusters
    plain = PerceivedScene(scene.points, scene.clusters, None)
    assert plain.held_mask(_tcp_at([0.52, 0.0, 0.05]), 0.055, spec).all()


def test_objects_given_up_are_counted_per_segment_not_per_merged_cluster():
    from station.pipeline.failure_memory import retryable_grasps

    scene, _ = _two_touching_boxes()
    g = _grasps([[0.52, 0.0, 0.07], [0.57, 0.0, 0.10]])  # closing centres on the two tops
    c = g.translations + g.depths[:, None] * g.approaches
    lost = (tuple(c[0]), tuple(c[0] + [0.005, 0.0, 0.0]))
    assert retryable_grasps(g, lost, scene, 2).allclose(g[1:])  # box b is still tried
    merged = PerceivedScene(scene.points, scene.clusters, None)
    assert len(retryable_grasps(g, lost, merged, 2)) == 0


def test_the_supervisor_ends_the_close_once_the_squeeze_reads_built():
    """The PickSupervisor alone, with fixed inputs, in the close of a pick: a high force
    while the fingers still move is not a squeeze; a high force with the opening still on
    two control periods, or fingers that met, replaces the rest of the close with the lift
    (the items kept from the pick); with squeeze_share 0 nothing is kept to send."""
    from planning import CommandKind
    from station.pipeline import ScoreSelector
    from station.pipeline.planner import PipelinePlanner
    from station.pipeline.records import AttemptRecord, Outcome
    from station.pipeline.sources import CallableSource
    from station.pipeline.supervisor import Phase, PickSupervisor, SupervisorState

    cfg = PipelineConfig(squeeze_share=0.9)
    planner = PipelinePlanner(load_scenario(), cfg)
    sup = PickSupervisor(
        planner, CallableSource(lambda frame, attempt: None), ScoreSelector(), cfg,
        K=np.eye(3), camera="c", object_names=[], object_body_indices=[],
        robot_labels=set(), object_labels=[],
    )  # fmt: skip
    ctx = sup.CreateDefaultContext()
    for name, value in (("arm_measured_state", np.zeros(12)), ("arm_desired_state", np.zeros(12)),
                        ("executor_done", [0.0]), ("executor_progress", [3.0, 0.5])):  # fmt: skip
        sup.GetInputPort(name).FixValue(ctx, value)
    names = ("open", "transit", "approach", "close", "lift")
    s = SupervisorState(
        phase=Phase.PICKING, seq=4, item_names=names, after_close=("the lift",),
        current=AttemptRecord(0, Outcome.SUCCESS),
    )  # fmt: skip

    def tick(s, width, force, t):
        sup.GetInputPort("gripper_width").FixValue(ctx, [width])
        sup.GetInputPort("gripper_force").FixValue(ctx, [force])
        return sup._monitor(ctx, s, t)

    # closing freely behind the set point: the effort reads high, the opening falls 5 mm
    for k, w in enumerate((0.07, 0.065, 0.06, 0.055)):
        s = tick(s, w, 95.0, 0.05 * k)
        assert s.command.seq == -1 and s.squeezed == 0
    s = tick(s, 0.0302, 100.0, 0.20)  # on the box: still moving 25 mm this period
    s = tick(s, 0.0300, 100.0, 0.25)  # still: once
    assert s.squeezed == 1 and s.command.seq == -1
    s = tick(s, 0.0299, 100.0, 0.30)  # still again: the lift replaces the close
    assert s.command.kind is CommandKind.REPLACE and s.command.items == ("the lift",)
    assert s.item_names == ("lift",) and s.after_close == () and s.phase is Phase.PICKING
    # fingers that met (nothing between them) end the close as well
    s = SupervisorState(phase=Phase.PICKING, item_names=names, after_close=("the lift",),
                        current=AttemptRecord(0, Outcome.SUCCESS))  # fmt: skip
    s = tick(tick(s, 0.0005, 100.0, 0.0), 0.0004, 100.0, 0.05)
    assert s.command.kind is CommandKind.REPLACE
    # nothing kept (squeeze_share 0): the close runs its planned time
    s = SupervisorState(
        phase=Phase.PICKING, item_names=names, current=AttemptRecord(0, Outcome.SUCCESS)
    )
    for k in range(4):
        s = tick(s, 0.03, 100.0, 0.05 * k)
    assert s.command.seq == -1
