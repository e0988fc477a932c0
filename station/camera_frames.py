"""The station's cameras as ``RgbdFrame``s: what a real camera would give (RGB, the noisy
depth when the camera's noise model is on, K, X_WC), read from the station's ports."""

from __future__ import annotations

from typing import TYPE_CHECKING

from pydrake.systems.framework import Context

from perception.frames import RgbdFrame
from station.cameras import intrinsics_matrix
from station.errors import StationError
from station.images import depth_array, label_array, rgb_array

if TYPE_CHECKING:
    from station.station_builder import Station


def camera_spec(station: Station, camera: str | None = None):
    """The ``CameraSpec`` of camera ``camera`` (default: the scenario's first); a
    StationError naming the valid cameras otherwise."""
    names = [c.name for c in station.cameras]
    if not names:
        raise StationError("the scenario has no cameras; add one under 'cameras'")
    name = names[0] if camera is None else camera
    if name not in names:
        raise StationError(f"camera {name!r} is not in the scenario; valid: {', '.join(names)}")
    return station.cameras[names.index(name)]


def camera_frame(
    station: Station,
    root: Context,
    camera: str | None = None,
    *,
    ideal_depth: bool = False,
    labels: bool = False,
) -> RgbdFrame:
    """The current frame of camera ``camera`` (default: the scenario's first camera).

    Args:
      root: a root context of the station diagram or of a diagram that contains it.
      ideal_depth: the noise-free depth (data generation) instead of the sensor's.
      labels: include the renderer's raw label image (data generation and evaluation only).
    Depth is metres, 0 = invalid.
    """
    spec = camera_spec(station, camera)
    name = spec.name
    d = station.diagram
    root = d.GetMyContextFromRoot(root)  # the station's own context, or inside a bigger one
    depth_port = f"{name}.depth_image_ideal" if ideal_depth else f"{name}.depth_image"
    return RgbdFrame(
        rgb=rgb_array(d.GetOutputPort(f"{name}.rgb_image").Eval(root)),
        depth=depth_array(d.GetOutputPort(depth_port).Eval(root)),
        K=intrinsics_matrix(spec),
        X_WC=d.GetOutputPort(f"{name}.X_WC").Eval(root).GetAsMatrix4(),
        camera=name,
        labels=label_array(d.GetOutputPort(f"{name}.label_image").Eval(root)) if labels else None,
    )
