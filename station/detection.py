"""Detectors in the cell: built for the scenario's gripper and the shared clearance, wired to a
camera's ports, and the ``pickstation detect`` job (settle, capture, detect, save).

Composition lives here (``perception`` knows nothing of scenarios): the detector gets the
scenario gripper's ``GripperSpec``, the one collision box model of labels, trials and planning
(``station.grasp_clearance``), and, unless its config names one, a workspace crop around the
scenario's clutter region.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
from pydrake.geometry import Rgba
from pydrake.perception import BaseField, Fields, PointCloud
from pydrake.systems.framework import DiagramBuilder

from perception.cloud import project_points
from perception.detectors import Detector, load_detector_config, make_detector
from perception.frames import RgbdFrame
from perception.grasps.grasp_set import GraspSet
from perception.grasps.gripper import GripperSpec
from perception.system import PerceptionSystem
from station.camera_frames import camera_frame, camera_spec
from station.cameras import intrinsics_matrix
from station.clutter import SettleReport, drop_and_settle
from station.errors import StationError
from station.evaluation.picture import (
    detection_picture,
    grasp_segments,
    heatmap_picture,
    score_colors,
)
from station.grasp_clearance import grasp_clearance
from station.images import write_png
from station.output_paths import check_output_dir, staged_dir
from station.replay import frame_cell, make_meshcat
from station.scenario import Scenario
from station.station_builder import Station, gripper_spec_of

#: Heights of the default workspace crop over the table top [m].
WORKSPACE_Z = (-0.05, 0.45)


def detection_workspace(scenario: Scenario) -> list[float]:
    """[x_min, x_max, y_min, y_max, z_min, z_max] in W: the clutter region grown by
    ``clutter.workspace_margin`` (the workspace the clutter settles in), from
    ``WORKSPACE_Z[0]`` to ``WORKSPACE_Z[1]`` over the table."""
    x0, x1, y0, y1 = scenario.clutter.region
    m = scenario.clutter.workspace_margin
    return [x0 - m, x1 + m, y0 - m, y1 + m, WORKSPACE_Z[0], WORKSPACE_Z[1]]


def station_detector(
    gripper: GripperSpec,
    name: str = "antipodal",
    config: Any = None,
    *,
    config_file: str | Path | None = None,
    config_text: str | None = None,
    workspace: list[float] | None = None,
) -> Detector:
    """Detector ``name`` for ``gripper``, its collision check with the shared box model
    (``station.grasp_clearance``). ``config`` (a detector config object) or ``config_file``
    / ``config_text`` (YAML over the defaults); a config without a workspace crop gets
    ``workspace`` (when given)."""
    if config is None:
        config = load_detector_config(name, config_file, config_text)
    cloud = getattr(config, "cloud", None)
    if workspace is not None and cloud is not None and cloud.workspace is None:
        config = dataclasses.replace(
            config, cloud=dataclasses.replace(cloud, workspace=list(workspace))
        )
    return make_detector(name, config, gripper, grasp_clearance(gripper).box_model(gripper))


def scenario_detector(
    scenario: Scenario,
    name: str = "antipodal",
    config: Any = None,
    *,
    config_file: str | Path | None = None,
    config_text: str | None = None,
) -> Detector:
    """:func:`station_detector` for the scenario's gripper, cropping to
    :func:`detection_workspace` unless the config names a workspace."""
    return station_detector(
        gripper_spec_of(scenario),
        name,
        config,
        config_file=config_file,
        config_text=config_text,
        workspace=detection_workspace(scenario),
    )


def add_perception(
    builder: DiagramBuilder,
    station: Station,
    detector: Detector,
    camera: str | None = None,
    *,
    period: float | None = None,
    seed: int = 0,
) -> PerceptionSystem:
    """Add a :class:`PerceptionSystem` for ``detector`` on camera ``camera`` (default: the
    first) of ``station`` (added to ``builder`` as ``station.diagram``) and connect its image
    and pose inputs to the station's camera ports."""
    spec = camera_spec(station, camera)
    name = spec.name
    system = builder.AddSystem(
        PerceptionSystem(detector, intrinsics_matrix(spec), camera=name, period=period, seed=seed)
    )
    system.set_name(f"perception_{name}")
    d = station.diagram
    builder.Connect(d.GetOutputPort(f"{name}.rgb_image"), system.GetInputPort("color_image"))
    builder.Connect(d.GetOutputPort(f"{name}.depth_image"), system.GetInputPort("depth_image"))
    builder.Connect(d.GetOutputPort(f"{name}.X_WC"), system.GetInputPort("X_WC"))
    return system


# --- the ``pickstation detect`` job ------------------------------------------------------

#: Every this-th pixel row and column goes into the HTML page's point cloud.
HTML_PIXEL_STRIDE = 3

#: Files that mark a folder as a previous detect output, which a new run may replace.
DETECT_MARKERS = ("grasps.npy", "camera.json", "detection.json")


def check_detect_out(out_dir: str | Path, flag: str = "--out") -> Path:
    """Refuse an output folder that cannot be written or replaced, before any work."""
    return check_output_dir(
        out_dir,
        flag,
        replaceable=lambda p: all((Path(p) / n).is_file() for n in DETECT_MARKERS),
        what=f"a previous detect output (with {', '.join(DETECT_MARKERS)})",
    )


@dataclasses.dataclass
class DetectResult:
    """What a detect run found and wrote."""

    out_dir: Path
    detector: str
    grasps_C: GraspSet
    frame: RgbdFrame
    timings_ms: dict[str, float]
    settle: SettleReport
    files: list[Path]

    def summary(self) -> str:
        g = self.grasps_C
        best = f", best score {g.scores[0]:.3f}" if len(g) else ""
        return (
            f"{self.detector}: {len(g)} grasps on camera {self.frame.camera}{best} in "
            f"{self.timings_ms.get('total', float('nan')):.0f} ms "
            f"({', '.join(f'{k} {v:.0f}' for k, v in self.timings_ms.items() if k != 'total')}); "
            f"{len(self.files)} files in {self.out_dir}"
        )


def camera_json(frame: RgbdFrame) -> dict:
    """The frame's camera: name, image size, K [px] and X_WC (4x4) as JSON."""
    return {
        "camera": frame.camera,
        "width": frame.width,
        "height": frame.height,
        "K": np.asarray(frame.K).tolist(),
        "X_WC": np.asarray(frame.X_WC).tolist(),
        "depth_units": "m",
        "grasp_frame": "camera",
    }


def grasps_html(frame: RgbdFrame, grasps_W: GraspSet, model, max_grasps: int = 30) -> str:
    """A self-contained Meshcat page: the frame's coloured point cloud and the best
    ``max_grasps`` grasps (world frame) as finger outlines in score colours."""
    meshcat = make_meshcat()
    try:
        frame_cell(meshcat)
        stride = np.zeros((frame.height, frame.width), dtype=bool)
        stride[::HTML_PIXEL_STRIDE, ::HTML_PIXEL_STRIDE] = True  # a page of about 1 MB
        p_W, px = frame.points_W(stride)
        cloud = PointCloud(len(p_W), Fields(BaseField.kXYZs | BaseField.kRGBs))
        cloud.mutable_xyzs()[:] = p_W.T
        cloud.mutable_rgbs()[:] = frame.rgb[px[:, 0], px[:, 1]].T
        meshcat.SetObject("/detection/cloud", cloud, point_size=0.003)
        g = grasps_W[:max_grasps]
        colors = score_colors(g.scores)
        for i, seg in enumerate(grasp_segments(g, model)):
            c = colors[i]
            meshcat.SetLineSegments(
                f"/detection/grasps/{i:03d}",
                seg[:, 0].T.copy(),
                seg[:, 1].T.copy(),
                3.0 if i < 10 else 1.5,
                Rgba(c[0] / 255, c[1] / 255, c[2] / 255, 1.0),
            )
        return meshcat.StaticHtml()
    finally:
        meshcat.Delete()


def run_detect(
    scenario: Scenario,
    out_dir: str | Path,
    detector: Detector,
    *,
    camera: str | None = None,
    base_dir: Path | None = None,
    html: bool = True,
) -> DetectResult:
    """Settle the scenario, capture ``camera`` (default: the first), detect, and write
    ``grasps.npy`` (graspnetAPI rows, camera frame), ``camera.json``, ``detection.png``
    (top grasps on the RGB image), ``heatmap.png`` (a detector with a grasp heatmap: it
    over the image, with the patch centres), ``grasps.html`` (Meshcat: grasps over the point cloud)
    and ``detection.json`` (counts and stage timings). The folder is replaced as a whole
    once every file is written."""
    out = check_detect_out(out_dir)
    if not scenario.cameras:
        raise StationError("the scenario has no cameras; add one under 'cameras'")
    settled = drop_and_settle(scenario, base_dir=base_dir)
    root = settled.simulator.get_mutable_context()
    frame = camera_frame(settled.station, root, camera)
    t0 = time.perf_counter()
    grasps_C = detector.detect(frame, rng=np.random.default_rng(scenario.random_seed))
    wall_ms = 1e3 * (time.perf_counter() - t0)
    timings = detector.last_timings.as_ms()
    grasps_W = grasps_C.transformed(frame.X_WC, "world")
    model = getattr(detector, "box_model", None)
    files: list[Path] = []
    with staged_dir(out) as work:
        grasps_C.save_npy(work / "grasps.npy")
        (work / "camera.json").write_text(json.dumps(camera_json(frame), indent=2))
        write_png(work / "detection.png", detection_picture(frame, grasps_W, model))
        summary = {
            "detector": detector.name,
            "camera": frame.camera,
            "num_grasps": len(grasps_C),
            "timings_ms": timings,
            "wall_ms": wall_ms,
            "scores": grasps_C.scores.tolist(),
            "settle": settled.report.to_json(),
        }
        counts = getattr(detector, "last_counts", None)
        if counts is not None:
            summary["counts"] = dataclasses.asdict(counts)
        (work / "detection.json").write_text(json.dumps(summary, indent=2))
        names = ["grasps.npy", "camera.json", "detection.png", "detection.json"]
        heatmap = getattr(detector, "heatmap", None)
        if heatmap is not None:  # the ngs detector's grasp heatmap and its patch centres
            prob = heatmap.predict(frame)
            peaks = project_points(detector.heatmap_centers(frame, prob), frame.K)
            write_png(work / "heatmap.png", heatmap_picture(frame, prob, peaks))
            names.append("heatmap.png")
        if html:
            (work / "grasps.html").write_text(grasps_html(frame, grasps_W, model))
            names.append("grasps.html")
        files = [out / n for n in names]
    return DetectResult(out, detector.name, grasps_C, frame, timings, settled.report, files)
