"""Where pickstation's model files live, and how Drake parsers find them."""

from __future__ import annotations

import importlib.resources
from pathlib import Path

from pydrake.multibody.parsing import PackageMap, Parser

PACKAGE_NAME = "pickstation"


def models_dir() -> Path:
    """The installed ``models/`` folder (holds ``package.xml``, ur5e/, scene/, scenarios/)."""
    return Path(str(importlib.resources.files("pickstation_models")))


def scenarios_file() -> Path:
    """The shipped scenario file with the named scenarios (``clutter``, ``empty``, ...)."""
    return models_dir() / "scenarios" / "scenarios.yaml"


def register_package(package_map: PackageMap) -> None:
    """Make ``package://pickstation/...`` URIs resolve to :func:`models_dir`."""
    if not package_map.Contains(PACKAGE_NAME):
        package_map.Add(PACKAGE_NAME, str(models_dir()))


def make_parser(plant, scene_graph=None) -> Parser:
    """A Drake ``Parser`` for ``plant`` that knows the ``pickstation`` package."""
    parser = Parser(plant) if scene_graph is None else Parser(plant, scene_graph)
    register_package(parser.package_map())
    return parser
