"""Detectors in the cell: built for the scenario's gripper with the shared box model, wired to
a station camera, and the ``pickstation detect`` command end to end (tiny scenes)."""

import json

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from perception.grasps import GraspSet
from station.cli.main import main
from station.detection import add_perception, detection_workspace, scenario_detector
from station.grasp_clearance import grasp_clearance
from station.scenario import load_scenario
from station.station_builder import make_station

TINY = "{clutter: {random_objects: 0, settle_time: 0.2}, simulation_duration: 0.2}"


def test_scenario_detector_uses_the_scenarios_gripper_and_clutter_region():
    sc = load_scenario(scenario_text="{gripper: {preset: robotiq_2f140}}")
    det = scenario_detector(sc)
    assert det.gripper.max_opening == pytest.approx(0.14)
    assert det.box_model == grasp_clearance(det.gripper).box_model(det.gripper)
    assert det.config.cloud.workspace == detection_workspace(sc)
    x0, x1, y0, y1 = sc.clutter.region
    w = detection_workspace(sc)
    assert w[0] < x0 < x1 < w[1] and w[2] < y0 < y1 < w[3]
    own = scenario_detector(sc, config_text="{cloud: {workspace: [0, 1, -1, 1, 0, 1]}}")
    assert own.config.cloud.workspace == [0, 1, -1, 1, 0, 1]  # a named crop is kept


def test_add_perception_reads_the_station_camera():
    sc = load_scenario(scenario_text="{objects: [{category: cuboid}], clutter: {settle_time: 0.1}}")
    builder = DiagramBuilder()
    station = make_station(sc)
    builder.AddSystem(station.diagram)
    system = add_perception(builder, station, scenario_detector(sc))
    diagram = builder.Build()
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    station.hold_inputs(ctx)  # the station inside a bigger diagram
    from station.clutter import place_clutter, settle

    place_clutter(station, ctx, np.random.default_rng(0))
    sim.Initialize()
    settle(station, sim)
    g = system.GetOutputPort("grasps_W").Eval(system.GetMyContextFromRoot(ctx))
    assert isinstance(g, GraspSet) and g.frame == "world" and len(g) > 0
    # The best grasp closes on the cuboid where it rests.
    X_WO = station.plant.GetFreeBodyPose(
        station.plant.GetMyContextFromRoot(ctx), station.objects[0].body
    )
    c = g.translations[0] + g.depths[0] * g.approaches[0]
    assert np.linalg.norm(c[:2] - X_WO.translation()[:2]) < 0.05


def test_detect_writes_its_files(tmp_path):
    out = tmp_path / "det"
    scenario = "{objects: [{category: soda_can}], clutter: {settle_time: 0.5}}"
    assert main(["detect", "--scenario-text", scenario, "--out", str(out), "--no-html"]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == ["camera.json", "detection.json", "detection.png", "grasps.npy"]
    rows = np.load(out / "grasps.npy")
    assert rows.ndim == 2 and rows.shape[1] == 17 and len(rows) > 0
    cam = json.loads((out / "camera.json").read_text())
    assert np.array(cam["K"]).shape == (3, 3) and np.array(cam["X_WC"]).shape == (4, 4)
    summary = json.loads((out / "detection.json").read_text())
    assert summary["num_grasps"] == len(rows) and summary["detector"] == "antipodal"
    assert set(summary["timings_ms"]) >= {"cloud", "postprocess", "total"}
    # A rerun replaces the previous output.
    assert main(["detect", "--scenario-text", scenario, "--out", str(out), "--no-html"]) == 0


def test_detect_html_view(tmp_path):
    out = tmp_path / "det"
    scenario = "{objects: [{category: cuboid}], clutter: {settle_time: 0.2}}"
    assert main(["detect", "--scenario-text", scenario, "--out", str(out)]) == 0
    html = (out / "grasps.html").read_text()
    assert html.startswith("<!DOCTYPE html>") or "<html" in html[:200]
    assert 1e4 < len(html) < 5e6


def test_eval_grasps_with_a_detector(tmp_path, capsys):
    js = tmp_path / "report.json"
    scenario = "{objects: [{category: cuboid}], clutter: {settle_time: 0.2}}"
    code = main(
        [
            "eval",
            "grasps",
            "--detector",
            "antipodal",
            "--scenario-text",
            scenario,
            "--no-sim",
            "--json",
            str(js),
        ]
    )
    assert code == 0
    out = capsys.readouterr().out
    assert "grasps from detector antipodal" in out
    report = json.loads(js.read_text())
    assert report["detector"] == "antipodal" and report["grasps_file"] is None


def test_bench_detect_quick_reports_speed_quality_and_what_is_unavailable(tmp_path):
    out = tmp_path / "b.json"
    assert main(["bench", "detect", "--quick", "--json", str(out)]) == 0
    r = json.loads(out.read_text())
    a = r["detectors"]["antipodal"]
    assert a["median_ms"] > 0 and set(a["stages_median_ms"]) >= {"cloud", "postprocess"}
    assert set(r["sets"]) == {"clutter", "clutter_2f140", "singulated"}
    for kind in ("clutter", "clutter_2f140", "singulated"):
        assert a[kind]["scenes"] == 1 and 0.0 <= a[kind]["collision_rate"] <= 1.0
    assert a["reproduce"]["scene"] == "clutter seed 1000" and a["reproduce"]["grasps"] > 0
    if "ngs" not in r["detectors"]:  # no checkpoint shipped yet: said, not crashed
        assert "no ngs checkpoint" in r["unavailable"]["ngs"]
    if "gpnet" not in r["detectors"]:
        assert "no gpnet checkpoint" in r["unavailable"]["gpnet"]
    one = a["singulated"]  # GPNet's rule figures against the object's full label set
    for k in (10, 30, 50, 100):
        assert 0.0 <= one[f"rule_success_at_{k}"] <= 1.0
        assert 0.0 <= one[f"coverage_at_{k}"] <= 1.0
    assert one["coverage_at_10"] <= one["coverage_at_100"]  # more grasps cover more labels


def test_detect_with_the_shipped_ngs_writes_its_heatmap(tmp_path):
    out = tmp_path / "d"
    assert main(["detect", "--detector", "ngs", "--out", str(out), "--no-html"]) == 0
    assert (out / "heatmap.png").is_file() and (out / "detection.png").is_file()
    report = json.loads((out / "detection.json").read_text())
    assert report["detector"] == "ngs" and report["num_grasps"] > 0
    assert "heatmap" in report["timings_ms"]
