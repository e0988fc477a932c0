"""Meshcat: a live viewer on request and a self-contained HTML replay of every run."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat, MeshcatParams

from station.errors import StationError


def make_meshcat(port: int | None = None) -> Meshcat:
    """A Meshcat server on localhost. ``port`` None picks a free one from 7000 up and keeps
    quiet (a recording for the HTML replay); a given port is announced for a live viewer."""
    params = MeshcatParams()
    params.host = "localhost"
    if port is not None:
        params.port = check_meshcat_port(port)
        try:
            return Meshcat(params)
        except RuntimeError as e:
            raise StationError(
                f"Meshcat could not listen on port {port} ({' '.join(str(e).split())}); "
                "give a free port, or 0 for any free port"
            ) from None
    logger = logging.getLogger("drake")
    previous = logger.level
    logger.setLevel(logging.WARNING)
    try:
        return Meshcat(params)
    finally:
        logger.setLevel(previous)


#: Ports Meshcat can listen on: 0 (any free port) or an unprivileged TCP port.
MESHCAT_PORTS = (1024, 65535)


def check_meshcat_port(port: int) -> int:
    """``port`` if Meshcat can listen on it (0, or 1024..65535); else a StationError."""
    lo, hi = MESHCAT_PORTS
    if not (
        isinstance(port, int) and not isinstance(port, bool) and (port == 0 or lo <= port <= hi)
    ):
        raise StationError(f"Meshcat port must be 0 (any free port) or {lo}..{hi}, got {port!r}")
    return port


def frame_cell(meshcat: Meshcat) -> None:
    """Hide the floor grid (it would cut through the table top at z = 0) and look at the
    cell from the front-left, a little above the table."""
    meshcat.SetProperty("/Grid", "visible", False)
    meshcat.SetProperty("/Axes", "visible", False)
    meshcat.SetCameraPose(np.array([1.6, 1.1, 0.9]), np.array([0.35, 0.0, 0.1]))


def start_recording(meshcat: Meshcat) -> None:
    """Record every frame the visualizer publishes from now on."""
    meshcat.StartRecording(set_visualizations_while_recording=False)


def write_html_replay(meshcat: Meshcat, path: str | Path) -> Path:
    """Stop recording, publish the animation and save it as one static HTML file."""
    meshcat.StopRecording()
    meshcat.PublishRecording()
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(meshcat.StaticHtml())
    return p
