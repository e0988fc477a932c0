"""RGBD cameras: Drake ``RgbdSensor``s from :class:`CameraSpec`, plus their housings."""

from __future__ import annotations

import numpy as np
from pydrake.geometry import (
    Box,
    ClippingRange,
    ColorRenderCamera,
    DepthRange,
    DepthRenderCamera,
    MakeRenderEngineVtk,
    RenderCameraCore,
    RenderEngineVtkParams,
    SceneGraph,
)
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.sensors import CameraInfo, RgbdSensor

from station.errors import ScenarioError
from station.scenario import CameraSpec, camera_pose_matrix

RENDERER = "pickstation_vtk"


def camera_info(spec: CameraSpec) -> CameraInfo:
    """Drake intrinsics of a camera spec (pixels).

    Our intrinsics (``CameraSpec``, :func:`intrinsics_matrix`, every RgbdFrame's K) follow
    OpenCV: pixel (u, v)'s centre is at (u, v), so the centre of a 640 px wide image is
    x = 319.5. Drake's renderer measures the principal point from the image's corner (pixel
    u spans [u, u + 1]), so it gets cx + 0.5, cy + 0.5. Passing cx unchanged rendered images
    half a pixel off their K: table points back-projected from the default camera sat
    0.39 mm above the table (0.000 mm with the shift), and object pixels 1.5 mm off their
    surfaces at 160 x 120."""
    return CameraInfo(spec.width, spec.height, spec.fx, spec.fy, spec.cx + 0.5, spec.cy + 0.5)


def intrinsics_matrix(spec: CameraSpec) -> np.ndarray:
    """3x3 pinhole matrix K of a camera spec (pixels)."""
    return np.array([[spec.fx, 0.0, spec.cx], [0.0, spec.fy, spec.cy], [0.0, 0.0, 1.0]])


def ensure_renderer(scene_graph: SceneGraph) -> None:
    """Add the headless VTK render engine once."""
    if not scene_graph.HasRenderer(RENDERER):
        params = RenderEngineVtkParams()
        params.default_clear_color = np.array([0.85, 0.88, 0.92])
        scene_graph.AddRenderer(RENDERER, MakeRenderEngineVtk(params))


def add_camera(
    builder: DiagramBuilder, plant: MultibodyPlant, scene_graph: SceneGraph, spec: CameraSpec
) -> RgbdSensor:
    """Add an RgbdSensor for ``spec``; its parent is ``spec.X_PC.base_frame`` (a plant frame)."""
    ensure_renderer(scene_graph)
    base = spec.X_PC.base_frame or "world"
    if not plant.HasFrameNamed(base):
        raise ScenarioError(
            f"cameras[{spec.name}].X_PC.base_frame {base!r} is not a frame of the plant; "
            "use 'world' or a body frame such as 'tool0'"
        )
    frame = plant.GetFrameByName(base)
    X_PC = RigidTransform(camera_pose_matrix(spec))
    X_BodyC = frame.GetFixedPoseInBodyFrame() @ X_PC
    parent_id = plant.GetBodyFrameIdOrThrow(frame.body().index())
    core = RenderCameraCore(
        RENDERER, camera_info(spec), ClippingRange(spec.near, spec.far), RigidTransform()
    )
    sensor = RgbdSensor(
        parent_id,
        X_BodyC,
        ColorRenderCamera(core, False),
        DepthRenderCamera(core, DepthRange(spec.depth_min, spec.depth_max)),
    )
    sensor.set_name(spec.name)
    builder.AddSystem(sensor)
    builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
    return sensor


def add_camera_housing(plant: MultibodyPlant, spec: CameraSpec) -> None:
    """A D435-sized housing just behind a world-fixed camera (visual only, not in images)."""
    if (spec.X_PC.base_frame or "world") != "world":
        return
    X_WC = RigidTransform(camera_pose_matrix(spec))
    X_CH = RigidTransform([0.0, 0.0, -0.02])
    plant.RegisterVisualGeometry(
        plant.world_body(),
        X_WC @ X_CH,
        Box(0.09, 0.025, 0.025),
        f"{spec.name}_housing",
        np.array([0.1, 0.1, 0.12, 1.0]),
    )
