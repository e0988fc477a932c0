"""Episodes of the pick pipeline, run through ``station.testing`` (its pytest fixtures and
assertions) exactly as a user's systems tests would: failures are recorded with their
reasons, never raised; a grasp file drives it; a two-object table is cleared with the
antipodal detector; the same seed gives the same episode."""

import json

import numpy as np
import pytest

from perception.grasps.grasp_set import GraspSet
from station.cli.main import main
from station.pipeline import Outcome, PipelineConfig
from station.scenario import load_scenario
from station.testing import assert_cleared, regression_scene

TWO = "{objects: [{category: cuboid}, {category: soda_can}], clutter: {settle_time: 2.0}}"


def _far_away(frame, attempt):
    """One grasp 3 m from the robot, in W: no IK solution reaches it."""
    R = np.array([[0, 0, 1.0], [0, 1.0, 0], [-1.0, 0, 0]])  # approach straight down
    return GraspSet(
        R[None], np.array([[3.0, 0.0, 0.1]]), np.array([0.04]), np.array([0.02]),
        np.array([0.02]), np.array([1.0]), np.array([-1]), "world",
    )  # fmt: skip


def test_no_grasps_from_a_file_folder_end_the_episode_with_that_reason(tmp_path, pick_episode):
    (tmp_path / "grasps").mkdir()
    e = pick_episode("two_objects", grasps=tmp_path / "grasps")
    assert e.ended == "no grasp found" and not e.cleared and e.objects == 2
    assert [a.outcome for a in e.attempts] == [Outcome.NO_GRASP]
    assert "found no grasp" in e.attempts[0].message
    assert e.attempts[0].stage_ms["capture"] > 0


def test_unreachable_grasps_are_recorded_and_the_episode_goes_on(pick_episode):
    e = pick_episode("two_objects", grasps=_far_away, grasps_frame="world", max_attempts=2)
    assert e.ended == "attempt limit reached"
    assert [a.outcome for a in e.attempts] == [Outcome.NO_IK, Outcome.NO_IK]
    assert len(e.on_table) == 2 and e.in_bin == []


def test_the_clear_cli_writes_its_report(tmp_path):
    (tmp_path / "g").mkdir()
    out = tmp_path / "r.json"
    code = main(
        [
            "clear",
            "--scenario-text",
            TWO,
            "--grasps",
            str(tmp_path / "g"),
            "--json",
            str(out),
            "--out",
            str(tmp_path / "run"),
            "--quiet",
        ]  # fmt: skip
    )
    assert code == 0
    r = json.loads(out.read_text())
    assert r["totals"]["scenes"] == 1 and r["totals"]["attempts"] == 1
    assert r["totals"]["failures"] == {"no grasp": 1}
    assert r["scenes"][0]["attempts"][0]["outcome"] == "no grasp"
    assert json.loads((tmp_path / "run" / "clear.json").read_text()) == r
    assert (tmp_path / "run" / "replay.html").is_file()  # written by default


@pytest.mark.slow
def test_a_two_object_table_is_cleared_with_antipodal_the_same_way_twice(pick_episode):
    runs = [pick_episode("two_objects", detector="antipodal") for _ in range(2)]
    e = runs[0]
    assert_cleared(e)
    assert sorted(e.in_bin) == ["cuboid_0", "soda_can_0"]
    assert e.successes == 2 and all(a.max_tracking_error < 0.05 for a in e.attempts)
    a, b = (r.to_json() for r in runs)
    for x in (a, b):
        x.pop("wall_s")
        for att in x["attempts"]:
            att.pop("stage_ms")
    assert a == b  # bit for bit: outcomes, grasps, simulated times


def test_two_workers_give_the_scenes_in_seed_order_with_the_outcomes_picture(tmp_path):
    (tmp_path / "g").mkdir()
    out = tmp_path / "run"
    args = ["clear", "--scenario-text", TWO, "--grasps", str(tmp_path / "g"), "--scenes", "2"]
    code = main([*args, "--seed", "5", "--workers", "2", "--out", str(out), "--quiet"])
    assert code == 0
    r = json.loads((out / "clear.json").read_text())
    assert [s["seed"] for s in r["scenes"]] == [5, 6]
    assert r["totals"]["scenes"] == 2 and r["totals"]["failures"] == {"no grasp": 2}
    import cv2

    img = cv2.imread(str(out / "outcomes.png"))
    assert img is not None and img.shape[0] > 100 and img.shape[1] > 300
    assert (out / "replay.html").stat().st_size > 10_000


def test_a_failing_episode_task_comes_back_with_its_error_and_the_others_run(tmp_path):
    from station.pipeline import run_episodes

    (tmp_path / "g").mkdir()
    (tmp_path / "g" / "attempt_000.npy").write_bytes(b"not a numpy file")
    (tmp_path / "h").mkdir()
    sc = load_scenario(scenario_text=TWO)
    bad = run_episodes(sc, PipelineConfig(), [1], grasps=(tmp_path / "g", "camera"))
    good = run_episodes(sc, PipelineConfig(), [1], grasps=(tmp_path / "h", "camera"))
    assert bad[0].ended.startswith("task failed") and bad[0].attempts == []
    assert good[0].ended == "no grasp found"


def test_every_regression_scene_loads_and_an_unknown_one_lists_them(pick_scene):
    # the CLI tests here use the same two objects as the regression scene
    assert regression_scene("two_objects").objects == load_scenario(scenario_text=TWO).objects
    from station.errors import ScenarioError
    from station.testing import SCENES

    for name in SCENES:
        sc = pick_scene(name, seed=3)
        assert sc.random_seed == 3 and sc.cameras
    with pytest.raises(ScenarioError, match="valid: .*two_objects"):
        pick_scene("nope")


def test_the_testing_assertions_say_what_happened(pick_episode):
    from station.testing import assert_attempt_success_at_least, assert_no_outcome

    e = pick_episode("two_objects", grasps=_far_away, grasps_frame="world", max_attempts=1)
    with pytest.raises(AssertionError, match="not cleared.*no IK"):
        assert_cleared(e)
    with pytest.raises(AssertionError, match="0.00 < 0.50"):
        assert_attempt_success_at_least(e, 0.5)
    with pytest.raises(AssertionError, match="attempt 0: no IK"):
        assert_no_outcome(e, Outcome.NO_IK)
    assert_no_outcome(e, Outcome.COLLISION)


@pytest.mark.slow
def test_one_or_two_workers_and_any_order_give_the_same_episodes():
    from station.pipeline import run_episodes

    sc = regression_scene("two_objects")
    cfg = PipelineConfig(max_attempts=1)
    runs = [run_episodes(sc, cfg, [3, 4], workers=w, progress=False) for w in (1, 2)]
    runs.append(run_episodes(sc, cfg, [4, 3], workers=1, progress=False)[::-1])  # other order
    for r in runs:
        for e in r:
            e.wall_s = 0.0
            for a in e.attempts:
                a.stage_ms = {}
    assert [e.to_json() for e in runs[0]] == [e.to_json() for e in runs[1]]
    assert [e.to_json() for e in runs[0]] == [e.to_json() for e in runs[2]]
    assert all(len(e.attempts) == 1 for e in runs[0])


def test_a_planner_that_finds_no_path_is_recorded_and_the_episode_goes_on(pick_episode):
    from planning import PlanResult, PlanStatus

    calls = []

    def no_path(checker, q_start, goals, config, seed):
        calls.append(len(goals))
        return PlanResult(PlanStatus.BUDGET_EXHAUSTED, np.zeros((0, 6)), message="a test")

    # planning failures do not count towards giving an object up (max_failures_per_object)
    cfg = PipelineConfig(detector="antipodal", max_attempts=3, max_failures_per_object=1)
    e = pick_episode("two_objects", config=cfg, transit=no_path)
    assert calls, "the user's transit planner was not called"
    assert [a.outcome for a in e.attempts] == [Outcome.NO_PATH] * 3
    assert e.ended == "attempt limit reached" and len(e.on_table) == 2


def _top_down_at(x: float, y: float, z: float, width: float, closing: str = "y"):
    """A grasp source: one top-down grasp closing along W's ``closing`` axis (x or y) with
    its TCP at (x, y, z) in W, for every attempt."""
    c = np.array([1.0, 0, 0]) if closing == "x" else np.array([0, 1.0, 0])
    a = np.array([0, 0, -1.0])
    R = np.c_[a, c, np.cross(a, c)]
    depth = 0.02

    def fn(frame, attempt):
        return GraspSet(
            R[None], np.array([[x, y, z + depth]]), np.array([width]), np.array([0.02]),
            np.array([depth]), np.array([1.0]), np.array([-1]), "world",
        )  # fmt: skip

    return fn


def _box_scene(tmp_path, name, size, density, xy, extra=""):
    """The clutter cell with one box mesh (``size`` [m], its frame at the bottom centre)
    named ``name`` standing at ``xy`` in W; ``extra``: more YAML fields of the scenario."""
    import trimesh

    box = trimesh.creation.box(size)
    box.apply_translation((0.0, 0.0, 0.5 * size[2]))
    path = tmp_path / f"{name}.obj"
    box.export(path)
    text = (
        "{objects: [!MeshObject {file: " + str(path) + ", name: " + name + ", density: "
        + str(density) + ", X_WO: {translation: [" + f"{xy[0]}, {xy[1]}" + ", 0.0]}}],"
        + extra + " clutter: {settle_time: 1.0}}"
    )  # fmt: skip
    return load_scenario(scenario_name="clutter", scenario_text=text)


def test_a_heavy_box_squeezed_softly_slips_in_the_lift_and_is_recorded(tmp_path, pick_episode):
    # A 5 x 5 x 10 cm steel-dense box (2.0 kg, 19.6 N) squeezed at 5 N per finger: pad
    # friction cannot carry it, so it slides out of the fingers as they rise. The gripper
    # read a hold as the lift began and none after it: slipped in the lift, not missed.
    # The same grasp at the preset's force carries it to the bin.
    grasp = _top_down_at(0.55, 0.0, 0.08, 0.07)
    runs = {}
    for force in ("5.0", "null"):
        extra = " gripper: {force_limit: " + force + "},"
        scenario = _box_scene(tmp_path, "steel", (0.05, 0.05, 0.10), 8000, (0.55, 0.0), extra)
        runs[force] = pick_episode(scenario, grasps=grasp, grasps_frame="world", max_attempts=1)
    e = runs["5.0"]
    assert [a.outcome for a in e.attempts] == [Outcome.SLIPPED_LIFT], e.attempts
    assert "held after closing" in e.attempts[0].message
    assert e.ended == "attempt limit reached" and e.on_table == ["steel"]
    assert [a.outcome for a in runs["null"].attempts] == [Outcome.SUCCESS], runs["null"].attempts


def test_the_lift_waits_until_the_squeeze_has_built(tmp_path, pick_episode):
    # A 3 cm box under a grasp that claims the whole 85 mm opening: the planned close
    # (squeeze_share 0) ends with the fingers only just on the box (85 - 5 - 30 = 50 mm of
    # set point travel, then the settle), so the lift begins before the squeeze has built;
    # by default the supervisor ends the close once the gripper reads 90% of its force
    # limit with the opening still.
    grasp = _top_down_at(0.55, 0.0, 0.04, 0.085)
    scenario = _box_scene(tmp_path, "box", (0.03, 0.03, 0.08), 600, (0.55, 0.0))
    runs = {}
    for share in (0.0, 0.9):
        cfg = PipelineConfig(max_attempts=1, squeeze_share=share)
        runs[share] = pick_episode(scenario, grasps=grasp, grasps_frame="world", config=cfg)
    width, force = runs[0.9].attempts[0].grip_at_lift
    assert force >= 0.9 * 100.0 and 0.024 < width < 0.031, (width, force)
    width, force = runs[0.0].attempts[0].grip_at_lift
    assert force < 50.0, (width, force)
    assert runs[0.9].attempts[0].outcome is Outcome.SUCCESS, runs[0.9].attempts


def test_an_object_that_slipped_as_often_as_allowed_is_given_up(tmp_path, pick_episode):
    # A 16 x 5 x 6 cm steel-dense box (3.8 kg) squeezed at 5 N per finger slips in every
    # lift. The grasp source offers a top-down grasp at one end, then one at the other end
    # 7 cm away (more than FAILED_RADIUS: a fresh place, on the same object). With
    # max_failures_per_object 1 the second capture gives up on the box: the episode ends
    # "no grasp left to try" with attempts to spare.
    extra = " gripper: {force_limit: 5.0},"
    scenario = _box_scene(tmp_path, "steel", (0.16, 0.05, 0.06), 8000, (0.55, 0.0), extra)
    ends = [_top_down_at(0.515, 0.0, 0.045, 0.07), _top_down_at(0.585, 0.0, 0.045, 0.07)]

    def one_end_then_the_other(frame, attempt):
        return ends[min(attempt, 1)](frame, attempt)

    cfg = PipelineConfig(max_attempts=4, max_failures_per_object=1)
    e = pick_episode(scenario, grasps=one_end_then_the_other, grasps_frame="world", config=cfg)
    assert [a.outcome for a in e.attempts] == [Outcome.SLIPPED_LIFT, Outcome.NO_GRASP], e.attempts
    assert e.ended == "no grasp left to try" and e.on_table == ["steel"]
    assert "lies on an object where 1 attempts missed or slipped" in e.attempts[1].message
    # with the default limit (3) the other end is tried next
    e = pick_episode(
        scenario, grasps=one_end_then_the_other, grasps_frame="world",
        config=PipelineConfig(max_attempts=2),
    )  # fmt: skip
    assert [a.outcome for a in e.attempts] == [Outcome.SLIPPED_LIFT] * 2, e.attempts


def test_when_no_grasp_of_the_primary_has_a_plan_the_fallback_plans_in_the_same_attempt(
    tmp_path, pick_episode
):
    """A primary source whose only grasp no IK reaches, and a fallback with a top-down
    grasp of the box: the first attempt picks the box with the fallback's grasp (one
    attempt, no failure recorded). With an unreachable fallback too, the attempt fails
    once, the primary's failure kept and the fallback's in its message."""
    from station.pipeline.sources import CallableSource, FallbackSource

    scenario = _box_scene(tmp_path, "box", (0.05, 0.05, 0.10), 500, (0.55, 0.0))
    far = CallableSource(_far_away, "world", "far")
    near = CallableSource(_top_down_at(0.55, 0.0, 0.08, 0.07), "world", "near")
    e = pick_episode(scenario, grasps=FallbackSource(far, near), max_attempts=1)
    assert [a.outcome for a in e.attempts] == [Outcome.SUCCESS], e.attempts
    assert e.attempts[0].grasps_from == "near" and e.in_bin == ["box"]
    far_too = CallableSource(_far_away, "world", "far too")
    e = pick_episode(scenario, grasps=FallbackSource(far, far_too), max_attempts=1)
    assert [a.outcome for a in e.attempts] == [Outcome.NO_IK], e.attempts
    assert e.attempts[0].grasps_from == "far" and "fallback far too" in e.attempts[0].message


def test_what_an_attempt_knocks_off_the_table_is_its_own_record():
    from station.pipeline.judge import knocked_off

    at_capture = ("a", "b", "c", "d")
    # "a" was lifted (the target), "b" is in the bin, "c" still on the table: only "d" is gone
    assert knocked_off(at_capture, "a", ["c"], ["b"]) == ["d"]
    assert knocked_off(at_capture, None, ["a", "b", "c", "d"], []) == []
    assert knocked_off(at_capture, None, [], []) == ["a", "b", "c", "d"]
    assert knocked_off((), "a", [], []) == []


def test_a_box_pushed_off_the_table_edge_is_recorded_and_the_episode_goes_on(
    tmp_path, pick_episode
):
    # A light 6 x 6 x 4 cm box overhangs the table's +y edge (y = 0.40 m) by 2.9 cm, its
    # centre 1 mm inside. A top-down grasp whose fingers land on the overhang tips it off:
    # the attempt misses and records the box as knocked off; nothing raises.
    scenario = _box_scene(tmp_path, "ledge", (0.06, 0.06, 0.04), 300, (0.55, 0.399))
    grasp = _top_down_at(0.55, 0.42, 0.03, 0.03, closing="x")
    e = pick_episode(scenario, grasps=grasp, grasps_frame="world", max_attempts=1)
    assert [a.outcome for a in e.attempts] == [Outcome.MISSED], e.attempts
    assert e.attempts[0].knocked_off == ["ledge"]
    assert e.on_table == [] and e.in_bin == [] and not e.cleared


def test_bench_pick_reports_totals_targets_and_every_attempt(tmp_path, capsys):
    out = tmp_path / "pick.json"
    code = main(["bench", "pick", "--quick", "--scenario-text", TWO, "--json", str(out)])
    assert code == 0
    r = json.loads(out.read_text())
    assert r == json.loads(capsys.readouterr().out)
    assert r["scenes"] == [100] and r["best"] == "antipodal" and r["objects_per_scene"] == 2
    a = r["detectors"]["antipodal"]
    assert a["scenes"] == 1 and 1 <= a["attempts"] <= 2
    scene = a["per_scene"][0]
    assert len(scene["attempt_records"]) == scene["attempts"] == a["attempts"]
    for rec, outcome in zip(scene["attempt_records"], scene["outcomes"], strict=True):
        assert rec["outcome"] == outcome and set(rec["stage_ms"]) >= {"capture", "detect"}
    assert a["attempt_success_rate"] == scene["successes"] / scene["attempts"]
    t = r["targets"]
    assert t["wall_s_per_attempt"]["met"] == (a["wall_s_per_attempt"] <= 10.0)
    assert t["better_than_antipodal"] is None  # antipodal alone: nothing to compare
