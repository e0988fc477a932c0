"""Scenario loading: shipped scenarios, YAML round trip, overrides, and bad input."""

import pytest

from station.errors import ScenarioError
from station.paths import scenarios_file
from station.scenario import (
    MeshObject,
    ProceduralObject,
    camera_pose_matrix,
    dump_scenario,
    load_scenario,
    load_scenario_text,
    scenario_names,
)


def test_shipped_scenarios_load():
    names = scenario_names(scenarios_file())
    assert {"clutter", "empty", "single_box"} <= set(names)
    for name in names:
        s = load_scenario(scenario_name=name)
        assert s.plant_config.time_step > 0
    assert len(load_scenario().objects) >= 6
    assert load_scenario(scenario_name="empty").objects == []


def test_yaml_round_trip_is_identical():
    s = load_scenario(
        scenario_text="{random_seed: 7, objects: [!MeshObject {file: a.obj, scale: 2.0}]}"
    )
    text = dump_scenario(s)
    again = load_scenario_text(text)
    assert dump_scenario(again) == text
    assert isinstance(again.objects[0], MeshObject) and again.objects[0].scale == 2.0


def test_overrides_apply_in_order_file_name_text(tmp_path):
    f = tmp_path / "mine.yaml"
    f.write_text(
        "a:\n  random_seed: 3\n  objects: [{category: mug, count: 2}]\nb:\n  random_seed: 4\n"
    )
    s = load_scenario(f, "a", "{random_seed: 11}")
    assert s.random_seed == 11
    assert s.objects == [ProceduralObject(category="mug", count=2)]
    assert load_scenario(f, "b").random_seed == 4


def test_unknown_key_names_the_key():
    with pytest.raises(ScenarioError, match="sed"):
        load_scenario(scenario_text="{random_sed: 3}")


def test_unknown_scenario_lists_valid_names():
    with pytest.raises(ScenarioError, match="valid: .*clutter"):
        load_scenario(scenario_name="nope")


@pytest.mark.parametrize(
    "text, match",
    [
        ("{objects: [{category: teapot}]}", "valid: bottle, bowl, cuboid"),
        ("{objects: [!MeshObject {file: a.obj, scale: 0.0}]}", "scale must be a positive"),
        ("{objects: [!MeshObject {file: a.obj, scale: -2}]}", "scale must be a positive"),
        ("{gripper: {preset: robotiq_3f}}", "valid: robotiq_2f140, robotiq_2f85"),
        ("{arm: {initial_q: [0, 0]}}", "6 finite numbers"),
        ("{plant_config: {time_step: 0}}", "time_step"),
        ("{clutter: {region: [1, 0, 0, 1]}}", "x_min, x_max"),
        ("{random_seed: abc}", "wrong type"),
    ],
)
def test_bad_values_are_rejected_with_what_is_valid(text, match):
    with pytest.raises(ScenarioError, match=match):
        load_scenario(scenario_text=text)


def test_missing_scenario_file():
    with pytest.raises(ScenarioError, match="does not exist"):
        load_scenario("/nonexistent/scenarios.yaml")


def test_look_at_gives_a_right_handed_camera_frame_facing_the_target():
    import numpy as np

    s = load_scenario()
    cam = s.cameras[0]
    X = camera_pose_matrix(cam)
    R = X[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    to_target = np.asarray(cam.look_at) - X[:3, 3]
    np.testing.assert_allclose(R[:, 2], to_target / np.linalg.norm(to_target), atol=1e-12)
    assert R[2, 1] < 0  # image y (down) points down in the world
