"""Meshcat: a live viewer on request and a self-contained HTML replay of every run."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat, MeshcatParams


def make_meshcat(port: int | None = None) -> Meshcat:
    """A Meshcat server on localhost. ``port`` None picks a free one from 7000 up and keeps
    quiet (a recording for the HTML replay); a given port is announced for a live viewer."""
    params = MeshcatParams()
    params.host = "localhost"
    if port is not None:
        params.port = port
        return Meshcat(params)
    logger = logging.getLogger("drake")
    previous = logger.level
    logger.setLevel(logging.WARNING)
    try:
        return Meshcat(params)
    finally:
        logger.setLevel(previous)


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
