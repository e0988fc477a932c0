"""Views of a settled scene for data generation: random camera poses on a hemisphere around
the workspace, and rendering (RGB, ideal depth, instance mask) at any camera pose.

Random views render through the scene graph's ``QueryObject`` with the same VTK engine and
intrinsics as the station's cameras, at a camera pose X_WC given per view, so no extra
sensors (or camera housings, which other views would see) are added to the station. Frames:
W world (z up), C camera (x right, y down, z forward). Units: m, rad, px.
"""

import dataclasses
import math

import numpy as np
from pydrake.geometry import (
    ClippingRange,
    ColorRenderCamera,
    DepthRange,
    DepthRenderCamera,
    RenderCameraCore,
    RenderLabel,
)
from pydrake.math import RigidTransform
from pydrake.systems.framework import Context

from perception.dataset import BACKGROUND_ID
from perception.frames import RgbdFrame
from station.camera_frames import camera_frame
from station.cameras import RENDERER, camera_info, intrinsics_matrix
from station.images import depth_array, label_array, rgb_array
from station.scenario import CameraSpec
from station.station_builder import Station


@dataclasses.dataclass
class ViewSampling:
    """Random views on a hemisphere looking at the workspace (SI units, degrees).

    count: random views per scene (the scenario's fixed cameras come in addition);
    distance: [min, max] camera distance from the look-at target [m]; elevation_deg:
    [min, max] angle above the table plane; azimuth_deg: [min, max] about the target's
    vertical, 0 = looking from +x (the camera-post side) towards -x; target: the look-at
    point in W [m]; target_jitter: uniform +- jitter of the target in x and y [m].
    """

    count: int = 2
    distance: list[float] = dataclasses.field(default_factory=lambda: [0.55, 0.85])
    elevation_deg: list[float] = dataclasses.field(default_factory=lambda: [40.0, 80.0])
    azimuth_deg: list[float] = dataclasses.field(default_factory=lambda: [-120.0, 120.0])
    target: list[float] = dataclasses.field(default_factory=lambda: [0.53, 0.0, 0.0])
    target_jitter: float = 0.05


def look_at(p_WC: np.ndarray, p_WT: np.ndarray) -> np.ndarray:
    """4x4 X_WC of a camera at ``p_WC`` looking at ``p_WT`` with image up towards +z."""
    z = np.asarray(p_WT, float) - np.asarray(p_WC, float)
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    if np.linalg.norm(x) < 1e-6:  # straight down: image x along -y of W
        x = np.array([0.0, -1.0, 0.0])
    x /= np.linalg.norm(x)
    X = np.eye(4)
    X[:3, :3] = np.c_[x, np.cross(z, x), z]
    X[:3, 3] = p_WC
    return X


def sample_view_poses(sampling: ViewSampling, rng: np.random.Generator) -> list[np.ndarray]:
    """``sampling.count`` camera poses X_WC (4x4) on the hemisphere (see ViewSampling)."""
    poses = []
    for _ in range(sampling.count):
        r = rng.uniform(*sampling.distance)
        el = math.radians(rng.uniform(*sampling.elevation_deg))
        az = math.radians(rng.uniform(*sampling.azimuth_deg))
        target = np.asarray(sampling.target, float).copy()
        target[:2] += rng.uniform(-sampling.target_jitter, sampling.target_jitter, 2)
        offset = r * np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), 0.0])
        offset[2] = r * math.sin(el)
        poses.append(look_at(target + offset, target))
    return poses


def render_fixed_camera(station: Station, root: Context, spec: CameraSpec) -> RgbdFrame:
    """The station's own camera ``spec.name`` through its ports: ideal depth (0 = invalid),
    ``labels`` the renderer's raw labels (see :func:`instance_mask`)."""
    return camera_frame(station, root, spec.name, ideal_depth=True, labels=True)


def render_at(
    station: Station, root: Context, spec: CameraSpec, X_WC: np.ndarray, name: str
) -> RgbdFrame:
    """Render with ``spec``'s intrinsics and clipping at camera pose X_WC (4x4, C in W), as
    the frame of camera ``name`` (raw render labels in ``labels``, depth 0 = invalid)."""
    query = station.diagram.GetOutputPort("query_object").Eval(root)
    core = RenderCameraCore(
        RENDERER, camera_info(spec), ClippingRange(spec.near, spec.far), RigidTransform()
    )
    color = ColorRenderCamera(core, False)
    depth_cam = DepthRenderCamera(core, DepthRange(spec.depth_min, spec.depth_max))
    world = station.scene_graph.world_frame_id()
    X = RigidTransform(X_WC)
    return RgbdFrame(
        rgb=rgb_array(query.RenderColorImage(color, world, X)),
        depth=depth_array(query.RenderDepthImage(depth_cam, world, X)),
        K=intrinsics_matrix(spec),
        X_WC=np.asarray(X_WC, dtype=float),
        camera=name,
        labels=label_array(query.RenderLabelImage(color, world, X)),
    )


def object_render_labels(station: Station) -> list[set[int]]:
    """For each station object, the render labels its perception geometry carries."""
    inspector = station.scene_graph.model_inspector()
    out = []
    for o in station.objects:
        labels = set()
        for gid in station.plant.GetVisualGeometriesForBody(o.body):
            props = inspector.GetPerceptionProperties(gid)
            if props is not None and props.HasProperty("label", "id"):
                labels.add(int(props.GetProperty("label", "id")))
        out.append(labels or {int(o.body.index())})
    return out


def instance_mask(labels: np.ndarray, object_labels: list[set[int]]) -> np.ndarray:
    """HxW int16: object_id (index into ``object_labels``) per pixel, else -1."""
    mask = np.full(labels.shape, BACKGROUND_ID, dtype=np.int16)
    reserved = {int(RenderLabel.kEmpty), int(RenderLabel.kDontCare), int(RenderLabel.kDoNotRender)}
    for object_id, values in enumerate(object_labels):
        for v in values - reserved:
            mask[labels == v] = object_id
    return mask
