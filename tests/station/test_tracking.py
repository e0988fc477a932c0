"""The closed loop's tracking: the velocity estimate, the grasp choice (reachable, the
gripper's nearer turn, no grasps from below, continuity with the tracked grasp), the
config checks, the CLI's bad inputs, and (slow) a conveyor and a handover trial grasped
and lifted, the same way twice."""

import json

import numpy as np
import pytest

from perception.grasps.grasp_set import GraspSet
from station.cli.main import main
from station.errors import StationError
from station.pipeline.servo import rotation_error
from station.pipeline.track_targets import (
    FLIP,
    TrackConfig,
    choose_grasp,
    register_translation,
    velocity_from,
)
from station.planning_model import make_planning_model
from station.scenario import load_scenario
from station.station_builder import gripper_spec_of


@pytest.fixture(scope="module")
def cell():
    sc = load_scenario(scenario_name="empty")
    model = make_planning_model(sc)
    return (
        model.ur5e_arm(),
        model.collision_checker(),
        gripper_spec_of(sc),
        np.array(sc.arm.initial_q),
    )


def _down(points, yaw=0.0, scores=None, up=False):
    """Top-down grasps at ``points`` (N, 3) in W, closing along yaw (``up``: from below)."""
    n = len(points)
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[0.0, c, s], [0.0, s, -c], [-1.0, 0.0, 0.0]])  # x down, y closing
    if up:
        R = R @ np.diag([-1.0, -1.0, 1.0])
    assert np.allclose(R.T @ R, np.eye(3)) and np.isclose(np.linalg.det(R), 1)
    return GraspSet(
        np.repeat(R[None], n, 0), np.asarray(points, float), np.full(n, 0.04), np.full(n, 0.02),
        np.full(n, 0.02), np.ones(n) if scores is None else np.asarray(scores, float),
        np.full(n, -1), "world",
    )  # fmt: skip


def test_the_velocity_is_the_least_squares_slope():
    v = np.array([0.01, 0.05, -0.02])
    rng = np.random.default_rng(0)
    hist = tuple((t, np.array([0.5, 0.0, 0.1]) + v * t + rng.normal(0, 1e-4, 3))
                 for t in np.arange(0.0, 1.2, 0.2))  # fmt: skip
    assert np.allclose(velocity_from(hist, np.zeros(3)), v, atol=1e-3)
    prev = np.array([1.0, 2.0, 3.0])
    assert velocity_from(hist[:1], prev) is prev
    jump = (hist[0], (0.2, hist[0][1] + [1.0, 0.0, 0.0]))  # 5 m/s: a segmentation change
    assert velocity_from(jump, prev) is prev


def _box_surface(rng: np.random.Generator, n: int = 3000) -> np.ndarray:
    """(n, 3) points on the faces of a 6 x 4 x 10 cm box around the origin."""
    half = np.array([0.03, 0.02, 0.05])
    p = rng.uniform(-half, half, (n, 3))
    axis = rng.integers(0, 3, n)
    p[np.arange(n), axis] = half[axis] * rng.choice([-1.0, 1.0], n)
    return p


def test_registration_finds_a_half_hidden_object_where_its_centroid_does_not():
    rng = np.random.default_rng(0)
    template = _box_surface(rng)
    template -= template.mean(axis=0)
    true = np.array([0.52, -0.03, 0.21])
    seen = _box_surface(rng) - template.mean(axis=0) + true
    seen = seen[seen[:, 2] > true[2]]  # the gripper hides the lower half
    guess = true + np.array([0.012, -0.008, 0.01])
    got = register_translation(template, seen, guess)
    assert got is not None and np.linalg.norm(got - true) < 0.003
    assert np.linalg.norm(seen.mean(axis=0) - true) > 0.015  # what a centroid would say
    assert register_translation(template, seen[:10], guess) is None  # too few points
    assert register_translation(template, seen + [0.2, 0, 0], guess) is None  # nothing near


def test_the_choice_is_reachable_turned_like_the_tool_and_not_from_below(cell):
    arm, checker, gripper, q0 = cell
    cfg = TrackConfig()
    far = _down([[3.0, 0.0, 0.1]], scores=[1.0])
    assert choose_grasp(far, gripper, arm, q0, checker, cfg) is None
    g = _down([[3.0, 0.0, 0.1], [0.5, 0.1, 0.05]], yaw=np.pi / 2, scores=[1.0, 0.5])
    X, score = choose_grasp(g, gripper, arm, q0, checker, cfg)
    assert score == 0.5  # the better-scored one is out of reach
    R_tool = arm.fk(q0)[:3, :3]
    R = X[:3, :3]  # closing along y like the tool, not half a turn round
    assert np.linalg.norm(rotation_error(R, R_tool)) < 1e-4  # home q is given to 1e-5 rad
    assert np.linalg.norm(rotation_error(R @ FLIP, R_tool)) > 3.0
    up = _down([[0.5, 0.1, 0.05]], yaw=np.pi / 2, up=True)
    assert choose_grasp(up, gripper, arm, q0, checker, cfg) is None


def test_the_tracked_grasp_is_kept_over_a_slightly_better_far_one(cell):
    arm, checker, gripper, q0 = cell
    g = _down([[0.45, -0.1, 0.1], [0.55, 0.12, 0.1]], yaw=np.pi / 2, scores=[1.0, 0.95])
    assert choose_grasp(g, gripper, arm, q0, checker, TrackConfig())[1] == 1.0  # untracked
    prev = g[1].tcp_poses(gripper)[0]
    X, score = choose_grasp(g, gripper, arm, q0, checker, TrackConfig(), prev)
    assert score == 0.95


@pytest.mark.parametrize(
    "kw, fragment",
    [({"perception_period": 0.0}, "perception_period"), ({"candidates": 0}, "candidates"),
     ({"velocity_window": 1}, "velocity_window"), ({"hold_min_force": -1.0}, "hold_min_force"),
     ({"occlusion_registration": "yes"}, "occlusion_registration"),
     ({"max_registration_jump": 0.0}, "max_registration_jump")],
)  # fmt: skip
def test_bad_track_configs_are_refused(kw, fragment):
    with pytest.raises(StationError, match=fragment):
        TrackConfig(**kw)


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["--scenario-name", "clutter"], "no mover"),
        (["--trials", "0"], "--trials"),
        (["--speed", "-0.1"], "--speed"),
        (["--detector", "nope"], "nope"),
        (["--scenario", "conveyor", "--scenario-name", "handover"], "not both"),
    ],
)
def test_track_cli_bad_input_is_one_line(argv, fragment, capsys):
    assert main(["track", *argv, "--quiet"]) == 2
    err = capsys.readouterr().err
    assert fragment in err and len(err.strip().splitlines()) == 1


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["conveyor", "handover"])
def test_a_moving_object_is_grasped_and_lifted_the_same_way_twice(scenario, tmp_path):
    runs = []
    for k in range(2):
        out = tmp_path / f"r{k}.json"
        assert main(["track", "--scenario", scenario, "--trials", "1", "--seed", "1",
                     "--json", str(out), "--quiet"]) == 0  # fmt: skip
        runs.append(json.loads(out.read_text()))
    t = runs[0]["trials"][0]
    assert t["outcome"] == "success", t["message"]
    assert t["max_v_ratio"] <= 1.0 + 1e-9 and t["max_a_ratio"] <= 1.0 + 1e-9
    assert runs[0]["totals"]["perception_hz"] > 1.0
    for r in runs:
        for x in r["trials"]:
            x.pop("wall_s"), x.pop("detect_ms_median")
        r["totals"].pop("wall_s_per_trial"), r["totals"].pop("detect_ms")
    assert runs[0] == runs[1]  # bit for bit: outcome, times, ratios


def test_a_trial_whose_task_fails_comes_back_as_a_simulation_error():
    from station.pipeline.track_episode import TrackOutcome, run_track_trials

    sc = load_scenario(scenario_name="conveyor")
    res = run_track_trials(sc, [3, 4], detector="nope", progress=False)
    assert [r.seed for r in res] == [3, 4]
    for r in res:
        assert r.outcome is TrackOutcome.SIMULATION_ERROR and not r.success
        assert r.message.startswith("task failed") and "nope" in r.message
        assert r.to_json()["outcome"] == "simulation error"
