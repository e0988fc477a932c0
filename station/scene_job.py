"""The ``pickstation scene`` job: build a scenario, settle its clutter, save what it shows."""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator
from tqdm import tqdm

from station.cameras import intrinsics_matrix
from station.clutter import SettleReport, drop_and_settle
from station.images import (
    colorize_depth,
    colorize_labels,
    contact_sheet,
    depth_array,
    label_array,
    label_color,
    rgb_array,
    write_png,
)
from station.output_paths import check_output_dir, staged_dir
from station.replay import frame_cell, make_meshcat, start_recording, write_html_replay
from station.scenario import Scenario, dump_scenario
from station.sim_failure import simulation_failure
from station.station_builder import Station


@dataclasses.dataclass
class SceneResult:
    """What a scene run wrote and measured."""

    out_dir: Path
    report: SettleReport
    files: list[Path]
    wall_time_s: float
    sim_time_s: float

    def summary(self) -> str:
        r = self.report
        state = "settled" if r.settled else "NOT settled"
        lost = f", lost: {', '.join(r.lost)}" if r.lost else ""
        if r.redropped:
            lost += f", {r.redropped} re-drops"
        if r.strays:
            lost += f", outside the workspace: {', '.join(r.strays)}"
        return (
            f"{len(r.poses)} objects {state} after {r.time:.2f} s simulated "
            f"(max speed {r.max_speed * 1000:.2f} mm/s{lost}); "
            f"{self.sim_time_s:.2f} s simulated in {self.wall_time_s:.1f} s wall; "
            f"{len(self.files)} files in {self.out_dir}"
        )


def capture_camera(station: Station, root, name: str, out_dir: Path) -> list[Path]:
    """Save one camera's rgb, depth (PNG picture + float32 .npy [m]), label and intrinsics."""
    d = station.diagram
    files = []
    rgb = rgb_array(d.GetOutputPort(f"{name}.rgb_image").Eval(root))
    depth = depth_array(d.GetOutputPort(f"{name}.depth_image").Eval(root))
    files.append(write_png(out_dir / f"{name}_rgb.png", rgb))
    files.append(write_png(out_dir / f"{name}_depth.png", colorize_depth(depth)))
    np.save(out_dir / f"{name}_depth.npy", depth)
    files.append(out_dir / f"{name}_depth.npy")
    panels = [("rgb", rgb), ("depth [m]", colorize_depth(depth))]
    legend = None
    if d.HasOutputPort(f"{name}.label_image"):
        labels = label_array(d.GetOutputPort(f"{name}.label_image").Eval(root))
        label_picture = colorize_labels(labels)
        files.append(write_png(out_dir / f"{name}_label.png", label_picture))
        panels.append(("labels (objects)", label_picture))
        legend = [
            (o.name, label_color(int(o.body.index())))
            for o in station.objects
            if np.any(labels == int(o.body.index()))
        ]
    valid = depth[np.isfinite(depth) & (depth > 0)]
    if valid.size:
        panels[1] = (f"depth {valid.min():.2f}-{valid.max():.2f} m", panels[1][1])
    files.append(write_png(out_dir / f"{name}_overview.png", contact_sheet(panels, legend)))
    spec = next(c for c in station.cameras if c.name == name)
    X_WC = d.GetOutputPort(f"{name}.X_WC").Eval(root).GetAsMatrix4()
    meta = {
        "width": spec.width,
        "height": spec.height,
        "K": intrinsics_matrix(spec).tolist(),
        "X_WC": X_WC.tolist(),
        "depth_unit": "m",
        "invalid_depth": 0.0,
    }
    p = out_dir / f"{name}_camera.json"
    p.write_text(json.dumps(meta, indent=2))
    files.append(p)
    return files


def run_scene(
    scenario: Scenario,
    out_dir: str | Path,
    replay: bool = True,
    meshcat_port: int | None = None,
    show_progress: bool = True,
    base_dir: Path | None = None,
) -> SceneResult:
    """Drop the scenario's clutter, settle it, then write camera images, the settled poses
    (``poses.json``), the resolved scenario (``scenario.yaml``) and ``replay.html``.

    ``out_dir`` is checked before anything is built (:func:`check_scene_out`); the files go
    to a temporary sibling folder that replaces ``out_dir`` as a whole once all are written,
    so a failed run leaves ``out_dir`` as it was."""
    t0 = time.perf_counter()
    out = check_scene_out(out_dir)
    meshcat = make_meshcat(meshcat_port) if (replay or meshcat_port is not None) else None
    bars: list[tqdm] = []  # made once the station is built, so bad input prints one line

    def start(station: Station, simulator: Simulator) -> None:
        if meshcat is not None:
            frame_cell(meshcat)
            start_recording(meshcat)
        bars.append(
            tqdm(
                total=scenario.clutter.settle_time,
                desc="settling",
                unit="sim s",
                disable=not show_progress,
                mininterval=0.5,
                bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} sim s [{elapsed}]",
            )
        )

    def progress(t: float, t_max: float) -> None:
        bars[0].update(min(t, t_max) - bars[0].n)

    try:
        settled = drop_and_settle(
            scenario, meshcat=meshcat, base_dir=base_dir, before_settle=start, progress=progress
        )
    finally:
        for bar in bars:
            bar.close()
    station, simulator, report = settled.station, settled.simulator, settled.report
    root = simulator.get_mutable_context()
    if root.get_time() < scenario.simulation_duration:
        try:
            simulator.AdvanceTo(scenario.simulation_duration)
        except RuntimeError as e:  # a failed step: one line naming the objects
            raise simulation_failure(station, root, e, root.get_time()) from e
    files: list[Path] = []
    with staged_dir(out) as work:  # replaces ``out`` only once every file is written
        for cam in station.cameras:
            files += capture_camera(station, root, cam.name, work)
        (work / "poses.json").write_text(json.dumps(report.to_json(), indent=2))
        (work / "scenario.yaml").write_text(dump_scenario(scenario))
        files += [work / "poses.json", work / "scenario.yaml"]
        if meshcat is not None and replay:
            files.append(write_html_replay(meshcat, work / "replay.html"))
        files = [out / f.relative_to(work) for f in files]
    return SceneResult(out, report, files, time.perf_counter() - t0, root.get_time())


#: Files that mark a folder as a previous scene output, which a new run may replace.
SCENE_MARKERS = ("poses.json", "scenario.yaml")


def is_scene_output(path: Path) -> bool:
    """Whether ``path`` holds a previous ``pickstation scene`` output."""
    return all((Path(path) / name).is_file() for name in SCENE_MARKERS)


def check_scene_out(out_dir: str | Path, flag: str = "out_dir") -> Path:
    """Refuse a scene output folder that cannot be written or replaced (before any work):
    valid are a new path in a writable folder, an empty folder or a previous scene output."""
    return check_output_dir(
        out_dir,
        flag,
        replaceable=is_scene_output,
        what=f"a previous scene output (with {' and '.join(SCENE_MARKERS)})",
    )
