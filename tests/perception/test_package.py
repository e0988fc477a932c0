"""Package-level contracts: re-exports and the dependency direction."""

from __future__ import annotations

import ast
import pathlib

import perception

PERCEPTION_DIR = pathlib.Path(perception.__file__).parent


def test_public_names_are_exported():
    for name in perception.__all__:
        assert hasattr(perception, name), name
    for name in (
        "GraspSet",
        "nms",
        "evaluate_grasps",
        "sample_antipodal_grasps",
        "GripperSpec",
        "Detector",
        "make_detector",
        "PerceptionSystem",
        "prepare_cloud",
    ):
        assert name in perception.__all__


def test_perception_never_imports_station_or_planning():
    offenders = []
    files = sorted(PERCEPTION_DIR.rglob("*.py"))
    assert len(files) >= 8
    for path in files:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                roots = [a.name.split(".")[0] for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                roots = [node.module.split(".")[0]]
            else:
                continue
            offenders += [f"{path.name}: {r}" for r in roots if r in ("station", "planning")]
    assert offenders == []
