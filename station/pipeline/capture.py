"""One camera frame for the pick pipeline: the RGBD frame, the robot's own pixels (the
robot self-filter), and for evaluation only the object-id mask.

The self-filter is what a real cell does with its robot model: it knows where its own links
are and renders them. Here the camera's label image marks the pixels whose geometry belongs
to the arm or the gripper (their render labels, :func:`robot_render_labels`); those pixels
get invalid depth before detection and planning, so the gripper in view neither makes grasps
nor makes the start pose "in collision".

``object_ids`` (H, W) int16 is the station object index per pixel (-1 background): ground
truth for evaluating a detector (which object a grasp is on), never an input to one.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import RenderLabel
from pydrake.math import RigidTransform
from pydrake.systems.framework import Context, LeafSystem
from pydrake.systems.sensors import ImageDepth32F, ImageLabel16I, ImageRgba8U

from perception.frames import RgbdFrame
from station.camera_frames import camera_frame
from station.errors import StationError
from station.images import depth_array, label_array, rgb_array
from station.station_builder import Station

_RESERVED = {int(RenderLabel.kEmpty), int(RenderLabel.kDontCare), int(RenderLabel.kDoNotRender)}


def _body_labels(station: Station, bodies) -> set[int]:
    inspector = station.scene_graph.model_inspector()
    out: set[int] = set()
    for body in bodies:
        found = False
        for gid in station.plant.GetVisualGeometriesForBody(body):
            props = inspector.GetPerceptionProperties(gid)
            if props is not None and props.HasProperty("label", "id"):
                out.add(int(props.GetProperty("label", "id")))
                found = True
        if not found:
            out.add(int(body.index()))
    return out - _RESERVED


def robot_render_labels(station: Station) -> set[int]:
    """The render labels of every arm and gripper body's perception geometry."""
    plant = station.plant
    bodies = [
        plant.get_body(i)
        for inst in (station.arm, station.gripper)
        for i in plant.GetBodyIndices(inst)
    ]
    return _body_labels(station, bodies)


def object_render_labels(station: Station) -> list[set[int]]:
    """For each station object (in ``station.objects`` order), its render labels."""
    return [_body_labels(station, [o.body]) for o in station.objects]


@dataclasses.dataclass(frozen=True)
class Capture:
    """A captured frame: ``frame`` with the robot's pixels invalid (depth 0), the robot mask
    (H, W) bool, and the ground-truth object-id mask (H, W) int16 (-1: none)."""

    frame: RgbdFrame
    robot_mask: np.ndarray
    object_ids: np.ndarray


def capture(station: Station, root: Context, camera: str | None = None) -> Capture:
    """Render ``camera`` (default: the first) now and filter the robot out of it. Needs the
    camera's label image (``label_image: true``, the default)."""
    frame = camera_frame(station, root, camera, labels=True)
    return filtered(frame, robot_render_labels(station), object_render_labels(station))


#: Pixels the robot mask grows by: depth at a silhouette's edge mixes the robot and what
#: lies behind it (the renderer's edge pixels carry no robot label), and those phantom
#: points next to the gripper would make grasps on it when it is near an object.
ROBOT_MARGIN_PX = 3


def declare_camera_inputs(system: LeafSystem) -> None:
    """Declare a system's camera input ports: ``color_image``, ``depth_image``,
    ``label_image`` (Drake images) and ``X_WC`` (RigidTransform), all abstract."""
    system.DeclareAbstractInputPort("color_image", AbstractValue.Make(ImageRgba8U()))
    system.DeclareAbstractInputPort("depth_image", AbstractValue.Make(ImageDepth32F()))
    system.DeclareAbstractInputPort("label_image", AbstractValue.Make(ImageLabel16I()))
    system.DeclareAbstractInputPort("X_WC", AbstractValue.Make(RigidTransform()))


def connect_camera(builder, station_system, system: LeafSystem, camera: str) -> None:
    """Connect a station camera's rgb, depth, label and pose outputs to the inputs
    :func:`declare_camera_inputs` declared on ``system`` (both added to ``builder``)."""
    for out, inp in (("rgb_image", "color_image"), ("depth_image", "depth_image"),
                     ("label_image", "label_image"), ("X_WC", "X_WC")):  # fmt: skip
        builder.Connect(station_system.GetOutputPort(f"{camera}.{out}"), system.GetInputPort(inp))


def frame_from_inputs(
    system: LeafSystem, context: Context, K: np.ndarray, camera: str
) -> RgbdFrame:
    """The RgbdFrame on a system's camera inputs (:func:`declare_camera_inputs`) now; the
    images are rendered when this is called, not before."""
    return RgbdFrame(
        rgb=rgb_array(system.GetInputPort("color_image").Eval(context)),
        depth=depth_array(system.GetInputPort("depth_image").Eval(context)),
        K=K,
        X_WC=system.GetInputPort("X_WC").Eval(context).GetAsMatrix4(),
        camera=camera,
        labels=label_array(system.GetInputPort("label_image").Eval(context)),
    )


def filtered(
    frame: RgbdFrame,
    robot_labels: set[int],
    object_labels: list[set[int]],
    margin_px: int = ROBOT_MARGIN_PX,
) -> Capture:
    """The :class:`Capture` of a frame that carries its label image; the robot mask grows by
    ``margin_px`` pixels."""
    if frame.labels is None:
        raise StationError(
            f"camera {frame.camera!r} has no label image; the pipeline's robot self-filter "
            "needs one (set label_image: true on the camera)"
        )
    labels = np.asarray(frame.labels)
    robot = np.isin(labels, sorted(robot_labels))
    if margin_px > 0 and robot.any():
        import cv2

        k = 2 * int(margin_px) + 1
        robot = cv2.dilate(robot.astype(np.uint8), np.ones((k, k), np.uint8)).astype(bool)
    ids = np.full(labels.shape, -1, dtype=np.int16)
    for k, values in enumerate(object_labels):
        if values:
            ids[np.isin(labels, sorted(values))] = k
    depth = np.where(robot, 0.0, frame.depth).astype(np.float32)
    return Capture(frame.replace(depth=depth, labels=None), robot, ids)
