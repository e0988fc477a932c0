"""CLI smoke tests with tiny horizons, and the documented bad-input behaviour."""

import json
import math
import subprocess
import sys

import pytest

from station.cli.main import main

TINY = "{clutter: {settle_time: 0.1}, simulation_duration: 0.1}"


def test_scene_writes_images_poses_and_replay(tmp_path, capsys):
    out = tmp_path / "scene"
    assert main(["scene", "--scenario-text", TINY, "--out", str(out), "--quiet"]) == 0
    for name in (
        "scene_camera_rgb.png",
        "scene_camera_depth.png",
        "scene_camera_depth.npy",
        "scene_camera_label.png",
        "scene_camera_camera.json",
        "poses.json",
        "scenario.yaml",
        "replay.html",
    ):
        assert (out / name).is_file(), name
    poses = json.loads((out / "poses.json").read_text())
    assert len(poses["poses"]) == 6
    html = (out / "replay.html").read_text()
    assert "<html" in html.lower() and len(html) > 10000
    assert "6 objects" in capsys.readouterr().out


def test_scene_with_a_user_mesh(tmp_path):
    import numpy as np
    import trimesh

    profile = np.array(
        [[0.0, 0], [0.04, 0], [0.04, 0.09], [0.034, 0.09], [0.034, 0.008], [0.0, 0.008]]
    )
    trimesh.creation.revolve(profile, sections=32).export(tmp_path / "cup.obj")
    (tmp_path / "s.yaml").write_text(
        "mine:\n  objects:\n  - !MeshObject { file: cup.obj, density: 800 }\n"
        "  cameras: [{name: cam, X_PC: {translation: [0.9, 0, 0.6]}, look_at: [0.5, 0, 0]}]\n"
        "  clutter: { settle_time: 0.3 }\n"
    )
    out = tmp_path / "out"
    args = ["scene", "--scenario-file", str(tmp_path / "s.yaml"), "--scenario-name", "mine"]
    assert main([*args, "--out", str(out), "--no-replay", "--quiet"]) == 0
    poses = json.loads((out / "poses.json").read_text())
    assert list(poses["poses"]) == ["cup_0"]
    assert (out / "cam_rgb.png").is_file() and not (out / "replay.html").exists()


def test_bench_station_quick_json(tmp_path):
    path = tmp_path / "bench.json"
    assert main(["bench", "station", "--quick", "--json", str(path)]) == 0
    data = json.loads(path.read_text())
    for key in ("fk_max_error_m", "settle_drift_m", "realtime_factor", "render_ms", "objects"):
        assert key in data
    assert data["rss_growth"]["stations"] == 8
    assert math.isfinite(data["rss_growth_mb_per_100_stations"])
    assert data["user_mesh_realtime_factor"] > 0 and "user_mesh_error" not in data
    assert data["fk_max_error_m"] < 1e-6 and data["objects"] == 6
    by_objects = data["realtime_factor_by_objects"]
    assert set(by_objects) == {"0", "6"} and all(v > 0 for v in by_objects.values())


def test_bench_trials_quick_json(tmp_path):
    path = tmp_path / "trials.json"
    assert main(["bench", "trials", "--quick", "--json", str(path)]) == 0
    out = json.loads(path.read_text())
    assert out["trials"] == 9 and out["trials_per_s"] > 0
    assert 0.0 <= out["reference_outcome_agreement"] <= 1.0
    assert sum(out["outcomes"].values()) == sum(out["reference_outcomes"].values()) == 9


def test_bench_planning_quick_json(tmp_path):
    path = tmp_path / "planning.json"
    assert main(["bench", "planning", "--quick", "--json", str(path)]) == 0
    data = json.loads(path.read_text())
    assert data["suite"]["queries_per_scene"] == 10
    for key in ("success_rate", "median_us", "drake_success_rate", "drake_median_us"):
        assert key in data["ik"]
    for key in ("success_rate", "median_ms", "p95_ms", "path_length_rad"):
        assert key in data["plan"]
    for key in ("median_ms", "duration_ratio_vs_drake", "max_limit_violation"):
        assert key in data["toppra"]
    assert data["plan"]["feasible"] > 0 and data["toppra"]["trajectories"] > 0


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["scene", "--scenario-text", "{random_sed: 1}"], "random_sed"),
        (["scene", "--scenario-name", "nope"], "valid: clutter"),
        (
            ["scene", "--scenario-text", "{objects: [!MeshObject {file: missing.obj}]}"],
            "does not exist",
        ),
        (
            ["scene", "--scenario-text", "{objects: [!MeshObject {file: a.obj, scale: -1}]}"],
            "scale",
        ),
        (["clear", "--pipeline-config-text", "{lift_factr: 0.5}"], "lift_factr"),
        (["clear", "--pipeline-config-text", "{lift_factor: 2}"], "lift_factor must be in"),
        (["bench", "planets"], "invalid choice"),
        (["dance"], "invalid choice"),
    ],
)
def test_bad_input_is_one_line_exit_2_no_traceback(tmp_path, args, fragment):
    proc = subprocess.run(
        [sys.executable, "-m", "station.cli.main", *args, "--out", str(tmp_path)]
        if args[0] == "scene"
        else [sys.executable, "-m", "station.cli.main", *args],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert proc.returncode == 2
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, proc.stderr
    assert fragment in lines[0] and "Traceback" not in proc.stderr
