"""The distribution installs every package of the tree; library inits export no benchmarks.
(The import direction is checked in tests/perception/test_package.py and the planning tests.)"""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _packages_in_tree() -> set[str]:
    return {
        ".".join(p.parent.relative_to(ROOT).parts)
        for top in ("station", "perception", "planning")
        for p in (ROOT / top).rglob("__init__.py")
    }


def test_pyproject_lists_every_package():
    tomllib = pytest.importorskip("tomllib")  # Python 3.11+
    listed = set(
        tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]
    )
    missing = _packages_in_tree() - listed
    assert not missing, f"add to [tool.setuptools] packages: {sorted(missing)}"


def test_library_inits_do_not_export_benchmarks():
    for pkg in ("station", "perception", "planning"):
        tops = ast.parse((ROOT / pkg / "__init__.py").read_text())
        for node in ast.walk(tops):
            if isinstance(node, ast.ImportFrom) and node.module:
                assert ".bench" not in node.module, f"{pkg}/__init__.py imports {node.module}"
