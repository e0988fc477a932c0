"""Shared fixtures: random grasp sets and simple meshes."""

from __future__ import annotations

import pytest
import trimesh


@pytest.fixture
def box_mesh() -> trimesh.Trimesh:
    """A 4 x 6 x 8 cm box resting on z = 0."""
    m = trimesh.creation.box((0.04, 0.06, 0.08))
    m.apply_translation([0.0, 0.0, 0.04])
    return m


@pytest.fixture
def cylinder_mesh() -> trimesh.Trimesh:
    """A cylinder of radius 2.5 cm and height 10 cm resting on z = 0."""
    m = trimesh.creation.cylinder(radius=0.025, height=0.10, sections=32)
    m.apply_translation([0.0, 0.0, 0.05])
    return m
