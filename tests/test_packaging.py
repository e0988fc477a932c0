"""The distribution installs every package of the tree, and the layers import in one direction."""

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


def _imported_tops(path: Path) -> set[str]:
    tops = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            tops |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            tops.add(node.module.split(".")[0])
    return tops


def test_perception_and_planning_never_import_station_or_each_other():
    for pkg, forbidden in (
        ("perception", {"station", "planning"}),
        ("planning", {"station", "perception"}),
    ):
        for path in (ROOT / pkg).rglob("*.py"):
            bad = _imported_tops(path) & forbidden
            assert not bad, f"{path.relative_to(ROOT)} imports {sorted(bad)}"


def test_library_inits_do_not_export_benchmarks():
    for pkg in ("station", "perception", "planning"):
        tops = ast.parse((ROOT / pkg / "__init__.py").read_text())
        for node in ast.walk(tops):
            if isinstance(node, ast.ImportFrom) and node.module:
                assert ".bench" not in node.module, f"{pkg}/__init__.py imports {node.module}"
